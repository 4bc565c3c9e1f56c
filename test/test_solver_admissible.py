"""The admissible Release 1 lock rule (docs/modelling-choices.md#lock-rule, issue 15 item 4).

A lock must follow a return inside the elbow limit by ``lock_margin_deg`` (0.5 deg: the elbow-angle
noise of one frame under the project's marker noise), and forward simulation with event detection
from the member's own start state must reproduce it to 1e-8 rad.  The family's edge (the rule of
``lock_margin_deg: null``) is refused and reported.
"""

import math
import pathlib

import numpy as np
import pytest

from wheelchair_ros.model.bvp import simulate_with_limit
from wheelchair_ros.model.clinical import LOCK_MARGIN_DEG, StrokeParameterError, elbow_angle
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke
from wheelchair_ros.results import Status

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def systems(params):
    return build_systems(params)


@pytest.fixture(scope="module")
def strokes(params, systems):
    """Piston Cycle 1 under the edge rule (null) and the admissible rule at 0.5 and 1.0 deg."""
    return {m: solve_stroke(params.with_values(lock_margin_deg=m), systems=systems) for m in (None, 0.5, 1.0)}


def _inside_excursion_deg(r1, n=20001):
    """Largest return inside the limit (deg) before the lock, from the phase's dense output sampled
    uniformly (independent of the rule's own per-step sampling)."""
    t = np.linspace(0.0, r1.events[0].time, n)
    y = r1.arcs[0].flow.sample(t)                       # the free arc, up to the lock
    elbow = np.degrees(elbow_angle(y[:, 0], y[:, 1]))
    assert np.degrees(elbow_angle(*r1.q0)) == pytest.approx(162.393, abs=1e-3)   # starts past the limit
    return 160.0 - elbow.min()


def test_margin_is_the_elbow_noise_of_one_frame(params):
    """LOCK_MARGIN_DEG is argued a priori from marker noise, not fitted: the elbow angle of three
    markers (shoulder, elbow, wrist) with 1 mm RMS noise per coordinate (the synth default) on the
    thesis's 0.275 / 0.253 m segments at a 160 deg elbow has a standard deviation of
    sigma * sqrt(2/L1^2 + 2/L2^2 + 2 cos(20 deg)/(L1 L2)) = 0.527 deg (first order); a Monte Carlo
    draw agrees, and the margin is that figure to one significant digit."""
    L1, L2, sigma = 0.275, 0.253, 0.001
    closed = math.degrees(sigma * math.sqrt(2 / L1 ** 2 + 2 / L2 ** 2 + 2 * math.cos(math.radians(20)) / (L1 * L2)))
    rng = np.random.default_rng(7)
    n = 200_000
    shoulder = np.zeros(2)
    elbow = np.array([L1, 0.0])
    wrist = elbow + L2 * np.array([math.cos(math.radians(20)), math.sin(math.radians(20))])
    S, E, W = (p + rng.normal(0.0, sigma, (n, 2)) for p in (shoulder, elbow, wrist))
    a, b = S - E, W - E
    ang = np.degrees(np.arccos(np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)))
    assert np.mean(ang) == pytest.approx(160.0, abs=0.01)
    assert np.std(ang) == pytest.approx(closed, rel=0.01)      # 200 000 draws: sampling error 0.16 %
    assert closed == pytest.approx(0.527, abs=1e-3)
    assert abs(LOCK_MARGIN_DEG - closed) < 0.05                 # 0.5 deg: 0.027 deg below the SD


