"""The node suite over real DDS: the sample bag replayed through filter_projection, kinematics,
stroke_solver and the recorder, each its own process on the private domain.

What is compared with what:

* *Same computation* (to 1e-9): the analysis library's StreamingAnalyzer run in this process on the
  raw frames decoded from the bag. The nodes split that chain in two processes (filter_projection ->
  SagittalFrame -> kinematics), so equality checks the split, the messages and the node code.
* *Zero-lag offline* (``pipeline.analyze`` with the same 10 Hz cutoff): the stream can only filter
  forward (order 2), so its angles lag by the filter's group delay, sqrt(2)/(2 pi f_c) = 22.5 ms
  = 2.7 frames at 120 Hz, and its order-2 magnitude response differs from the zero-lag order 4. Bounded
  here (measured 0.67 deg upper arm, 1.61 deg elbow): events within 4 frames, angles within 2 deg RMS once
  shifted by 3 frames, every cycle found by both.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from nodes_sci_fixtures import (BAG, ROOT, GOLDEN, bag_trial, start_pipeline, stop_pipeline, stream_reference,
                                wait_closed, wait_for_late_outputs)


pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def trial():
    return bag_trial()[0]


@pytest.fixture(scope="module")
def reference(trial):
    return stream_reference(trial)


@pytest.fixture(scope="module")
def run(tmp_path_factory, reference):
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    r = start_pipeline(ctx, tmp_path_factory.mktemp("nodes_sci") / "bag")
    wait_for_late_outputs(r.executor, r.capture, reference)
    yield r
    stop_pipeline(r)
    r.executor.shutdown()
    r.node.destroy_node()
    rclpy.shutdown(context=ctx)


def angles_by_frame(run):
    out = {}
    for m in run.capture.messages["angles"]:
        out[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = (np.array(m.position), np.array(m.velocity))
    return out


def stamps(run):
    return [t for t, _ in run.frames]


def test_every_frame_arrives(run):
    n = len(run.frames)
    c = run.capture
    assert c.count("markers/filtered") == n and c.count("sagittal") == n
    assert c.count("angles") == n - 2 and c.count("energies") == n - 2   # central differences: no rate at either end
    assert c.count("stick_figure") > 0
    fig = c.messages["stick_figure"][-1]
    assert [m.ns for m in fig.markers] == ["arm", "wheel", "pushrim", "wrist_path"]
    arm, wheel, rim, path = fig.markers
    assert len(arm.points) == 3 and len(path.points) > 10 and fig.markers[0].header.frame_id == "lab"
    hub = np.mean([[p.x, p.y, p.z] for p in rim.points[:-1]], axis=0)
    radius = np.linalg.norm([[p.x - hub[0], p.y - hub[1], p.z - hub[2]] for p in rim.points], axis=1)
    assert np.allclose(radius, 0.186, atol=1e-3)                        # the pushrim drawn at push_distance


def test_stream_equals_streaming_analyzer(run, reference):
    from wheelchair_ros.analysis.clinical import FIELDS, clinical_parameters

    by_stamp = angles_by_frame(run)
    st = stamps(run)
    worst = 0.0
    for k in range(1, len(st) - 1):
        pos, vel = by_stamp[st[k]]
        ref = reference[k].kinematics.angles
        rates = reference[k + 1].kinematics.rates             # the analyzer reports frame k's rates at k+1
        worst = max(worst, float(np.nanmax(np.abs(np.concatenate([pos - ref, vel - rates])))))
        assert np.array_equal(np.isnan(pos), np.isnan(ref))
    assert worst < 1e-9, worst

    e_worst = 0.0
    for m in run.capture.messages["energies"]:
        k = st.index(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
        ref = reference[k + 1].kinematics.energies
        got = np.array([m.potential, m.kinetic_translational, m.kinetic_rotational]).T
        assert list(m.segment_names) == ["upper_arm", "forearm", "wheel"]
        e_worst = max(e_worst, float(np.max(np.abs(got - ref))))
    assert e_worst < 1e-9 * 100, e_worst       # J; wheel kinetic energy is ~20 J, so this is < 1e-9 relative

    ref_events = [(kind, f) for r in reference for kind, _, f in r.kinematics.events]
    got = [({0: "contact", 1: "release", 2: "cycle"}[e.kind], int(e.frame_number) - 1) for e in run.capture.messages["events"]]
    assert got == ref_events

    ref_cycles = [clinical_parameters(r.kinematics.cycle) for r in reference if r.kinematics.cycle is not None]
    cycles = run.capture.messages["cycles"]
    assert len(cycles) == len(ref_cycles) > 0
    for msg, cp in zip(cycles, ref_cycles):
        np.testing.assert_allclose([getattr(msg.parameters, f) for f in FIELDS], [getattr(cp, f) for f in FIELDS],
                                   rtol=0, atol=1e-9)


def test_stream_vs_zero_lag_offline(run, trial):
    from wheelchair_ros.analysis.markerset import load_marker_set
    from wheelchair_ros.analysis.pipeline import AnalysisOptions, analyze

    off = analyze(trial, load_marker_set(), AnalysisOptions(cutoff=10.0, push_distance=0.186))
    by_stamp = angles_by_frame(run)
    st = stamps(run)
    lag = 3
    ks = np.arange(20, len(st) - 20)
    stream_up = np.array([by_stamp[st[k]][0][0] for k in ks])
    stream_el = np.array([by_stamp[st[k]][0][4] for k in ks])
    rms_up = np.sqrt(np.mean((stream_up - off.angles["theta_up"][ks - lag]) ** 2))
    rms_el = np.sqrt(np.mean((stream_el - off.angles["elbow_angle"][ks - lag]) ** 2))
    assert np.degrees(rms_up) < 2.0 and np.degrees(rms_el) < 2.0, (np.degrees(rms_up), np.degrees(rms_el))
    contacts = [int(e.frame_number) - 1 for e in run.capture.messages["events"] if e.kind == 0]
    assert len(contacts) == len(off.pushes.contacts)
    assert np.max(np.abs(np.array(contacts) - off.pushes.contacts)) <= 4
    assert len(run.capture.messages["cycles"]) == len(off.cycles)


def test_every_cycle_of_the_sample_is_detected(run):
    from wheelchair_ros.analysis import synth

    _, truth = synth.generate(synth.SynthConfig(duration=10.0, seed=1))     # how tools/make_sample_bag.py made it
    contacts = np.array([int(e.frame_number) - 1 for e in run.capture.messages["events"] if e.kind == 0])
    assert len(contacts) == len(truth.contacts)
    assert np.all(contacts - truth.contacts >= 0) and np.all(contacts - truth.contacts <= 4)   # causal filter lag
    assert len(run.capture.messages["cycles"]) == len(truth.contacts) - 1


def test_matches_golden(run):
    golden = json.loads(GOLDEN.read_text())
    tol = golden["tolerances"]
    events = [[e.kind, int(e.frame_number)] for e in run.capture.messages["events"]]
    assert events == golden["events"]
    by_stamp = angles_by_frame(run)
    for stamp, pos, vel in golden["angles"]:
        np.testing.assert_allclose(by_stamp[stamp][0], pos, rtol=0, atol=tol["angle_rad"])
        np.testing.assert_allclose(by_stamp[stamp][1], vel, rtol=0, atol=tol["rate_rad_s"])
    totals = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.total for m in run.capture.messages["energies"]}
    for stamp, total in golden["energy_totals"]:
        assert abs(totals[stamp] - total) <= tol["energy_J"]
    cycles = [[getattr(m.parameters, k) for k in golden["cycle_fields"]] for m in run.capture.messages["cycles"]]
    np.testing.assert_allclose(cycles, golden["cycles"], rtol=0, atol=tol["cycle_parameter"])


def test_last_cycle_has_equal_clinical_parameters_offline_on_cycles_and_from_solve_last_cycle(run, trial):
    """One converter: the causal offline twin, the kinematics node's cycles topic and the stroke
    solver's solve_last_cycle give the same ten parameters for the sample bag's last cycle."""
    from wheelchair_msgs.srv import SolveLastCycle
    from wheelchair_ros.analysis.clinical import FIELDS, clinical_parameters
    from wheelchair_ros.analysis.markerset import load_marker_set
    from wheelchair_ros.analysis.streaming import StreamOptions, analyze_causal
    from wheelchair_ros.nodes.session import spin_until

    options = StreamOptions.from_params_file(ROOT / "config" / "pipeline.yaml")
    offline = clinical_parameters(analyze_causal(trial, load_marker_set(), options).cycles[-1],
                                  wheel_speed=options.wheel_speed)
    topic = run.capture.messages["cycles"][-1].parameters
    client = run.node.create_client(SolveLastCycle, "/wheelchair/solve_last_cycle")
    assert spin_until(run.executor, client.service_is_ready, 30.0), "solve_last_cycle not available"
    future = client.call_async(SolveLastCycle.Request())
    assert spin_until(run.executor, future.done, 120.0), "no reply from solve_last_cycle"
    solved = future.result().cycle.parameters
    want = [getattr(offline, f) for f in FIELDS]
    np.testing.assert_allclose([getattr(topic, f) for f in FIELDS], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose([getattr(solved, f) for f in FIELDS], want, rtol=0, atol=1e-9)


def test_recorded_bag_reads_back_in_mcap_and_rosbags(run):
    stop_pipeline(run)
    files = wait_closed(run.bag_dir)
    assert files, f"no bag in {run.bag_dir}: {run.outputs['recorder']}"
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    for f in files:
        with open(f, "rb") as fh:
            for _, channel, _, decoded in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                assert decoded is not None
    expected = {f"/wheelchair/{t}": run.capture.count(t) for t in run.capture.messages}
    expected["/wheelchair/markers/raw"] = len(run.frames)
    expected["/wheelchair/stick_figure"] = -(-len(run.frames) // 4)   # 30 Hz of 120 Hz; the test's own reader may drop some
    for t, n in expected.items():
        assert counts.get(t) == n, (t, counts.get(t), n)

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    rb_counts: dict[str, int] = {}
    with Reader(run.bag_dir) as reader:
        for conn in reader.connections:
            if conn.msgtype.startswith("wheelchair_msgs/"):
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            rb_counts[conn.topic] = rb_counts.get(conn.topic, 0) + 1
    for t, n in expected.items():
        assert rb_counts.get(t) == n, (t, rb_counts.get(t), n)


def test_nodes_stop_cleanly(run):
    stop_pipeline(run)
    for name, (rc, out) in run.outputs.items():
        assert rc == 0, f"{name}: rc {rc}\n{out}"
        assert "Traceback" not in out, f"{name}:\n{out}"


def mcap_records(path):
    """What a reader decodes from an MCAP file (header, schemas, channels, messages in file order) and
    its chunks (uncompressed, compressed size)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = [(channel.topic, m.sequence, m.log_time, m.publish_time, m.data)
                    for _, channel, m in reader.iter_messages(log_time_order=False)]
    return {
        "header": (header.profile, header.library),
        "schemas": [(s.id, s.name, s.encoding, s.data) for s in summary.schemas.values()],
        "channels": [(c.id, c.topic, c.schema_id, c.message_encoding, c.metadata) for c in summary.channels.values()],
        "messages": messages,
    }, [(c.uncompressed_size, c.compressed_size) for c in summary.chunk_indexes]


