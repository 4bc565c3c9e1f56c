"""`wheelchair-ros synth` and `wheelchair-ros analyze` end to end, and a Y-up right-side lab."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from wheelchair_ros import cli
from wheelchair_ros.analysis import io, markerset, pipeline, synth
from wheelchair_ros.analysis.trial import Trial

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(120)
def test_synth_then_analyze_writes_every_output(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "synth", "--out", str(tmp_path / "s"),
                           "--duration", "3", "--plot", str(tmp_path / "truth.png")],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "truth.png").stat().st_size > 0
    truth = yaml.safe_load((tmp_path / "s" / "synthetic_truth.yaml").read_text())
    assert cli.main(["analyze", str(tmp_path / "s" / "synthetic.c3d"), "--out", str(tmp_path / "a")]) == 0
    out = tmp_path / "a"
    for name in ("angles.csv", "energies.csv", "cycles.csv", "cycles.yaml", "report.yaml",
                 "angles.png", "energies.png", "cutoff.png", "pushes.png"):
        assert (out / name).stat().st_size > 0, name
    report = yaml.safe_load((out / "report.yaml").read_text())
    assert report["files"] == {"trial": str(tmp_path / "s" / "synthetic.c3d"),         # the files it used
                               "marker_set": str(ROOT / "config" / "markers_thesis.yaml"),
                               "athlete": str(ROOT / "config" / "athlete_piston.yaml")}
    assert report["accommodations"] == []                                 # a clean file: nothing to say
    contacts = np.array(report["push_detection"]["contacts"]) - 1          # capture frames -> indices
    assert np.max(np.abs(contacts - np.array(truth["contact_frames"]))) <= 1
    cyc = yaml.safe_load((out / "cycles.yaml").read_text())["cycles"]
    assert len(cyc) == len(contacts) - 1 and "wheel_contact_angle_deg" in cyc[0]
    stroke = yaml.safe_load((out / "stroke_parameters.yaml").read_text())
    assert set(stroke["parameters"]) == {"wheel_speed_deg_s", "hub_distance_m", "hub_angle_deg", "cycle_time_s",
                                         "recovery_time_s", "contact_angle_deg", "release_angle_deg",
                                         "elbow_limit_deg", "upper_arm_end_deg", "release1_time_s"}
    assert stroke["parameters"]["hub_distance_m"] == pytest.approx(0.490, abs=0.003)
    inv = (out / "inverse" / "cycle_000.csv").read_text().splitlines()
    assert inv[0].startswith("# release_time_s:") and inv[1] == "t_s,upper_arm_deg,forearm_deg,wheel_deg"
    rows = np.loadtxt(inv[2:], delimiter=",")
    assert rows[0, 0] == 0.0 and np.all(np.diff(rows[:, 3]) > 0)          # the wheel turns on
    header = (out / "angles.csv").read_text().splitlines()[0].split(",")
    assert {"theta_up", "theta_up_deg", "pushrim_contact_angle_deg", "wheel_contact_angle_deg", "omega_up",
            "omega_up_deg_s", "wheel_omega_deg_s"} <= set(header)


def test_analyze_reports_a_bad_file_without_a_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"\x02\x50" + b"\x00" * 100)
    assert cli.main(["analyze", str(bad), "--out", str(tmp_path / "a"), "--no-plots"]) == 2
    assert "shorter than one 512-byte header block" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_y_up_lab_right_side_marker_set(tmp_path):
    trial, truth = synth.generate(synth.SynthConfig(duration=3.0, seed=9))
    p = trial.positions
    yup = Trial(labels=trial.labels, rate=trial.rate, positions=np.stack([p[..., 0], p[..., 2], -p[..., 1]], -1),
                valid=trial.valid)
    io.write_trc(yup, tmp_path / "yup.trc")
    ms = markerset.load_marker_set(ROOT / "config" / "markers_yup.yaml")
    back = io.read_trial(tmp_path / "yup.trc", up_axis=ms.up_axis)
    assert np.nanmax(np.abs(back.positions - trial.positions)) < 1e-6
    res = pipeline.analyze(back, ms, pipeline.AnalysisOptions(cutoff=10.0))
    err = np.rad2deg(np.sqrt(np.mean((res.angles["theta_up"] - truth.theta_up)[5:-5] ** 2)))
    assert err < 0.5


@pytest.mark.timeout(120)
def test_analyze_names_what_it_did_to_accept_a_lab_export(tmp_path, capsys):
    """A Motion Analysis-style TRC (names without data columns, a Time column rounded to 1 ms):
    analyze runs, says each accommodation in one line, and lists them in report.yaml."""
    from quirk_cases import motion_analysis_trc

    trial, _ = synth.generate(synth.SynthConfig(duration=3.0, rate=150.0, seed=4))
    motion_analysis_trc(trial, tmp_path / "ma.trc", virtual=("V1", "V2"), decimals=3)
    assert cli.main(["analyze", str(tmp_path / "ma.trc"), "--out", str(tmp_path / "a"), "--no-plots"]) == 0
    notes = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith(f"note: {tmp_path / 'ma.trc'}: ")]
    report = yaml.safe_load((tmp_path / "a" / "report.yaml").read_text())
    assert len(notes) == 2 and [n.split(": ", 2)[2] for n in notes] == report["accommodations"], notes
    assert "dropped: V1, V2" in notes[0] and "printed to 1 ms" in notes[1]
