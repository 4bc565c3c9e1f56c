"""CAST calibration (wheelchair_ros.analysis.cast): the rigid fit against an independent SVD, the
cluster frame rule, the synthetic cluster-and-probe session against its truth, lost frames, the
calibration file, bad input, and the real ktk session checked for plausibility.

Run with ``-s`` to see the numbers.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wheelchair_ros.analysis import cast, synth_cast
from wheelchair_ros.analysis.io import read_trial
from wheelchair_ros.analysis.trial import Trial

KTK = Path(__file__).parent / "data" / "ktk"
KTK_PROBING = {"acromion": "acromion_R", "medial_epicondyle": "medial_epicondyle_R", "olecranon": "olecrane_R",
               "radial_styloid": "radial_styloid_R", "ulnar_styloid": "ulnar_styloid_R"}


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q * np.linalg.det(q)


def _kabsch_svd(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Textbook Kabsch on the points given (no mask): SVD of the cross-covariance, det guard."""
    cx, cy = x.mean(0), y.mean(0)
    u, _, vt = np.linalg.svd((y - cy).T @ (x - cx))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    return rot, cy - rot @ cx


# --------------------------------------------------------------------------- the rigid fit

def test_fit_rigid_matches_an_independent_svd_on_the_visible_markers():
    rng = np.random.default_rng(3)
    source = rng.normal(0, 0.05, (5, 3))
    n = 40
    rots = np.stack([_rotation(rng) for _ in range(n)])
    target = np.einsum("nij,mj->nmi", rots, source) + rng.normal(0, 1, (n, 1, 3)) + rng.normal(0, 0.002, (n, 5, 3))
    valid = rng.random((n, 5)) > 0.25
    valid[:, :3] = True                              # at least three in every frame
    target[~valid] = np.nan
    fit = cast.fit_rigid(source, target, valid)
    for f in range(n):
        v = valid[f]
        rot, t = _kabsch_svd(source[v], target[f, v])
        np.testing.assert_allclose(fit.rotation[f], rot, atol=1e-10)
        np.testing.assert_allclose(fit.translation[f], t, atol=1e-10)
        miss = target[f, v] - (source[v] @ rot.T + t)
        assert fit.residual[f] == pytest.approx(np.sqrt((miss ** 2).sum(-1).mean()), rel=1e-9)
        one = cast.fit_rigid(source, target[f], valid[f])          # one frame: the same code
        np.testing.assert_allclose(one.rotation, fit.rotation[f], atol=1e-14)
    assert fit.fitted.all() and (fit.used == valid).all()


def test_fit_rigid_exact_pose_reflection_guard_and_too_few_markers():
    rng = np.random.default_rng(4)
    source = rng.normal(0, 0.05, (4, 3))
    rot, t = _rotation(rng), np.array([0.3, -0.2, 1.1])
    exact = cast.fit_rigid(source, source @ rot.T + t, np.ones(4, bool))
    np.testing.assert_allclose(exact.rotation, rot, atol=1e-12)
    np.testing.assert_allclose(exact.translation, t, atol=1e-12)
    assert exact.residual < 1e-12
    mirrored = source * np.array([1.0, 1.0, -1.0])              # the best orthogonal map is a reflection
    guarded = cast.fit_rigid(source, mirrored, np.ones(4, bool))
    assert np.linalg.det(guarded.rotation) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(guarded.rotation, _kabsch_svd(source, mirrored)[0], atol=1e-10)
    two = cast.fit_rigid(source, source, np.array([True, True, False, False]))
    assert not two.fitted and np.isnan(two.residual) and np.isnan(two.rotation).all()


def test_reference_pose_follows_the_stated_frame_rule():
    """Markers a, b, c, d in a known rigid pose: in the reference, b - a lies on +x, c - a in the
    xy-plane with y > 0, the centroid at 0 and every distance kept (FRAME_RULE)."""
    rng = np.random.default_rng(5)
    local = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.02, 0.04, 0.0], [0.03, 0.01, 0.06]])
    rots = np.stack([_rotation(rng) for _ in range(30)])
    pos = np.einsum("nij,mj->nmi", rots, local) + rng.normal(0, 1, (30, 1, 3))
    trial = Trial(("a", "b", "c", "d"), 100.0, pos, np.ones((30, 4), bool))
    c = cast.reference_pose(trial, "plate", ("a", "b", "c", "d"))
    ref = c.reference
    np.testing.assert_allclose(ref.mean(0), 0.0, atol=1e-15)
    np.testing.assert_allclose((ref[1] - ref[0])[1:], 0.0, atol=1e-15)
    assert (ref[1] - ref[0])[0] > 0 and abs((ref[2] - ref[0])[2]) < 1e-15 and (ref[2] - ref[0])[1] > 0
    np.testing.assert_allclose(ref - ref[0], local @ cast._cluster_frame(*local[:3]), atol=1e-14)
    assert c.static_frames == 30


