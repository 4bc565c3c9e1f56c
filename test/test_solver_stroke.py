"""The three-phase stroke of thesis 9.2 (Piston Cycle 1): ledger, balance, conservation, agreement.

Thesis numbers and what explains each difference (docs/modelling-choices.md#ledger-choices) are listed in
THESIS_9_2 below; the closing note of the solver piece repeats the comparison.
"""

import math
import pathlib

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wheelchair_ros.model import impact, kinetic_energy, potential_energy, state_derivative
from wheelchair_ros.model.bvp import relax_constrained, relax_free, relax_locked, shoot_free
from wheelchair_ros.model.clinical import StrokeParameterError
from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"

# Section 9.2 (J, m, J/m, W/m)
THESIS_9_2 = {"release (push -> release 1)": 18.824, "elbow lock (release 1)": -0.374,
              "release 1 -> release 2": 2.297, "pushrim contact": -1.897,
              "braking at contact (-> push)": -18.725}
# relative tolerance per entry, about 1.5x what the default member achieves; re-baselined for the
# admissible lock rule (lock_margin_deg 0.5, issue 15), which moves only the release entry (2026-12-17)
ENTRY_TOLERANCE = {"release (push -> release 1)": 0.020,     # achieved 1.41 % (19.090 J; edge rule 1.37 %)
                   "release 1 -> release 2": 0.033,          # achieved 2.22 % (2.2459 J)
                   "pushrim contact": 0.036,                 # achieved 2.42 % (-1.9429 J)
                   "braking at contact (-> push)": 0.029}    # achieved 1.94 % (-18.362 J)
TABLE_9_1_PRE = np.array([-509.160, 686.557, 1211.613])
TABLE_9_1_POST = np.array([-788.842, 1016.789, 940.960])


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def pc1(params):
    result = solve_stroke(params)
    assert result.success, result.message
    return result


@pytest.mark.timeout(300)
def test_section_9_2_totals(pc1):
    led = pc1.ledger
    assert led.distance == pytest.approx(3.218, abs=1e-3)
    assert pc1.pushrim_impact["pre_deg_s"][2] == pytest.approx(1211.6, abs=0.05)
    # achieved (2026-12-17, admissible rule) 0.37 %, 0.36 %, 0.36 % (39.698 J, 12.337 J/m, 25.543 W/m); tolerance
    # 0.6 %: margin 1.6x (the edge rule gave 0.39 %, 0.38 %, 0.38 %)
    assert led.muscle_energy == pytest.approx(39.846, rel=0.006)
    assert led.cost_per_metre == pytest.approx(12.382, rel=0.006)
    assert led.power_per_metre == pytest.approx(25.636, rel=0.006)


def test_section_9_2_entries(pc1):
    """Every entry within its ENTRY_TOLERANCE except the elbow lock: the admissible min-cost rule picks
    the Release 1 family member that returns just the margin inside the limit, with a small lock loss,
    where the thesis's 0.374 J is another member (section 9.2; see
    test_release1_family_contains_the_thesis_lock_loss)."""
    led = pc1.ledger
    print("\nsection 9.2, thesis vs ours (J):")
    for name, thesis in THESIS_9_2.items():
        print(f"  {name:<30} {thesis:9.3f} {led.entry(name).delta:9.3f}")
    for name, thesis, ours in (("muscle energy", 39.846, led.muscle_energy), ("impact loss", 2.271, led.impact_loss),
                               ("distance (m)", 3.218, led.distance), ("cost (J/m)", 12.382, led.cost_per_metre),
                               ("power (W/m)", 25.636, led.power_per_metre)):
        print(f"  {name:<30} {thesis:9.3f} {ours:9.3f}")
    for name, thesis in THESIS_9_2.items():
        ours = led.entry(name).delta
        assert np.sign(ours) == np.sign(thesis) or abs(ours) < 1e-6
        if name != "elbow lock (release 1)":
            assert ours == pytest.approx(thesis, rel=ENTRY_TOLERANCE[name]), name
    # regression baseline: 0.0079 J, the lock 0.5 deg inside the limit at 0.0269 s (2026-12-17)
    assert 0.004 < -led.entry("elbow lock (release 1)").delta < 0.012
    # impact loss = lock + pushrim; the pushrim part matches (above), the lock part is the rule's choice
    assert led.impact_loss == pytest.approx(-led.entry("pushrim contact").delta - led.entry("elbow lock (release 1)").delta)
    assert "min_cost" in pc1.phases["release1"].rule


