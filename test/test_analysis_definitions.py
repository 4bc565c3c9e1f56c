"""Role definitions (issue 13 item 2): the plane from the chair or the lab, the hub fixed in the chair
frame or fitted, the wheel angle from a wheel cluster; a missing role disables only what needs it.

Each case is the synthetic trial with markers taken away, analysed with a marker set that names
another definition, and checked against the synthetic truth and against the full trial analysed
the thesis's way (trunk plane, hub and rim markers)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from quirk_cases import CHAIR_ROLES, hub_in_chair

from wheelchair_ros.analysis import markerset, pipeline, streaming, synth
from wheelchair_ros.analysis.errors import AnalysisError, MarkerSetError, MissingRoleError
from wheelchair_ros.share import config_file

OPTIONS = pipeline.AnalysisOptions(cutoff=10.0)


HUB_IN_CHAIR = hub_in_chair()


@pytest.fixture(scope="module")
def full():
    """A 4 s synthetic trial with chair markers and a left-wheel cluster, and its thesis analysis."""
    trial, truth = synth.generate(synth.SynthConfig(duration=4.0, chair_markers=True, wheel_cluster=True))
    return trial, truth, pipeline.analyze(trial, markerset.load_marker_set(), OPTIONS)


def marker_set(tmp_path, name="ms", roles=None, **keys):
    """The thesis marker set with top-level keys replaced and roles added, written as a user would."""
    doc = yaml.safe_load(config_file("markers_thesis.yaml").read_text())
    doc["roles"].update(roles or {})
    doc.update(keys)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return markerset.load_marker_set(path)


def without(trial, *suffixes):
    return trial.select([x for x in trial.labels if not x.endswith(suffixes)])


def same_pushes(res, ref, truth):
    """The same pushes as the thesis analysis, each within a frame of the truth (a contact on the
    band's edge may move a frame with the noise of the markers that replace the thesis's)."""
    assert len(res.pushes.contacts) == len(ref.pushes.contacts) == len(truth.contacts)
    assert np.all(np.abs(res.pushes.contacts - truth.contacts) <= 1)
    assert np.all(np.abs(res.pushes.releases - truth.releases) <= 1)
    assert len(res.cycles) == len(ref.cycles)


def test_the_thesis_analysis_of_the_full_trial_finds_the_true_pushes(full):
    trial, truth, ref = full
    assert np.all(np.abs(ref.pushes.contacts - truth.contacts) <= 1) and len(ref.cycles) == len(truth.contacts) - 1
    assert ref.definitions["plane"].startswith("trunk") and not ref.availability.not_computed


def test_chair_plane_serves_a_trial_without_trunk_markers(full, tmp_path):
    trial, truth, ref = full
    ms = marker_set(tmp_path, roles=CHAIR_ROLES, plane={"from": "chair", "offset": 0.19})
    res = pipeline.analyze(without(trial, "C7", "L5"), ms, OPTIONS)
    same_pushes(res, ref, truth)
    # the chair markers lie in the athlete's plane of symmetry: the same plane up to noise on three
    # markers (1 mm); 0.2 deg of margin over the 0.14 deg the chair plane's noise costs
    assert np.nanmax(np.abs(res.angles["theta_up"] - ref.angles["theta_up"])) < np.deg2rad(0.2)
    assert np.nanmax(np.abs(res.angles["elbow_angle"] - ref.angles["elbow_angle"])) < np.deg2rad(0.2)
    assert set(res.availability.not_computed) == {"shoulder angle (5.4, against the trunk line to L5)",
                                                 "3D shoulder angles (Grood-Suntay, trunk -> upper arm)"}
    assert "elbow" in res.joint3d and "shoulder" not in res.joint3d        # 3D elbow needs only the arm
    assert "C7" in res.availability.not_computed["3D shoulder angles (Grood-Suntay, trunk -> upper arm)"]
    # the offset moves the plane to the analysed side: the left shoulder is 0.19 m from the mid-plane
    k = res.trial.index("LTUB")
    oop = np.einsum("nk,nk->n", res.filtered[:, k] - res.plane.origin, res.plane.normal)
    assert abs(np.nanmedian(oop)) < 0.01


def test_a_lab_plane_serves_when_nothing_on_the_athlete_or_chair_does(full, tmp_path):
    trial, truth, ref = full
    ms = marker_set(tmp_path, plane={"from": "lab", "normal": truth.plane_normal.tolist()})
    res = pipeline.analyze(without(trial, "C7", "L5"), ms, OPTIONS)
    same_pushes(res, ref, truth)
    assert np.nanmax(np.abs(res.angles["theta_up"] - truth.theta_up)) < np.deg2rad(1.0)   # as the trunk plane: 0.6


def test_hub_fixed_in_the_chair_frame_serves_a_trial_without_hub_markers(full, tmp_path):
    trial, truth, ref = full
    ms = marker_set(tmp_path, roles=CHAIR_ROLES, hub={"from": "chair", "position": HUB_IN_CHAIR.tolist()})
    res = pipeline.analyze(without(trial, "HUB"), ms, OPTIONS)
    same_pushes(res, ref, truth)
    hub = res.filtered[:, res.trial.index("LHUB.chair")]
    # 1 mm noise on three markers, 0.6 m apart, moves the point by ~1 mm; 3 mm bound
    assert np.nanmax(np.linalg.norm(hub - truth.joint_centres_3d["Lhub"], axis=1)) < 0.003
    assert res.roles.label["LHUB"] == "LHUB.chair" and "chair" in res.definitions["hub"]


def test_wheel_cluster_serves_a_trial_without_rim_markers(full, tmp_path):
    trial, truth, ref = full
    ms = marker_set(tmp_path, wheel={"from": "cluster", "labels": list(synth.WHEEL_CLUSTER_LABELS)})
    res = pipeline.analyze(without(trial, "RIM"), ms, OPTIONS)
    inner = slice(10, -10)
    err = res.angles["wheel_omega"][inner] - truth.wheel_omega[inner]
    # the rim marker's own error on this trial is 0.03 rad/s RMS; the cluster's markers are closer
    # to the axle (0.12 m against 0.25 m), so noise turns them more: bound 0.15 rad/s (0.7 %)
    assert np.sqrt(np.mean(err ** 2)) < 0.15
    assert "wheel" in res.energies["2d"].segments and "cluster" in res.definitions["wheel"]
    assert np.all(np.isfinite([c.wheel_speed for c in res.cycles]))


def test_wheel_none_reports_wheel_quantities_unavailable(full, tmp_path):
    trial, truth, ref = full
    res = pipeline.analyze(trial, marker_set(tmp_path, wheel="none"), OPTIONS)
    why = res.availability.not_computed["wheel angle, speed and energy (parameter 1, 4.5.1)"]
    assert "wheel definition is none" in why and "wheel" not in res.energies["2d"].segments
    assert all(np.isnan(c.wheel_speed) for c in res.cycles) and len(res.cycles) == len(ref.cycles)


def test_missing_arm_roles_disable_only_what_needs_them(full):
    trial, truth, ref = full
    res = pipeline.analyze(without(trial, "LMEP"), markerset.load_marker_set(), OPTIONS)
    assert not res.joint3d and "upper_arm" in res.energies["2d"].unavailable
    np.testing.assert_array_equal(res.pushes.contacts, ref.pushes.contacts)   # the wrist and hub remain
    assert "LMEP" in res.availability.not_computed["planar arm angles (5.4: horizon angles, elbow angle)"]


def test_the_plane_roles_are_required_and_the_error_names_the_alternatives(full):
    trial, _, _ = full
    with pytest.raises(MissingRoleError, match=r"C7.*choose another 'plane' definition.*chair, lab"):
        pipeline.analyze(without(trial, "C7"), markerset.load_marker_set(), OPTIONS)


def test_chair_markers_named_for_the_other_side_are_refused(full, tmp_path):
    trial, _, _ = full
    swapped = dict(CHAIR_ROLES, CHAIR_REAR_L={"labels": ["WheelchairRearR"]},
                   CHAIR_REAR_R={"labels": ["WheelchairRearL"]})
    ms = marker_set(tmp_path, roles=swapped, plane={"from": "chair"})
    with pytest.raises(AnalysisError, match=r"'WheelchairRearL \(CHAIR_REAR_R\)' and 'WheelchairRearR \(CHAIR_REAR_L\)' "
                                            r"look swapped.*swap the two rear labels"):
        pipeline.analyze(trial, ms, OPTIONS)


@pytest.mark.parametrize("keys, match", [
    ({"plane": "torso"}, "plane must be one of trunk, chair, lab"),
    ({"plane": {"from": "lab"}}, "a lab plane's normal must be three numbers"),
    ({"plane": {"from": "chair"}}, "role 'CHAIR_REAR_R' is needed by the chair plane"),
    ({"hub": "fit"}, "role 'CHAIR_REAR_R' is needed by hub: fit"),
    ({"plane": {"from": "chair", "offset": -0.2}}, "distance toward the analysed side"),
    ({"hub": {"from": "chair", "position": [0, 1]}}, "chair-fixed hub's position must be three"),
    ({"wheel": {"from": "cluster", "labels": ["A"]}}, "at least two marker labels"),
    ({"virtual": {"Glove.C": ["A", "B"]}}, "a dot is reserved"),
])
def test_bad_definitions_name_the_key_and_the_rule(tmp_path, keys, match):
    with pytest.raises(MarkerSetError, match=match):
        marker_set(tmp_path, **keys)


def test_a_virtual_mean_marker_serves_a_role(full, tmp_path):
    trial, truth, ref = full
    ms = marker_set(tmp_path, virtual={"HandC": ["LMET1", "LRAD", "LULN"]}, roles={"LMET1": {"labels": ["HandC"]}})
    res = pipeline.analyze(trial, ms, OPTIONS)
    k, members = res.trial.index("HandC"), [trial.index(x) for x in ("LMET1", "LRAD", "LULN")]
    both = trial.valid[:, members].all(axis=1)
    np.testing.assert_allclose(res.trial.positions[both, k], trial.positions[both][:, members].mean(axis=1), atol=1e-12)
    assert not res.trial.valid[~both, k].any()          # valid only where every member is
    assert res.roles.label["LMET1"] == "HandC"


def test_live_and_causal_agree_with_chair_plane_and_chair_hub(full, tmp_path):
    trial, _, _ = full
    ms = marker_set(tmp_path, roles=CHAIR_ROLES, plane={"from": "chair", "offset": 0.19},
                    hub={"from": "chair", "position": HUB_IN_CHAIR.tolist()})
    cut = without(trial, "C7", "L5", "HUB")
    causal = streaming.analyze_causal(cut, ms, streaming.StreamOptions())
    live = streaming.StreamingAnalyzer(cut.labels, ms, rate=cut.rate)
    events = [(kind, f) for k in range(cut.n_frames)
              for kind, _, f in live.step(cut.positions[k], cut.valid[k]).kinematics.events]
    assert events == list(causal.events) and len(causal.cycles) >= 5


def test_a_fitted_hub_is_offline_only(full, tmp_path):
    trial, _, _ = full
    ms = marker_set(tmp_path, roles=CHAIR_ROLES, hub="fit")
    with pytest.raises(AnalysisError, match="hub: fit is offline only.*from: chair, position"):
        streaming.analyze_causal(without(trial, "HUB"), ms)
    with pytest.raises(AnalysisError, match="hub: fit is offline only"):
        streaming.StreamingAnalyzer(trial.labels, ms, rate=trial.rate)


def test_a_fitted_hub_serves_a_trial_without_hub_markers(tmp_path):
    """Offline ``hub: fit`` on a trial whose wrist rides the pushrim (synth.rim_riding_angles): the
    hub comes back where the generator put it in the chair frame, the grip radius is the pushrim's,
    and the pushes with the fitted hub are the truth's."""
    cfg = replace(synth.RIM_RIDING, duration=4.0, chair_markers=True)
    trial, truth = synth.generate(cfg, angles=synth.rim_riding_angles(cfg))
    ms = marker_set(tmp_path, roles=CHAIR_ROLES, hub="fit")
    res = pipeline.analyze(without(trial, "HUB"), ms)          # the residual cutoff (10 Hz rounds the joins more)
    fit = res.fitted_hub
    assert res.hub_fit.success and fit["fixed_point"] and not fit["warnings"], res.hub_fit.message
    # the chair layout about the hub is the same as in the default trial (quirk_cases.hub_in_chair):
    # measured 4.1 mm off in x, 3.1 mm in z (the band's approach and lift-off samples pull the
    # circle, hubfit's docstring; on the unfiltered path 2.7 mm); 6 mm allowed. Laterally the hub is
    # put at the wrist's place on the rim, 0.19 m from the mid-plane (the hub itself is at 0.24):
    # nothing in the plane depends on it
    x, y, z = fit["position_m"]
    assert abs(x - HUB_IN_CHAIR[0]) < 0.006 and abs(z - HUB_IN_CHAIR[2]) < 0.006 and abs(y - 0.19) < 0.005
    assert abs(fit["grip_radius_m"] - cfg.pushrim_radius) < 0.005          # measured +3.3 mm
    assert np.all(np.abs(res.pushes.contacts - truth.contacts) <= 1) and len(res.pushes.contacts) == len(truth.contacts)
    (note,) = [m for m in res.messages if m.startswith("hub fitted at")]
    assert "grip radius" in note and "for a live session: hub: {from: chair, position:" in note


def test_a_rim_point_that_is_not_a_name_is_refused(tmp_path):
    """Found by test_fuzz_yaml: ``rim_point: []`` raised a TypeError instead of naming the key."""
    with pytest.raises(MarkerSetError, match=r"rim_point must be one of wrist, hand, got \[\]"):
        marker_set(tmp_path, rim_point=[])
