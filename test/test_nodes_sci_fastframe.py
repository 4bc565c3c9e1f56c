"""The compiled path of common frames (analysis.fastframe) equals filter_projection's numpy path."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("gap_mode", ["hold", "bridge", "flag"])
def test_compiled_common_frames_equal_the_numpy_chain(gap_mode):
    from wheelchair_ros.analysis import synth
    from wheelchair_ros.analysis.markerset import load_marker_set
    from wheelchair_ros.nodes.filter_projection import FilterProjection

    trial, _ = synth.generate(synth.SynthConfig(rate=240.0, duration=4.0, n_gaps=6, seed=5))
    markers = load_marker_set()
    fast = FilterProjection(trial.labels, trial.rate, markers, 10.0, 12, gap_mode, fast=True)
    slow = FilterProjection(trial.labels, trial.rate, markers, 10.0, 12, gap_mode, fast=False)
    taken = []
    common = fast._common
    fast._common = lambda x: taken.append(1) or common(x)
    worst = 0.0
    for k in range(trial.n_frames):
        a = fast.step(trial.positions[k], trial.valid[k])
        b = slow.step(trial.positions[k], trial.valid[k])
        assert np.array_equal(a.valid, b.valid) and np.array_equal(a.status, b.status)
        for u, v in ((a.filtered, b.filtered), (a.xy, b.xy), (a.out_of_plane, b.out_of_plane), (a.origin, b.origin),
                     (a.normal, b.normal), (a.e_x, b.e_x), (a.e_y, b.e_y)):
            assert np.array_equal(np.isnan(u), np.isnan(v))
            worst = max(worst, float(np.nanmax(np.abs(u - v), initial=0.0)))
    assert worst < 1e-12, worst
    gaps = int((~trial.valid.all(axis=1)).sum())
    assert 0 < gaps and len(taken) >= trial.n_frames - gaps - 1 - 12 * 6     # every common frame but restarts
    assert np.array_equal(fast.filter.state, slow.filter.state)
    assert np.array_equal(fast.gaps.last, slow.gaps.last, equal_nan=True)
