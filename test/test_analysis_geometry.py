"""Sagittal projection, planar angles, closest rotation, Euler xyz, body angular velocity, Grood-Suntay."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.spatial.transform import Rotation

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import angles3d as a3
from wheelchair_ros.analysis import synth
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.rigid import closest_rotation, rigid_fit
from wheelchair_ros.analysis.sagittal import planar, project, sagittal_plane

RNG = np.random.default_rng(11)


def _trunk(rot=np.eye(3)):
    pts = {"LTUB": [0, 0.19, 1.0], "RTUB": [0, -0.19, 1.0], "C7": [0.05, 0, 1.06], "L5": [0.25, 0, 0.6]}
    return {k: rot @ np.array(v, float) for k, v in pts.items()}


def test_projection_eq51_lands_in_plane_and_keeps_in_plane_part():
    t = _trunk(Rotation.from_euler("xz", [5, 4], degrees=True).as_matrix())
    plane = sagittal_plane(t["LTUB"], t["RTUB"], t["C7"], t["L5"])
    x = RNG.normal(size=(50, 3))
    xs = project(x, plane)
    assert np.allclose((xs - plane.origin) @ plane.normal, 0.0, atol=1e-12)
    assert np.allclose(np.cross(x - xs, plane.normal), 0.0, atol=1e-12)   # removed part is along n
    assert plane.normal @ (t["LTUB"] - t["RTUB"]) > 0                      # normal to the left


def test_in_plane_horizon_angle_equals_eq52_for_an_untilted_plane():
    t = _trunk()
    plane = sagittal_plane(t["LTUB"], t["RTUB"], t["C7"], t["L5"])
    assert np.allclose(np.abs(plane.normal), [0, 1, 0])
    p, d = project(RNG.normal(size=(200, 3)), plane), project(RNG.normal(size=(200, 3)), plane)
    ours = a2.horizon_angle(planar(p, plane), planar(d, plane))
    assert np.allclose(ours, a2.horizon_angle_eq52(p, d), atol=1e-12)


def test_horizon_angles_survive_a_tilted_plane():
    rot = Rotation.from_euler("xz", [8, 10], degrees=True).as_matrix()
    base, tilted = _trunk(), _trunk(rot)
    p0, p1 = sagittal_plane(*(base[k] for k in ("LTUB", "RTUB", "C7", "L5"))), \
        sagittal_plane(*(tilted[k] for k in ("LTUB", "RTUB", "C7", "L5")))
    a, b = RNG.normal(size=(100, 3)), RNG.normal(size=(100, 3))
    ang0 = a2.horizon_angle(planar(a, p0), planar(b, p0))
    ang1 = a2.horizon_angle(planar(a @ rot.T, p1), planar(b @ rot.T, p1))
    assert np.allclose(ang0, ang1, atol=1e-12)
    # Eq. 5.2 copes with a roll about x but mixes a yaw of the plane into the angle
    eq52 = a2.horizon_angle_eq52(project(a @ rot.T, p1), project(b @ rot.T, p1))
    assert np.max(np.abs(np.angle(np.exp(1j * (eq52 - ang1))))) > 1e-3


def test_vector_angle_is_eq53_and_pushrim_and_wheel_angles_are_distinct():
    a, b = RNG.normal(size=(100, 2)), RNG.normal(size=(100, 2))
    ref = np.arccos(np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1))
    assert np.allclose(a2.vector_angle(a, b), ref, atol=1e-9)
    elbow, wrist, hub = np.array([0.2, -0.2]), np.array([0.2, -0.45]), np.array([0.36, -0.33])
    alpha = a2.pushrim_contact_angle(elbow, wrist, hub)
    wheel = a2.wheel_contact_angle(wrist, hub)
    assert alpha == pytest.approx(np.pi / 2 - np.arctan2(0.12, 0.16), abs=1e-12)
    assert wheel == pytest.approx(np.arctan2(0.12, 0.16), abs=1e-12)


def test_closest_rotation_recovers_an_exact_rotation_and_matches_scipy_with_noise():
    r0 = Rotation.random(20, random_state=3).as_matrix()
    pts = RNG.normal(size=(20, 5, 3))
    pts -= pts.mean(axis=1, keepdims=True)
    moved = np.einsum("nij,nmj->nmi", r0, pts)
    assert np.max(np.abs(closest_rotation(pts, moved) - r0)) < 1e-9
    noisy = moved + RNG.normal(scale=0.01, size=moved.shape)
    ours = closest_rotation(pts, noisy)
    for k in range(20):
        ref, _ = Rotation.align_vectors(noisy[k], pts[k])
        assert np.max(np.abs(ours[k] - ref.as_matrix())) < 1e-9
    assert np.allclose(np.linalg.det(ours), 1.0)
    # a mirrored cloud still gets a proper rotation (the det(P Q^T) factor of Eq. 4.10)
    assert np.linalg.det(closest_rotation(pts[0], pts[0] * [1, 1, -1])) == pytest.approx(1.0)
    three = pts[:, :3] - pts[:, :3].mean(axis=1, keepdims=True)          # a three-marker cluster: rank-2 C
    assert np.max(np.abs(closest_rotation(three, np.einsum("nij,nmj->nmi", r0, three)) - r0)) < 1e-9
    rot, t = rigid_fit(pts[0], moved[0] + [1.0, 2.0, 3.0])
    assert np.allclose(t, [1, 2, 3], atol=1e-12)


def test_euler_matrix_eq49_against_scipy_and_round_trip():
    theta = RNG.uniform([-3, -1.4, -3], [3, 1.4, 3], size=(100, 3))
    e = a3.euler_matrix(theta)
    # E = R3(th3) R2(th2) R1(th1) as printed: its transpose is intrinsic XYZ with -th2
    ref = Rotation.from_euler("XYZ", theta * [1, -1, 1]).as_matrix()
    assert np.max(np.abs(e - np.swapaxes(ref, 1, 2))) < 1e-12
    assert np.max(np.abs(a3.euler_xyz(np.swapaxes(e, 1, 2)) - theta)) < 1e-9


def test_body_angular_velocity_derivation_with_sympy():
    t = sp.symbols("t")
    th = [sp.Function(f"th{i}")(t) for i in (1, 2, 3)]
    c, s = [sp.cos(x) for x in th], [sp.sin(x) for x in th]
    r3 = sp.Matrix([[c[2], s[2], 0], [-s[2], c[2], 0], [0, 0, 1]])
    r2 = sp.Matrix([[c[1], 0, s[1]], [0, 1, 0], [-s[1], 0, c[1]]])
    r1 = sp.Matrix([[1, 0, 0], [0, c[0], s[0]], [0, -s[0], c[0]]])
    e = r3 * r2 * r1
    w = e * e.diff(t).T        # hat(omega) in body axes for body axes R = E^T
    vals = {th[0]: 0.3, th[1]: -0.7, th[2]: 1.1}
    rates = {th[0].diff(t): 0.9, th[1].diff(t): -1.3, th[2].diff(t): 0.4}
    num = [float(x.subs(rates).subs(vals)) for x in (w[2, 1], w[0, 2], w[1, 0])]
    ours = a3.body_angular_velocity(np.array([0.3, -0.7, 1.1]), np.array([0.9, -1.3, 0.4]))
    assert np.allclose(ours, num, atol=1e-12)
    printed_411 = [0.9 * np.cos(-0.7) * np.cos(1.1) + (-1.3) * np.sin(1.1)]
    assert abs(printed_411[0] - num[0]) > 0.1   # Eq. 4.11 as printed has the other th2 sign


def _theta(t):
    return np.stack([0.6 * np.sin(2.0 * t), 0.4 * np.cos(3.0 * t), 1.5 * t], axis=-1)


def _orientation(t):
    return np.swapaxes(a3.euler_matrix(_theta(t)), -1, -2)


def test_body_angular_velocity_from_fitted_markers_converges_at_second_order():
    cloud = np.array([[0.0, 0, 0.1], [0.03, 0, -0.1], [-0.02, 0.03, 0.0], [0.0, -0.03, 0.02]])
    cloud -= cloud.mean(0)
    t_eval = 0.37

    def omega_exact(t):
        hstep = 1e-5
        rd = (_orientation(np.array([t + hstep])) - _orientation(np.array([t - hstep])))[0] / (2 * hstep)
        w = _orientation(np.array([t]))[0].T @ rd
        return np.array([w[2, 1], w[0, 2], w[1, 0]])

    errs = []
    for h in (0.01, 0.005):
        ts = t_eval + h * np.arange(-1, 2)
        markers = np.einsum("nij,mj->nmi", _orientation(ts), cloud) + [0.3, -0.1, 0.9]
        rot = a3.orientation_from_reference(markers, cloud)
        assert np.max(np.abs(rot - _orientation(ts))) < 1e-9          # closest rotation = closed form
        theta = a3.euler_xyz(rot)
        assert np.max(np.abs(theta - _theta(ts))) < 1e-9                # Euler angles = closed form
        rates = (theta[2] - theta[0]) / (2 * h)                        # Eq. 4.12
        errs.append(np.linalg.norm(a3.body_angular_velocity(theta[1], rates) - omega_exact(t_eval)))
    assert errs[0] < 1e-3
    assert 3.0 < errs[0] / errs[1] < 5.0                               # O(h^2)


def test_grood_suntay_recovers_constructed_joint_angles():
    prox = Rotation.random(50, random_state=5).as_matrix()
    ang = RNG.uniform([-1.5, -1.0, -1.5], [1.5, 1.0, 1.5], size=(50, 3))
    dist = prox @ Rotation.from_euler("YXZ", ang).as_matrix()
    gs = a3.grood_suntay(prox, dist, "L")
    assert np.allclose(gs.flexion, -ang[:, 0], atol=1e-9)
    assert np.allclose(gs.abduction, ang[:, 1], atol=1e-9)
    assert np.allclose(gs.rotation, -ang[:, 2], atol=1e-9)
    assert not gs.gimbal.any()
    locked = prox[:1] @ Rotation.from_euler("YXZ", [[0.2, np.pi / 2 - 0.05, 0.1]]).as_matrix()
    assert a3.grood_suntay(prox[:1], locked).gimbal.all()
    right = a3.grood_suntay(prox, dist, "R")
    assert np.allclose(right.abduction, -gs.abduction) and np.allclose(right.flexion, gs.flexion)


def test_segment_frames_point_the_documented_way():
    sh, lep, mep = np.array([0, 0.19, 1.0]), np.array([0.0, 0.225, 0.725]), np.array([0, 0.155, 0.725])
    up = a3.upper_arm_frame(sh, lep, mep, "L")
    assert np.allclose(up[:, 2], [0, 0, 1]) and np.allclose(up[:, 1], [0, 1, 0]) and np.allclose(up[:, 0], [1, 0, 0])
    # forearm straight forward (elbow flexed 90 deg) -> Grood-Suntay flexion +90 deg
    rad, uln = np.array([0.253, 0.215, 0.725]), np.array([0.253, 0.165, 0.725])
    fore = a3.forearm_frame(lep, mep, rad, uln, "L")
    assert np.rad2deg(a3.grood_suntay(up, fore).flexion) == pytest.approx(90.0, abs=1e-9)


def test_planar_angles_equal_the_3d_forms():
    """planar_angles works on in-plane points only: its wheel angle (rim about hub in the plane)
    equals the 3D rotation angle about the sagittal normal, and every angle equals the function it
    stands for, on tilted planes with out-of-plane noise."""
    for seed in range(20):
        rng = np.random.default_rng(seed)
        rot = Rotation.from_euler("xyz", rng.uniform(-12, 12, 3), degrees=True).as_matrix()
        t = _trunk(rot)
        arm = rot @ np.array([[0.02, 0.19, 1.0], [0.2, 0.225, 0.8], [0.2, 0.155, 0.8], [0.3, 0.23, 0.6],
                              [0.3, 0.18, 0.58], [0.36, 0.26, 0.33], [0.5, 0.25, 0.4]]).T
        arm = arm.T + rng.normal(scale=0.01, size=(7, 3))
        plane = sagittal_plane(t["LTUB"], t["RTUB"], t["C7"], t["L5"])
        sh, el, wr = a2.joint_centres(arm[0], arm[1], arm[2], arm[3], arm[4])
        p = {k: planar(v, plane) for k, v in (("shoulder", sh), ("elbow", el), ("wrist", wr), ("hub", arm[5]),
                                              ("l5", t["L5"]), ("rim", arm[6]))}
        ang = dict(zip(a2.ANGLE_KEYS, a2.planar_angles(p["shoulder"], p["elbow"], p["wrist"], p["hub"], p["l5"],
                                                       p["rim"])))
        ref = {"theta_up": a2.horizon_angle(p["shoulder"], p["elbow"]),
               "theta_fore": a2.horizon_angle(p["elbow"], p["wrist"]),
               "wheel_contact_angle": a2.wheel_contact_angle(p["wrist"], p["hub"]),
               "shoulder_angle": a2.shoulder_angle(p["shoulder"], p["elbow"], p["l5"]),
               "elbow_angle": a2.elbow_angle(p["shoulder"], p["elbow"], p["wrist"]),
               "pushrim_contact_angle": a2.pushrim_contact_angle(p["elbow"], p["wrist"], p["hub"]),
               "wheel_angle": a2.wheel_rotation_angle(arm[5], arm[6], plane.normal, plane.e_x, plane.e_y)}
        for k, v in ref.items():
            assert ang[k] == pytest.approx(float(v), abs=1e-12), k

def test_horizon_reference_nearly_perpendicular_to_the_plane_is_an_error_not_a_mirror():
    cfg = synth.SynthConfig(duration=0.5, n_gaps=0, noise=0.0005, tilt=(0.0, np.deg2rad(90.0)))
    trial, truth = synth.generate(cfg)
    t = {lab: trial.positions[:, i] for i, lab in enumerate(trial.labels)}
    with pytest.raises(AnalysisError, match="horizon_reference .* 9[0-9].[0-9] deg from") as info:
        sagittal_plane(t["LTUB"], t["RTUB"], t["C7"], t["L5"], (-1.0, 0.0, 0.0))
    assert "marker set" in str(info.value)
    plane = sagittal_plane(t["LTUB"], t["RTUB"], t["C7"], t["L5"], (0.0, -1.0, 0.0))   # the athlete's axis
    th = a2.horizon_angle(planar(t["LTUB"], plane), planar(t["LLEP"], plane))
    assert np.max(np.abs(th - truth.theta_up)) < np.deg2rad(5.0)       # not mirrored (LEP is off the axis)