def position_difference(a: bytes, b: bytes) -> float:
    """The largest difference of the marker positions of two serialized MarkerFrames (m)."""
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays

    pa, pb = (marker_frame_to_arrays(deserialize_message(d, MarkerFrame)).positions for d in (a, b))
    return float(np.nanmax(np.abs(pa - pb))) if pa.shape == pb.shape else np.inf


def test_sample_bag_is_small_and_reproducible(tmp_path, monkeypatch):
    """tools/make_sample_bag.py regenerates the committed bag: the same records, then the same bytes.

    Regenerated on a slow machine by construction (the clock jumps 1 s at every reading): the bag is
    written offline, so where its chunks close does not depend on how long the writing takes.
    """
    import importlib.util
    import itertools
    import time

    assert BAG.stat().st_size < 5e6
    spec = importlib.util.spec_from_file_location("make_sample_bag", BAG.parents[1] / "tools" / "make_sample_bag.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    readings = itertools.count()
    start = time.monotonic()
    monkeypatch.setattr(time, "monotonic", lambda: start + next(readings))
    out = tmp_path / "again.mcap"
    tool.write_bag(out)
    monkeypatch.undo()

    (want, want_chunks), (got, got_chunks) = mcap_records(BAG), mcap_records(out)
    for part in ("header", "schemas", "channels"):
        assert got[part] == want[part], f"the regenerated bag's {part} differ: {got[part]} != {want[part]}"
    fields = ("topic", "sequence", "log time", "publish time", "data")
    for k, (g, w) in enumerate(zip(got["messages"], want["messages"])):
        differ = [name for name, a, b in zip(fields, g, w) if a != b]
        assert not differ, f"message {k} of the regenerated bag differs in {', '.join(differ)}" + (
            f" (marker positions up to {position_difference(g[-1], w[-1]):.1e} m apart)" if "data" in differ else "")
    assert len(got["messages"]) == len(want["messages"])
    assert out.read_bytes() == BAG.read_bytes(), (
        f"same records, different bytes: chunks (uncompressed, compressed) {got_chunks} != {want_chunks}")