# --------------------------------------------------------------------------- the synthetic session

@pytest.fixture(scope="module")
def session():
    return synth_cast.session()


@pytest.fixture(scope="module")
def calibrated(session):
    run = cast.calibrate(session.static, session.probing, session.probe, session.spec)
    return run, cast.track(run.calibration, session.propulsion)


def test_synthetic_landmarks_are_rigid_in_their_segment_frames(session):
    """The truth landmarks (the generator's noise-free LTUB, LMEP, LRAD, LULN) are fixed points of
    the segment frames synth_cast builds (so plates in those frames are rigid with them)."""
    clean, truth = synth_cast.generate(replace(session.config.synth, noise=0.0, skin_artefact=0.0, n_gaps=0))
    frames = synth_cast.segment_frames(clean, truth)
    for label, (marker, cluster) in zip(session.truth, synth_cast.LANDMARKS.values()):
        rot, origin = frames[cluster]
        local = np.einsum("nji,nj->ni", rot, session.truth[label] - origin)
        assert np.ptp(local, axis=0).max() < 1e-12, label
        np.testing.assert_array_equal(session.truth[label], clean.marker(marker))


def test_synthetic_session_recovers_its_landmarks_within_twice_the_noise(calibrated, session):
    """The issue's bar: RMS error <= 2 x the marker noise. Measured as the 3D distance (stricter
    than per coordinate, sqrt(3) smaller): 1.67-1.84 x the noise of 1 mm (seed 7), so the bar itself
    is the tolerance (margin 8 %)."""
    run, tr = calibrated
    sigma = session.config.noise
    for j, label in enumerate(tr.labels):
        err = np.linalg.norm(tr.positions[:, j] - session.truth[label], axis=-1)
        ratio = np.sqrt(np.mean(err ** 2)) / sigma
        print(f"{label}: RMS 3D error {ratio:.2f} x noise ({sigma * 1000:g} mm); "
              f"tip spread {run.calibration.landmarks[j].tip_spread * 1000:.2f} mm")
        assert tr.valid[:, j].all()
        assert ratio <= 2.0, label
    # the RMS fit residual of rigid markers is the noise's: sqrt((3m - 6) / m) sigma for m markers (6 of
    # the 3m coordinates go into the pose): 1.22 and 1.00 mm; 1.20 (ArmL, m = 4) and 0.99 mm (ForearmL,
    # m = 3) measured
    expected = {"ArmL": np.sqrt(6 / 4) * sigma, "ForearmL": np.sqrt(3 / 3) * sigma}
    for k, name in enumerate(tr.clusters):
        assert np.sqrt(np.mean(tr.residual[:, k] ** 2)) == pytest.approx(expected[name], rel=0.04), name