def test_release1_family_contains_the_thesis_lock_loss(params):
    """The lock loss grows along the family; the thesis's 0.374 J lies inside its range."""
    losses = []
    for t_lock in (0.04, 0.10, 0.16):
        r = solve_stroke(params.with_values(lock_time_s=t_lock))
        assert r.success, r.message
        assert r.lock_time == pytest.approx(t_lock)
        assert "fixed" in r.phases["release1"].rule
        losses.append(-r.ledger.entry("elbow lock (release 1)").delta)
        # the family's invariants (docs/modelling-choices.md#lock-rule): release jump minus lock loss and R1->R2 stay put
        # regression baseline: 2.2459 J is the default member's jump (solve_stroke on
        # config/piston_cycle_1.yaml, 2026-12-17; thesis 2.297 J); these members give 2.2460-2.2474 J
        assert r.ledger.entry("release 1 -> release 2").delta == pytest.approx(2.2459, abs=2e-3)
    assert all(x >= 0 for x in losses) and losses == sorted(losses)
    assert losses[0] < 0.374 < losses[-1]


def test_cycle_energy_balance(pc1):
    """docs/modelling-choices.md#cycle-balance: the jumps sum to the energy the wheel's resistance dissipated."""
    led = pc1.ledger
    assert abs(led.balance_residual) < 1e-6
    w = pc1.systems.config.wheel
    I = 0.5 * w.mass * w.radius ** 2
    w0 = pc1.boundaries.wheel_speed
    w1 = w0 - w.free_deceleration * 0.450
    recovery = 0.5 * I * (w0 ** 2 - w1 ** 2)
    # regression baseline: 1.0052 J, this closed form with athlete_piston.yaml's wheel (Eq. 3.1), 2026-12-17
    assert recovery == pytest.approx(1.005, abs=2e-3)
    assert 0 < led.dissipated - recovery < 0.02  # a few mJ more during Push


def test_arm_energy_conserved_inside_ballistic_phases(pc1):
    S = pc1.systems
    for name in ("release1", "release2"):
        for arc in pc1.phases[name].arcs:
            E = [kinetic_energy(S.arm, y[:2], y[2:]) + potential_energy(S.arm, y[:2]) for y in arc.flow.y]
            ke = max(kinetic_energy(S.arm, y[:2], y[2:]) for y in arc.flow.y)
            assert np.ptp(E) < 1e-8 * ke, (name, arc.system)
    push = pc1.phases["push"].arcs[0].flow
    tau = S.push.rolling_torque
    E = [kinetic_energy(S.push, y[:3], y[3:]) + potential_energy(S.push, y[:3]) + tau * (y[2] - push.y[0, 2])
         for y in push.y]
    ke = max(kinetic_energy(S.push, y[:3], y[3:]) for y in push.y)
    assert np.ptp(E) < 1e-8 * ke


