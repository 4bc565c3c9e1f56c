"""Unit tests of the node-suite I/O helpers (no DDS): conversions, QoS, input checks, bags, launch specs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nodes_io_fixtures import MARKERS, T0_NS, marker_frame, write_marker_bag


def test_marker_frame_numpy_round_trip_keeps_nan_for_occluded():
    from rclpy.serialization import deserialize_message, serialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame, marker_frame_to_arrays

    pos = np.arange(12, dtype=float).reshape(4, 3) / 10
    frame = MarkerArrays(MARKERS, pos, [True, False, True, True], T0_NS + 123, 77, "lab")
    msg = deserialize_message(serialize_message(arrays_to_marker_frame(frame)), MarkerFrame)
    assert math.isnan(msg.positions[1].x) and msg.valid == [True, False, True, True]   # never zeros
    back = marker_frame_to_arrays(msg)
    assert (back.names, back.stamp_ns, back.frame_number, back.frame_id) == (MARKERS, T0_NS + 123, 77, "lab")
    np.testing.assert_array_equal(back.positions[[0, 2, 3]], pos[[0, 2, 3]])
    assert np.isnan(back.positions[1]).all()
    nan_but_valid = MarkerArrays(("A",), [[math.nan, 0, 0]], [True], 0, 0)
    assert not nan_but_valid.valid[0]
    with pytest.raises(ValueError, match="differ in length"):
        MarkerArrays(("A", "B"), pos[:1], [True], 0, 0)


def test_time_and_joint_state_helpers():
    from wheelchair_ros.nodes.convert import joint_state, joint_state_arrays, ns_to_stamp, stamp_to_ns

    for ns in (0, 1, 999_999_999, 1_000_000_000, T0_NS + 5):
        assert stamp_to_ns(ns_to_stamp(ns)) == ns
    with pytest.raises(ValueError):
        ns_to_stamp(-1)
    msg = joint_state(["theta1", "theta2"], [0.1, -0.2], [1.0, 2.0], stamp_ns=T0_NS)
    names, pos, vel, stamp = joint_state_arrays(msg)
    assert names == ("theta1", "theta2") and stamp == T0_NS
    np.testing.assert_array_equal(pos, [0.1, -0.2])
    np.testing.assert_array_equal(vel, [1.0, 2.0])
    assert np.isnan(joint_state_arrays(joint_state(["a"], [0.0]))[2]).all()
    with pytest.raises(ValueError, match="2 positions for 1"):
        joint_state(["a"], [0.0, 1.0])


def test_qos_profiles_and_rosbag2_yaml_round_trip():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from wheelchair_ros.nodes.qos import (qos_list_from_yaml, qos_list_to_yaml, qos_profile,
                                          subscription_qos_for)

    assert qos_profile("sensor_data").reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos_profile("sensor_data").depth == 5
    assert qos_profile("reliable", 7).depth == 7
    assert qos_profile("latched").durability == DurabilityPolicy.TRANSIENT_LOCAL
    with pytest.raises(ValueError, match="choose one of"):
        qos_profile("fast")
    profiles = [qos_profile("reliable", 50), qos_profile("best_effort")]
    back = qos_list_from_yaml(qos_list_to_yaml(profiles))
    assert [(q.reliability, q.durability, q.depth) for q in back] == \
        [(q.reliability, q.durability, q.depth) for q in profiles]
    assert subscription_qos_for(profiles).reliability == ReliabilityPolicy.BEST_EFFORT
    assert subscription_qos_for(profiles[:1]).reliability == ReliabilityPolicy.RELIABLE


def test_recording_splits_and_recover_rewrites_a_truncated_file(tmp_path):
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.reading import BagReadError, bag_info, iter_messages
    from wheelchair_ros.bags.recording import Recording
    from wheelchair_ros.bags.recover import recover

    rec = Recording(tmp_path / "bag", split_size=20_000, flush_interval=0.0)
    rec.add_topic("/wheelchair/markers/raw", "wheelchair_msgs/msg/MarkerFrame")
    for k in range(600):
        rec.write("/wheelchair/markers/raw", serialize_message(marker_frame(k, k, T0_NS + k)), T0_NS + k)
    rec.close()
    files = sorted((tmp_path / "bag").glob("*.mcap"))
    assert len(files) > 2
    info = bag_info(tmp_path / "bag")
    assert info.message_count == 600 and info.start_ns == T0_NS and info.end_ns == T0_NS + 599
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "bag") as r:
        assert r.message_count == 600
    data = files[1].read_bytes()
    files[1].write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(BagReadError, match="recover"):
        list(iter_messages(tmp_path / "bag"))
    results = recover(tmp_path / "bag")
    assert [r.status for r in results].count("recovered") == 1
    times = [m.log_time_ns for m in iter_messages(tmp_path / "bag")]
    assert times == sorted(times) and 0 < 600 - len(times) < 600 // len(files)
    with Reader(tmp_path / "bag") as r:
        assert r.message_count == len(times)


def test_offline_bag_writer_and_recover_close_chunks_by_size_not_by_clock(tmp_path, monkeypatch):
    """A slow machine (here the clock jumps 1 s at every reading) makes the live writer close a chunk
    per message, but changes no byte that the offline writer (``flush_interval=None``) or recover writes."""
    import itertools
    import time

    from mcap.reader import make_reader
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.recover import recover_file
    from wheelchair_ros.bags.writer import BagWriter

    topic, chunk_size = "/wheelchair/markers/raw", 20_000
    frames = [serialize_message(marker_frame(k, k, T0_NS + k)) for k in range(200)]

    def write(path, flush_interval):
        with BagWriter(path, flush_interval=flush_interval, chunk_size=chunk_size) as w:
            w.add_topic(topic, "wheelchair_msgs/msg/MarkerFrame")
            for k, data in enumerate(frames):
                w.write(topic, data, T0_NS + k)
        return path.read_bytes()

    def chunk_sizes(path):
        with open(path, "rb") as f:
            return [c.uncompressed_size for c in make_reader(f).get_summary().chunk_indexes]

    def recovered(data, name):
        (tmp_path / f"{name}.cut.mcap").write_bytes(data[: len(data) * 2 // 3])
        recover_file(tmp_path / f"{name}.cut.mcap", tmp_path / f"{name}.recovered.mcap")
        return (tmp_path / f"{name}.recovered.mcap").read_bytes()

    idle = write(tmp_path / "idle.mcap", None)
    idle_recovered = recovered(idle, "idle")
    sizes = chunk_sizes(tmp_path / "idle.mcap")
    assert len(sizes) > 1 and min(sizes[:-1]) > chunk_size           # closed by size, the last one at close()

    readings = itertools.count()
    start = time.monotonic()
    monkeypatch.setattr(time, "monotonic", lambda: start + next(readings))
    assert write(tmp_path / "slow.mcap", None) == idle
    assert recovered(idle, "slow") == idle_recovered
    write(tmp_path / "live.mcap", 0.5)
    assert len(chunk_sizes(tmp_path / "live.mcap")) == len(frames)   # the slow clock does reach the live writer


def test_bag_command_info_and_recover(tmp_path, capsys):
    from wheelchair_ros import cli

    write_marker_bag(tmp_path / "a.mcap", n=30)
    assert cli.main(["bag", "info", str(tmp_path / "a.mcap")]) == 0
    assert "/wheelchair/markers/raw" in capsys.readouterr().out
    data = (tmp_path / "a.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:-200])
    assert cli.main(["bag", "info", str(tmp_path / "cut.mcap")]) == 2  # an unreadable bag is input error: one line, exit 2 (wheelchair_ros.cli)
    assert cli.main(["bag", "recover", str(tmp_path / "cut.mcap"), "-o", str(tmp_path / "fixed.mcap")]) == 0
    assert "recovered" in capsys.readouterr().out
    assert cli.main(["bag", "info", str(tmp_path / "fixed.mcap")]) == 0


def test_pipeline_specs_and_ros_args(tmp_path):
    from wheelchair_ros.launch import LaunchError, NodeSpec, pipeline_specs, ros_args

    specs = pipeline_specs(f"bag:{tmp_path}/x.mcap", record=str(tmp_path / "out"))
    names = [s.name for s in specs]
    assert names[0] == "recorder" and names[-1] == "marker_source"     # recorder first, source last
    source = specs[-1]
    assert source.ends_launch and source.params["source"] == f"bag:{tmp_path}/x.mcap"
    assert source.params["wait_for_subscribers"] >= 1
    graph = set(source.params["wait_for_graph"])     # inputs of the nodes, every published topic at the recorder
    assert {"sagittal kinematics", "cycles stroke_solver", "angles recorder", "/diagnostics recorder"} <= graph
    assert not any(e.endswith(" recorder") for e in pipeline_specs(f"bag:{tmp_path}/x.mcap")[-1].params["wait_for_graph"])
    assert pipeline_specs("qtm:10.0.0.5")[-1].ends_launch           # a live source that ends for good ends the launch
    with pytest.raises(LaunchError, match="KIND:TARGET"):
        pipeline_specs("camera:0")
    with pytest.raises(LaunchError, match="unknown node"):
        NodeSpec("teleporter")
    assert ros_args({"rate": 2.0, "loop": True, "topics": ["/a", "/b"], "source": "bag:x"}, "p.yaml") == [
        "--ros-args", "--params-file", "p.yaml", "-p", "rate:=2.0", "-p", "loop:=true",
        "-p", "topics:=[/a, /b]", "-p", "source:=bag:x"]


def test_recording_splits_by_duration_while_idle(tmp_path):
    import time

    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.reading import bag_info
    from wheelchair_ros.bags.recording import Recording

    rec = Recording(tmp_path / "bag", split_duration=0.2, flush_interval=0.05)
    rec.add_topic("/wheelchair/markers/raw", "wheelchair_msgs/msg/MarkerFrame")
    for k in range(3):
        rec.write("/wheelchair/markers/raw", serialize_message(marker_frame(k, k, T0_NS + k)), T0_NS + k)
        time.sleep(0.25)
        rec.tick()
    rec.close()
    assert len(rec.files) == 3 and bag_info(tmp_path / "bag").message_count == 3
    again = Recording(tmp_path / "bag")            # an existing bag is never overwritten
    assert again.directory.name == "bag_1"
    again.close()


def test_launcher_children_get_the_launchers_discovery_range():
    from wheelchair_ros.launch import Launcher, NodeSpec

    spec = NodeSpec("recorder", {"output": "out/x"})
    local = Launcher([spec]).command(spec)
    assert local[local.index("--dds-discovery") + 1] == "localhost"
    wide = Launcher([spec], discovery_range="subnet").command(spec)
    assert wide[wide.index("--dds-discovery") + 1] == "subnet"
    assert wide[1:3] == ["-m", "wheelchair_ros.nodes.recorder"] and "output:=out/x" in wide


def test_recorder_selection_skips_hidden_topics():
    from wheelchair_ros.nodes.recorder import is_hidden, topic_selected

    patterns = ["/wheelchair/*", "/diagnostics"]
    assert topic_selected("/wheelchair/markers/raw", patterns) and topic_selected("/diagnostics", patterns)
    assert not topic_selected("/rosout", patterns)
    assert not topic_selected("/wheelchair/markers/raw", patterns, exclude=["*/raw"])
    action_status = "/wheelchair/search_motion_space/_action/status"
    assert is_hidden(action_status) and not is_hidden("/wheelchair/angles")
    assert not topic_selected(action_status, patterns)                    # as ros2 bag record
    assert topic_selected(action_status, patterns, include_hidden=True)
