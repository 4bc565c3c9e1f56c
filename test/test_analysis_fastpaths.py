"""The fast forms of the offline chain against straightforward reference formulations kept here.

Each reference is the plain numpy/scipy form of the same equation (batched LAPACK eigh for Eq. 4.10,
``scipy.signal.sosfiltfilt`` per valid run, np.cross/einsum for the segment frames and Grood-Suntay),
run on a synthetic trial with gaps; the fast forms must agree to 1e-12 (the filter and the 3D frames
bit for bit).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import angles3d as a3
from wheelchair_ros.analysis import filters, markerset, synth
from wheelchair_ros.analysis.filters import true_runs
from wheelchair_ros.analysis.rigid import closest_rotation

TOL = 1e-12


@pytest.fixture(scope="module")
def trial():
    return synth.generate(synth.SynthConfig(duration=5.0))[0]


@pytest.fixture(scope="module")
def arm(trial):
    """Marker clusters and segment frames of the left arm, gaps left as NaN."""
    ms = markerset.load_marker_set()
    p = lambda role: trial.marker(ms.role(role))
    tub, lep, mep, rad, uln = p("TUB"), p("LEP"), p("MEP"), p("RAD"), p("ULN")
    return dict(tub=tub, lep=lep, mep=mep, rad=rad, uln=uln, c7=p("C7"), l5=p("L5"),
                up_mk=np.stack([tub, lep, mep], axis=1), fo_mk=np.stack([lep, mep, rad, uln], axis=1))


def closest_rotation_reference(source, target):
    """Eq. 4.10 from the two largest eigenpairs of C^T C by batched LAPACK eigh (the former form)."""
    c = np.einsum("...ij,...ik->...jk", target, source)
    out = np.full(c.shape, np.nan)
    ok = np.isfinite(c).all(axis=(-2, -1))
    c = c[ok]
    w, q = np.linalg.eigh(np.swapaxes(c, -1, -2) @ c)
    q1, q2 = q[..., :, 2], q[..., :, 1]
    p1 = np.einsum("...ij,...j->...i", c, q1) / np.sqrt(w[..., 2:3])
    p2 = np.einsum("...ij,...j->...i", c, q2) / np.sqrt(np.maximum(w[..., 1:2], 1e-300))
    p3, q3 = np.cross(p1, p2), np.cross(q1, q2)
    out[ok] = (p1[..., :, None] * q1[..., None, :] + p2[..., :, None] * q2[..., None, :]
               + p3[..., :, None] * q3[..., None, :])
    return out


def frame_reference(k, j_hint):
    k = k / np.linalg.norm(k, axis=-1, keepdims=True)
    j = j_hint - np.sum(j_hint * k, axis=-1, keepdims=True) * k
    j = j / np.linalg.norm(j, axis=-1, keepdims=True)
    return np.stack([np.cross(j, k), j, k], axis=-1)


def grood_suntay_reference(prox, dist, side):
    i_p, j_p, k_p = prox[..., :, 0], prox[..., :, 1], prox[..., :, 2]
    i_d, j_d, k_d = dist[..., :, 0], dist[..., :, 1], dist[..., :, 2]
    cos_b = np.clip(np.sum(j_p * k_d, axis=-1), -1.0, 1.0)
    l_raw = np.cross(j_p, k_d)
    norm = np.linalg.norm(l_raw, axis=-1, keepdims=True)
    l = l_raw / np.where(norm > 0, norm, np.nan)
    sign = 1.0 if side == "L" else -1.0
    return (np.arctan2(np.sum(l * k_p, axis=-1), np.sum(l * i_p, axis=-1)), -sign * np.arcsin(cos_b),
            sign * np.arctan2(np.sum(l * j_d, axis=-1), np.sum(l * i_d, axis=-1)))


def zero_lag_reference(positions, valid, fs, cutoff):
    """sosfiltfilt per marker axis and valid run longer than the padding (NaN elsewhere)."""
    n, m, _ = positions.shape
    cut = np.broadcast_to(cutoff, (m, 3))
    out = np.full(positions.shape, np.nan)
    for k in range(m):
        for a in range(3):
            d = filters.design_lowpass(fs, float(cut[k, a]), passes=2)
            for s, e in true_runs(valid[:, k]):
                if e - s > 3 * (2 * len(d.sos) + 1):
                    out[s:e, k, a] = signal.sosfiltfilt(d.sos, positions[s:e, k, a])
    return out


def test_closest_rotation_equals_the_eigh_form_on_marker_clusters_with_gaps(trial, arm):
    assert not np.isfinite(arm["fo_mk"]).all()            # the trial has gaps: NaN frames included
    for mk in (arm["up_mk"], arm["fo_mk"]):               # rank-2 (three markers) and full-rank C
        centred = mk - mk.mean(axis=1, keepdims=True)
        ref = np.nanmean(centred, axis=0) + 0.01
        fast = a3.orientation_from_reference(mk, ref)
        slow = closest_rotation_reference(np.broadcast_to(ref, centred.shape), centred)
        assert np.array_equal(np.isnan(fast), np.isnan(slow))
        assert np.nanmax(np.abs(fast - slow)) < TOL
        # frame t -> t+1 increments: both inputs vary per frame
        inc, inc_ref = closest_rotation(centred[:-1], centred[1:]), closest_rotation_reference(centred[:-1], centred[1:])
        assert np.array_equal(np.isnan(inc), np.isnan(inc_ref)) and np.nanmax(np.abs(inc - inc_ref)) < TOL


def test_zero_lag_filter_equals_sosfiltfilt_per_run(trial):
    cut = np.random.default_rng(0).choice([6.0, 10.0], size=(trial.n_markers, 3))
    for c in (10.0, cut):
        fast = filters.filter_zero_lag(trial.positions, trial.rate, c, valid=trial.valid)
        assert np.array_equal(fast, zero_lag_reference(trial.positions, trial.valid, trial.rate, c), equal_nan=True)


def test_segment_frames_and_grood_suntay_equal_the_vector_forms(trial, arm):
    normal = np.cross(arm["c7"] - arm["tub"], arm["l5"] - arm["tub"])
    elbow, wrist = a2.joint_centres(arm["tub"], arm["lep"], arm["mep"], arm["rad"], arm["uln"])[1:]
    trunk = a3.trunk_frame(arm["c7"], arm["l5"], normal)
    upper = a3.upper_arm_frame(arm["tub"], arm["lep"], arm["mep"], "L")
    fore = a3.forearm_frame(arm["lep"], arm["mep"], arm["rad"], arm["uln"], "L")
    assert np.array_equal(trunk, frame_reference(arm["c7"] - arm["l5"], normal), equal_nan=True)
    assert np.array_equal(upper, frame_reference(arm["tub"] - elbow, arm["lep"] - arm["mep"]), equal_nan=True)
    assert np.array_equal(fore, frame_reference(elbow - wrist, arm["rad"] - arm["uln"]), equal_nan=True)
    for side in ("L", "R"):
        ang = a3.grood_suntay(upper, fore, side)
        for fast, slow in zip((ang.flexion, ang.abduction, ang.rotation), grood_suntay_reference(upper, fore, side)):
            assert np.array_equal(fast, slow, equal_nan=True)
    local = np.einsum("nji,nmj->nmi", upper, arm["up_mk"] - arm["up_mk"].mean(axis=1, keepdims=True))
    ok = np.isfinite(local).all(axis=(1, 2))
    assert np.array_equal(a3.reference_pose(arm["up_mk"], upper), local[ok].mean(axis=0))
