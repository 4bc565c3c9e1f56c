"""Reference dynamics (Eq. 6.14-6.31) against an independent sympy Lagrangian (model_fixtures)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from model_fixtures import config, relative_error, sympy_model
from wheelchair_ros.model import (FixedHub, JointLimit, build_system, constrained_acceleration,
                                  kinetic_energy, mass_matrix, point_positions, point_velocities,
                                  potential_energy, quadratic_energy, segment_ends, unconstrained_acceleration)

N_STATES = 24
TOL = 1e-9


def random_states(n, seed, speed=15.0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-math.pi, math.pi, n), rng.uniform(-speed, speed, n))
            for _ in range(N_STATES)]


FREE_CASES = [("athlete_piston", "none"), ("athlete_trunk", "none"),
              ("athlete_piston", "free"), ("athlete_trunk", "attached")]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name, wheel", FREE_CASES)
def test_unconstrained_acceleration_matches_sympy(name, wheel):
    system = build_system(config(name), wheel, rolling_resistance=False)
    ref = sympy_model(name, wheel)
    for theta, omega in random_states(system.n, 1):
        ours = unconstrained_acceleration(system, theta, omega)
        assert relative_error(ours, ref.free_acceleration(theta, omega)) <= TOL


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name, wheel", FREE_CASES)
def test_energies_match_sympy(name, wheel):
    system = build_system(config(name), wheel)
    ref = sympy_model(name, wheel)
    for theta, omega in random_states(system.n, 2):
        assert mass_matrix(system, theta) == pytest.approx(ref.mass(theta), rel=1e-12, abs=1e-14)
        assert kinetic_energy(system, theta, omega) == pytest.approx(ref.kinetic(theta, omega),
                                                                     rel=1e-12)
        # with the mass matrix evaluated once (the lock-time search): sympy's energy, to the same bound
        assert quadratic_energy(mass_matrix(system, theta), omega) == pytest.approx(ref.kinetic(theta, omega),
                                                                                   rel=1e-12)
        assert potential_energy(system, theta) == pytest.approx(ref.potential(theta), rel=1e-12,
                                                                abs=1e-12)


def _tangent(jac_rows, omega):
    basis = linalg.null_space(jac_rows)
    return basis @ (basis.T @ omega)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name, resistance", [("athlete_piston", False), ("athlete_piston", True),
                                              ("athlete_trunk", False)])
def test_fixed_hub_acceleration_and_force_match_sympy(name, resistance):
    system = build_system(config(name), "attached", rolling_resistance=resistance)
    ref = sympy_model(name, "attached", resistance)
    checked = 0
    for theta, omega in random_states(system.n, 3):
        jac = ref.hub_jacobian(theta)
        if np.linalg.svd(jac, compute_uv=False)[-1] < 1e-3:
            continue  # near a singular (stretched-out) chain
        omega = _tangent(jac, omega)
        hub = FixedHub.at_configuration(system, theta)
        assert hub.hub == pytest.approx(ref.hub_position(theta), abs=1e-14)
        res = constrained_acceleration(system, [hub], theta, omega)
        acc, force = ref.hub_acceleration(theta, omega)
        assert relative_error(res.acceleration, acc) <= TOL
        reaction = np.array([res.reactions[0]["hub_x"], res.reactions[0]["hub_y"]])
        assert relative_error(reaction, force) <= TOL
        checked += 1
    assert checked >= 20


@pytest.mark.timeout(60)
def test_joint_lock_matches_rigid_elbow():
    """An elbow lock is a rigid arm: one degree of freedom; compare with sympy on that 1-DOF
    reduction (the forearm angle tied to the upper arm) and the lock torque's own definition."""
    system = build_system(config("athlete_piston"), "none")
    ref = sympy_model("athlete_piston", "none")
    limit = math.radians(160)
    for theta, omega in random_states(2, 4):
        theta = np.array([theta[0], theta[0] - (math.pi - limit)])
        omega = np.array([omega[0], omega[0]])
        lock = JointLimit(system, "upper_arm", "forearm", limit, "max")
        res = constrained_acceleration(system, [lock], theta, omega)
        m, b = ref.mass(theta), ref.bias(theta, omega)
        e = np.array([1.0, 1.0])
        alpha = (e @ b) / (e @ m @ e)          # rigid-body acceleration of the locked arm
        assert relative_error(res.acceleration, alpha * e) <= TOL
        # the lock torque tau on the forearm makes the forearm's own equation hold
        tau = (m @ (alpha * e) - b)[1]
        assert res.reactions[0]["lock_torque"] == pytest.approx(tau, rel=TOL, abs=1e-12)


