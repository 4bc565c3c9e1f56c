"""Comparing a recorded replay of the pipeline with ``analyze --causal`` on the same trial, topic by topic."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from nodes_io_fixtures import read_bag_messages

TOL = 1e-9


def causal_files(trial, markers, out, params=None, calibration=None) -> None:
    """``wheelchair-ros analyze TRIAL --causal --markers MARKERS [--params-file PARAMS]
    [--calibration CAL] --out OUT`` (the real CLI)."""
    extra = (["--params-file", str(params)] if params else []) + (["--calibration", str(calibration)] if calibration
                                                                  else [])
    done = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "analyze", str(trial), "--causal",
                           "--markers", str(markers), "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    files = yaml.safe_load((Path(out) / "cycles.yaml").read_text())["files"]     # the run names its files
    assert files["trial"] == str(trial) and files["marker_set"] == str(markers), files
    assert Path(files["params_file"]).name == (Path(params).name if params else "pipeline.yaml"), files
    assert Path(files["athlete"]).is_file(), files


def table(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def stamp_ns(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def assert_close(got: np.ndarray, want: np.ndarray, what: str) -> float:
    assert got.shape == want.shape, (what, got.shape, want.shape)
    assert np.array_equal(np.isnan(got), np.isnan(want)), what
    worst = float(np.nanmax(np.abs(got - want), initial=0.0))
    assert worst < TOL, (what, worst)
    return worst


def compare_with_causal(bag, causal, *, min_events: int = 10, min_cycles: int = 3) -> dict:
    from sensor_msgs.msg import JointState

    from wheelchair_msgs.msg import CycleSummary, MarkerFrame, SagittalFrame, SegmentEnergies, StrokeEvent
    from wheelchair_ros.analysis.clinical import FIELDS

    """Every topic of a recorded replay vs the per-topic files of ``analyze --causal``: equal within
    1e-9 (NaN where the twin has NaN), frames and events identical. Returns the largest differences."""
    raw = read_bag_messages(bag, "/wheelchair/markers/raw", MarkerFrame)
    frame_of = {stamp_ns(m.header): int(m.frame_number) for m in raw}
    worst = {}

    head, want = table(causal / "markers_filtered.csv")
    msgs = read_bag_messages(bag, "/wheelchair/markers/filtered", MarkerFrame)
    assert [int(m.frame_number) for m in msgs] == want[:, 0].astype(int).tolist()
    got = np.array([[v for p, ok in zip(m.positions, m.valid) for v in (p.x, p.y, p.z, float(ok))] for m in msgs])
    valid = want[:, 4::4].astype(bool)
    for a in range(3):      # positions where valid (the message's meaningless elsewhere)
        worst["markers/filtered"] = assert_close(np.where(valid, got[:, a::4], np.nan),
                                                 np.where(valid, want[:, 1 + a::4], np.nan), "markers/filtered")
    assert np.array_equal(got[:, 3::4], want[:, 4::4])

    head, want = table(causal / "sagittal.csv")
    msgs = read_bag_messages(bag, "/wheelchair/sagittal", SagittalFrame)
    got = np.array([[c for p in (m.plane_origin, m.plane_normal, m.plane_x_axis, m.plane_y_axis)
                     for c in (p.x, p.y, p.z)] for m in msgs])
    worst["sagittal plane"] = assert_close(got, want[:, 1:13], "sagittal plane")
    per = np.array([[v for i in range(len(m.names)) for v in (m.x[i], m.y[i], m.out_of_plane[i], float(m.valid[i]))]
                    for m in msgs])
    ok = want[:, 16::4].astype(bool)
    assert np.array_equal(per[:, 3::4].astype(bool), ok)
    for a in range(3):
        worst["sagittal"] = assert_close(np.where(ok, per[:, a::4], np.nan), np.where(ok, want[:, 13 + a::4], np.nan),
                                         "sagittal")

    head, want = table(causal / "angles.csv")
    msgs = read_bag_messages(bag, "/wheelchair/angles", JointState)
    assert [frame_of[stamp_ns(m.header)] for m in msgs] == want[:, 0].astype(int).tolist()
    got = np.array([list(m.position) + list(m.velocity) for m in msgs])
    worst["angles"] = assert_close(got, want[:, 1:], "angles")

    head, want = table(causal / "energies.csv")
    msgs = read_bag_messages(bag, "/wheelchair/energies", SegmentEnergies)
    assert [int(m.frame_number) for m in msgs] == want[:, 0].astype(int).tolist()
    nan = float("nan")         # without a wheel measurement the node publishes the two arm segments only
    got = np.array([[v for i in range(3) for v in ((m.potential[i], m.kinetic_translational[i], m.kinetic_rotational[i])
                                                   if i < len(m.potential) else (nan, nan, nan))] for m in msgs])
    worst["energies"] = assert_close(got, want[:, 1:], "energies")

    kinds = {0: "contact", 1: "release", 2: "cycle"}
    events = [(kinds[m.kind], int(m.frame_number)) for m in read_bag_messages(bag, "/wheelchair/events", StrokeEvent)]
    with open(causal / "events.csv") as fh:
        want_events = [(k, int(f)) for k, f in list(csv.reader(fh))[1:]]
    assert events == want_events and len(events) >= min_events

    cycles = read_bag_messages(bag, "/wheelchair/cycles", CycleSummary)
    want_cycles = yaml.safe_load((causal / "cycles.yaml").read_text())["cycles"]
    assert len(cycles) == len(want_cycles) >= min_cycles
    got = np.array([[getattr(m.parameters, f) for f in FIELDS] for m in cycles])
    worst["cycles"] = assert_close(got, np.array([[c[f] for f in FIELDS] for c in want_cycles]), "cycles")
    return worst
