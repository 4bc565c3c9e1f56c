"""player over DDS: recorded bytes republished (stamps kept), rate, topic selection, start offset, loop, /clock."""

from __future__ import annotations

import time

import pytest
from nodes_io_fixtures import T0_NS, OutputWatcher, marker_frame, node_cmd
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