def test_viscous_torques_match_rayleigh_dissipation():
    raw = config("athlete_trunk")
    segs = tuple(type(s)(**{**s.__dict__, "joint_viscosity": 0.1 * (i + 1)})
                 for i, s in enumerate(raw.segments))
    cfg = type(raw)(**{**raw.__dict__, "segments": segs})
    system = build_system(cfg, "none")
    from model_fixtures import SympyModel
    ref = SympyModel(cfg, "none")
    for theta, omega in random_states(system.n, 5)[:5]:
        assert relative_error(unconstrained_acceleration(system, theta, omega),
                              ref.free_acceleration(theta, omega)) <= TOL


def test_free_wheel_decelerates_at_eq_3_1_rate():
    system = build_system(config("athlete_piston"), "free")
    theta = np.radians([-30.0, -50.0, 10.0])
    for w in (21.7, 5.0):
        acc = unconstrained_acceleration(system, theta, np.array([1.0, -2.0, w]))
        assert math.degrees(acc[2]) == pytest.approx(-72.19, rel=1e-12)


@pytest.mark.timeout(60)
def test_rolling_resistance_in_push_matches_sympy():
    system = build_system(config("athlete_piston"), "attached")
    ref = sympy_model("athlete_piston", "attached", True)
    theta, omega = np.radians([-43.575, -85.825, 37.711]), np.array([-3.0, 4.0, 16.0])
    assert relative_error(unconstrained_acceleration(system, theta, omega),
                          ref.free_acceleration(theta, omega)) <= TOL


def test_kinematics_are_consistent():
    """Positions against hand-written geometry; velocities against a finite difference."""
    system = build_system(config("athlete_piston"), "attached")
    theta = np.radians([-43.575, -85.825, 37.711])
    omega = np.array([-2.0, 3.0, 15.0])
    u = np.column_stack((np.cos(theta), np.sin(theta)))
    elbow, wrist = 0.275 * u[0], 0.275 * u[0] + 0.253 * u[1]
    pos = point_positions(system, theta)
    assert pos[0] == pytest.approx(0.120 * u[0], abs=1e-15)
    assert pos[1] == pytest.approx(elbow + 0.109 * u[1], abs=1e-15)
    assert pos[2] == pytest.approx(wrist + 0.186 * u[2], abs=1e-15)
    assert segment_ends(system, theta)[1] == pytest.approx(wrist, abs=1e-15)
    h = 1e-6
    fd = (point_positions(system, theta + h * omega)
          - point_positions(system, theta - h * omega)) / (2 * h)
    real = system.real_points
    assert point_velocities(system, theta, omega)[real] == pytest.approx(fd[real], rel=1e-8,
                                                                           abs=1e-9)


def test_root_with_origin_at_its_distal_end_matches_sympy():
    """A trunk whose origin (hip) is its distal end: the chain runs back along the root."""
    raw = config("athlete_trunk")
    trunk = type(raw.segments[0])(**{**raw.segments[0].__dict__, "origin_end": "distal"})
    cfg = type(raw)(**{**raw.__dict__, "segments": (trunk,) + raw.segments[1:]})
    from model_fixtures import SympyModel
    for wheel in ("none", "attached"):
        system = build_system(cfg, wheel, rolling_resistance=False)
        ref = SympyModel(cfg, wheel)
        for theta, omega in random_states(system.n, 6)[:6]:
            assert relative_error(unconstrained_acceleration(system, theta, omega),
                                  ref.free_acceleration(theta, omega)) <= TOL
            assert potential_energy(system, theta) == pytest.approx(ref.potential(theta),
                                                                    rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_quadratic_form_is_quadratic_energy_in_python_floats(n):
    """dynamics.QuadraticForm (Python floats, M fixed) against quadratic_energy (numpy) on random
    symmetric positive definite M and velocities: the same sums in the same order, so equal to
    rounding; the bound, 4 eps relative, allows numpy's build to contract a product and a sum into
    one FMA where Python rounds both (equal bit for bit on the machines we run: 0 of 2000 differ)."""
    from wheelchair_ros.model.dynamics import QuadraticForm

    rng = np.random.default_rng(n)
    worst = 0.0
    for _ in range(2000):
        a = rng.normal(size=(n, n))
        mass = a @ a.T + n * np.eye(n)
        omega = rng.normal(size=n) * 10.0
        ref = quadratic_energy(mass, omega)
        worst = max(worst, abs(QuadraticForm(mass)(*(float(w) for w in omega)) - ref) / ref)
    assert worst <= 4 * np.finfo(float).eps, worst
