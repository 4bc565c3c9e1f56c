"""The two-phase cycle of thesis 9.4 (model/two_phase.py): Push, then one ballistic recovery."""

import math
import pathlib

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wheelchair_ros.model import kinetic_energy, potential_energy, state_derivative
from wheelchair_ros.model.clinical import elbow_angle
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke
from wheelchair_ros.model.two_phase import solve_two_phase

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def systems(params):
    return build_systems(params)


@pytest.fixture(scope="module")
def two(params, systems):
    r = solve_two_phase(params, systems=systems)
    assert r.success, r.message
    return r


@pytest.fixture(scope="module")
def reference(two, systems):
    """The recovery re-integrated from its initial velocities with SciPy (DOP853) on the model's
    reference equations (the free arm: this solution has no lock, see test below)."""
    rec = two.recovery
    return solve_ivp(lambda t, y: state_derivative(systems.arm, y, ()), (0.0, rec.duration),
                     np.concatenate([rec.q0, rec.v0]), method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)


def test_recovery_is_one_ballistic_phase_from_release_to_contact(two, reference):
    led = two.ledger
    assert [e.boundary for e in led.entries] == ["release (push -> recovery)", "pushrim contact",
                                                 "braking at contact (-> push)"]
    rec = two.recovery
    assert rec.duration == pytest.approx(0.450) and np.allclose(rec.q0, two.boundaries.release[:2])
    # regression baseline (2026-12-17): for Piston Cycle 1's parameters the recovery never meets the
    # limit again once the elbow is back inside (elbow 162.39 deg at release), so there is no lock
    assert rec.events == () and "no event" in two.notes[-1]
    assert rec.residual < 1e-10
    # SciPy on the reference equations lands on the contact configuration (achieved 7e-10 rad: margin 15x)
    assert np.max(np.abs(reference.y[:2, -1] - two.boundaries.contact[:2])) < 1e-8
    t = np.linspace(0.0, rec.duration, 4001)
    elbow = np.degrees(elbow_angle(*reference.sol(t)[:2]))
    inside = np.argmax(elbow < 160.0)
    assert elbow[0] > 160.0 and inside > 0 and elbow[inside:].max() < 160.0


def test_ledger_balances_against_an_independent_energy_count(two, reference, systems):
    """Over a periodic cycle the jumps make up exactly what the continuous motion loses.  Counted
    without the ledger: the recovery's loss from the SciPy re-integration (arm energy) plus the
    free wheel's kinetic energy under Eq. 3.1; the Push's from its own trajectory energies."""
    S, bc = systems, two.boundaries
    led = two.ledger
    assert abs(led.balance_residual) < 1e-8            # the ledger's own count (achieved 6e-10 J)
    w = S.config.wheel
    w0, T = bc.wheel_speed, 0.450
    wc = w0 - w.free_deceleration * T
    q_end, v_end = reference.y[:2, -1], reference.y[2:, -1]
    arm_change = (kinetic_energy(S.arm, q_end, v_end) + potential_energy(S.arm, q_end)
                  - kinetic_energy(S.arm, two.recovery.q0, two.recovery.v0) - potential_energy(S.arm, two.recovery.q0))
    assert abs(arm_change) < 1e-10                       # ballistic: arm energy conserved (achieved 3e-12 J)
    wheel_change = -0.25 * w.mass * w.radius ** 2 * (w0 ** 2 - wc ** 2)
    push = two.push.arcs[0].flow
    push_change = (kinetic_energy(S.push, push.y[-1, :3], push.y[-1, 3:]) + potential_energy(S.push, push.y[-1, :3])
                   - kinetic_energy(S.push, push.y[0, :3], push.y[0, 3:]) - potential_energy(S.push, push.y[0, :3]))
    assert push_change < 0.0
    # achieved 5e-10 J (the Push and recovery end errors carried into the energies): margin 10x
    assert led.jump_sum + arm_change + wheel_change + push_change == pytest.approx(0.0, abs=5e-9)
    assert led.distance == pytest.approx(3.218, abs=1e-3)


def test_two_phase_against_the_three_phase_stroke(two, params, systems):
    """Same eight parameters and elbow limit: the single recovery needs a larger release jump and
    braking step than Piston Cycle 1's three-phase stroke and no Release 1 -> Release 2 jump.
    Regression baselines (2026-12-17): two-phase 47.624 J muscle, 0.902 J impact (pushrim only);
    three-phase (admissible rule) 39.698 J, 1.951 J."""
    three = solve_stroke(params, systems=systems)
    assert three.success
    assert two.ledger.muscle_energy == pytest.approx(47.624, abs=5e-3)
    assert two.ledger.impact_loss == pytest.approx(0.902, abs=5e-3)
    assert two.ledger.muscle_energy > three.ledger.muscle_energy + 5.0
    assert two.ledger.impact_loss < three.ledger.impact_loss
    # both cycles cover the same wheel turn and dissipate the same energy
    assert two.ledger.dissipated == pytest.approx(three.ledger.dissipated, abs=1e-12)
    assert two.ledger.distance == pytest.approx(three.ledger.distance, abs=1e-12)
    assert math.isclose(two.push.v0[2], three.phases["push"].v0[2], rel_tol=1e-9)
