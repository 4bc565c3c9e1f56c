"""Optimiser mode of the motion-space search (thesis 10.2): the cheapest stroke under limits.

Thesis 10.2 proposes a limit on the impact loss an athlete can absorb, ranges wider than the
experimental ones of 9.4, and the full stroke space.  :func:`optimise` searches a box of any of the
search axes (:data:`wheelchair_ros.model.search.AXIS_NAMES`, SI) for the point of least objective
(:class:`~wheelchair_ros.model.search.Objective`, muscle energy per metre by default) that keeps
the :class:`~wheelchair_ros.model.search.Limits` and solves::

    from wheelchair_ros.model.optimise import optimise
    res = optimise(space, limits=Limits(max_impact_loss_J=2.271), warm_start=grid, seed=0)
    res.x, res.outcome.cost_J_per_m, res.active, res.local_check.worse, res.path

How (docs/search_optimise.md):

* **Global stage**: ``scipy.optimize.differential_evolution`` over the unit cube of the axes'
  ``(low, high)`` bounds (each axis scaled to [0, 1], so one step size suits seconds and
  radians), seeded (``rng=seed``), one evaluation at a time in a fixed order, so the same seed gives
  the same path bit for bit.  The limits are a ``NonlinearConstraint`` (Lampinen's rule: a
  feasible point beats an infeasible one, two infeasible points compare by their violations).
  A point that does not solve (unreachable rim, not converged, invalid) is infeasible:
  its constraint values are :data:`FAILED_VIOLATION` on every limit plus a "solved" constraint
  of 1 (+ the unreachable miss in metres, so DE is led back toward the rim), and its objective
  is :data:`PENALTY`.
* **Initial population**: the best feasible points of a ``warm_start`` grid/sample result
  (:class:`~wheelchair_ros.model.search.SearchResult`; axes it did not vary take its base
  parameters' values) that lie inside the box, then a scrambled Sobol fill (seeded) up to
  ``popsize * len(axes)`` members.
* **Polish**: SLSQP (``scipy.optimize.minimize``) from DE's best, honouring the bounds and the
  constraints as inequalities, with finite differences of :data:`POLISH_STEP` of each axis's
  range (the solver's noise, ~5e-10 J, is far below what such a step resolves).  DE's own
  ``polish=True`` would use trust-constr, but scipy accepts its result without checking the
  constraints (it only then marks the result unsuccessful), so the polish runs outside DE and is
  kept only when the polished point solves, is feasible and costs less.
* **Continuation**: every evaluation starts from the solution of the nearest solved, balanced
  point so far (unit-cube distance), the path's analogue of the grid's serpentine order;
  evaluations are cached by their exact values, so DE's objective and constraint calls solve a
  point once.
* **Balance rule**: the engine's (docs/search.md#outcomes): a continued stroke whose ledger does not
  balance is solved again from no guess, and is not_converged (infeasible) if it still does not.
* **Compass refinement**: from the best feasible point, step +-1 % of each axis's range to the
  cheapest feasible step that costs less, until none does (at most ``refine`` moves).  SLSQP's
  finite differences break down where the optimum touches a kink (the rim's reach, where a step
  is unreachable, or a limit); the compass needs no derivatives and only compares feasible
  strokes, so it ends where the local check's axis steps all cost more.
* **Local check** (:func:`local_check`): +-1 % of each axis's range about the optimum (and a few
  seeded random directions of the same unit-cube length); every feasible perturbation must cost
  more, and the ones that do not are reported.

The result is frozen (:class:`OptimiseResult`, ``success``/``status``/``message`` as in
:mod:`wheelchair_ros.results`).  Cancel is cooperative: ``cancel()`` is polled before every
evaluation; a cancelled run returns the best feasible point found so far with status CANCELLED.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution, minimize
from scipy.stats import qmc

from wheelchair_ros.model.clinical import StrokeParameterError
from wheelchair_ros.model.search import (REBUILD_AXES, Limits, Objective, PointOutcome, Progress, SearchError,
                                         SearchResult, SearchSpace, evaluate_point)
from wheelchair_ros.model.stroke import build_systems
from wheelchair_ros.results import Result, Status

__all__ = ["optimise", "local_check", "reach_margin", "OptimiseResult", "PathPoint", "ActiveLimit", "LocalCheck", "Perturbation",
           "PENALTY", "FAILED_VIOLATION", "POLISH_STEP", "CHECK_STEP", "ACTIVE_TOLERANCE"]

PENALTY = 1.0e6
"""Objective of a point that did not solve: far above any stroke's cost (Table 9.2: 9-40 J/m, J)."""
FAILED_VIOLATION = 1.0e3
"""Constraint violation of a point that did not solve, on every limit (above any solved stroke's
violation in J or rad), so that any solved point beats it under Lampinen's rule."""
POLISH_STEP = 1.0e-3
"""SLSQP's finite-difference step, as a fraction of each axis's range."""
CHECK_STEP = 0.01
"""The local check's perturbation, as a fraction of each axis's range (issue 15: "1 %")."""
ACTIVE_TOLERANCE = 0.005
"""A limit is active when the optimum's margin to it is within this fraction of the limit's
magnitude (an axis bound: within this fraction of the axis's range)."""

