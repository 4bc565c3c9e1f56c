"""The compiled kernels (analysis.fastframe) equal the numpy forms of their stages to 1e-12 (relative to
magnitudes above 1)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelchair_ros.analysis import synth
from wheelchair_ros.analysis.kinematics import KinematicsStream
from wheelchair_ros.analysis.markerset import load_marker_set, resolve
from wheelchair_ros.analysis.projection import ProjectionStream


@pytest.fixture(scope="module")
def trial():
    return synth.generate(synth.SynthConfig(rate=240.0, duration=4.0, n_gaps=6, seed=5))[0]


@pytest.mark.parametrize("gap_mode", ["hold", "bridge", "flag"])
def test_compiled_common_frames_equal_the_numpy_projection(trial, gap_mode):
    markers = load_marker_set()
    roles = resolve(markers, trial)
    fast, slow = (ProjectionStream(markers, roles, trial.n_markers, rate=trial.rate, cutoff=10.0, max_gap=12,
                                   gap_mode=gap_mode, fast=f) for f in (True, False))
    taken = []
    common = fast._common

    def counted(x, v):
        out = common(x, v)
        taken.extend([1] if out is not None else [])
        return out

    fast._common = counted
    worst = 0.0
    for k in range(trial.n_frames):
        a = fast.step(trial.positions[k], trial.valid[k])
        b = slow.step(trial.positions[k], trial.valid[k])
        assert np.array_equal(a.valid, b.valid) and np.array_equal(a.status, b.status)
        for u, v in ((a.filtered, b.filtered), (a.xy, b.xy), (a.out_of_plane, b.out_of_plane),
                     (a.plane.rows, b.plane.rows)):
            assert np.array_equal(np.isnan(u), np.isnan(v))
            worst = max(worst, float(np.nanmax(np.abs(u - v), initial=0.0)))
    assert worst < 1e-12, worst
    gaps = int((~trial.valid.all(axis=1)).sum())
    assert 0 < gaps and len(taken) >= trial.n_frames - gaps - 1 - 12 * 6     # every common frame but restarts
    assert np.array_equal(fast.filter.state, slow.filter.state)
    assert np.array_equal(fast.gaps.last, slow.gaps.last, equal_nan=True)


@pytest.mark.parametrize("rate_estimate", ["central", "backward"])
def test_compiled_kinematics_equals_the_numpy_form(trial, rate_estimate):
    """Angles (with continuity), rates, energies, events and cycles, frame by frame, gaps included."""
    markers = load_marker_set()
    roles = resolve(markers, trial)
    proj = ProjectionStream(markers, roles, trial.n_markers, rate=trial.rate, cutoff=10.0, max_gap=4,
                            gap_mode="flag")
    fast, slow = (KinematicsStream(markers, roles, rate=trial.rate, push_distance=0.186,
                                   rate_estimate=rate_estimate, fast=f) for f in (True, False))
    worst, nan_frames, cycles = 0.0, 0, 0
    for k in range(trial.n_frames):
        p = proj.step(trial.positions[k], trial.valid[k])
        a, b = (k.step(p.xy, p.valid, p.out_of_plane, p.plane) for k in (fast, slow))
        nan_frames += bool(np.isnan(a.angles).any())
        assert a.events == b.events and (a.rates is None) == (b.rates is None)
        pairs = [(a.angles, b.angles), (a.points, b.points)]
        if a.rates is not None:
            pairs += [(a.rated, b.rated), (a.rates, b.rates), (a.energies, b.energies)]
        for u, v in pairs:
            assert np.array_equal(np.isnan(u), np.isnan(v))
            worst = max(worst, float(np.nanmax(np.abs(u - v) / np.maximum(1.0, np.abs(v)), initial=0.0)))
        if a.cycle is not None:
            cycles += 1
            da, db = a.cycle.as_dict(), b.cycle.as_dict()
            assert da.pop("notes") == db.pop("notes")
            assert da == pytest.approx(db, rel=1e-12, abs=1e-12, nan_ok=True)
    # relative to the magnitude (energies are tens of J): the compiled form may contract a*b+c to one
    # FMA where the CPU has it, numpy never does, so the last bits differ by CPU (seen: 6e-12 J of ~40 J)
    assert worst < 1e-12, worst
    assert nan_frames > 0 and cycles > 3       # the gaps reached the stage; cycles were closed