def test_edge_is_refused_and_reported(strokes, params, systems):
    """The edge rule's member (lock about 0.0172 s, approach speed ~5e-4 rad/s) is not reproduced by
    forward simulation; the admissible rule reports it with both findings and does not choose it."""
    old = strokes[None]
    assert old.success and old.phases["release1"].on_family_edge
    r1 = old.phases["release1"]
    S = systems
    arcs, events = simulate_with_limit(S.arm_c, S.locked_c, S.limit, r1.q0, r1.v0, r1.duration,
                                       policy="arm_from_inside")
    miss = np.max(np.abs(arcs[-1].flow.y[-1, :2] - r1.qf))
    assert events == []
    assert miss > 0.5                                          # 0.962 rad (2026-12-17)
    assert _inside_excursion_deg(r1) < 1e-3                    # far below any margin
    new = strokes[0.5]
    assert new.success and new.lock_time > old.lock_time + 0.005
    note = next(n for n in new.phases["release1"].notes if "family's edge" in n)
    assert f"lock at {old.lock_time:.5f} s" in note and "inadmissible" in note
    assert "0.5 deg margin (lock_margin_deg)" in note and "no lock event" in note and "0.962 rad" in note
    # fixing the edge's lock time explicitly is refused with the same reason
    fixed = solve_stroke(params.with_values(lock_time_s=old.lock_time), systems=systems)
    assert not fixed.success and fixed.status is Status.PART_FAILED
    assert fixed.phases["release1"].status is Status.INADMISSIBLE
    assert "lock_margin_deg" in fixed.message


@pytest.mark.parametrize("margin", [0.5, 1.0])
def test_chosen_member_returns_by_the_margin_and_is_reproduced(strokes, systems, margin):
    r = strokes[margin]
    r1 = r.phases["release1"]
    assert r.success and f"margin {margin:g} deg" in r1.rule and "margin's boundary" in r1.rule
    excursion = _inside_excursion_deg(r1)
    # the boundary is located to 1e-5 of the phase and stepped 1e-4 inside: achieved 0.0015 / 0.0023 deg over
    assert margin <= excursion < margin + 0.01
    S = systems
    arcs, events = simulate_with_limit(S.arm_c, S.locked_c, S.limit, r1.q0, r1.v0, r1.duration,
                                       policy="arm_from_inside")
    assert [e.kind for e in events] == ["lock"]
    assert events[0].time == pytest.approx(r1.events[0].time, abs=1e-9)
    assert np.max(np.abs(arcs[-1].flow.y[-1, :2] - r1.qf)) < 1e-8


def test_sensitivity_to_the_margin(strokes):
    """A wider margin locks later and costs a little more; regression baselines (2026-12-17):
    lock 0.01717 / 0.02687 / 0.03176 s, muscle 39.6903 / 39.6982 / 39.7061 J."""
    t = [strokes[m].lock_time for m in (None, 0.5, 1.0)]
    muscle = [strokes[m].ledger.muscle_energy for m in (None, 0.5, 1.0)]
    assert t == sorted(t) and muscle == sorted(muscle)
    assert muscle[2] - muscle[0] < 0.05                        # achieved 0.016 J: the choice barely moves the cost
    assert t[1] == pytest.approx(0.02687, abs=2e-4) and t[2] == pytest.approx(0.03176, abs=2e-4)
    for r in strokes.values():
        assert abs(r.ledger.balance_residual) < 1e-6


def test_no_admissible_member_says_so(params, systems):
    """A margin no member reaches: success False, PART_FAILED, the reason names the margin."""
    r = solve_stroke(params.with_values(lock_margin_deg=60.0), systems=systems)
    assert not r.success and r.status is Status.PART_FAILED and r.ledger is None
    assert r.phases["release1"].status is Status.INADMISSIBLE
    assert "no admissible lock time" in r.message and "60 deg margin (lock_margin_deg)" in r.message


def test_bad_margin_names_the_option(params):
    with pytest.raises(StrokeParameterError, match="lock_margin_deg"):
        solve_stroke(params.with_values(lock_margin_deg=-1.0))
    with pytest.raises(StrokeParameterError, match="lock_margin_deg.*must be a number"):
        solve_stroke(params.with_values(lock_margin_deg="wide"))


class _Fake:
    """A polished member as _parabola_vertex reads it: its cost (value) and a solution its jumps
    are computed from (here the lock time itself)."""

    def __init__(self, t, cost):
        self.solution, self.value = t, cost(t)


def _vertex(cost, jumps, c=0.30, h=1e-3):
    from wheelchair_ros.model.stroke import _parabola_vertex
    return _parabola_vertex(lambda t: _Fake(t, cost), cost, c, (c - h, c + h), jumps)