def test_every_bvp_hits_its_end_and_matches_the_reference_dynamics(pc1):
    """End error <= 1e-8 rad; re-integrating each free/constrained phase from its initial velocity
    with scipy (DOP853) over the model's reference equations lands on the same end."""
    S = pc1.systems
    for name, ph in pc1.phases.items():
        assert ph.success and ph.residual < 1e-8, name
    cases = [("release2", S.arm, ()), ("push", S.push, (S.hub,))]
    for name, system, cons in cases:
        ph = pc1.phases[name]
        y0 = np.concatenate([ph.q0, ph.v0])
        ref = solve_ivp(lambda t, y: state_derivative(system, y, cons), (0, ph.duration), y0,
                        method="DOP853", rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(ref.y[:system.n, -1] - ph.qf)[[0, 1] if name == "release2" else [2]]) < 1e-7
    push_end = pc1.phases["push"].y_end[:3]
    assert np.max(np.abs(push_end - pc1.boundaries.release)) < 1e-8  # the other two land too (docs/modelling-choices.md#push-shooting)


def test_lock_impact_loses_energy_and_push_starts_in_tangent_space(pc1):
    S = pc1.systems
    ev = pc1.phases["release1"].events[0]
    assert ev.kind == "lock"
    loss = kinetic_energy(S.arm, ev.q, ev.v_before) - kinetic_energy(S.arm, ev.q, ev.v_after)
    assert loss >= 0.0
    assert abs(S.elbow.residual(ev.q)[0]) < 1e-9
    v0 = pc1.phases["push"].v0
    assert np.max(np.abs(S.hub.jacobian(pc1.boundaries.contact).T @ v0)) < 1e-9
    # the exact Push BVP needs a faster start than the thesis's 272.450 deg/s (section 9.2);
    # regression baseline: 301.18 deg/s from solve_stroke on config/piston_cycle_1.yaml, 2026-12-17
    assert math.degrees(v0[2]) == pytest.approx(301.18, rel=0.01)


def test_pushrim_projection_of_table_9_1_at_the_ik_contact(pc1):
    """Table 9.1's pre-impact velocities projected at our contact configuration (from inverse
    kinematics) land within 0.5 % of its post-impact velocities."""
    S = pc1.systems
    post = impact(S.push, [S.hub], pc1.boundaries.contact, np.radians(TABLE_9_1_PRE), before=S.recovery)
    assert np.allclose(np.degrees(post.omega_plus), TABLE_9_1_POST, rtol=5e-3)
    # the stroke's own Release 2 ends 2 % off the table's arm velocities; its projection lands
    # within about 1 % (upper arm 0.1 %, forearm 0.3 %, wheel 1.0 %).  The gap is an energy gap that
    # the thesis's own numbers cannot close: see test_solver_release2_gap.py
    assert np.allclose(pc1.pushrim_impact["pre_deg_s"], TABLE_9_1_PRE, rtol=0.025)
    assert np.allclose(pc1.pushrim_impact["post_deg_s"], TABLE_9_1_POST, rtol=0.012)


@pytest.mark.timeout(300)
def test_shooting_and_relaxation_agree(pc1, params):
    S = pc1.systems
    ts = np.linspace(0.0, 1.0, 41)
    r2 = pc1.phases["release2"]
    relaxed, raw = relax_free(S.arm_c, r2.q0, r2.qf, r2.duration, guess=r2, tol=1e-10)
    assert relaxed.success
    assert np.max(np.abs(r2.sample(ts * r2.duration)[:, :2] - raw.sol(ts)[:2].T)) < 1e-6
    push = pc1.phases["push"]
    from wheelchair_ros.model import tangent_basis
    basis = tangent_basis(S.hub.jacobian(push.q0))
    relaxed, raw = relax_constrained(S.push_c, push.q0, push.qf, push.duration, basis, [2], tol=1e-10)
    assert relaxed.success
    assert np.max(np.abs(push.sample(ts * push.duration)[:, :3] - raw.sol(ts)[:3].T)) < 1e-6
    fixed = solve_stroke(params.with_values(lock_time_s=0.1))
    r1 = fixed.phases["release1"]
    relaxed, raw = relax_locked(S.arm_c, S.locked_c, S.limit, r1.q0, r1.qf, r1.duration, 0.1, tol=1e-10)
    assert relaxed.success
    d = 4
    free = r1.sample(ts * 0.1)[:, :2] - raw.sol(ts)[:2].T
    locked = r1.sample(0.1 + ts * (r1.duration - 0.1))[:, :2] - raw.sol(ts)[d:d + 2].T
    assert max(np.max(np.abs(free)), np.max(np.abs(locked))) < 1e-6