_LIMITS = (("max_impact_loss_J", "impact_loss_J", +1.0),
           ("min_elbow_angle", "min_elbow_angle", -1.0),
           ("max_shoulder_extension", "max_shoulder_extension", +1.0))
"""(Limits field, PointOutcome field, sign): the constraint is sign * (value - limit) <= 0."""


class _Cancelled(Exception):
    """Raised inside the objective when ``cancel()`` says stop (caught by :func:`optimise`)."""


@dataclass(frozen=True)
class PathPoint:
    """One evaluated point of the optimiser's path, in evaluation order (``order`` from 0).

    ``stage`` is "init" (DE's initial population), "evolve", "polish", "refine" or "check" (a point is
    recorded once, when first evaluated: later calls hit the cache); ``guess_from`` is the
    ``order`` of the point whose solution was the first guess (-1 = none, or solved again from
    no guess because the continued solution did not balance: the engine's balance rule);
    ``balance_residual_J`` is the ledger's (NaN when not solved)."""

    order: int
    stage: str
    x: dict[str, float]
    objective: float
    feasible: bool
    kind: str
    violations: tuple[str, ...]
    guess_from: int
    balance_residual_J: float


@dataclass(frozen=True)
class ActiveLimit:
    """A limit at the optimum: its value there, the limit, the margin (>= 0 inside) and whether
    the margin lies within ``tolerance`` (same unit as the limit).  The limits are the
    :class:`~wheelchair_ros.model.search.Limits` given, "reachability" (value and margin: how far
    inside the arm's reach the contact and release rim points lie, m; :func:`reach_margin`) and
    each axis's low and high bound."""

    name: str
    value: float
    limit: float
    margin: float
    tolerance: float
    active: bool


@dataclass(frozen=True)
class Perturbation:
    """One perturbed point of the local check: the step (SI, per axis), its outcome's objective,
    feasibility and the objective change from the optimum (``delta`` > 0: costs more)."""

    step: dict[str, float]
    objective: float
    feasible: bool
    kind: str
    violations: tuple[str, ...]
    delta: float


@dataclass(frozen=True)
class LocalCheck(Result):
    """The local-optimality check: success when every feasible perturbation costs more.
    ``worse`` counts the feasible perturbations that cost more; ``not_worse`` lists the others;
    ``skipped`` names the steps left out because they leave the box."""

    success: bool
    status: Status
    message: str
    step: dict[str, float]
    perturbations: tuple[Perturbation, ...]
    not_worse: tuple[Perturbation, ...]
    skipped: tuple[str, ...]