def test_a_cluster_tracks_with_three_markers_and_loses_the_frames_with_two(calibrated, session):
    run, full = calibrated
    trial = session.propulsion
    valid = trial.valid.copy()
    valid[100:160, trial.index("ArmL1")] = False          # ArmL keeps ArmL2, ArmL3, LLEP
    valid[200:230, trial.index("ForearmL2")] = False      # ForearmL keeps two
    valid[300:310, trial.index("ArmL2")] = False
    valid[300:320, trial.index("ArmL3")] = False          # ArmL keeps two in 300-309 only
    tr = cast.CalibratedLandmarks(run.calibration, trial.labels).track(trial.positions, valid)
    arm, fore = tr.clusters.index("ArmL"), tr.clusters.index("ForearmL")
    np.testing.assert_array_equal(tr.lost("ArmL"), np.arange(300, 310))
    np.testing.assert_array_equal(tr.lost("ForearmL"), np.arange(200, 230))
    assert tr.too_few[200:230, fore].all() and not tr.over_threshold.any()
    assert tr.used["ArmL"][120].tolist() == [False, True, True, True]
    on_arm = [j for j, lm in enumerate(run.calibration.landmarks) if lm.cluster == "ArmL"]
    assert tr.valid[100:160][:, on_arm].all() and not tr.valid[300:310][:, on_arm].any()
    assert np.isnan(tr.positions[200:230, [j for j in range(len(tr.labels)) if j not in on_arm]]).all()
    sigma = session.config.noise
    for j in on_arm:                                      # three markers still track within the bar's order
        err = np.linalg.norm(tr.positions[100:160, j] - session.truth[tr.labels[j]][100:160], axis=-1)
        assert np.sqrt(np.mean(err ** 2)) < 3.0 * sigma, tr.labels[j]   # 1.7-2.8 x measured (the acromion's)
    assert np.isnan(tr.residual[300:310, arm]).all() and np.isfinite(tr.residual[100:160, arm]).all()
    assert tr.report(trial.first_frame) == (   # capture frame numbers
        "cluster ArmL lost its landmarks (acromion_L, medial_epicondyle_L) in 10 of 480 frames: fewer than 3 "
        "markers visible in 10, fit residual over 10 mm in 0; frames 301-310",
        "cluster ForearmL lost its landmarks (radial_styloid_L, ulnar_styloid_L) in 30 of 480 frames: fewer than 3 "
        "markers visible in 30, fit residual over 10 mm in 0; frames 201-230")


def test_a_frame_over_the_residual_threshold_loses_its_landmarks(calibrated, session):
    """A plate marker displaced 40 mm (a swapped label) in frames 50-54 drives the ForearmL residual
    above the 10 mm threshold: those frames lose the styloids, the others keep them."""
    run, _ = calibrated
    trial = session.propulsion
    pos = trial.positions.copy()
    pos[50:55, trial.index("ForearmL1")] += [0.04, 0.0, 0.0]
    plan = cast.CalibratedLandmarks(run.calibration, trial.labels)
    tr = plan.track(pos, trial.valid)
    k = tr.clusters.index("ForearmL")
    np.testing.assert_array_equal(tr.lost("ForearmL"), np.arange(50, 55))
    assert tr.report(1)[0].endswith("fewer than 3 markers visible in 0, fit residual over 10 mm in 5; "
                                          "frames 51-55")
    assert tr.over_threshold[50:55, k].all() and (tr.residual[50:55, k] > run.calibration.residual_threshold).all()
    positions, valid, residual = plan.compute(pos, trial.valid)
    np.testing.assert_array_equal(valid, tr.valid)
    for f in (10, 52):                                    # a frame alone gives the trial's row
        p1, v1, r1 = plan.compute(pos[f], trial.valid[f])
        np.testing.assert_allclose(p1, positions[f], atol=1e-12)
        np.testing.assert_array_equal(v1, valid[f])
        np.testing.assert_allclose(r1, residual[f], atol=1e-12)


def test_the_calibration_does_not_depend_on_the_lab_axes(calibrated, session):
    """Every trial turned by one rotation and shifted: the same calibration (it lives in the
    clusters' frames), and the tracked landmarks turn with the lab."""
    run, tr = calibrated
    rot, shift = _rotation(np.random.default_rng(9)), np.array([1.0, 2.0, -0.5])
    moved = lambda t: t.with_positions(t.positions @ rot.T + shift)  # noqa: E731
    again = cast.calibrate(moved(session.static), {k: moved(t) for k, t in session.probing.items()},
                           session.probe, session.spec).calibration
    for a, b in zip(run.calibration.clusters, again.clusters):
        np.testing.assert_allclose(a.reference, b.reference, atol=1e-12)
    for a, b in zip(run.calibration.landmarks, again.landmarks):
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    turned = cast.track(again, moved(session.propulsion))
    np.testing.assert_allclose(turned.positions, tr.positions @ rot.T + shift, atol=1e-12)


