"""Gap detection, filling and its report, streaming gap handling."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from wheelchair_ros.analysis import gaps
from wheelchair_ros.analysis.trial import Trial


def _rigid_trial(n=200):
    t = np.arange(n) / 120.0
    rot = Rotation.from_rotvec(np.stack([0.8 * np.sin(2 * t), 0.3 * t, 0.5 * np.cos(3 * t)], 1)).as_matrix()
    body = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.08, 0], [0, 0, 0.12]])
    pos = np.einsum("nij,mj->nmi", rot, body) + np.stack([0.1 * t, np.sin(t), 0 * t], 1)[:, None, :]
    return Trial(labels=("A", "B", "C", "D"), rate=120.0, positions=pos, valid=np.ones((n, 4), bool)), pos


def test_rigid_body_fill_reproduces_a_rigid_motion():
    trial, exact = _rigid_trial()
    valid = trial.valid.copy()
    valid[50:60, 0] = False
    filled, report = gaps.fill_gaps(trial.with_positions(trial.positions, valid), max_gap=12,
                                    segments={"seg": ("A", "B", "C", "D")})
    assert report.fills == (gaps.Fill("A", 50, 60, "rigid-body"),)
    assert report.success and report.message.startswith("1 gap(s) filled, 0 left open")
    assert np.max(np.abs(filled.positions - exact)) < 1e-9
    assert filled.valid.all()


def test_spline_fill_without_segment_and_long_gap_left_and_reported():
    t = np.arange(300) / 120.0
    x = np.stack([np.sin(2 * t), np.cos(3 * t), t], 1)[:, None, :]
    valid = np.ones((300, 1), bool)
    valid[100:106, 0] = False
    valid[200:240, 0] = False
    trial = Trial(labels=("A",), rate=120.0, positions=x, valid=valid)
    filled, report = gaps.fill_gaps(trial, max_gap=12)
    assert report.fills == (gaps.Fill("A", 100, 106, "cubic-spline"),)
    assert np.max(np.abs(filled.positions[100:106] - x[100:106])) < 1e-5   # 10 micrometres
    (gap, why), = report.unfilled
    assert (gap.start, gap.stop) == (200, 240) and "fill limit" in why
    assert not filled.valid[200:240].any() and np.isnan(filled.positions[200:240]).all()
    assert report.as_dict()["unfilled"][0]["reason"] == why


def test_edge_gap_and_marker_missing_everywhere_are_reported():
    x = np.ones((50, 2, 3))
    valid = np.ones((50, 2), bool)
    valid[:3, 0] = False
    valid[:, 1] = False
    filled, report = gaps.fill_gaps(Trial(labels=("A", "B"), rate=100.0, positions=x, valid=valid))
    assert report.missing_markers == ("B",)
    assert report.unfilled[0][0].marker == "A" and "edge" in report.unfilled[0][1]


def test_streaming_gap_modes():
    trial, exact = _rigid_trial(60)
    valid = trial.valid.copy()
    valid[20:40, 0] = False
    for mode, expect in (("flag", gaps.MISSING), ("hold", gaps.HELD), ("bridge", gaps.BRIDGED)):
        g = gaps.StreamingGapFiller(4, max_gap=12, mode=mode, segments=[[0, 1, 2, 3]])
        out = [g.step(trial.positions[f], valid[f]) for f in range(60)]
        status = np.array([o[2][0] for o in out])
        assert status[25] == expect and status[10] == gaps.MEASURED
        assert status[35] == gaps.MISSING              # beyond max_gap frames
        if mode == "hold":
            assert np.allclose(out[25][0][0], exact[19, 0])
        if mode == "bridge":
            assert np.max(np.abs(out[25][0][0] - exact[25, 0])) < 1e-9
