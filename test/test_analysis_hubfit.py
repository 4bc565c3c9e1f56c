"""The chair frame from three chair markers and the offline fitted hub (issue 13, items 2 and 3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wheelchair_ros.analysis import synth
from wheelchair_ros.analysis.chairframe import chair_frame, symmetry_plane
from wheelchair_ros.analysis.cycles import detect_pushes
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.hubfit import fit_circle, fit_hub
from wheelchair_ros.analysis.sagittal import planar
from wheelchair_ros.results import Status

# ---------------------------------------------------------------------------------------------- chair frame

CHAIR = {"rr": [0.0, -0.25, 0.0], "rl": [0.0, 0.25, 0.0], "front": [0.9, 0.0, 0.0]}   # chair coordinates


def _placed(n=5):
    """Chair markers placed in the lab by known rotations (pitch, roll, yaw per frame) and origins."""
    angles = np.stack([np.linspace(-0.2, 0.1, n), np.linspace(0.05, -0.1, n), np.linspace(0.0, 2.5, n)], 1)
    rot = Rotation.from_euler("yxz", angles).as_matrix()             # y first: pitch about the chair's y
    origin = np.stack([np.linspace(0, 1, n), np.linspace(2, 1, n), np.full(n, 0.6)], 1)
    lab = {k: origin + rot @ np.array(v) for k, v in CHAIR.items()}
    return lab, rot, origin, angles


def test_chair_frame_recovers_a_known_placement_over_frames_and_for_one_frame():
    lab, rot, origin, angles = _placed()
    f = chair_frame(lab["rr"], lab["rl"], lab["front"])
    for axis, name in enumerate(("e_x", "e_y", "e_z")):
        assert np.max(np.abs(getattr(f, name) - rot[:, :, axis])) < 1e-12
    assert np.max(np.abs(f.origin - origin)) < 1e-12
    pts = np.array([[0.3, 0.2, -0.25], [-0.1, -0.3, 0.4]])
    assert np.max(np.abs(f.to_chair(f.to_lab(pts[:, None, :])) - pts[:, None, :])) < 1e-12   # (k, n, 3)
    assert np.max(np.abs(f.sagittal(f.to_lab(pts[0])) - pts[0, [0, 2]])) < 1e-12
    # pitch of e_x above the horizontal, closed form: R = Rz(yaw) Rx(roll) Ry(a) takes x to a
    # height of -sin(a) cos(roll) (Ry(a) lowers +x's tip for a > 0, Rx scales it, Rz keeps it)
    assert np.max(np.abs(f.pitch - np.arcsin(-np.sin(angles[:, 0]) * np.cos(angles[:, 1])))) < 1e-12
    one = chair_frame(lab["rr"][2], lab["rl"][2], lab["front"][2])
    assert one.e_x.shape == (3,) and np.max(np.abs(one.e_z - rot[2, :, 2])) < 1e-12


def test_chair_frame_is_right_handed_with_an_off_midline_front_marker():
    lab, rot, _, _ = _placed()
    off = lab["front"] + 0.07 * rot[:, :, 1] + 0.2 * rot[:, :, 2]    # front marker left of and above the midline
    f = chair_frame(lab["rr"], lab["rl"], off)
    assert np.max(np.abs(np.sum(f.e_x * f.e_y, axis=1))) < 1e-12      # forward is made orthogonal to the lateral axis
    assert np.max(np.abs(np.linalg.det(np.stack([f.e_x, f.e_y, f.e_z], 2)) - 1)) < 1e-12
    assert np.max(np.abs(f.e_y - rot[:, :, 1])) < 1e-12


def test_chair_frame_names_swapped_rear_labels_and_degenerate_markers():
    lab, _, _, _ = _placed()
    names = ("WheelchairRearR", "WheelchairRearL", "WheelchairFront")
    with pytest.raises(AnalysisError, match="'WheelchairRearR' and 'WheelchairRearL' look swapped") as err:
        chair_frame(lab["rl"], lab["rr"], lab["front"], labels=names)
    assert "5 frame(s) (first index 0)" in str(err.value) and "swap the two rear labels" in str(err.value)
    with pytest.raises(AnalysisError, match="'rear right' and 'rear left' are 0.000 m apart"):
        chair_frame(lab["rr"], lab["rr"], lab["front"])
    with pytest.raises(AnalysisError, match="'front' is 0.000 m from the line through the rear markers"):
        chair_frame(lab["rr"], lab["rl"], 2 * lab["rl"] - lab["rr"])
    nan = lab["front"].copy()
    nan[1] = np.nan
    assert np.isnan(chair_frame(lab["rr"], lab["rl"], nan).e_x[1]).all()   # a missing frame stays NaN, unchecked


def test_symmetry_plane_is_the_chairs_midplane_offset_to_the_analysed_side():
    lab, rot, origin, _ = _placed()
    f = chair_frame(lab["rr"], lab["rl"], lab["front"])
    mid = symmetry_plane(f)
    left, right = symmetry_plane(f, side="L", offset=0.2), symmetry_plane(f, side="R", offset=0.2)
    assert np.max(np.abs(mid.normal - rot[:, :, 1])) < 1e-12
    assert np.max(np.abs(left.origin - (origin + 0.2 * rot[:, :, 1]))) < 1e-12
    assert np.max(np.abs(right.origin - (origin - 0.2 * rot[:, :, 1]))) < 1e-12
    pts = f.to_lab(np.array([0.3, 0.1, -0.2]))
    # the offset moves the plane along its normal: in-plane coordinates of a point do not change
    assert np.max(np.abs(planar(pts, left) - planar(pts, mid))) < 1e-12
    assert np.max(np.abs(np.sum(mid.e_y * mid.normal, axis=1))) < 1e-12 and (mid.e_y[:, 2] > 0.9).all()
    # e_x along horizon_reference: backwards (lab -x) by default, so the chair's forward axis is against it
    assert (np.sum(mid.e_x * np.array([-1.0, 0, 0]), axis=1) > 0).all()
    with pytest.raises(AnalysisError, match="side must be 'L' or 'R'"):
        symmetry_plane(f, side="left")
    with pytest.raises(AnalysisError, match="offset must be a distance >= 0"):
        symmetry_plane(f, offset=-0.1)


# ----------------------------------------------------------------------------------------------- circle fit

def test_circle_fit_closed_form_exact_and_noisy():
    a = np.deg2rad(np.linspace(150, 270, 400))                     # a 120 deg arc, like a racing push
    exact = np.array([0.3, -0.2]) + 0.186 * np.stack([np.cos(a), np.sin(a)], 1)
    fit = fit_circle(exact)
    assert np.max(np.abs(fit.centre - [0.3, -0.2])) < 1e-9 and abs(fit.radius - 0.186) < 1e-9 and fit.rms < 1e-9
    noisy = exact + np.random.default_rng(3).normal(0, 0.001, exact.shape)
    fit = fit_circle(noisy)
    # 1 mm noise on 400 points over 200 seeds: centre error mean 0.29 mm, largest 0.76 mm; radius
    # error sd 0.27 mm, largest 0.63 mm; rms 0.89-1.09 mm (this seed: 0.54, 0.41, 1.04 mm). 1 mm and
    # 0.85-1.15 mm hold every seed with a 1.3x margin on the largest
    assert np.hypot(*(fit.centre - [0.3, -0.2])) < 1e-3 and abs(fit.radius - 0.186) < 1e-3
    assert 0.00085 < fit.rms < 0.00115
    with pytest.raises(AnalysisError, match="collinear"):
        fit_circle(np.stack([np.linspace(0, 1, 10), np.linspace(0, 2, 10)], 1))


# ------------------------------------------------------------------- synthetic trial with a rim-riding push

RIM_CFG = synth.RIM_RIDING


def _chair_sagittal(trial, truth, rng_seed=5):
    """Chair markers fixed to the synthetic plane (rear pair 0.6 m apart about the hub, front 0.9 m
    ahead and 0.2 m lower, 1 mm noise): the chair frame, the wrist (styloid midpoint) and the hub
    marker in chair-sagittal coordinates."""
    ex, ey, n = truth.plane_e_x, truth.plane_e_y, truth.plane_normal      # e_x points backwards
    mid = truth.joint_centres_3d["Lhub"][0] - 0.24 * n + 0.05 * ex + 0.10 * ey
    rng = np.random.default_rng(rng_seed)
    noisy = lambda p: p + rng.normal(0.0, 0.001, (trial.n_frames, 3))
    f = chair_frame(noisy(mid - 0.30 * n), noisy(mid + 0.30 * n), noisy(mid - 0.90 * ex - 0.20 * ey))
    wrist = f.sagittal(0.5 * (trial.marker("LRAD") + trial.marker("LULN")))
    return wrist, np.nanmean(f.sagittal(trial.marker("LHUB")), axis=0)


@pytest.fixture(scope="module")
def rim_trial():
    trial, truth = synth.generate(RIM_CFG, angles=synth.rim_riding_angles(RIM_CFG))
    wrist, hub = _chair_sagittal(trial, truth)
    return wrist, hub, truth


def test_fitted_hub_matches_the_hub_marker_on_a_rim_riding_synthetic_push(rim_trial):
    wrist, hub, truth = rim_trial
    fit = fit_hub(wrist)
    assert fit.success and fit.fixed_point and not fit.warnings, fit.message
    assert fit.provisional_source == "curvature mode" and fit.rounds <= 3
    # the curvature mode alone: measured 0.47 mm from the hub marker; 3 mm leaves a 6x margin
    assert np.hypot(*(fit.curvature_mode - hub)) < 0.003
    # the fit: measured 2.7 mm from the hub marker's mean (the band's approach and lift-off samples,
    # up to 8 mm off the rim, pull the circle, module docstring); 4 mm leaves a 1.5x margin
    assert np.hypot(*(fit.centre - hub)) < 0.004, fit.centre - hub
    # the designed wrist rides the pushrim exactly (offset 0), so the grip radius is pushrim_radius
    # plus the band's pull: measured 0.1877 m (+1.7 mm); 3 mm allowed
    assert abs(fit.grip_radius - RIM_CFG.pushrim_radius) < 0.003
    assert fit.rms_residual < 0.002 and np.degrees(fit.arc) > 120
    # the pushes with the fitted hub are the pushes with the hub marker, and the generator's
    # (the marker noise splits one of the 20 true pushes in both: the detector's hysteresis, not the hub)
    with_marker = detect_pushes(np.linalg.norm(wrist - hub, axis=1))
    assert np.array_equal(fit.contacts, with_marker.contacts)
    assert np.max(np.abs(fit.releases - with_marker.releases)) <= 1      # the 2.7 mm move shifts 5 by a frame
    assert set(truth.contacts) <= {int(c) + d for c in fit.contacts for d in (-1, 0, 1)}
    assert fit.as_dict()["pushes"] == len(fit.contacts) and fit.hub_chair(0.3)[1] == 0.3


def test_fitted_hub_converges_from_a_deliberately_bad_provisional_centre(rim_trial):
    wrist, hub, _ = rim_trial
    good = fit_hub(wrist)
    for offset in ([0.05, 0.0], [0.0354, -0.0354]):                 # 5 cm forward; 5 cm forward-down
        start = hub + np.array(offset)
        fit = fit_hub(wrist, provisional=start)
        assert fit.success and fit.fixed_point and not fit.warnings, fit.message
        assert fit.provisional_source == "given" and np.array_equal(fit.history[0], start)
        assert 3 <= fit.rounds <= 5 and len(fit.history) == fit.rounds + 1     # measured: 4 rounds each
        # the fixed point reached from the curvature mode (measured: 0.08 mm and 0 mm from it)
        assert np.hypot(*(fit.centre - good.centre)) < 0.001
    one = fit_hub(wrist, provisional=hub + [0.05, 0.0], max_rounds=1)
    assert one.success and not one.fixed_point and one.rounds == 1
    assert one.message.startswith("warning: not at a fixed point after 1 rounds")


def test_a_provisional_centre_outside_the_basin_is_never_a_silent_hub(rim_trial):
    wrist, hub, _ = rim_trial
    # 8 cm behind: the rounds settle on the recovery, a circle 7 cm off -- flagged against the curvature mode
    behind = fit_hub(wrist, provisional=hub + [-0.08, 0.0])
    assert behind.success and np.hypot(*(behind.centre - hub)) > 0.05
    assert any("from the curvature mode" in w for w in behind.warnings) and behind.message.startswith("warning:")
    # 2 cm above: the detector picks the approach to the rim, the rounds diverge -- refused (round 2's
    # touches of the approach last under min_push_frames, so it has no push left to fit)
    above = fit_hub(wrist, provisional=hub + [0.0, 0.02])
    assert not above.success and above.status is Status.NOT_CONVERGED and np.isnan(above.centre).all()
    assert "give the hub" in above.message
    # a detector that finds nothing (a push distance no sample reaches)
    none = fit_hub(wrist, detect=lambda w, h: detect_pushes(np.linalg.norm(w - h, axis=1), push_distance=0.05))
    assert not none.success and none.status is Status.NOT_CONVERGED and "round 1 found 0 push(es)" in none.message


def test_default_synthetic_trial_touches_the_rim_too_briefly_for_a_silent_fit():
    """The default generator's wrist touches the rim at mid-push and leaves at once (10 deg of arc in
    the band), so its curvature cannot be fitted: the result carries warnings, never a plain hub."""
    trial, truth = synth.generate()
    wrist, _ = _chair_sagittal(trial, truth)
    fit = fit_hub(wrist)
    assert fit.warnings and fit.message.startswith("warning:")


def test_hub_fit_input_errors():
    with pytest.raises(AnalysisError, match=r"points must be \(n, 2\)"):
        fit_hub(np.zeros((10, 4)))
    with pytest.raises(AnalysisError, match="max_rounds >= 1"):
        fit_hub(np.zeros((10, 2)), max_rounds=0)
    with pytest.raises(AnalysisError, match="fewer than 8 finite samples"):
        fit_hub(np.full((20, 3), np.nan))
    line = np.stack([np.linspace(0, 1, 50), np.zeros(50)], 1)
    with pytest.raises(AnalysisError, match="give a provisional hub centre"):
        fit_hub(line)
