"""Joint-limit activation and release (6.5.1) and the constraint derivatives (6.29)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model_fixtures import config
from wheelchair_ros.model import (FixedHub, JointLimit, JointRange, build_system,
                                  constrained_acceleration, unconstrained_acceleration)


def test_elbow_angle_convention():
    arm = build_system(config("athlete_piston"), "none")
    lock = JointLimit(arm, "upper_arm", "forearm", math.radians(160), "max")
    assert math.degrees(lock.angle(np.radians([-31.0, -51.0]))) == pytest.approx(160.0)  # docs/modelling-choices.md#joint-angle-form
    assert math.degrees(lock.angle(np.radians([-43.575, -85.825]))) == pytest.approx(137.75)


def test_range_reports_the_limit_reached():
    arm = build_system(config("athlete_piston"), "none")
    (elbow,) = JointRange.from_config(arm)
    assert elbow.limit_reached(np.radians([-31.0, -60.0])) is None
    assert elbow.limit_reached(np.radians([-31.0, -31.0])) is elbow.upper      # straight: 180
    assert elbow.limit_reached(np.radians([0.0, -155.0])) is elbow.lower       # 25 deg
    # across the +-180 seam: 170 and -170 deg are 20 deg apart, an elbow of 200 deg
    assert math.degrees(elbow.angle(np.radians([170.0, -170.0]))) == pytest.approx(200.0)
    assert elbow.limit_reached(np.radians([170.0, -170.0])) is elbow.upper


def test_release_rule_matches_free_motion():
    """At a max limit, the lock torque keeps the lock (<= 0) exactly when the free motion
    would push the joint past the limit (alpha-ddot > 0); otherwise the lock releases."""
    arm = build_system(config("athlete_piston"), "none")
    limit = math.radians(160)
    rng = np.random.default_rng(30)
    seen = set()
    for _ in range(200):
        up = rng.uniform(-math.pi, math.pi)
        theta = np.array([up, up - (math.pi - limit)])
        omega = np.full(2, rng.uniform(-6, 6))
        lock = JointLimit(arm, "upper_arm", "forearm", limit, "max")
        torque = constrained_acceleration(arm, [lock], theta, omega).reactions[0]["lock_torque"]
        free = unconstrained_acceleration(arm, theta, omega)
        alpha_ddot = free[1] - free[0]
        assert lock.holds(torque) == (alpha_ddot > 0), (theta, omega, torque, alpha_ddot)
        seen.add(lock.holds(torque))
    assert seen == {True, False}


def test_hessian_term_is_second_time_derivative():
    """d^2G/dt^2 = H + J^T Theta-ddot, checked by finite differences along a quadratic path."""
    push = build_system(config("athlete_piston"), "attached")
    theta = np.radians([-43.575, -85.825, 37.711])
    hub = FixedHub.at_configuration(push, theta)
    omega, accel = np.array([-3.0, 4.0, 16.0]), np.array([10.0, -20.0, 5.0])
    h = 1e-4

    def g(t):
        return hub.residual(theta + omega * t + 0.5 * accel * t * t)

    second = (g(h) - 2 * g(0.0) + g(-h)) / (h * h)
    expected = hub.hessian_term(theta, omega) + hub.jacobian(theta).T @ accel
    assert second == pytest.approx(expected, rel=1e-6, abs=1e-6)
    first = (g(h) - g(-h)) / (2 * h)
    assert first == pytest.approx(hub.jacobian(theta).T @ omega, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("bound", ["max", "min"])
def test_holds_all_is_holds_of_every_multiplier(bound):
    """JointLimit.holds_all (one reduction) equals all(holds(x)) over the multipliers, with zeros,
    both signs and a NaN (never holds)."""
    arm = build_system(config("athlete_piston"), "none")
    lock = JointLimit(arm, "upper_arm", "forearm", math.radians(160), bound)
    rng = np.random.default_rng(5)
    for lam in [np.zeros(4), -np.abs(rng.normal(size=6)), np.abs(rng.normal(size=6)), rng.normal(size=6),
                np.array([0.0, -1.0, 2.0]), np.array([-1.0, np.nan]), np.array([1.0, np.nan])]:
        assert lock.holds_all(lam) == all(lock.holds(float(x)) for x in lam), (bound, lam)