def test_fact_11_multiple_shooting_finds_the_small_solution(pc1):
    """docs/modelling-choices.md#first-guesses: single shooting from the straight line fails; multiple shooting finds the only
    solution with |v0| <= 20 rad/s, (9.3706, -10.4845) rad/s."""
    S = pc1.systems
    q0, qf = np.array([-0.5, -1.2]), np.array([-0.2, -0.9])
    single = shoot_free(S.arm_c, q0, qf, 0.275)
    multi = shoot_free(S.arm_c, q0, qf, 0.275, segments=8)
    assert not single.success and single.message
    # regression baseline: (9.37056, -10.48453) rad/s from this multiple shooting, 2026-12-17
    assert multi.success and np.allclose(multi.v0, [9.3706, -10.4845], atol=1e-4)


def test_release1_time_017_variant(params):
    """docs/modelling-choices.md#release-1-time: the section 9.2 solution was probably run with 0.17 s; its total is 39.846 J."""
    r = solve_stroke(params.with_values(release1_time_s=0.17))
    assert r.success
    assert r.ledger.muscle_energy == pytest.approx(39.846, rel=0.01)


def test_strict_policy_refuses_a_start_past_the_limit(params):
    with pytest.raises(StrokeParameterError) as err:
        solve_stroke(params.with_values(limit_policy="strict"))
    # regression baseline: the release elbow of the Piston Cycle 1 inverse kinematics, 162.393 deg (2026-12-17)
    assert err.value.parameter == "limit_policy" and "162.39" in str(err.value)


def test_zero_length_push_is_the_bare_projection(params):
    p = params.with_values(recovery_time_s=0.483, release_angle_deg=37.711)
    r = solve_stroke(p)
    assert r.success and r.phases["push"].method == "projection"
    assert r.ledger.entry("braking at contact (-> push)").delta == pytest.approx(0.0, abs=1e-12)
    assert abs(r.ledger.balance_residual) < 1e-6


def test_trajectory_is_continuous_in_angles(pc1):
    tr = pc1.trajectory(800)
    step = np.max(np.abs(np.diff(tr["theta"], axis=0)), axis=0)
    assert np.all(step < math.radians(3.0))
    assert tr["kinetic_energy"].min() > 0 and len(tr["boundaries"]) == 3


def test_event_driven_simulation_reproduces_release1(pc1, params):
    """Forward simulation from the Release 1 initial velocities, with the limit armed from inside,
    the impact projection at the crossing and the lock held until its torque would change sign,
    reproduces the BVP solution: same lock time, same end, no release.  The default member is
    included: the admissible rule (docs/modelling-choices.md#lock-rule) makes reproduction to
    1e-8 rad part of its choice, so the family's edge, which dips inside for about 4 us and which
    a step-end event check cannot see, is no longer exempted."""
    from wheelchair_ros.model.bvp import simulate_with_limit

    S = pc1.systems
    for r in (pc1, *(solve_stroke(params.with_values(lock_time_s=t)) for t in (0.05, 0.1))):
        r1 = r.phases["release1"]
        arcs, events = simulate_with_limit(S.arm_c, S.locked_c, S.limit, r1.q0, r1.v0, r1.duration)
        assert [e.kind for e in events] == ["lock"]
        # the event is located to round-off (achieved 1e-15 s); the end to 1e-8 rad (achieved 3e-15 rad)
        assert events[0].time == pytest.approx(r1.events[0].time, abs=1e-9)
        assert np.max(np.abs(arcs[-1].flow.y[-1, :2] - r1.qf)) < 1e-8
    with pytest.raises(ValueError, match="strict"):
        simulate_with_limit(S.arm_c, S.locked_c, S.limit, r1.q0, r1.v0, r1.duration, policy="strict")