@dataclass(frozen=True)
class OptimiseResult(Result):
    """The optimiser's result.  ``success`` when a feasible optimum was found (the local check's
    verdict is in ``local_check``, not in ``success``).

    ``x``: the optimum (axis name -> SI); ``outcome``: its PointOutcome (with the StrokeResult);
    ``path``: every evaluation in order; ``active``: each limit and each axis bound at the optimum
    (:class:`ActiveLimit`); ``nit``: DE generations (+ SLSQP iterations); ``nfev``: objective
    calls (DE + polish, cache hits included); ``strokes``: strokes actually solved;
    ``stages``: a line per stage (DE, polish) saying what it found."""

    success: bool
    status: Status
    message: str
    x: dict[str, float]
    outcome: PointOutcome | None
    path: tuple[PathPoint, ...]
    active: tuple[ActiveLimit, ...]
    local_check: LocalCheck | None
    nit: int
    nfev: int
    strokes: int
    seed: int
    warm_points: int
    stages: tuple[str, ...] = field(default=())

    @property
    def active_limits(self) -> tuple[str, ...]:
        """Names of the active constraints and bounds."""
        return tuple(a.name for a in self.active if a.active)


def _bounds(space: SearchSpace) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    names, lo, hi = [], [], []
    for ax in space.axes:
        if len(ax.values) != 2 or not float(ax.values[0]) < float(ax.values[1]):
            raise SearchError(f"optimise: axis {ax.name} = {tuple(ax.values)!r}: the optimiser needs (low, high) "
                              f"bounds with low < high; give the axis as a range NAME=MIN:MAX")
        names.append(ax.name)
        lo.append(float(ax.values[0]))
        hi.append(float(ax.values[1]))
    if not names:
        raise SearchError("optimise: the space has no axes; give at least one --vary NAME=MIN:MAX")
    return tuple(names), np.array(lo), np.array(hi)


class _Evaluator:
    """Evaluations on the unit cube: cached by exact values, continued from the nearest solved
    point, recorded in order as the path."""

    def __init__(self, space, names, lo, hi, objective, limits, progress, cancel, total):
        self.space, self.names, self.lo, self.hi = space, names, lo, hi
        self.objective, self.limits, self.progress, self.cancel = objective, limits, progress, cancel
        self.total, self.start = total, time.monotonic()
        self.cache: dict[tuple[float, ...], tuple[PointOutcome, int]] = {}
        self.solved_u: list[np.ndarray] = []
        self.solved: list[tuple[PointOutcome, int]] = []
        self.path: list[PathPoint] = []
        self.stage = "evolve"
        self.init_keys: set[tuple[float, ...]] = set()
        self.failures = 0
        self.strokes = 0
        self.best: tuple[float, int] = (math.inf, -1)
        self.active_limits = [(lf, of, s) for lf, of, s in _LIMITS if getattr(limits, lf) is not None]
        self.rebuild = tuple(n for n in names if n in REBUILD_AXES)
        self.systems: dict[tuple[float, ...], object] = {}

    def systems_for(self, values: dict[str, float]):
        """The solver's systems for ``values``, built once per value of the rebuilding axes (None
        when they cannot be built: evaluate_point then reports the point)."""
        key = tuple(values[n] for n in self.rebuild)
        if key not in self.systems:
            try:
                self.systems[key] = build_systems(*self.space.parameters(values))
            except StrokeParameterError:
                self.systems[key] = None
        return self.systems[key]

    def values(self, u: np.ndarray) -> dict[str, float]:
        x = self.lo + np.clip(u, 0.0, 1.0) * (self.hi - self.lo)
        return {n: float(v) for n, v in zip(self.names, x)}

    def __call__(self, u) -> PointOutcome:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = tuple(float(v) for v in u)
        hit = self.cache.get(key)
        if hit is not None:
            return hit[0]
        if self.cancel is not None and self.cancel():
            raise _Cancelled()
        guess, guess_from = None, -1
        if self.solved:
            d = np.linalg.norm(np.asarray(self.solved_u) - u, axis=1)
            j = int(np.argmin(d))
            guess, guess_from = self.solved[j][0].result, self.solved[j][1]
        values = self.values(u)
        out = evaluate_point(self.space, values, objective=self.objective, limits=self.limits, guess=guess,
                             systems=self.systems_for(values), keep_result=True)
        guess_from = -1 if out.restarted else guess_from
        self.strokes += 2 if out.restarted else 1
        order = len(self.path)
        self.cache[key] = (out, order)
        if out.kind == "solved":        # balanced (the engine's balance rule): it may seed the next ones
            self.solved_u.append(u)
            self.solved.append((out, order))
        else:
            self.failures += 1
        if out.feasible and out.objective < self.best[0]:
            self.best = (out.objective, order)
        stage = "init" if key in self.init_keys else self.stage
        self.path.append(PathPoint(order, stage, dict(out.values), float(out.objective), bool(out.feasible),
                                   out.kind, tuple(out.violations), guess_from, float(out.balance_residual_J)))
        if self.progress is not None:
            self.progress(Progress(done=len(self.path), total=max(self.total, len(self.path)), failures=self.failures,
                                   best_objective=self.best[0], best_index=self.best[1],
                                   elapsed_s=time.monotonic() - self.start))
        return out

    def fun(self, u) -> float:
        out = self(u)
        return float(out.objective) if out.kind == "solved" else PENALTY

    def constraints(self, u) -> np.ndarray:
        """g(u) <= 0 when feasible: the limits (J, rad), then "solved" (balanced: the engine's rule)."""
        out = self(u)
        if out.kind != "solved":
            miss = out.unreachable_by_m if out.kind == "unreachable" and math.isfinite(out.unreachable_by_m) else 0.0
            return np.array([FAILED_VIOLATION] * len(self.active_limits) + [1.0 + miss])
        g = [s * (float(getattr(out, of)) - float(getattr(self.limits, lf))) for lf, of, s in self.active_limits]
        return np.array(g + [0.0])


