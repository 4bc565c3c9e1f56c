"""Energies against independent computations (positions, closed forms, Table 4.5)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.derivatives import StreamingCentralDifference, central_difference
from wheelchair_ros.model.frustum import frustum_inertia

P = en.BodyParameters()


def test_table51_energies_equal_point_masses_moving_on_the_chain():
    t = np.linspace(0, 1, 2001)
    dt = t[1] - t[0]
    a, b = -0.6 + 0.5 * np.sin(4 * t), -1.4 + 0.7 * np.sin(4 * t + 1)
    wa, wb = 2.0 * np.cos(4 * t), 2.8 * np.cos(4 * t + 1)
    e = en.arm_energies_2d(a, b, dt, P, shoulder_height=0.7)
    up, fo = P.upper_arm, P.forearm
    u = lambda x: np.stack([np.cos(x), np.sin(x)], 1)
    du = lambda x, w: np.stack([-np.sin(x), np.cos(x)], 1) * w[:, None]
    v_up = up.com_from_proximal * du(a, wa)
    v_fo = up.length * du(a, wa) + fo.com_from_proximal * du(b, wb)
    com_fo = up.length * u(a) + fo.com_from_proximal * u(b)
    inner = slice(1, -1)
    assert np.allclose(e["upper_arm"].kinetic[inner], 0.5 * up.mass * np.sum(v_up ** 2, 1)[inner], rtol=1e-4)
    assert np.allclose(e["forearm"].kinetic[inner], 0.5 * fo.mass * np.sum(v_fo ** 2, 1)[inner], rtol=1e-4)
    assert np.allclose(e["forearm"].potential, fo.mass * P.g * (0.7 + com_fo[:, 1]), atol=1e-12)


def test_wheel_speed_and_energy_eq42_to_45():
    t = np.arange(240) / 120.0
    omega = 21.4
    hub = np.array([0.4, 0.24, 0.33])
    rim = hub + 0.25 * np.stack([np.cos(omega * t), np.zeros_like(t), np.sin(omega * t)], 1)
    w = en.wheel_speed_3d(np.broadcast_to(hub, rim.shape), rim, 1 / 120)
    h = 1 / 120
    assert np.allclose(w[1:-1], omega * np.sin(omega * h) / (omega * h), rtol=1e-12)  # central-difference bias
    e = en.wheel_energy(np.full(240, 0.33), np.full(240, omega), P)
    assert e.rotational[0] == pytest.approx(0.25 * P.wheel_mass * (omega * P.wheel_radius) ** 2)
    assert e.potential[0] == pytest.approx(P.g * (P.wheel_mass + 0.5 * P.rest_mass) * 0.33)


def test_frustum_inertias_match_table_4_5_within_3_percent():
    up = frustum_inertia(2.077, 0.275, 0.054, 0.042)
    fo = frustum_inertia(1.692, 0.253, 0.038, 0.029)
    for got, table in ((up.transverse_inertia, 0.0139), (up.axial_inertia, 0.00247), (up.com_fraction, 0.459),
                       (fo.transverse_inertia, 0.00931), (fo.axial_inertia, 0.000994), (fo.com_fraction, 0.457)):
        assert got == pytest.approx(table, rel=0.03)


def test_rotational_energy_of_a_spinning_segment():
    t = np.arange(121) / 120.0
    w = np.array([1.2, -0.7, 3.0])                      # constant body angular velocity
    axes = Rotation.from_rotvec(t[:, None] * w).as_matrix()
    ke = en.rotational_energy(axes, 1 / 120, transverse=0.014, axial=0.0025)
    exact = 0.5 * (0.014 * (w[0] ** 2 + w[1] ** 2) + 0.0025 * w[2] ** 2)
    assert np.allclose(ke[5:-5], exact, rtol=2e-3)


def test_streaming_central_difference_equals_offline_inside():
    x = np.sin(np.linspace(0, 3, 50))
    sd = StreamingCentralDifference(0.1)
    out = [sd.step(v) for v in x]
    assert out[0] is None and out[1] is None
    assert np.allclose(np.array(out[2:]), central_difference(x, 0.1)[1:-1], atol=1e-15)


def test_streaming_backward_difference_is_first_order_with_no_wait():
    """(x[t] - x[t-1]) / dt at frame t itself; against the exact derivative of a sinusoid its
    error is within (dt/2) max|x''| + (dt^2/6) max|x'''|, and reaches most of the first term."""
    from wheelchair_ros.analysis.derivatives import StreamingBackwardDifference

    dt, w = 1 / 120, 2 * np.pi * 1.5
    t = np.arange(240) * dt
    x = np.sin(w * t)
    sd = StreamingBackwardDifference(dt)
    out = [sd.step(v) for v in x]
    assert out[0] is None and sd.lag == 0 and StreamingCentralDifference.lag == 1
    got = np.array(out[1:])
    assert np.allclose(got, np.diff(x) / dt, atol=1e-12)
    err = np.abs(got - w * np.cos(w * t[1:]))
    first, second = 0.5 * dt * w ** 2, dt ** 2 / 6 * w ** 3
    assert err.max() <= first + second
    assert err.max() >= 0.9 * (first - second)


def test_reference_pose_orientation_vs_the_thesis_frame_to_frame_increment():
    """Eq. 4.10 as printed fits frame t to t+1; Euler angles of that increment are about
    omega dt, so differencing them (Eq. 4.12) loses the rotation. Fitting every frame to a
    reference pose gives the orientation itself and the right energy."""
    from wheelchair_ros.analysis import angles3d as a3
    from wheelchair_ros.analysis.rigid import closest_rotation
    dt = 1 / 120
    t = np.arange(240) * dt
    w = np.array([2.0, -1.0, 4.0])
    rot = Rotation.from_rotvec(t[:, None] * w).as_matrix()
    cloud = np.array([[0.0, 0, 0.12], [0.03, 0, -0.1], [-0.03, 0.02, 0.0], [0.0, -0.03, 0.02]])
    cloud -= cloud.mean(0)
    markers = np.einsum("nij,mj->nmi", rot, cloud)
    exact = 0.5 * (0.014 * (w[0] ** 2 + w[1] ** 2) + 0.0025 * w[2] ** 2)
    ours = en.rotational_energy(a3.orientation_from_reference(markers, cloud), dt, 0.014, 0.0025)
    increment = closest_rotation(markers[:-1], markers[1:])            # frame t -> t+1 (Eq. 4.10)
    theta_inc = a3.euler_xyz(increment)
    omega_inc = a3.body_angular_velocity(theta_inc, central_difference(theta_inc, dt))
    ke_inc = 0.5 * (0.014 * (omega_inc[:, 0] ** 2 + omega_inc[:, 1] ** 2) + 0.0025 * omega_inc[:, 2] ** 2)
    assert np.allclose(ours[5:-5], exact, rtol=2e-3)
    assert np.max(ke_inc[5:-5]) < 0.01 * exact


def test_body_parameters_from_the_athlete_config_equal_tables_4_2_and_4_3():
    for name in ("athlete_piston", "athlete_trunk"):     # the trunk counts in m_rest for arm-only energies
        got = en.BodyParameters.from_config(name)
        ref = en.BodyParameters()
        assert got.upper_arm == ref.upper_arm and got.forearm == ref.forearm
        assert (got.wheel_mass, got.wheel_radius, got.body_mass, got.g) == (1.538, 0.328, 76.9, 9.81)
        assert got.chair_mass == pytest.approx(3.167, abs=1e-12)
        assert got.rest_mass == pytest.approx(ref.rest_mass, abs=1e-12)
