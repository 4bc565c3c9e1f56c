"""The nodes' direct CDR reading and writing of MarkerFrame/SagittalFrame equals rclpy's serialization."""

from __future__ import annotations

import numpy as np
import pytest

NAMES = [["a"], ["C7", "L5", "LTUB", "xxxxxxx"], []]
FRAME_IDS = ["", "lab", "abcdefg"]


def _marker_frame(rng, frame_id, names):
    from geometry_msgs.msg import Point

    from wheelchair_msgs.msg import MarkerFrame

    pos = rng.normal(size=(len(names), 3))
    valid = rng.random(len(names)) > 0.3
    m = MarkerFrame(frame_number=123456789012, names=names, positions=[Point(x=a, y=b, z=c) for a, b, c in pos],
                    valid=valid.tolist())
    m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = frame_id, 17, 999
    return m, pos.reshape(-1, 3), valid


@pytest.mark.parametrize("frame_id", FRAME_IDS)
@pytest.mark.parametrize("names", NAMES)
def test_marker_frame_both_ways(frame_id, names):
    from rclpy.serialization import deserialize_message, serialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.cdr import MarkerFrameReader, MarkerWriter, header_fields

    m, pos, valid = _marker_frame(np.random.default_rng(len(names) + len(frame_id)), frame_id, names)
    f = MarkerFrameReader().read(serialize_message(m))
    assert f.names == tuple(names) and f.frame_number == 123456789012 and f.stamp_ns == 17 * 10**9 + 999
    assert np.array_equal(f.positions, pos) and np.array_equal(f.valid, valid) and header_fields(f.header) == (f.stamp_ns, frame_id)
    out = MarkerWriter().marker_frame(f.header, f.frame_number, f.names, f.positions, f.valid)
    assert deserialize_message(out, MarkerFrame) == m


@pytest.mark.parametrize("frame_id", FRAME_IDS)
@pytest.mark.parametrize("names", NAMES)
def test_sagittal_frame_both_ways(frame_id, names):
    from geometry_msgs.msg import Point, Vector3
    from rclpy.serialization import deserialize_message, serialize_message

    from wheelchair_msgs.msg import SagittalFrame
    from wheelchair_ros.nodes.cdr import MarkerFrameReader, MarkerWriter, SagittalFrameReader

    rng = np.random.default_rng(7)
    m, _, valid = _marker_frame(rng, frame_id, names)
    header = MarkerFrameReader().read(serialize_message(m)).header
    n = len(names)
    xy, oop, pl = rng.normal(size=(n, 2)), rng.normal(size=n), rng.normal(size=(4, 3))
    s = SagittalFrame(header=m.header, frame_number=5, plane_origin=Point(x=pl[0, 0], y=pl[0, 1], z=pl[0, 2]),
                      plane_normal=Vector3(x=pl[1, 0], y=pl[1, 1], z=pl[1, 2]),
                      plane_x_axis=Vector3(x=pl[2, 0], y=pl[2, 1], z=pl[2, 2]),
                      plane_y_axis=Vector3(x=pl[3, 0], y=pl[3, 1], z=pl[3, 2]), names=names, x=xy[:, 0].tolist(),
                      y=xy[:, 1].tolist(), out_of_plane=oop.tolist(), valid=valid.tolist())
    out = MarkerWriter().sagittal_frame(header, 5, pl[0], pl[1], pl[2], pl[3], tuple(names), xy, oop, valid)
    assert deserialize_message(out, SagittalFrame) == s
    r = SagittalFrameReader().read(serialize_message(s))
    assert r.names == tuple(names) and r.frame_number == 5
    for got, want in ((r.x, xy[:, 0]), (r.y, xy[:, 1]), (r.out_of_plane, oop), (r.plane, pl), (r.valid, valid)):
        assert np.array_equal(got, want)


def test_malformed_bytes_raise_cdr_error():
    from rclpy.serialization import serialize_message

    from wheelchair_ros.nodes.cdr import CdrError, MarkerFrameReader

    m, _, _ = _marker_frame(np.random.default_rng(1), "lab", ["C7", "L5"])
    raw = serialize_message(m)
    for bad in (raw[:len(raw) // 2], b"\x01\x00\x00\x00" + raw[4:], raw[:6]):
        with pytest.raises(CdrError):
            MarkerFrameReader().read(bad)


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_joint_state_and_segment_energies(frame_id):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from wheelchair_msgs.msg import SegmentEnergies
    from wheelchair_ros.nodes.cdr import MarkerFrameReader, MarkerWriter

    rng = np.random.default_rng(3)
    m, _, _ = _marker_frame(rng, frame_id, ["a"])
    header = MarkerFrameReader().read(serialize_message(m)).header
    names = ("upper_arm_horizon", "forearm_horizon", "wheel")
    pos, vel = rng.normal(size=3), rng.normal(size=3)
    w = MarkerWriter()
    js = deserialize_message(w.joint_state(header, names, pos, vel), JointState)
    assert js == JointState(header=m.header, name=list(names), position=pos.tolist(), velocity=vel.tolist())
    p, t, r = rng.normal(size=(3, 2))
    e = deserialize_message(w.segment_energies(header, 42, ("upper_arm", "forearm"), p, t, r, [True, False], 1.5),
                            SegmentEnergies)
    assert e == SegmentEnergies(header=m.header, frame_number=42, segment_names=["upper_arm", "forearm"],
                                potential=p.tolist(), kinetic_translational=t.tolist(), kinetic_rotational=r.tolist(),
                                valid=[True, False], total=1.5)


def test_point_lists_writer_equals_rclpy_serialization_on_every_reuse():
    """The stick figure's template (built once per list lengths) deserializes to the message rclpy
    would send for new points and stamps (byte equality is not expected: rclpy leaves padding
    bytes uninitialised, so two of its own serializations of one message differ)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from visualization_msgs.msg import MarkerArray
    from wheelchair_ros.nodes.cdr import PointListsWriter
    from wheelchair_ros.nodes.kinematics import stick_figure_message

    rng = np.random.default_rng(11)
    writer = PointListsWriter(stick_figure_message)
    for lengths in ((3, 37, 37, 0), (3, 37, 37, 1), (3, 37, 37, 5), (3, 37, 37, 5), (3, 37, 37, 5), (1, 2, 0, 3)):
        for frame_id in ("lab", ""):
            lists = [rng.normal(size=(k, 3)) for k in lengths]
            stamp = int(rng.integers(0, 2**60))   # int32 seconds
            got = deserialize_message(writer.serialize(frame_id, stamp, lists), MarkerArray)
            want = deserialize_message(serialize_message(stick_figure_message(frame_id, stamp, lists)), MarkerArray)
            assert got == want
    assert len(writer._templates) == 8      # one per (frame_id, lengths): reused, not rebuilt
