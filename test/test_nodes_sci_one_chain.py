"""One chain live and offline: the launched pipeline (separate processes, real DDS) publishes what
``analyze --causal`` computes from the same file, with the marker set's semantics applied alike.

The trial is synthetic at 70 Hz (not the shipped 120 Hz), recorded Y-up, with every marker
relabelled; the marker set names the new labels as alternatives and says ``up_axis: y``. Every
topic of the replay (read back from its recording) is compared with the causal twin's per-topic
files: equal within 1e-9 (the twin is vectorised numpy, the nodes a compiled kernel and CDR
messages; measured differences are about 1e-12), events identical.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml
from chain_compare import causal_files, compare_with_causal
from nodes_io_fixtures import ROOT, read_bag_messages, run_pipeline

pytestmark = pytest.mark.timeout(240)

RATE = 70.0
RENAME = {"C7": "CV7", "L5": "LV5", "LTUB": "L.Shoulder", "RTUB": "R.Shoulder", "LLEP": "L.Elbow.Lat",
          "LMEP": "L.Elbow.Med", "LRAD": "L.Wrist.Rad", "LULN": "L.Wrist.Uln", "LHUB": "L.Hub", "LRIM": "L.Rim"}


def y_up_trial(tmp_path):
    """A 70 Hz synthetic trial with gaps, written Y-up with relabelled markers, and its marker set."""
    from wheelchair_ros.analysis import io, synth
    from wheelchair_ros.analysis.trial import Trial

    trial, _ = synth.generate(synth.SynthConfig(rate=RATE, duration=5.0, n_gaps=4, seed=11))
    y_up = np.stack([trial.positions[..., 0], trial.positions[..., 2], -trial.positions[..., 1]], axis=-1)
    labels = tuple(RENAME.get(x, x) for x in trial.labels)
    path = tmp_path / "yup70.c3d"
    io.write_c3d(Trial(labels=labels, rate=RATE, positions=y_up, valid=trial.valid), path)
    ms = yaml.safe_load((ROOT / "config" / "markers_thesis.yaml").read_text())
    ms["up_axis"] = "y"
    for role, label in RENAME.items():
        ms["roles"][role]["labels"] = list(ms["roles"][role]["labels"]) + [label]
    markers = tmp_path / "markers_yup70.yaml"
    markers.write_text(yaml.safe_dump(ms, sort_keys=False))
    return path, markers


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("one_chain")
    trial, markers = y_up_trial(tmp)
    causal = tmp / "causal"
    causal_files(trial, markers, causal)
    rc, text = run_pipeline("--source", f"file:{trial}", "--markers", str(markers), "--rate", "5", "--record",
                            str(tmp / "rec"), "--nodes", "marker_source,filter_projection,kinematics,recorder",
                            timeout=150)
    assert rc == 0, text
    (bag,) = (tmp / "rec").iterdir()
    return bag, causal, text


def test_every_topic_equals_the_causal_twin(replay):
    bag, causal, text = replay
    assert "sampling rate 70 Hz, announced by the source" in text, text
    print("largest differences, topic vs analyze --causal:", compare_with_causal(bag, causal))


def test_a_configured_rate_that_contradicts_the_source_fails_at_once_naming_both(tmp_path):
    trial, markers = y_up_trial(tmp_path)
    cfg = yaml.safe_load((ROOT / "config" / "pipeline.yaml").read_text())
    cfg["/**/filter_projection"]["ros__parameters"]["rate"] = 120.0
    params = tmp_path / "pipeline.yaml"
    params.write_text(yaml.safe_dump(cfg))
    rc, text = run_pipeline("--source", f"file:{trial}", "--markers", str(markers), "--params-file", str(params),
                            "--nodes", "marker_source,filter_projection", timeout=90)
    assert rc == 1, text
    lines = [x for x in text.splitlines() if "configured rate 120 Hz differs from the source's 70 Hz" in x]
    assert lines, text
    assert not re.search(r"filter_projection died .*restarting", text), text


def test_a_stage_error_on_one_frame_is_counted_and_the_node_keeps_running(tmp_path):
    """C7 drifting 2 m sideways and back (10 cm a frame, 12 m/s: under the jump rule's bound, so not
    cut as a jump, :mod:`~wheelchair_ros.analysis.jumps`) turns the filtered sagittal plane through
    ~90 deg for a few frames, so the plane stage refuses them (the horizon reference no longer tells
    forward from backward). filter_projection logs it once, counts it on /diagnostics and goes on:
    every later frame still reaches ``sagittal``."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message, serialize_message

    from wheelchair_msgs.msg import MarkerFrame, SagittalFrame
    from wheelchair_ros.bags.reading import iter_messages
    from wheelchair_ros.bags.writer import BagWriter

    topic, n, bad = "/wheelchair/markers/raw", 240, 120
    with BagWriter(tmp_path / "in.mcap", flush_interval=None) as w:
        w.add_topic(topic, "wheelchair_msgs/msg/MarkerFrame")
        for k, m in enumerate(iter_messages(ROOT / "bags" / "sample_trial.mcap", {topic})):
            if k == n:
                break
            msg = deserialize_message(m.data, MarkerFrame)
            if abs(k - bad - 20) <= 20:
                msg.positions[list(msg.names).index("C7")].y += 2.0 * (1 - abs(k - bad - 20) / 20)
            w.write(topic, serialize_message(msg), m.log_time_ns)
    rc, text = run_pipeline("--source", f"bag:{tmp_path}/in.mcap", "--rate", "5", "--record", str(tmp_path / "rec"),
                            "--nodes", "marker_source,filter_projection,recorder", timeout=120)
    assert rc == 0, text
    assert len(re.findall(r"\(stage_error\): .*AnalysisError: horizon_reference", text)) == 1, text   # logged once
    (bag,) = (tmp_path / "rec").iterdir()
    sagittal = read_bag_messages(bag, "/wheelchair/sagittal", SagittalFrame)
    refused = n - len(sagittal)
    assert 1 <= refused < 40, refused
    assert int(sagittal[-1].frame_number) == int(read_bag_messages(bag, topic, MarkerFrame)[-1].frame_number)
    counts = [int(kv.value) for a in read_bag_messages(bag, "/diagnostics", DiagnosticArray) for s in a.status
              if "filter_projection" in s.name for kv in s.values if kv.key == "bad_input.stage_error"]
    assert counts and counts[-1] == refused, (counts, refused)