def test_parabola_vertex_against_closed_forms():
    """The interior refinement's parabolic step (stroke._parabola_vertex) on costs whose minimum is
    known: a parabola's vertex to round-off (measured 4.4e-14 s); with a cubic term (the minimum of
    a (t - m)^2 + k (t - m)^3 at m) off by less than the stated first-order bound h^2 f3 / (6 f2)
    (f2 = 2a, f3 = 6k: 2.5e-7 s at h = 1e-3 s; measured 1.3e-7 s); a kink (a jump changing sign inside the
    bracket) or a minimum outside the bracket gives None (the caller's Brent search)."""
    m = 0.3004
    v = _vertex(lambda t: 2.0 * (t - m) ** 2 + 7.0, lambda t: (2.0 * (t - m) ** 2 + 7.0,))
    assert v == pytest.approx(m, abs=1e-12)     # round-off: eps |f| / (f2 h) = 4e-13 s
    k, a, h = 1.0, 2.0, 1e-3
    v = _vertex(lambda t: a * (t - m) ** 2 + k * (t - m) ** 3 + 7.0, lambda t: (1.0,), h=h)
    assert abs(v - m) < h ** 2 * (6.0 * k) / (6.0 * 2.0 * a)
    assert _vertex(lambda t: abs(t - m) + (t - m) ** 2, lambda t: (t - m,)) is None     # the kink of |jump|
    assert _vertex(lambda t: (t - 0.35) ** 2, lambda t: (1.0,)) is None                 # minimum beyond the bracket


def test_parabolic_refinement_agrees_with_brent(params, systems, monkeypatch):
    """At a 180 deg elbow limit (Release 1 starts inside it: an interior minimum on polished
    members) the parabolic step and the bounded Brent search it replaces (xatol 1e-9 of the phase)
    choose the same member: cost equal to 1e-11 J (measured 7e-15 J; the polished cost is smooth to
    1e-14 J), lock time to 1e-8 s (measured 2.5e-9 s: the vertex's cubic term and the Brent
    tolerance, 1.7e-10 s)."""
    from wheelchair_ros.model import stroke

    p = params.with_values(elbow_limit_deg=180.0)
    S = build_systems(p)
    fast = solve_stroke(p, systems=S)
    assert "interior minimum (refined on polished members)" in fast.phases["release1"].rule
    monkeypatch.setattr(stroke, "_parabola_vertex", lambda *args: None)
    brent = solve_stroke(p, systems=S)
    assert fast.ledger.muscle_energy == pytest.approx(brent.ledger.muscle_energy, abs=1e-11)
    assert fast.lock_time == pytest.approx(brent.lock_time, abs=1e-8)


def test_edge_judged_from_its_search_member_agrees_with_the_polished_edge(strokes, params, systems):
    """The note's edge refusal comes from the edge's search member when it falls short of the
    margin (no polish: stroke._edge_refusal); polishing it and judging it in full finds the same:
    no lock event in forward simulation, the same miss to the note's three digits."""
    from wheelchair_ros.model.stroke import _not_admissible, _not_reproduced

    S = systems
    old = strokes[None].phases["release1"]                  # the polished edge (the old rule chooses it)
    full = _not_admissible(S, old, 0.5)
    note = next(n for n in strokes[0.5].phases["release1"].notes if "family's edge" in n)
    assert "0.5 deg margin" in full and full in note        # the margin's finding, word for word
    assert _not_reproduced(S, old) in note                  # and forward simulation's: no lock event, 0.962 rad


def test_events_only_reproduction_ignores_the_end_miss(strokes, systems):
    """``events_only``: one lock is enough, whatever the end miss (a search member's start state is
    known to the search tolerance only); the full check refuses the same state by its miss."""
    from dataclasses import replace

    from wheelchair_ros.model.stroke import _not_reproduced

    r1 = strokes[0.5].phases["release1"]
    assert _not_reproduced(systems, r1) == ""                     # the chosen member is reproduced
    nudged = replace(r1, v0=r1.v0 + 1e-6)                         # a start state off by a search tolerance
    assert "rad from the end configuration" in _not_reproduced(systems, nudged)
    assert _not_reproduced(systems, nudged, events_only=True) == ""
