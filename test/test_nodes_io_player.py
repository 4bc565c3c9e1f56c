"""player over DDS: recorded bytes republished (stamps kept), rate, topic selection, start offset, loop, /clock."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from hostile_cases import Case
from nodes_io_fixtures import STALLED_SUBSCRIBER, T0_NS, OutputWatcher, marker_frame, node_cmd
from ros_helpers import spawn, spin_until

MARKERS_TOPIC = "/wheelchair/markers/raw"
OTHER_TOPIC = "/wheelchair/note"
N, RATE = 100, 100.0  # 1 s of frames


@pytest.fixture
def bag(tmp_path):
    """A bag of 100 MarkerFrames at 100 Hz plus a String topic at 10 Hz, logged at the capture times."""
    from rclpy.serialization import serialize_message
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from wheelchair_ros.bags.writer import BagWriter
    from wheelchair_ros.nodes.qos import qos_list_to_yaml

    path = tmp_path / "two.mcap"
    qos = qos_list_to_yaml([QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)])
    with BagWriter(path, flush_interval=None) as w:
        w.add_topic(MARKERS_TOPIC, "wheelchair_msgs/msg/MarkerFrame", qos)
        w.add_topic(OTHER_TOPIC, "std_msgs/msg/String", qos)
        for k in range(N):
            t = T0_NS + round(k * 1e9 / RATE)
            w.write(MARKERS_TOPIC, serialize_message(marker_frame(k, 1000 + k, t)), t)
            if k % 10 == 0:
                w.write(OTHER_TOPIC, serialize_message(String(data=f"note {k}")), t)
    return path


@pytest.fixture
def node_and_executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ex = SingleThreadedExecutor(context=ros_context)
    n = Node("player_test", context=ros_context)
    ex.add_node(n)
    yield n, ex
    n.destroy_node()
    ex.shutdown()


def _subscribe(node, with_clock=False):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from wheelchair_msgs.msg import MarkerFrame

    got = {"markers": [], "other": [], "clock": []}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(MarkerFrame, MARKERS_TOPIC, lambda m: got["markers"].append((time.monotonic(), m)), qos)
    node.create_subscription(String, OTHER_TOPIC, lambda m: got["other"].append(m), qos)
    if with_clock:
        node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(m.clock.sec * 10**9 + m.clock.nanosec), 100)
    return got


@pytest.mark.timeout(60)
def test_player_rate_topics_and_clock(bag, node_and_executor):
    node, ex = node_and_executor
    got = _subscribe(node, with_clock=True)
    proc = spawn(node_cmd("player", f"bag:={bag}", "rate:=2.0", f"topics:=[{MARKERS_TOPIC}]", "clock:=true",
                          "wait_for_subscribers:=1"))
    out = OutputWatcher(proc)
    assert spin_until(ex, lambda: proc.poll() is not None, 30.0), out.text
    spin_until(ex, lambda: len(got["markers"]) >= N, 3.0)
    assert proc.returncode == 0, out.text
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in got["markers"]]
    assert stamps == [T0_NS + round(k * 1e9 / RATE) for k in range(N)]      # original capture stamps
    assert [m.frame_number for _, m in got["markers"]] == list(range(1000, 1000 + N))
    assert got["other"] == []                                                # not selected
    span = got["markers"][-1][0] - got["markers"][0][0]
    assert 0.3 < span < 0.9, f"1 s of frames at rate 2 took {span:.3f} s"
    clock = got["clock"]
    assert clock and clock == sorted(clock) and T0_NS <= clock[0] and clock[-1] == stamps[-1]


@pytest.mark.timeout(60)
def test_player_start_offset_and_loop(bag, node_and_executor):
    node, ex = node_and_executor
    got = _subscribe(node)
    proc = spawn(node_cmd("player", f"bag:={bag}", "rate:=4.0", "start_offset:=0.5", "loop:=true",
                          "wait_for_subscribers:=1"))
    out = OutputWatcher(proc)
    try:
        assert spin_until(ex, lambda: len(got["markers"]) >= 120, 30.0), out.text
    finally:
        rc = out.stop()
    assert rc == 0, out.text
    numbers = [m.frame_number for _, m in got["markers"]]
    assert numbers[:50] == list(range(1050, 1100))         # from 0.5 s into the bag to its end
    assert numbers[50:100] == list(range(1050, 1100))      # and again: the loop restarts at the offset
    notes = [m.data for m in got["other"]]
    assert notes[:5] == [f"note {k}" for k in range(50, 100, 10)]


@pytest.mark.timeout(90)
def test_player_never_ends_0_with_messages_unacknowledged(bag):
    """A subscriber frozen mid-replay (SIGSTOP: starved on a busy machine) never acknowledges the
    rest: after ``ack_timeout`` the player names the topic and exits 3, not 0 (it used to ignore
    wait_for_all_acked's answer)."""
    sub = spawn(["-c", STALLED_SUBSCRIBER])
    sub_out = OutputWatcher(sub)
    proc = spawn(node_cmd("player", f"bag:={bag}", "rate:=0.33", f"topics:=[{MARKERS_TOPIC}]",
                          "wait_for_subscribers:=1", "ack_timeout:=2.0"))        # 3 s of replay
    out = OutputWatcher(proc)
    try:
        assert sub_out.wait_for("frame", 40.0), out.text + "\n".join(sub_out.lines)
        os.killpg(sub.pid, signal.SIGSTOP)
        rc = out.wait(40.0)
    finally:
        os.killpg(sub.pid, signal.SIGCONT)
        sub_out.stop()
        out.stop()
    assert rc == 3, out.text
    assert (f"data missing: not every subscriber acknowledged every message of {MARKERS_TOPIC} within 2 s"
            in out.text), out.text


@pytest.mark.timeout(120)
def test_a_launched_player_with_data_missing_is_not_replayed_again(bag):
    """The launcher restarts a node that died, but a player that ended with 3 (a subscriber did not
    acknowledge everything) finished its replay: a second one would duplicate what did arrive. It
    is not restarted, and the launch ends with 3, naming the data missing."""
    import io

    from wheelchair_ros.launch import Launcher, NodeSpec

    sub = spawn(["-c", STALLED_SUBSCRIBER])
    sub_out = OutputWatcher(sub)
    out = io.StringIO()
    spec = NodeSpec("player", {"bag": str(bag), "rate": 0.33, "topics": [MARKERS_TOPIC],
                               "wait_for_subscribers": 1, "ack_timeout": 2.0})
    launcher = Launcher([spec], out=out)

    def freeze():                      # the launcher must run in the main thread (signal handlers)
        if sub_out.wait_for("frame", 60.0):
            os.killpg(sub.pid, signal.SIGSTOP)

    t = threading.Thread(target=freeze, daemon=True)
    t.start()
    try:
        rc = launcher.run()
    finally:
        t.join(5.0)
        os.killpg(sub.pid, signal.SIGCONT)
        sub_out.stop()
    text = out.getvalue()
    assert rc == 3, text
    assert text.count("started player") == 1 and "restarting" not in text, text
    assert "player exited (exit code 3, data missing)" in text, text
    assert "completed with data missing (exit code 3)" in text.splitlines()[-1], text


HOSTILE_CASES = [
    Case("slow subscriber", "player: a subscriber frozen (SIGSTOP) mid-replay",
         "exit 3, the topic named as not acknowledged; never a silent 0",
         "test_player_never_ends_0_with_messages_unacknowledged"),
    Case("slow subscriber", "launched player: a subscriber frozen (SIGSTOP) mid-replay",
         "exit 3, not restarted (no duplicate replay), the launch ends with 3",
         "test_a_launched_player_with_data_missing_is_not_replayed_again"),
]
