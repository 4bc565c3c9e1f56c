"""Projection theorem (Eq. 8.17-8.18, section 8.5) and the pushrim impact (Table 9.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model_fixtures import config, sympy_model
from wheelchair_ros.model import (FixedHub, JointLimit, build_system, impact, kinetic_energy,
                                  mass_matrix, project_velocity, pushrim_contact, tangent_basis)

CONTACT = np.radians([-43.575, -85.825, 37.711])          # docs/modelling-choices.md#pushrim-radius
PRE = np.array([-509.160, 686.557, 1211.613])              # Table 9.1, deg/s
POST = np.array([-788.842, 1016.789, 940.960])


def _states(seed, n=20):
    rng = np.random.default_rng(seed)
    push = build_system(config("athlete_piston"), "attached")
    out = []
    while len(out) < n:
        theta = rng.uniform(-math.pi, math.pi, 3)
        hub = FixedHub.at_configuration(push, theta)
        if np.linalg.svd(hub.jacobian(theta), compute_uv=False)[-1] < 1e-3:
            continue
        out.append((push, hub, theta, rng.uniform(-20, 20, 3)))
    return out


def test_projection_properties_fixed_hub():
    for push, hub, theta, v in _states(10):
        res = impact(push, [hub], theta, v)
        jac = hub.jacobian(theta)
        m = mass_matrix(push, theta)
        scale = np.linalg.norm(v)
        assert np.max(np.abs(jac.T @ res.omega_plus)) < 1e-12 * max(scale, 1.0)   # in T
        assert res.energy_loss >= 0.0                                              # one M
        a = tangent_basis(jac)
        assert np.max(np.abs(a.T @ m @ (v - res.omega_plus))) < 1e-12 * np.linalg.norm(m) * scale
        again = impact(push, [hub], theta, res.omega_plus)                         # idempotent
        assert again.omega_plus == pytest.approx(res.omega_plus, rel=1e-12, abs=1e-12 * scale)
        assert again.energy_loss == pytest.approx(0.0, abs=1e-12 * res.energy_before)
        assert res.generalized_impulse == pytest.approx(jac @ res.multipliers, abs=1e-10)


def test_projection_equals_constrained_least_squares():
    """Independent check: v+ minimizes (v - v-)^T M (v - v-) subject to J^T v = 0 (KKT)."""
    for push, hub, theta, v in _states(11, 10):
        m, jac = mass_matrix(push, theta), hub.jacobian(theta)
        kkt = np.block([[m, jac], [jac.T, np.zeros((2, 2))]])
        expected = np.linalg.solve(kkt, np.concatenate((m @ v, np.zeros(2))))[:3]
        assert project_velocity(m, jac, v) == pytest.approx(expected, rel=1e-10, abs=1e-10)


def test_no_constraint_is_identity_and_conserves_momentum():
    arm = build_system(config("athlete_trunk"), "free")
    rng = np.random.default_rng(12)
    for _ in range(10):
        theta, v = rng.uniform(-3, 3, arm.n), rng.uniform(-20, 20, arm.n)
        res = impact(arm, [], theta, v)
        assert res.omega_plus == pytest.approx(v, rel=1e-13, abs=1e-13)
        m = mass_matrix(arm, theta)
        assert m @ res.omega_plus == pytest.approx(m @ v, rel=1e-12, abs=1e-12)
        assert res.energy_loss == pytest.approx(0.0, abs=1e-12 * res.energy_before)


def test_elbow_lock_impact():
    arm = build_system(config("athlete_piston"), "none")
    lock = JointLimit(arm, "upper_arm", "forearm", math.radians(160.0), "max")
    theta = np.radians([-31.0, -51.0])
    res = impact(arm, [lock], theta, np.array([4.0, 7.0]))
    assert res.omega_plus[0] == pytest.approx(res.omega_plus[1], rel=1e-14)   # rigid after
    assert res.energy_loss > 0.0
    # angular momentum about the shoulder is conserved by an internal (elbow) impulse
    m = mass_matrix(arm, theta)
    assert np.sum(m @ res.omega_plus) == pytest.approx(np.sum(m @ np.array([4.0, 7.0])), rel=1e-12)
    assert res.impulses[0]["lock_torque"] < 0.0   # a max limit pushes the joint closed


def test_table_9_1_pushrim_projection():
    """docs/modelling-choices.md#pushrim-radius: with the hub at the chain's end, Table 9.1 within 0.1 %."""
    push = build_system(config("athlete_piston"), "attached")
    recovery = build_system(config("athlete_piston"), "free")
    hub = FixedHub.at_configuration(push, CONTACT)
    assert np.linalg.norm(hub.hub) == pytest.approx(0.490, abs=1e-3)   # 0.65 mm off D
    res = impact(push, [hub], CONTACT, np.radians(PRE), before=recovery)
    assert np.degrees(res.omega_plus) == pytest.approx(POST, rel=1e-3)
    same = impact(push, [hub], CONTACT, np.radians(PRE))
    assert same.omega_plus == pytest.approx(res.omega_plus, rel=1e-12)   # m_rest/hub drop out


