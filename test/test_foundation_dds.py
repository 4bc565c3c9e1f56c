"""Real DDS across processes: every message type, the service, the action, and MCAP recording."""

from __future__ import annotations

import time

import pytest
from ros_helpers import spawn, spin_until, stop
from ros_peer import fill, message_class

MESSAGE_TYPES = [f"wheelchair_msgs/msg/{n}" for n in (
    "MarkerFrame", "SagittalFrame", "SegmentEnergies", "StrokeEvent", "StrokeParameters", "LedgerEntry",
    "StrokePhase", "StrokeSolution", "CycleSummary", "SearchAxis")]


def _wait_ready(proc, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.strip() == "ready":
            return
        if proc.poll() is not None:
            raise AssertionError(f"peer exited with {proc.returncode}: {proc.stdout.read()}")
    raise AssertionError("peer did not get ready")


def _reliable():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.timeout(120)
def test_every_message_type_crosses_processes(node, executor):
    received: dict[str, object] = {}
    for t in MESSAGE_TYPES:
        node.create_subscription(message_class(t), f"peer/{t.split('/')[-1]}",
                                 lambda m, t=t: received.setdefault(t, m), _reliable())
    peer = spawn(["test/ros_peer.py", "publish", *MESSAGE_TYPES])
    try:
        _wait_ready(peer)
        assert spin_until(executor, lambda: len(received) == len(MESSAGE_TYPES), 30.0), \
            f"missing: {sorted(set(MESSAGE_TYPES) - set(received))}"
    finally:
        rc, out = stop(peer)
    for t in MESSAGE_TYPES:
        assert received[t] == fill(message_class(t)()), t
    assert rc == 0, out


@pytest.mark.timeout(120)
def test_service_and_action_across_processes(node, executor):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.msg import SearchAxis
    from wheelchair_msgs.srv import SolveStroke

    peer = spawn(["test/ros_peer.py", "serve"])
    try:
        _wait_ready(peer)
        client = node.create_client(SolveStroke, "solve_stroke")
        assert spin_until(executor, client.service_is_ready, 30.0)

        def call(request):
            future = client.call_async(request)
            assert spin_until(executor, future.done, 20.0)
            return future.result()

        good = SolveStroke.Request()
        good.parameters.cycle_time, good.parameters.recovery_time, good.parameters.wheel_speed = 0.483, 0.45, 21.7
        answer = call(good)
        assert answer.success and answer.message == "push time 0.033 s"
        assert answer.solution.distance == pytest.approx(21.7 * 0.483 * 0.328)
        bad = SolveStroke.Request()
        bad.parameters.cycle_time, bad.parameters.recovery_time = 0.4, 0.45
        answer = call(bad)
        assert not answer.success and "recovery_time" in answer.message

        actions = ActionClient(node, SearchMotionSpace, "search_motion_space")
        assert spin_until(executor, actions.server_is_ready, 30.0)

        def send(n_values):
            feedback = []
            goal = SearchMotionSpace.Goal(axes=[SearchAxis(name="release1_time", values=[0.1] * n_values)])
            fut = actions.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback.done))
            assert spin_until(executor, fut.done, 20.0)
            handle = fut.result()
            assert handle.accepted
            return handle, feedback

        handle, feedback = send(5)
        result_future = handle.get_result_async()
        assert spin_until(executor, result_future.done, 30.0)
        result = result_future.result()
        assert result.status == GoalStatus.STATUS_SUCCEEDED
        assert result.result.success and list(result.result.objective_values) == pytest.approx([1, 1 / 2, 1 / 3, 1 / 4, 1 / 5])
        assert feedback == [1, 2, 3, 4, 5]

        handle, feedback = send(200)
        assert spin_until(executor, lambda: len(feedback) >= 3, 20.0)
        cancel_future = handle.cancel_goal_async()
        assert spin_until(executor, cancel_future.done, 20.0)
        result_future = handle.get_result_async()
        assert spin_until(executor, result_future.done, 20.0)
        result = result_future.result()
        assert result.status == GoalStatus.STATUS_CANCELED
        assert result.result.message.startswith("cancelled after")
        assert len(feedback) < 200
    finally:
        rc, out = stop(peer)
    assert rc in (0, -2), out


def plain(obj):
    """A message from rclpy, mcap_ros2 or rosbags as nested plain Python values, for comparison."""
    import array

    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, (list, tuple, array.array, np.ndarray)):
        return [plain(v) for v in obj]
    if hasattr(obj, "get_fields_and_field_types"):
        fields = obj.get_fields_and_field_types()
    elif hasattr(obj, "__dataclass_fields__"):
        fields = [f for f in obj.__dataclass_fields__ if f != "__msgtype__" and not f.isupper()]
    else:
        fields = [f for f in getattr(obj, "__slots__", ()) if not f.startswith("_")]
    return {f: plain(getattr(obj, f)) for f in fields}


@pytest.mark.timeout(120)
def test_raw_subscriber_writes_mcap_that_mcap_and_rosbags_read(node, executor, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from wheelchair_ros.bags.definitions import complete_definition
    from wheelchair_ros.bags.writer import BagWriter

    types = ["wheelchair_msgs/msg/MarkerFrame", "wheelchair_msgs/msg/StrokeSolution"]
    path = tmp_path / "trial.mcap"
    writer = BagWriter(path)
    counts = {t: 0 for t in types}

    def record(topic, t):
        def callback(data: bytes, info):
            if counts[t] < 5:
                writer.write(topic, data, info["received_timestamp"], info["source_timestamp"])
                counts[t] += 1
        return callback

    for t in types:
        topic = f"/peer/{t.split('/')[-1]}"
        writer.add_topic(topic, t)
        node.create_subscription(message_class(t), topic, record(topic, t), _reliable(), raw=True)
    peer = spawn(["test/ros_peer.py", "publish", *types])
    try:
        _wait_ready(peer)
        assert spin_until(executor, lambda: all(c == 5 for c in counts.values()), 30.0), counts
    finally:
        stop(peer)
        writer.close()

    expected = {f"/peer/{t.split('/')[-1]}": fill(message_class(t)()) for t in types}
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        got = [(ch.topic, deserialize_message(m.data, message_class(sch.name))) for sch, ch, m in reader.iter_messages()]
    assert len(got) == 10 and all(msg == expected[topic] for topic, msg in got)

    with open(path, "rb") as f:
        decoded = [(ch.topic, plain(m)) for _, ch, _, m in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == 10 and all(m == plain(expected[topic]) for topic, m in decoded)

    store = get_typestore(Stores.ROS2_KILTED)
    for t in types:
        store.register(get_types_from_msg(complete_definition(t), t))
    with Reader(path) as bag:
        rb = [(c.topic, plain(store.deserialize_cdr(raw, c.msgtype))) for c, _, raw in bag.messages()]
    assert len(rb) == 10 and all(m == plain(expected[topic]) for topic, m in rb)