KTK = pathlib.Path(__file__).resolve().parent / "data" / "ktk"


def _scaled(solve, scale):
    """``solve`` with its solution's velocities and trajectory scaled: a failure that stopped elsewhere."""
    from dataclasses import replace

    def scaled(*args, **kw):
        sol = solve(*args, **kw)
        return replace(sol, v0=sol.v0 * scale, arcs=tuple(replace(a, flow=replace(a.flow, y=a.flow.y * scale))
                                                          for a in sol.arcs))
    return scaled


def test_a_diverged_push_does_not_steer_release1(monkeypatch):
    """Release 1's lock time minimises the stroke's muscle energy, whose release jump starts from
    Push's end. The ktk session's Push does not converge: its relaxation stops at ~1e50 rad/s, and
    the choice among Release 1's members came down to rounding (0.0086 s here, 0.0014 s or 0.0374 s
    when that garbage is scaled by 1e-45 or 1e-49; "no admissible member" on another CPU). The jump
    is left out, and said: the member is the same wherever the failed Push stopped."""
    from wheelchair_ros.model import stroke

    params = load_stroke_parameters(KTK / "session_stroke_parameters.yaml",
                                    {"system": str(KTK / "session_athlete.yaml"), "wheel_speed_deg_s": 1244.1})
    real, members = stroke.solve_push, []
    for scale in (1.0, 1e-45, 1e-49):
        monkeypatch.setattr(stroke, "solve_push", _scaled(real, scale))
        result = solve_stroke(params)
        assert not result.phases["push"].success and result.message.startswith("phase(s) did not converge: push")
        r1 = result.phases["release1"]
        members.append((r1.success, r1.events[0].time, r1.v0.tolist()))
        assert any(n.startswith("lock time chosen without the release jump (Push did not converge)")
                   for n in r1.notes), r1.notes
    assert members[0][0] and members.count(members[0]) == 3, members


def test_a_failed_release2_is_left_out_of_release1s_choice(params, monkeypatch):
    """The same for the Release 1 -> Release 2 jump, which ends at Release 2's start (a failure
    injected into Piston Cycle 1's Release 2): the same member wherever it stopped, and said."""
    from dataclasses import replace

    from wheelchair_ros.commands.solve import format_result
    from wheelchair_ros.model import stroke
    from wheelchair_ros.results import Status

    real, members = stroke.solve_release2, []
    for scale in (1e50, -3e20):
        failed = (lambda s: lambda *a, **k: replace(s(*a, **k), success=False, status=Status.NOT_CONVERGED,
                                                    message="stopped (injected)"))(_scaled(real, scale))
        monkeypatch.setattr(stroke, "solve_release2", failed)
        result = solve_stroke(params)
        r1 = result.phases["release1"]
        assert not result.success and "release2" in result.message
        members.append((r1.success, r1.events[0].time, r1.v0.tolist()))
        assert any("lock time chosen without the Release 1 -> Release 2 jump (Release 2 did not converge)" in n
                   for n in r1.notes), r1.notes
        assert any(n.startswith("Release 1: lock time chosen without") for n in result.notes)
        # the text output does not print where the failed solver stopped as if it were a result
        text = format_result(result)
        (line,) = [ln for ln in text.splitlines() if ln.startswith("release2 ")]
        assert "FAILED (not converged): end error" in line and "where the solver stopped: v0" in line, line
        assert "Release 2 did not converge, so this is not a result" in text
    assert members[0][0] and members[0] == members[1], members
    monkeypatch.setattr(stroke, "solve_release2", real)
    assert not any("chosen without" in n for n in solve_stroke(params).phases["release1"].notes)