def test_the_calibration_file_round_trips(calibrated, tmp_path):
    run, _ = calibrated
    path = cast.write_calibration(run.calibration, tmp_path / "calibration.yaml")
    back = cast.read_calibration(path)
    assert back.labels == run.calibration.labels == ("ArmL1", "ArmL2", "ArmL3", "LLEP",
                                                     "ForearmL1", "ForearmL2", "ForearmL3")
    assert back.residual_threshold == run.calibration.residual_threshold
    for a, b in zip(run.calibration.clusters, back.clusters):
        assert a.markers == b.markers and (a.reference == b.reference).all()
    for a, b in zip(run.calibration.landmarks, back.landmarks):
        assert (a.label, a.cluster) == (b.label, b.cluster) and (a.position == b.position).all()
    assert back.provenance["probing"]["acromion"] == "synthetic probing acromion" and back.provenance["date"]


# --------------------------------------------------------------------------- bad input

def test_bad_input_a_cluster_with_fewer_than_three_markers_in_the_static_trial(session):
    static = session.static
    valid = static.valid.copy()
    valid[:, [static.index("ForearmL1"), static.index("ForearmL2")]] = False
    with pytest.raises(cast.CalibrationError, match=r"synthetic static: static trial: cluster ForearmL has "
                                                    r"fewer than 3 markers visible .*ForearmL1 in 0"):
        cast.calibrate(static.with_positions(static.positions, valid), session.probing, session.probe, session.spec)


def test_bad_input_a_probe_that_is_never_visible(session):
    trial = session.probing["radial_styloid"]
    valid = trial.valid.copy()
    valid[:, [trial.index(m) for m in session.probe.markers[1:]]] = False
    probing = {**session.probing, "radial_styloid": trial.with_positions(trial.positions, valid)}
    with pytest.raises(cast.CalibrationError, match=r"synthetic probing radial_styloid: probing trial for "
                                                    r"radial_styloid: the probe .* is never visible"):
        cast.calibrate(session.static, probing, session.probe, session.spec)


def test_bad_input_a_probe_tip_that_moves_more_than_the_tolerance():
    """The tip slides 30 mm along the segment over each probing trial: spread about 14 mm, over the
    8 mm tolerance of this noise (synth_cast.TIP_TOLERANCE_PER_NOISE)."""
    s = synth_cast.session(synth_cast.CastConfig(probe_drift=0.030))
    with pytest.raises(cast.CalibrationError, match=r"synthetic probing acromion: probing trial for acromion: "
                                                    r"the probe tip moves 1\d\.\d mm in cluster ArmL's frame .*"
                                                    r"more than tip_tolerance 8 mm"):
        cast.calibrate(s.static, s.probing, s.probe, s.spec)


def test_bad_input_a_calibration_made_for_other_labels(calibrated, session):
    run, _ = calibrated
    trial = session.propulsion
    renamed = replace(trial, labels=tuple("LeftArm1" if x == "ArmL1" else x for x in trial.labels))
    with pytest.raises(cast.CalibrationError, match=r"synthetic propulsion: the calibration .*was made for labels "
                                                    r"ArmL1, ArmL2.*; the trial lacks ArmL1"):
        cast.track(run.calibration, renamed)


def test_bad_calibration_and_clusters_files_name_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: wheelchair_ros.calibration/1\nlabels: [a, b, c]\nclusters:\n  P:\n    markers: [a, b, c]\n"
                   "    reference: {a: [0, 0, 0], b: [1, 0, 0], c: [0, 1]}\nlandmarks: {x: {cluster: P, "
                   "position: [0, 0, 0]}}\n")
    with pytest.raises(cast.CalibrationError, match=r"bad.yaml: clusters.P.reference.c must be three finite"):
        cast.read_calibration(bad)
    clusters = tmp_path / "clusters.yaml"
    clusters.write_text("clusters: {Arm: [a, b]}\nlandmarks: {x: Arm}\n")
    with pytest.raises(cast.CalibrationError, match=r"clusters.yaml: clusters.Arm lists 2 marker\(s\); a cluster "
                                                    r"needs at least 3"):
        cast.read_clusters(clusters)
    clusters.write_text("clusters: {Arm: [a, b, c]}\nlandmarks: {x: Forearm}\n")
    with pytest.raises(cast.CalibrationError, match=r"landmarks.x: cluster 'Forearm' is not among the clusters"):
        cast.read_clusters(clusters)


# --------------------------------------------------------------------------- the real ktk session