def _within(o: PointOutcome, limits: Limits) -> bool:
    """A solved outcome keeps ``limits`` (judged again: the warm start may have had others)."""
    return all(lim is None or sign * (float(getattr(o, of)) - lim) <= 0.0
               for lf, of, sign in _LIMITS for lim in (getattr(limits, lf),))


def _warm_points(warm: SearchResult | None, limits: Limits, names, lo, hi, count: int) -> np.ndarray:
    """Unit-cube points of the ``count`` best outcomes of ``warm`` (its objective, lowest first)
    that solved, keep ``limits`` and lie inside the box; an axis ``warm`` did not vary takes its
    value in ``warm``'s base parameters (``SearchSpace.all_values``)."""
    if warm is None:
        return np.empty((0, len(names)))
    rows = []
    for o in sorted((o for o in warm.outcomes if o.kind == "solved" and _within(o, limits)),
                    key=lambda o: (o.objective, o.index)):
        every = warm.space.all_values(o.values)
        x = [o.values.get(n, every[n]) for n in names]
        if not all(math.isfinite(v) for v in x):
            continue
        u = (np.array(x, dtype=float) - lo) / (hi - lo)
        if np.all(u >= -1e-12) and np.all(u <= 1.0 + 1e-12):
            rows.append(np.clip(u, 0.0, 1.0))
        if len(rows) == count:
            break
    return np.array(rows).reshape(-1, len(names))


def _initial_population(warm_u: np.ndarray, n: int, size: int, seed: int) -> np.ndarray:
    """Warm points first, then a scrambled Sobol fill (seeded): the first members of the
    2**m-point sequence (m the smallest with 2**m >= the members needed), up to ``size``."""
    need = max(size - len(warm_u), 0)
    fill = qmc.Sobol(d=n, scramble=True, rng=np.random.default_rng(seed)).random_base2(
        max(int(math.ceil(math.log2(max(need, 1)))), 0))[:need]
    return np.vstack([warm_u, fill])[:size]


def reach_margin(result) -> float:
    """How far (m) the optimum's pushrim points at contact and release lie inside the arm's
    reachable annulus |L1 - L2| <= r <= L1 + L2 (the push chain's reachability,
    docs/modelling-choices.md#push-chain): the smallest of the four margins."""
    bc, S = result.boundaries, result.systems
    L1, L2 = S.arm.config.segments[0].length, S.arm.config.segments[1].length
    rp = S.config.wheel.pushrim_radius
    margins = []
    for th in (bc.contact[2], bc.release[2]):
        r = math.hypot(bc.hub_distance * math.cos(bc.hub_angle) - rp * math.cos(th),
                       bc.hub_distance * math.sin(bc.hub_angle) - rp * math.sin(th))
        margins += [L1 + L2 - r, r - abs(L1 - L2)]
    return float(min(margins))


