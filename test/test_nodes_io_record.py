"""Bag source -> recorder over DDS (separate processes): round trip, SIGKILL + recover, bad input."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from hostile_cases import Case
from nodes_io_fixtures import (MARKERS, T0_NS, OutputWatcher, marker_frame, node_cmd, read_bag_messages,
                               write_marker_bag)
from ros_helpers import spawn, spin_until

TOPIC = "/wheelchair/markers/raw"


def _arrays(msg):
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays

    return marker_frame_to_arrays(msg)


def _assert_same_frames(got, sent):
    assert [m.frame_number for m in got] == [m.frame_number for m in sent]
    for g, s in zip(got, sent):
        a, b = _arrays(g), _arrays(s)
        assert a.stamp_ns == b.stamp_ns and a.names == b.names
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.positions, b.positions)  # NaN where occluded, on both sides


def _wait_for_recorder(watch, topic=TOPIC, timeout=20.0):
    assert watch.wait_for("recording /", timeout), watch.text


@pytest.mark.timeout(90)
def test_bag_source_to_recorder_round_trip(tmp_path, node, executor):
    """Every frame arrives and is recorded with its capture stamp; gaps and occlusions are reported;
    the bag reads back in mcap, mcap_ros2 and rosbags."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame

    sent = write_marker_bag(tmp_path / "in.mcap", n=180, skip_frames=(1050, 1051, 1052, 1100),
                            occluded_at={10: (1,), 11: (1, 2), 60: (3,)})
    live, diags = [], []
    node.create_subscription(MarkerFrame, TOPIC, live.append, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    rec = spawn(node_cmd("recorder", f"output:={tmp_path}/rec", "flush_interval:=0.2"))
    rec_out = OutputWatcher(rec)
    src = spawn(node_cmd("marker_source", f"source:=bag:{tmp_path}/in.mcap", "wait_for_subscribers:=2",
                         "rate:=3.0", "diagnostics_period:=0.2"))
    src_out = OutputWatcher(src)
    try:
        assert spin_until(executor, lambda: src.poll() is not None, 40.0), src_out.text
        assert src.returncode == 0, src_out.text
        assert spin_until(executor, lambda: len(live) >= len(sent), 5.0)
        assert rec_out.wait_for("recording /wheelchair/markers/raw", 5.0), rec_out.text
        time.sleep(0.5)
    finally:
        rc = rec_out.stop()
        src_out.stop()
    assert rc == 0, rec_out.text
    _assert_same_frames(live, sent)
    occluded = _arrays(live[11])
    assert occluded.valid.tolist() == [True, False, False, True] and np.isnan(occluded.positions[1:3]).all()
    final = [s for d in diags for s in d.status if "source ended" in s.message]
    assert final, [s.message for d in diags for s in d.status]
    values = {kv.key: kv.value for kv in final[-1].values}
    assert values["frames_dropped"] == "4" and values["gap_events"] == "2" and values["frames_published"] == "176"

    bag = next((tmp_path).glob("rec*"))
    _assert_same_frames(read_bag_messages(bag, TOPIC, MarkerFrame), sent)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    decoded = []
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _, channel, message, ros_msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                if channel.topic == TOPIC:
                    decoded.append((message.log_time, ros_msg.frame_number, ros_msg.header.stamp.sec,
                                    ros_msg.header.stamp.nanosec, list(ros_msg.names)))
    assert [d[1] for d in decoded] == [m.frame_number for m in sent]
    assert all(s * 10**9 + ns == _arrays(m).stamp_ns for (_, _, s, ns, _), m in zip(decoded, sent))
    assert decoded[0][4] == list(MARKERS)

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        store.register(get_types_from_msg(conns[0].msgdef.data, "wheelchair_msgs/msg/MarkerFrame"))
        frames = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
        assert reader.message_count == sum(1 for _ in reader.messages())
        qos = conns[0].ext.offered_qos_profiles
    assert [f.frame_number for f in frames] == [m.frame_number for m in sent]
    assert frames[0].header.stamp.sec * 10**9 + frames[0].header.stamp.nanosec == T0_NS
    assert qos and qos[0].reliability.name == "RELIABLE"


@pytest.mark.timeout(90)
def test_recorder_killed_mid_stream_is_recovered(tmp_path, node, executor):
    """SIGKILL the recorder while 200 Hz frames stream: every frame older than the flush interval
    (plus the recorder's 0.1 s flush timer) at the kill is in the recovered bag."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.bags.reading import BagReadError, iter_messages
    from wheelchair_ros.bags.recover import recover

    flush = 0.5
    write_marker_bag(tmp_path / "in.mcap", n=1000, rate=200.0)
    seen: dict[int, float] = {}
    node.create_subscription(MarkerFrame, TOPIC, lambda m: seen.setdefault(m.frame_number, time.monotonic()),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    rec = spawn(node_cmd("recorder", f"output:={tmp_path}/rec", f"flush_interval:={flush}"))
    rec_out = OutputWatcher(rec)
    src = spawn(node_cmd("marker_source", f"source:=bag:{tmp_path}/in.mcap", "wait_for_subscribers:=2"))
    src_out = OutputWatcher(src)
    try:
        assert spin_until(executor, lambda: len(seen) >= 500, 30.0), src_out.text
        rec.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        rec.wait(5)
    finally:
        src_out.stop()
        rec_out.stop()
    bag = next(tmp_path.glob("rec*"))
    with pytest.raises(BagReadError):
        list(iter_messages(bag))
    results = recover(bag)
    assert [r.status for r in results] == ["recovered"], [r.message for r in results]
    recorded = {m.frame_number for m in read_bag_messages(bag, TOPIC, MarkerFrame)}
    old_enough = {n for n, t in seen.items() if t < t_kill - flush - 0.1}
    assert old_enough and old_enough <= recorded, sorted(old_enough - recorded)[:10]
    lost = len([n for n in seen if seen[n] < t_kill]) - len(recorded)
    print(f"kill -9 at {len(seen)} frames received by the test: recovered {len(recorded)}, lost {lost} "
          f"(flush interval {flush} s, 200 Hz)")
    assert rec_out.text


HOSTILE_CASES = [
    Case("bag source", "a MarkerFrame bag with NaN positions, wrong array lengths, unknown marker names and a "
                       "stamp going backwards; the first three also stamped a day ahead",
         "each kind logged once and counted on /diagnostics, the frame skipped without being paced on; exit 0",
         "test_bad_input_is_logged_once_per_kind_and_skipped"),
]


@pytest.mark.timeout(60)
def test_bad_input_is_logged_once_per_kind_and_skipped(tmp_path, node, executor):
    """NaN positions, unknown markers, wrong lengths and time going backwards: each kind logged once
    with a count on diagnostics, the frame skipped, the stream goes on.  The first three are stamped
    a day ahead (a corrupt stamp as well): a skipped frame is never paced on, so the replay does not
    wait for that day (the source used to pace a frame before checking it: 15 s of this test at a
    minute ahead; a day would be 6 h at 4x)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Point
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.convert import ns_to_stamp

    def bad_nan(k):
        m = marker_frame(k, 5000 + k, T0_NS + 10**9 * 86400)
        m.positions[0] = Point(x=float("nan"), y=0.0, z=0.0)
        m.valid = [True] * len(MARKERS)
        return m

    def bad_length(k):
        m = marker_frame(k, 5000 + k, T0_NS + 10**9 * 86400)
        m.valid = m.valid[:2]
        return m

    def bad_name(k):
        m = marker_frame(k, 5000 + k, T0_NS + 10**9 * 86400)
        m.names = [*MARKERS[:3], "TOE"]
        return m

    def backwards(k):
        m = marker_frame(k, 5000 + k, 0)
        m.header.stamp = ns_to_stamp(T0_NS - 10**9)
        return m

    extra = [(5, bad_nan(5)), (6, bad_nan(6)), (7, bad_length(7)), (8, bad_name(8)), (9, bad_name(9)),
             (10, bad_name(10)), (20, backwards(20)), (21, bad_length(21))]
    sent = write_marker_bag(tmp_path / "bad.mcap", n=60, extra=extra)
    live, diags = [], []
    node.create_subscription(MarkerFrame, TOPIC, live.append, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    names = ",".join(MARKERS)
    src = spawn(node_cmd("marker_source", f"source:=bag:{tmp_path}/bad.mcap", "wait_for_subscribers:=1",
                         f"marker_names:=[{names}]", "rate:=4.0"))
    out = OutputWatcher(src)
    assert spin_until(executor, lambda: src.poll() is not None, 30.0), out.text
    spin_until(executor, lambda: False, 0.5)
    rc = out.stop()
    assert rc == 0, out.text
    _assert_same_frames(live, sent)
    for kind in ("nan_position", "wrong_array_length", "unknown_marker_name", "time_backwards"):
        assert out.text.count(f"({kind}):") == 1, out.text
    final = [s for d in diags for s in d.status if "source ended" in s.message][-1]
    values = {kv.key: kv.value for kv in final.values}
    assert (values["bad_input.nan_position"], values["bad_input.wrong_array_length"],
            values["bad_input.unknown_marker_name"], values["bad_input.time_backwards"]) == ("2", "2", "3", "1")
    assert values["bad_input_total"] == "8"