@pytest.fixture(scope="module")
def ktk():
    static = read_trial(KTK / "kinematics_racing_static.c3d", up_axis="y")
    probing = {k: read_trial(KTK / f"kinematics_racing_probing_{v}.c3d", up_axis="y") for k, v in KTK_PROBING.items()}
    run = cast.calibrate(static, probing, cast.read_probe(KTK / "probe_ktk.yaml"),
                         cast.read_clusters(KTK / "clusters_ktk.yaml"))
    prop = read_trial(KTK / "kinematics_racing_propulsion.c3d", up_axis="y")
    return run, prop, cast.track(run.calibration, prop)


def test_ktk_calibration_and_tracking_are_plausible(ktk):
    """Independent checks (nothing here is fitted to them):
    * residuals: the rigid forearm plate stays under 1 mm; the arm cluster, whose skin-taped
      epicondyle slides, under the 10 mm threshold; no frame lost;
    * each probing trial's tip spread within the 5 mm tolerance (0.6-2.4 mm measured);
    * segment lengths in adult ranges: acromion -> elbow centre (mean of the lateral epicondyle
      marker and the probed medial one) 0.25-0.40 m (0.256 measured), elbow centre -> wrist centre
      (mean of the styloids) 0.20-0.32 m (median 0.261);
    * the epicondyle width (the LateralEpicondyleR marker to the probed medial one: two different
      sources) 60-110 mm and constant to 2 mm (93.5 mm, 1.0 mm p5-p95); the styloid width 40-80 mm.
    Not constant: the epicondyle-styloid distances, which join the two clusters (e.g. medial
    epicondyle -> ulnar styloid varies 69 mm p5-p95): the soft tissue under the arm plate and the
    forearm plate moves (see the report); asserted only as within the forearm's range."""
    run, prop, tr = ktk
    cal = run.calibration
    res = {c: tr.residual[:, k] for k, c in enumerate(tr.clusters)}
    print("\nktk propulsion:")
    for c, r in res.items():
        print(f"  {c}: residual median {np.median(r) * 1000:.2f} mm, p95 {np.percentile(r, 95) * 1000:.2f} mm, "
              f"max {r.max() * 1000:.2f} mm, frames lost {len(tr.lost(c))}")
    for lm in cal.landmarks:
        print(f"  {lm.label} ({lm.cluster}): tip spread {lm.tip_spread * 1000:.2f} mm over {lm.frames} frames")
    assert np.percentile(res["ForearmR"], 95) < 0.001 and res["ArmR"].max() < cal.residual_threshold
    assert tr.valid.all() and not any(len(tr.lost(c)) for c in tr.clusters)
    assert all(0 < lm.tip_spread <= cal.tip_tolerance for lm in cal.landmarks)
    p = dict(zip(tr.labels, np.moveaxis(tr.positions, 1, 0)))
    lep = prop.marker("LateralEpicondyleR")
    elbow = (lep + p["medial_epicondyle_R"]) / 2
    wrist = (p["radial_styloid_R"] + p["ulnar_styloid_R"]) / 2
    dist = {"acromion -> elbow centre": np.linalg.norm(elbow - p["acromion_R"], axis=-1),
            "elbow centre -> wrist centre": np.linalg.norm(wrist - elbow, axis=-1),
            "epicondyles": np.linalg.norm(lep - p["medial_epicondyle_R"], axis=-1),
            "styloids": np.linalg.norm(p["radial_styloid_R"] - p["ulnar_styloid_R"], axis=-1),
            "medial epicondyle -> ulnar styloid": np.linalg.norm(p["ulnar_styloid_R"] - p["medial_epicondyle_R"], axis=-1),
            "lateral epicondyle -> radial styloid": np.linalg.norm(p["radial_styloid_R"] - lep, axis=-1)}
    for name, d in dist.items():
        print(f"  {name}: median {np.median(d):.4f} m, p5-p95 {np.percentile(d, 5):.4f}-{np.percentile(d, 95):.4f} m")
    assert 0.25 <= np.median(dist["acromion -> elbow centre"]) <= 0.40
    assert 0.20 <= np.median(dist["elbow centre -> wrist centre"]) <= 0.32
    assert 0.060 <= np.median(dist["epicondyles"]) <= 0.110 and np.ptp(np.percentile(dist["epicondyles"], [5, 95])) < 0.002
    assert 0.040 <= np.median(dist["styloids"]) <= 0.080
    for name in ("medial epicondyle -> ulnar styloid", "lateral epicondyle -> radial styloid"):
        assert 0.20 <= np.percentile(dist[name], 5) and np.percentile(dist[name], 95) <= 0.32, name