def _active(space_names, lo, hi, x: dict[str, float], outcome: PointOutcome, limits: Limits,
            tolerance: float) -> tuple[ActiveLimit, ...]:
    rows = []
    if outcome.result is not None:   # reachability: the tolerance is a fraction of the arm's reach
        S = outcome.result.systems
        reach = S.arm.config.segments[0].length + S.arm.config.segments[1].length
        margin = reach_margin(outcome.result)
        rows.append(ActiveLimit("reachability", margin, 0.0, margin, tolerance * reach, margin <= tolerance * reach))
    for lf, of, sign in _LIMITS:
        lim = getattr(limits, lf)
        if lim is None:
            continue
        value = float(getattr(outcome, of))
        margin = -sign * (value - lim)
        tol = tolerance * max(abs(lim), 1e-12)
        rows.append(ActiveLimit(lf, value, float(lim), margin, tol, abs(margin) <= tol))
    for n, a, b in zip(space_names, lo, hi):
        tol = float(tolerance * (b - a))
        for side, bound, margin in (("low", a, x[n] - a), ("high", b, b - x[n])):
            rows.append(ActiveLimit(f"{n} {side} bound", x[n], float(bound), float(margin), tol,
                                    bool(abs(margin) <= tol)))
    return tuple(rows)


def local_check(space: SearchSpace, x: Mapping[str, float], *, objective: Objective = Objective(),
                limits: Limits = Limits(), step: float = CHECK_STEP, random_directions: int = 0, seed: int = 0,
                guess=None, reference: PointOutcome | None = None, evaluate=None) -> LocalCheck:
    """Evaluate ``x`` +- ``step`` of each axis's range (and ``random_directions`` seeded random
    directions of the same unit-cube length); every feasible perturbation must cost more than
    ``x``.  Steps that leave the axes' bounds are skipped (and named).  ``evaluate`` (values ->
    PointOutcome) replaces a plain :func:`evaluate_point` from ``guess`` (the optimiser passes
    its cached, continued evaluator)."""
    names, lo, hi = _bounds(space)
    span = hi - lo
    x0 = np.array([float(x[n]) for n in names])
    if evaluate is None:
        def evaluate(values):
            return evaluate_point(space, values, objective=objective, limits=limits, guess=guess)
    ref = reference if reference is not None else evaluate(dict(zip(names, map(float, x0))))
    if not (ref.kind == "solved" and ref.feasible):
        return LocalCheck(False, Status.INADMISSIBLE, f"the point itself is not feasible ({ref.kind}; "
                          f"{'; '.join(ref.violations) or ref.message})", {}, (), (), ())
    dirs: list[tuple[str, np.ndarray]] = []
    for i, n in enumerate(names):
        for sgn in (+1.0, -1.0):
            d = np.zeros(len(names))
            d[i] = sgn * step
            dirs.append((f"{n} {'+' if sgn > 0 else '-'}{step:g} of range", d))
    rng = np.random.default_rng(seed)
    for k in range(random_directions):
        d = rng.normal(size=len(names))
        dirs.append((f"random direction {k}", step * d / np.linalg.norm(d)))
    perturbations, not_worse, skipped = [], [], []
    for label, d in dirs:
        xs = x0 + d * span
        if np.any(xs < lo - 1e-12) or np.any(xs > hi + 1e-12):
            skipped.append(label)
            continue
        out = evaluate(dict(zip(names, map(float, xs))))
        ok = out.kind == "solved"
        delta = float(out.objective) - float(ref.objective) if ok else math.nan
        p = Perturbation({n: float(v) for n, v in zip(names, d * span)}, float(out.objective), bool(out.feasible),
                         out.kind, tuple(out.violations), delta)
        perturbations.append(p)
        if out.feasible and not delta > 0.0:
            not_worse.append(p)
    feasible = [p for p in perturbations if p.feasible]
    if not_worse:
        msg = (f"{len(not_worse)} of {len(feasible)} feasible perturbations (step {step:g} of each range) do not "
               f"cost more: not shown to be a local optimum")
        return LocalCheck(False, Status.NOT_CONVERGED, msg, dict(zip(names, map(float, step * span))),
                          tuple(perturbations), tuple(not_worse), tuple(skipped))
    msg = (f"all {len(feasible)} feasible perturbations (step {step:g} of each range) cost more"
           f"; {len(perturbations) - len(feasible)} infeasible, {len(skipped)} outside the box")
    return LocalCheck(True, Status.SUCCESS, msg, dict(zip(names, map(float, step * span))), tuple(perturbations),
                      (), tuple(skipped))