def test_pushrim_contact_energy_and_impulse():
    """docs/modelling-choices.md#impact-systems: pre-impact kinetic energy from the recovery system, post from the push system."""
    res = pushrim_contact(config("athlete_piston"), CONTACT, np.radians(PRE))
    recovery = build_system(config("athlete_piston"), "free")
    push = build_system(config("athlete_piston"), "attached")
    assert res.energy_before == pytest.approx(kinetic_energy(recovery, CONTACT, np.radians(PRE)))
    assert res.energy_after == pytest.approx(kinetic_energy(push, CONTACT, res.omega_plus))
    # independent: the same impact from the sympy Lagrangians' mass matrices and hub Jacobian (Eq. 8.17
    # as a KKT system, recovery system before, push system after); achieved agreement 1e-13
    rec, ref = sympy_model("athlete_piston", "free"), sympy_model("athlete_piston", "attached")
    m_after, jac_ref = ref.mass(CONTACT), ref.hub_jacobian(CONTACT)
    kkt = np.block([[m_after, jac_ref.T], [jac_ref, np.zeros((2, 2))]])
    v_plus = np.linalg.solve(kkt, np.concatenate([rec.mass(CONTACT) @ np.radians(PRE), np.zeros(2)]))[:3]
    loss = rec.kinetic(CONTACT, np.radians(PRE)) - ref.kinetic(CONTACT, v_plus)
    assert res.energy_loss == pytest.approx(loss, rel=1e-9)
    # regression baseline: 2.0827 J from this call (athlete_piston.yaml, Table 9.1 pre-impact velocities),
    # 2026-12-17; the thesis's pushrim loss is 1.897 J (section 9.2), 9.8 % less
    assert res.energy_loss == pytest.approx(2.0827, abs=5e-4)
    # the hub does not move after contact, so its velocity is zero
    assert ref.hub_jacobian(CONTACT) @ res.omega_plus == pytest.approx([0, 0], abs=1e-12)
    # impulse = dG/dTheta Lambda, and the hub impulse is minus Lambda
    jac = FixedHub(push).jacobian(CONTACT)
    assert res.generalized_impulse == pytest.approx(jac @ res.multipliers, abs=1e-10)
    assert res.impulses[0]["hub_x"] == pytest.approx(-res.multipliers[0])
    # braking to the thesis's Push start velocities (section 9.2: -18.725 J); regression baseline:
    # -18.408 J from this configuration, 2026-12-17
    start = kinetic_energy(push, CONTACT, np.radians([-228.405, 294.406, 272.450]))
    assert start - res.energy_after == pytest.approx(-18.4, abs=0.15)


def test_push_start_velocities_lie_in_tangent_space():
    """docs/modelling-choices.md#pushrim-radius: the thesis's Push start velocities are tangent at the contact configuration."""
    push = build_system(config("athlete_piston"), "attached")
    a = tangent_basis(FixedHub.at_configuration(push, CONTACT).jacobian(CONTACT))[:, 0]
    scaled = np.degrees(a * (math.radians(272.450) / a[2]))
    assert scaled == pytest.approx([-228.405, 294.406, 272.450], rel=1e-3)
