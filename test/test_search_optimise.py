"""Optimiser mode of the search (wheelchair_ros.model.optimise, issue 15 item 1): seeded and
repeatable, the limits kept (checked by re-solving the optimum from scratch), warm-started from a
real grid search, the 1 % local check on a case whose answer is known from direct solves, cancel,
and refused input.  Small on purpose (2 axes, one generation): the closing-note run is not a test."""

import math
import pathlib

import pytest

from wheelchair_ros.model.optimise import local_check, optimise
from wheelchair_ros.model.search import Axis, Limits, Objective, SearchError, evaluate_point, make_space, run_search
from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke
from wheelchair_ros.results import Status

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"
RAD = math.radians


@pytest.fixture(scope="module")
def base():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def space(base):
    return make_space(base, [Axis("release1_time", (0.12, 0.22)), Axis("upper_arm_end_angle", (RAD(-40), RAD(-20)))],
                      max_points=4)


LIMITS = Limits(max_impact_loss_J=2.0)


@pytest.fixture(scope="module")
def warm(base):
    grid = make_space(base, [Axis("release1_time", (0.14, 0.16)), Axis("upper_arm_end_angle", (RAD(-31),))],
                      max_points=2)
    return run_search(grid, limits=LIMITS, backend="serial")


@pytest.fixture(scope="module")
def runs(space, warm):
    kw = dict(limits=LIMITS, seed=3, maxiter=1, popsize=2, warm_start=warm, polish_maxiter=1, refine=2, check=False)
    return optimise(space, **kw), optimise(space, **kw)


def test_same_seed_same_path_bit_for_bit(runs):
    a, b = runs
    assert a.success, a.message
    assert [(p.x, p.objective, p.feasible, p.guess_from) for p in a.path] == \
           [(p.x, p.objective, p.feasible, p.guess_from) for p in b.path]
    assert a.x == b.x and a.outcome.objective == b.outcome.objective
    # each point solved once (the cache answers repeats), twice when a continued stroke did not balance
    assert len(a.path) <= a.strokes <= 2 * len(a.path)
    assert all(abs(p.balance_residual_J) <= 1e-6 for p in a.path if p.feasible)


def test_warm_start_points_open_the_path(runs, warm):
    a = runs[0]
    solved = sorted((o for o in warm.outcomes if o.kind == "solved" and o.impact_loss_J <= 2.0),
                    key=lambda o: o.objective)
    assert a.warm_points == len(solved) >= 1
    first = a.path[0]
    assert first.stage == "init"
    for name in ("release1_time", "upper_arm_end_angle"):   # the warm point, through the unit-cube round trip
        assert first.x[name] == pytest.approx(solved[0].values[name], abs=1e-15)


def test_the_optimum_keeps_the_limits_when_solved_from_scratch(runs, base):
    a = runs[0]
    x = a.x
    r = solve_stroke(base.with_values(release1_time_s=x["release1_time"],
                                      upper_arm_end_deg=math.degrees(x["upper_arm_end_angle"])))
    assert r.success
    # a cold start differs from the continued solve by the solver's noise (measured 4.5e-10 J): margin 1e-8 J
    assert r.ledger.impact_loss <= LIMITS.max_impact_loss_J + 1e-8
    assert r.ledger.cost_per_metre == pytest.approx(a.outcome.cost_J_per_m, abs=1e-8)
    assert all(p.feasible == (p.kind == "solved" and not p.violations) for p in a.path)
    best_feasible = min(p.objective for p in a.path if p.feasible)
    assert a.outcome.objective == best_feasible
    lim = {al.name: al for al in a.active}["max_impact_loss_J"]
    assert lim.margin == pytest.approx(2.0 - a.outcome.impact_loss_J, abs=1e-15) and lim.margin >= 0.0


def test_local_check_on_a_slope_known_from_direct_solves(base):
    """Cost per metre falls with Release 1 time at Piston Cycle 1 (direct solves below), so with no
    limit the + step is cheaper (check fails, naming it); with an impact limit that the + step
    breaks (impact loss rises with t1), every feasible step costs more (check passes)."""
    one = make_space(base, [Axis("release1_time", (0.10, 0.25))], max_points=2)
    t, h = 0.175, 0.01 * 0.15
    direct = {s: solve_stroke(base.with_values(release1_time_s=t + s * h)).ledger for s in (-1, 0, 1)}
    assert direct[1].cost_per_metre < direct[0].cost_per_metre < direct[-1].cost_per_metre
    assert direct[1].impact_loss > direct[0].impact_loss
    solved = {}

    def scored(limits):          # one solve per point, scored under each check's limits
        def evaluate(values):
            key = values["release1_time"]
            if key not in solved:
                solved[key] = evaluate_point(one, values)
            return solved[key].scored(Objective(), limits)
        return evaluate

    free = local_check(one, {"release1_time": t}, evaluate=scored(Limits()))
    assert not free.success and free.status is Status.NOT_CONVERGED
    assert [p.step["release1_time"] for p in free.not_worse] == [pytest.approx(h, rel=1e-12)]
    for p in free.perturbations:     # the check's objectives are the direct solves' (noise 4.5e-10 J/m)
        s = 1 if p.step["release1_time"] > 0 else -1
        assert p.objective == pytest.approx(direct[s].cost_per_metre, abs=1e-8)
    cap = Limits(max_impact_loss_J=0.5 * (direct[0].impact_loss + direct[1].impact_loss))
    capped = local_check(one, {"release1_time": t}, limits=cap, evaluate=scored(cap))
    assert capped.success, capped.message
    assert [p.feasible for p in capped.perturbations] == [False, True]
    assert len(solved) == 3
    edge = local_check(one, {"release1_time": 0.25 - 0.5 * h}, evaluate=scored(Limits()))
    assert edge.skipped == ("release1_time +0.01 of range",) and len(edge.perturbations) == 1


def test_cancel_returns_the_best_so_far(space):
    calls = []
    res = optimise(space, limits=LIMITS, seed=0, maxiter=1, popsize=2, cancel=lambda: len(calls) > 2 or calls.append(1))
    assert res.status is Status.CANCELLED and not res.success
    assert len(res.path) == 3
    if res.outcome is not None:
        assert res.outcome.objective == min(p.objective for p in res.path if p.feasible)


def test_an_axis_without_bounds_is_refused(base):
    grid = make_space(base, [Axis("release1_time", (0.1, 0.15, 0.2))], max_points=3)
    with pytest.raises(SearchError, match=r"release1_time.*\(low, high\)"):
        optimise(grid)