def _compass(ev: _Evaluator, u: np.ndarray, step: float, max_moves: int) -> tuple[np.ndarray, int]:
    """Compass search on the unit cube: from ``u``, evaluate +-``step`` along each axis and move
    to the cheapest feasible step that costs less; stop when none does (then every feasible
    axis step of the local check costs more) or after ``max_moves`` moves."""
    moves = 0
    while moves < max_moves:
        here = ev(u).objective
        better = []
        for i in range(len(u)):
            for sign in (1.0, -1.0):
                v = u.copy()
                v[i] += sign * step
                if 0.0 <= v[i] <= 1.0:
                    o = ev(v)
                    if o.feasible and o.objective < here:
                        better.append((o.objective, i, sign, v))
        if not better:
            break
        u = min(better, key=lambda b: b[:3])[3]
        moves += 1
    return u, moves


def optimise(space: SearchSpace, *, objective: Objective = Objective(), limits: Limits = Limits(), seed: int = 0,
             maxiter: int = 30, popsize: int = 10, warm_start: SearchResult | None = None, polish: bool = True,
             polish_maxiter: int = 20, refine: int = 50, check: bool = True, random_directions: int = 4, tol: float = 1e-3,
             active_tolerance: float = ACTIVE_TOLERANCE,
             progress: Callable[[Progress], None] | None = None,
             cancel: Callable[[], bool] | None = None) -> OptimiseResult:
    """The cheapest stroke in ``space``'s box under ``limits`` (module docstring).

    ``space.axes`` each give ``(low, high)`` (SI); ``space.base`` the other parameters.
    ``maxiter``/``popsize``/``tol`` are DE's (population = ``popsize * len(axes)``); ``polish``
    runs SLSQP afterwards (``polish_maxiter`` iterations); ``refine`` bounds the compass
    refinement's moves from the best feasible point (0: none); ``check`` runs :func:`local_check` at
    the optimum with ``random_directions`` extra directions.  ``progress`` receives a
    :class:`~wheelchair_ros.model.search.Progress` after every evaluation (``total`` is the
    budget estimate ``(maxiter + 1) * population``, raised when exceeded)."""
    names, lo, hi = _bounds(space)
    n = len(names)
    size = max(popsize * n, 5)
    ev = _Evaluator(space, names, lo, hi, objective, limits, progress, cancel, (maxiter + 1) * size)
    warm_u = _warm_points(warm_start, limits, names, lo, hi, size // 2)
    init = _initial_population(warm_u, n, size, seed)
    ev.init_keys = {tuple(float(v) for v in row) for row in init}
    ev.stage = "evolve"
    constraint = NonlinearConstraint(ev.constraints, -np.inf, 0.0)
    stages: list[str] = []
    nit = nfev = 0
    cancelled = False
    best_u: np.ndarray | None = None

    try:
        de = differential_evolution(ev.fun, [(0.0, 1.0)] * n, constraints=(constraint,), init=init, rng=seed,
                                    maxiter=maxiter, popsize=popsize, tol=tol, polish=False, updating="immediate",
                                    workers=1)
        nit, nfev = int(de.nit), int(de.nfev)
        stages.append(f"differential evolution: {de.message} ({de.nit} generations, {de.nfev} calls)")
        best_u = np.clip(de.x, 0.0, 1.0)
        if polish and ev(best_u).feasible:
            ev.stage = "polish"
            cons = [{"type": "ineq", "fun": lambda u: -ev.constraints(u)}]
            pol = minimize(ev.fun, best_u, method="SLSQP", bounds=[(0.0, 1.0)] * n, constraints=cons,
                           options={"maxiter": polish_maxiter, "eps": POLISH_STEP, "ftol": 1e-9})
            nit += int(pol.get("nit", 0))
            nfev += int(pol.get("nfev", 0))
            pu = np.clip(pol.x, 0.0, 1.0)
            po, do = ev(pu), ev(best_u)
            if po.kind == "solved" and po.feasible and po.objective < do.objective:
                stages.append(f"SLSQP polish: {pol.message}; kept ({po.objective - do.objective:+.3g} on the objective)")
                best_u = pu
            else:
                stages.append(f"SLSQP polish: {pol.message}; not kept (its point is "
                              f"{'feasible' if po.feasible else 'infeasible'}, objective {po.objective:.6g} against "
                              f"{do.objective:.6g})")
        if refine > 0 and ev.best[1] >= 0:
            ev.stage = "refine"
            start = next(k for k, (o, order) in ev.cache.items() if order == ev.best[1])
            best_u, moves = _compass(ev, np.array(start), CHECK_STEP, refine)
            stages.append(f"compass refinement (+-{CHECK_STEP:g} of each range): {moves} move(s), "
                          f"{'stopped: no feasible axis step costs less' if moves < refine else 'move limit reached'}; "
                          f"objective {ev(best_u).objective:.6g}")
    except _Cancelled:
        cancelled = True
        stages.append(f"cancelled after {len(ev.path)} evaluations")
    # the reported optimum: the best feasible evaluation (DE's or the polish's best is one of them)
    feas = [(o.objective, order, key) for key, (o, order) in ev.cache.items() if o.feasible and o.kind == "solved"]
    if best_u is not None and ev(best_u).feasible:
        chosen = ev.cache[tuple(float(v) for v in best_u)]
        best_key = tuple(float(v) for v in best_u)
        if feas and min(feas)[0] < chosen[0].objective:
            stages.append(f"the best feasible evaluation (path order {min(feas)[1]}) is below the last stage's "
                          f"final point and is reported instead")
            best_key = min(feas)[2]
    elif feas:
        best_key = min(feas)[2]
    else:
        best_key = None
    path = tuple(ev.path)
    if best_key is None:
        status = Status.CANCELLED if cancelled else Status.NOT_CONVERGED
        msg = (f"no feasible point among {len(path)} evaluations "
               f"({ev.failures} did not solve)" + (" (cancelled)" if cancelled else ""))
        return OptimiseResult(False, status, msg, {}, None, path, (), None, nit, nfev, ev.strokes,
                              seed, len(warm_u), tuple(stages))
    outcome = ev.cache[best_key][0]
    x = ev.values(np.array(best_key))
    active = _active(names, lo, hi, x, outcome, limits, active_tolerance)
    lc = None
    if check and not cancelled:
        ev.stage = "check"
        lc = local_check(space, x, objective=objective, limits=limits, random_directions=random_directions,
                         seed=seed, reference=outcome, evaluate=lambda v: ev((np.array([v[k] for k in names]) - lo)
                                                                              / (hi - lo)))
    act = [a.name for a in active if a.active]
    where = f"{objective.kind} {outcome.objective:.6g} at path order {ev.cache[best_key][1]}"
    if cancelled:
        return OptimiseResult(False, Status.CANCELLED, f"cancelled; best feasible so far: {where}", x, outcome,
                              path, active, lc, nit, nfev, ev.strokes, seed, len(warm_u),
                              tuple(stages))
    msg = (f"optimum {where}; active: {', '.join(act) or 'none'}"
           + (f"; local check: {lc.message}" if lc is not None else ""))
    return OptimiseResult(True, Status.SUCCESS, msg, x, outcome, path, active, lc, nit, nfev,
                          ev.strokes, seed, len(warm_u), tuple(stages))