def test_the_landmarks_follow_the_calibration_order_whatever_the_clusters(calibrated, session):
    """Landmarks listed out of cluster order come back in the calibration's order, each the same."""
    run, tr = calibrated
    cal = run.calibration
    shuffled = replace(cal, landmarks=tuple(cal.landmarks[k] for k in (2, 0, 3, 1)))
    again = cast.track(shuffled, session.propulsion)
    assert again.labels == tuple(tr.labels[k] for k in (2, 0, 3, 1))
    for j, label in enumerate(again.labels):
        np.testing.assert_array_equal(again.positions[:, j], tr.positions[:, tr.labels.index(label)])


def test_virtual_markers_append_the_calibrated_landmarks_as_role_labels(calibrated, session):
    """VirtualMarkers(calibration=...): the landmark columns follow the source's, a marker set's
    mean virtual may use them (the elbow centre from the taped and the probed epicondyle), a role
    names them; one frame gives the trial's row."""
    from wheelchair_ros.analysis.markerset import MarkerSet, RoleSpec, resolve
    from wheelchair_ros.analysis.virtual import VirtualMarkers, with_virtual

    run, tr = calibrated
    ms = MarkerSet("cast", {"LTUB": RoleSpec(("acromion_L",)), "LMEP": RoleSpec(("medial_epicondyle_L",))},
                   virtual={"LElbow": ("LLEP", "medial_epicondyle_L")})
    trial, plan = with_virtual(session.propulsion, ms, calibration=run.calibration)
    n = session.propulsion.n_markers
    assert plan.added == (*tr.labels, "LElbow") and trial.labels[n:] == plan.added
    np.testing.assert_array_equal(trial.positions[:, n:n + 4][tr.valid], tr.positions[tr.valid])
    elbow = (session.propulsion.marker("LLEP") + tr.positions[:, 1]) / 2
    np.testing.assert_allclose(trial.marker("LElbow"), elbow, atol=1e-15)
    assert resolve(ms, trial).index["LTUB"] == n
    p1, v1 = VirtualMarkers(ms, session.propulsion.labels, calibration=run.calibration).compute(
        session.propulsion.positions[70], session.propulsion.valid[70])
    np.testing.assert_allclose(p1, trial.positions[70], atol=1e-12, equal_nan=True)
    np.testing.assert_array_equal(v1, trial.valid[70])
    upstream, _ = with_virtual(trial, ms, calibration=run.calibration)     # the columns came upstream
    assert upstream.labels == trial.labels


def _fields(d, path=()):
    """Every key path of a nested YAML document (dicts and lists)."""
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        yield path + (k,)
        yield from _fields(v, path + (k,))


def test_every_bad_field_of_a_calibration_file_is_an_input_error(calibrated, tmp_path):
    """Each field of a written calibration (each list by its first item) replaced by a value of the
    wrong kind: the reader
    refuses it as bad input (a WheelchairError naming the file) or reads a file whose every number
    is finite; never another exception."""
    import copy

    import yaml

    from wheelchair_ros.errors import WheelchairError

    run, _ = calibrated
    good = cast.calibration_dict(run.calibration)
    path = tmp_path / "c.yaml"
    refused = tried = 0
    for where in [w for w in _fields(good) if w[-1] in (0, "markers") or not isinstance(w[-1], int)]:
        for bad in (None, "x", [1, 2], float("nan")):        # (a list's first item stands for the others)
            doc = copy.deepcopy(good)
            node = doc
            for k in where[:-1]:
                node = node[k]
            node[where[-1]] = bad
            tried += 1
            path.write_text(yaml.dump(doc, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper)))
            try:
                cal = cast.read_calibration(path)
            except WheelchairError as exc:
                assert str(path) in str(exc)
                refused += 1
                continue
            assert all(np.isfinite(c.reference).all() for c in cal.clusters)
            assert all(np.isfinite(lm.position).all() for lm in cal.landmarks)
            assert cal.residual_threshold > 0
    assert refused > 100
    print(f"{refused} of {tried} refused")
