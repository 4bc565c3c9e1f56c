"""Motion-space search (thesis 9.4, 10.2): one engine for the CLI, the action and a cluster.

A :class:`SearchSpace` is the base stroke (:class:`~wheelchair_ros.model.clinical.StrokeParameters`)
plus the searched :class:`Axis` list.  Axis names are the ten clinical parameters'
(:data:`wheelchair_ros.analysis.clinical.FIELDS`, SI) and three model options (``lock_time``,
``pushrim_radius``, ``free_wheel_deceleration``); see :data:`AXIS_NAMES`, :data:`AXIS_UNITS`.

* A Cartesian grid of the axes' values (index row-major, the last axis fastest), or, with
  ``sample="sobol:N"`` / ``"lhs:N"``, N seeded low-discrepancy points (``scipy.stats.qmc``) between
  each axis's (low, high).
* The space is cut into :class:`Chunk` s fixed by the axes, never by the worker count: a grid has one
  chunk per value combination of the axes that rebuild the systems (:data:`REBUILD_AXES`: elbow
  limit, hub distance and angle, pushrim radius, free-wheel deceleration), so Table 9.2 (one elbow
  limit) is one chunk and Figure 9.12's volume one chunk per elbow slice.  Inside a chunk the
  points follow a serpentine path (docs/modelling-choices.md#first-guesses): each starts from a
  solved neighbour (the fastest axis first, the one before, then the one after; then the slower
  axes) or else from the last solved point of the chunk -- today's Table 9.2 path exactly; a point
  that fails with no first guess is solved once more from its neighbour after the chunk's other
  points (:func:`solve_chunk`).  A chunk
  that would hold more than :data:`MAX_CHUNK_POINTS` is sliced along its slowest axes.  Sampled
  points are cut into chunks of ``chunk_points`` in sample order; each point starts from the
  nearest solved point of its chunk (Euclidean in the axes scaled to [0, 1]).  A chunk never
  starts from another chunk's solution, so chunks can run anywhere in any order and the table is
  the same whatever the backend (docs/search.md).
* :func:`run_search` solves every chunk on a backend (:mod:`.search_backends`: serial, process pool,
  Dask) and keeps every point's :class:`PointOutcome` -- solved (ledger, characteristics), unreachable
  (by how much), not converged (residual, iterations), invalid (the parameter's message) or
  cancelled -- with its continuation order and first guess; the muscle/impact Pareto front and
  the best feasible points under the :class:`Objective` and :class:`Limits`.
* Resumable: with ``cache_dir`` every finished chunk is stored (:mod:`.search_cache`).

:func:`grid_search` (the Table 9.2 grid in degrees, used by tests and docs) is a thin wrapper.
"""

from __future__ import annotations

import heapq
import math
import time
import warnings
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from wheelchair_ros.analysis.clinical import FIELDS
from wheelchair_ros.errors import WheelchairError
from wheelchair_ros.model.clinical import StrokeParameterError, StrokeParameters, UnreachableRimError
from wheelchair_ros.model.ledger import BALANCE_TOLERANCE
from wheelchair_ros.model.stroke import StrokeResult, build_systems, solve_stroke
from wheelchair_ros.results import Result, Status

AXIS_NAMES = (*FIELDS, "lock_time", "pushrim_radius", "free_wheel_deceleration")
AXIS_UNITS = {"wheel_speed": "rad/s", "hub_distance": "m", "hub_angle": "rad", "cycle_time": "s",
              "recovery_time": "s", "wheel_contact_angle": "rad", "wheel_release_angle": "rad",
              "elbow_limit": "rad", "upper_arm_end_angle": "rad", "release1_time": "s", "lock_time": "s",
              "pushrim_radius": "m", "free_wheel_deceleration": "rad/s^2"}
_FIELD = {"wheel_speed": ("wheel_speed_deg_s", True), "hub_distance": ("hub_distance_m", False),
          "hub_angle": ("hub_angle_deg", True), "cycle_time": ("cycle_time_s", False),
          "recovery_time": ("recovery_time_s", False), "wheel_contact_angle": ("contact_angle_deg", True),
          "wheel_release_angle": ("release_angle_deg", True), "elbow_limit": ("elbow_limit_deg", True),
          "upper_arm_end_angle": ("upper_arm_end_deg", True), "release1_time": ("release1_time_s", False),
          "lock_time": ("lock_time_s", False), "pushrim_radius": ("pushrim_radius_m", False)}
"""Axis name -> (StrokeParameters field, stored in degrees)."""
REBUILD_AXES = frozenset({"elbow_limit", "hub_distance", "hub_angle", "pushrim_radius", "free_wheel_deceleration"})
"""Axes whose value changes the solver's systems (:func:`wheelchair_ros.model.stroke.build_systems`)."""
MAX_CHUNK_POINTS = 512
"""A grid chunk larger than this is sliced along its slowest non-rebuilding axes (Table 9.2: 63)."""
SAMPLE_CHUNK_POINTS = 32
"""Default number of sampled points per chunk (SearchSpace.chunk_points)."""
SAMPLERS = ("sobol", "lhs")
OBJECTIVES = ("cost_per_metre", "muscle_energy", "impact_loss", "weighted")
KINDS = ("solved", "unreachable", "not_converged", "invalid", "cancelled")


class SearchError(WheelchairError, ValueError):
    """A search that cannot be set up (bad axis, empty range, too many points, unusable scheduler)."""


@dataclass(frozen=True)
class Axis:
    """One searched axis: SI values (a grid), or (low, high) bounds for a sampled space."""

    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Limits:
    """Constraints (None = no limit): impact loss [J], minimal elbow angle [rad], maximal shoulder
    extension [rad] (characteristics, Table 9.3 sense)."""

    max_impact_loss_J: float | None = None
    min_elbow_angle: float | None = None
    max_shoulder_extension: float | None = None

    def violations(self, impact_loss_J: float, min_elbow_angle: float, max_shoulder_extension: float) -> tuple[str, ...]:
        out = []
        if self.max_impact_loss_J is not None and not impact_loss_J <= self.max_impact_loss_J:
            out.append(f"impact loss {impact_loss_J:.4g} J > {self.max_impact_loss_J:g} J")
        if self.min_elbow_angle is not None and not min_elbow_angle >= self.min_elbow_angle:
            out.append(f"minimal elbow angle {math.degrees(min_elbow_angle):.3f} deg < "
                       f"{math.degrees(self.min_elbow_angle):.3f} deg")
        if self.max_shoulder_extension is not None and not max_shoulder_extension <= self.max_shoulder_extension:
            out.append(f"maximal shoulder extension {math.degrees(max_shoulder_extension):.3f} deg > "
                       f"{math.degrees(self.max_shoulder_extension):.3f} deg")
        return tuple(out)


@dataclass(frozen=True)
class Objective:
    """What to minimise: muscle energy per metre (default), muscle energy, impact loss, or
    weights[0] * muscle energy + weights[1] * impact loss (J)."""

    kind: str = "cost_per_metre"
    weights: tuple[float, float] = (1.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise SearchError(f"objective = {self.kind!r}: choose one of {', '.join(OBJECTIVES)}")

    def value(self, muscle_energy_J: float, impact_loss_J: float, cost_J_per_m: float) -> float:
        if self.kind == "cost_per_metre":
            return cost_J_per_m
        if self.kind == "muscle_energy":
            return muscle_energy_J
        if self.kind == "impact_loss":
            return impact_loss_J
        return self.weights[0] * muscle_energy_J + self.weights[1] * impact_loss_J


@dataclass(frozen=True)
class Chunk:
    """Points solved together, in continuation order (``indices``), on one set of systems when
    the grid's rebuilding axes are fixed in it."""

    number: int
    indices: tuple[int, ...]


@dataclass(frozen=True)
class SearchSpace:
    """The base stroke, the axes, and how they are covered (module docstring)."""

    base: StrokeParameters
    axes: tuple[Axis, ...]
    sample: str | None = None
    seed: int = 0
    system_config: Any = None
    chunk_points: int = SAMPLE_CHUNK_POINTS

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def sampled(self) -> tuple[str, int] | None:
        if self.sample is None:
            return None
        kind, _, n = self.sample.partition(":")
        return kind, int(n)

    def size(self) -> int:
        """The number of points, exactly, before any value is built."""
        s = self.sampled()
        return s[1] if s else math.prod(len(a.values) for a in self.axes)

    def points(self) -> np.ndarray:
        """(size, n_axes) SI values in index order (the whole space: use :meth:`rows` for a part)."""
        return self.rows(range(self.size()))

    def rows(self, indices: Sequence[int]) -> np.ndarray:
        """(len(indices), n_axes) SI values of some points, without building the whole space (a
        grid point from its multi-index; Sobol rows by fast-forwarding the seeded sequence to the
        first index; a Latin hypercube is drawn whole, it has no parts)."""
        indices = np.asarray(list(indices), dtype=np.int64)
        s = self.sampled()
        if s is None:
            shape = tuple(len(a.values) for a in self.axes)
            at = np.unravel_index(indices, shape) if len(indices) else [np.zeros(0, np.int64)] * len(shape)
            return np.column_stack([np.asarray(a.values, float)[k] for a, k in zip(self.axes, at)]).reshape(
                len(indices), len(self.axes))
        from scipy.stats import qmc

        kind, n = s
        d = len(self.axes)
        if kind == "lhs" or not len(indices):
            unit = qmc.LatinHypercube(d, seed=self.seed).random(n)[indices] if len(indices) else np.zeros((0, d))
        else:
            lo, hi = int(indices.min()), int(indices.max()) + 1
            sobol = qmc.Sobol(d, scramble=True, seed=self.seed)
            if lo:
                sobol.fast_forward(lo)
            with warnings.catch_warnings():      # a part of the sequence is not a power of two long: that is intended
                warnings.simplefilter("ignore", UserWarning)
                unit = sobol.random(hi - lo)[indices - lo]
        return _scaled(unit, self.axes)

    def values_at(self, index: int) -> dict[str, float]:
        """The axes' SI values at one point."""
        return {name: float(v) for name, v in zip(self.names, self.rows([index])[0])}

    def chunks(self) -> list[Chunk]:
        """The chunks (fixed by the axes and, for samples, ``chunk_points``)."""
        n = self.size()
        if self.sampled() is not None:
            k = self.chunk_points
            return [Chunk(c, tuple(range(s, min(s + k, n)))) for c, s in enumerate(range(0, n, k))]
        shape = tuple(len(a.values) for a in self.axes)
        rebuild = [i for i, a in enumerate(self.axes) if a.name in REBUILD_AXES]
        others = [i for i in range(len(shape)) if i not in rebuild]
        split = 0
        while split < len(others) - 1 and math.prod(shape[i] for i in others[split:]) > MAX_CHUNK_POINTS:
            split += 1
        fixed, walked = rebuild + others[:split], others[split:]
        out = []
        for number, head in enumerate(np.ndindex(*(shape[i] for i in sorted(fixed)))):
            at = dict(zip(sorted(fixed), head))
            indices = []
            for tail in _serpentine([shape[i] for i in walked]):
                at.update(zip(walked, tail))
                indices.append(int(np.ravel_multi_index(tuple(at[i] for i in range(len(shape))), shape)))
            out.append(Chunk(number, tuple(indices)))
        return out

    def parameters(self, values: Mapping[str, float]) -> tuple[StrokeParameters, Any]:
        """The stroke parameters and system configuration of a point (axis values SI)."""
        changes = {}
        for name, v in values.items():
            if name == "free_wheel_deceleration":
                continue
            key, deg = _FIELD[name]
            changes[key] = math.degrees(v) if deg else float(v)
        params = self.base.with_values(**changes)
        config = self.system_config
        if "free_wheel_deceleration" in values:
            cfg = _loaded(config, params)
            config = replace(cfg, wheel=replace(cfg.wheel, free_deceleration=float(values["free_wheel_deceleration"]),
                                                free_deceleration_stated=True))
        return params, config

    def all_values(self, values: Mapping[str, float]) -> dict[str, float]:
        """Every axis's SI value at a point (the ten parameters and the three options), for the table."""
        params, config = self.parameters(values)
        out = {}
        for name in AXIS_NAMES[:-1]:
            key, deg = _FIELD[name]
            v = getattr(params, key)
            out[name] = math.nan if v is None else (math.radians(v) if deg else float(v))
        cfg = _loaded(config, params)
        if math.isnan(out["pushrim_radius"]):
            out["pushrim_radius"] = cfg.wheel.pushrim_radius
        out["free_wheel_deceleration"] = cfg.wheel.free_deceleration
        out.update((k, float(v)) for k, v in values.items())      # the searched values exactly as given
        return out

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (the cache key's input, the table's metadata)."""
        base = {f.name: getattr(self.base, f.name) for f in fields(self.base) if f.name != "files"}
        return {"base": base, "axes": [[a.name, list(a.values)] for a in self.axes], "sample": self.sample,
                "seed": self.seed, "chunk_points": self.chunk_points if self.sample else None,
                "max_chunk_points": MAX_CHUNK_POINTS}


_CONFIGS: dict[Any, Any] = {}


def _loaded(config, params):
    """The configuration as a BodyConfig (a named file is read once per process)."""
    from wheelchair_ros.model.config import load_config

    if config is not None and not isinstance(config, str):
        return config
    name = config or params.system
    if name not in _CONFIGS:
        _CONFIGS[name] = load_config(name)
    return _CONFIGS[name]


def _serpentine(shape: Sequence[int]) -> list[tuple[int, ...]]:
    """Multi-indices of ``shape`` on a boustrophedon path (consecutive points are neighbours; the
    last axis fastest, every other line reversed) -- today's Table 9.2 order in 2-D."""
    if not shape:
        return [()]
    inner = _serpentine(shape[1:])
    out = []
    for i in range(shape[0]):
        out += [(i, *t) for t in (inner if i % 2 == 0 else inner[::-1])]
    return out


def _scaled(unit: np.ndarray, axes: Sequence[Axis]) -> np.ndarray:
    low = np.array([a.values[0] for a in axes], float)
    high = np.array([a.values[1] for a in axes], float)
    return low + unit * (high - low)


def make_space(base: StrokeParameters, axes: Sequence[Axis | tuple[str, Sequence[float]]], *, sample: str | None = None,
               seed: int = 0, system_config: Any = None, max_points: int,
               chunk_points: int = SAMPLE_CHUNK_POINTS) -> SearchSpace:
    """A checked :class:`SearchSpace`: known, distinct axis names, finite values, non-empty axes,
    (low, high) bounds with low < high for a sampled space, and at most ``max_points`` points
    (counted before any value is built).  Raises :class:`SearchError` naming what is wrong."""
    if not axes:
        raise SearchError("axes: at least one axis is needed")
    built, seen = [], set()
    for a in axes:
        name, values = (a.name, a.values) if isinstance(a, Axis) else a
        if name not in AXIS_NAMES:
            raise SearchError(f"axis {name!r}: unknown; choose from {', '.join(AXIS_NAMES)}")
        if name in seen:
            raise SearchError(f"axis {name!r} given twice")
        seen.add(name)
        try:
            values = tuple(float(v) for v in values)
        except (TypeError, ValueError):
            raise SearchError(f"axis {name!r}: values must be numbers, got {values!r}") from None
        if not values:
            raise SearchError(f"axis {name!r}: empty range (no values); give at least one value")
        if not all(math.isfinite(v) for v in values):
            raise SearchError(f"axis {name!r}: values must be finite, got {list(values)}")
        built.append(Axis(name, values))
    if sample is not None:
        kind, _, n = str(sample).partition(":")
        if kind not in SAMPLERS or not n.isdigit() or int(n) < 1:
            raise SearchError(f"sample = {sample!r}: give sobol:N or lhs:N with N >= 1")
        for a in built:
            if len(a.values) != 2 or not a.values[0] < a.values[1]:
                raise SearchError(f"axis {a.name!r}: a sampled axis needs (low, high) with low < high, got {list(a.values)}")
        sample = f"{kind}:{int(n)}"
    if int(chunk_points) < 1:
        raise SearchError(f"chunk_points = {chunk_points}: must be >= 1")
    space = SearchSpace(base, tuple(built), sample, int(seed), system_config, int(chunk_points))
    if space.size() > max_points:
        raise SearchError(f"search of {space.size()} points exceeds the limit max_points = {max_points}")
    return space


# ----------------------------------------------------------------------------------------------
# One point


@dataclass(frozen=True)
class PointOutcome(Result):
    """One point of the space and what became of it (SI; NaN / -1 where not applicable).

    ``balance_residual_J``: the solved cycle's jumps minus its dissipation (Ledger.balance_residual).
    A stroke continued from a neighbour that does not balance within
    :data:`~wheelchair_ros.model.ledger.BALANCE_TOLERANCE` is solved again from no first guess
    (``restarted``; ``guess_from`` is then -1); one that still does not balance is "not_converged"
    with its residual, and seeds no neighbour."""

    success: bool
    status: Status
    message: str
    index: int
    values: dict[str, float]
    kind: str
    chunk: int = -1
    order: int = -1
    guess_from: int = -1
    muscle_energy_J: float = math.nan
    impact_loss_J: float = math.nan
    cost_J_per_m: float = math.nan
    objective: float = math.nan
    lock_time_s: float = math.nan
    feasible: bool = False
    violations: tuple[str, ...] = ()
    max_shoulder_extension: float = math.nan
    min_elbow_angle: float = math.nan
    peak_wrist_height_m: float = math.nan
    unreachable_by_m: float = math.nan
    residual: float = math.nan
    iterations: int = -1
    balance_residual_J: float = math.nan
    restarted: bool = False
    wrist_path: np.ndarray | None = field(default=None, repr=False, compare=False)
    hub: tuple[float, float] = (math.nan, math.nan)
    pushrim_radius_m: float = math.nan
    result: StrokeResult | None = field(default=None, repr=False, compare=False)

    def scored(self, objective: Objective, limits: Limits) -> "PointOutcome":
        """This outcome with ``objective``, ``feasible`` and ``violations`` for the given objective/limits."""
        if self.kind != "solved":
            return replace(self, objective=math.nan, feasible=False, violations=())
        broken = limits.violations(self.impact_loss_J, self.min_elbow_angle, self.max_shoulder_extension)
        return replace(self, objective=objective.value(self.muscle_energy_J, self.impact_loss_J, self.cost_J_per_m),
                       feasible=not broken, violations=broken)


def _solve(space: SearchSpace, values: Mapping[str, float], guess: StrokeResult | None, systems,
           index: int = -1, characteristics: bool = True, relaxation: bool = True
           ) -> tuple[PointOutcome, StrokeResult | None]:
    """Solve one point (no scoring; ``characteristics`` False leaves them NaN, for grid_search;
    ``relaxation`` as in :func:`.stroke.solve_stroke`)."""
    from wheelchair_ros.model.characteristics import stroke_characteristics

    values = dict(values)
    try:
        params, config = space.parameters(values)
        if systems is None:
            systems = build_systems(params, config)
        r = solve_stroke(params, systems=systems, guess=guess, relaxation=relaxation)
    except UnreachableRimError as exc:
        g = exc.geometry
        reach, inner = g.upper_arm + g.forearm, abs(g.upper_arm - g.forearm)
        by = exc.distance - reach if exc.distance > reach else inner - exc.distance
        return PointOutcome(False, Status.INVALID_INPUT, str(exc), index, values, "unreachable",
                            unreachable_by_m=float(by)), None
    except StrokeParameterError as exc:
        return PointOutcome(False, Status.INVALID_INPUT, str(exc), index, values, "invalid"), None
    if not r.success:
        failed = [ph for ph in r.phases.values() if not ph.success]
        worst = max(failed, key=lambda ph: ph.residual if ph.residual == ph.residual else math.inf)
        return PointOutcome(False, r.status, r.message, index, values, "not_converged",
                            residual=float(worst.residual), iterations=int(worst.iterations)), r
    led, lock = r.ledger, r.lock_time
    balance = float(led.balance_residual)
    if abs(balance) > BALANCE_TOLERANCE:
        if guess is not None:       # continuation can land on a converged but unbalanced solution
            out, r = _solve(space, values, None, systems, index, characteristics)
            return replace(out, restarted=True), r
        return PointOutcome(False, Status.NOT_CONVERGED,
                            f"the phases converged but the cycle's ledger does not balance: jumps - dissipated = "
                            f"{balance:.3g} J (more than {BALANCE_TOLERANCE:g} J), so it is no periodic stroke",
                            index, values, "not_converged", balance_residual_J=balance), None
    if not characteristics:
        return PointOutcome(True, Status.SUCCESS, "converged", index, values, "solved",
                            muscle_energy_J=float(led.muscle_energy), impact_loss_J=float(led.impact_loss),
                            cost_J_per_m=float(led.cost_per_metre), balance_residual_J=balance,
                            lock_time_s=math.nan if lock is None else float(lock)), r
    ch = stroke_characteristics(r)
    return PointOutcome(True, Status.SUCCESS, "converged", index, values, "solved",
                        muscle_energy_J=float(led.muscle_energy), impact_loss_J=float(led.impact_loss),
                        cost_J_per_m=float(led.cost_per_metre), lock_time_s=math.nan if lock is None else float(lock),
                        balance_residual_J=balance, max_shoulder_extension=ch.max_shoulder_extension, min_elbow_angle=ch.min_elbow_angle,
                        peak_wrist_height_m=ch.peak_wrist_height, wrist_path=ch.wrist_path,
                        hub=(float(ch.wrist_path_hub[0]), float(ch.wrist_path_hub[1])),
                        pushrim_radius_m=ch.pushrim_radius), r


def evaluate_point(space: SearchSpace, values: Mapping[str, float], *, objective: Objective = Objective(),
                   limits: Limits = Limits(), guess: StrokeResult | None = None, systems=None,
                   keep_result: bool = False) -> PointOutcome:
    """One stroke at ``values`` (SI, by axis name; axes not given keep the base's values), scored.
    ``systems`` may be reused when the rebuilding axes are the same (the optimiser's loop)."""
    unknown = [k for k in values if k not in AXIS_NAMES]
    if unknown:
        raise SearchError(f"axis {unknown[0]!r}: unknown; choose from {', '.join(AXIS_NAMES)}")
    out, r = _solve(space, values, guess, systems)
    return replace(out.scored(objective, limits), result=r if keep_result else None)


# ----------------------------------------------------------------------------------------------
# One chunk (runs in a worker)


@dataclass(frozen=True)
class ChunkResult:
    """The outcomes of one chunk, in continuation order; ``complete`` False when it was cancelled."""

    number: int
    outcomes: tuple[PointOutcome, ...]
    complete: bool


def solve_chunk(space: SearchSpace, chunk: Chunk, should_stop: Callable[[], bool] | None = None,
                on_point: Callable[[PointOutcome, StrokeResult | None], None] | None = None, *,
                characteristics: bool = True) -> ChunkResult:
    """Solve a chunk's points in order, each from its first guess (module docstring); ``should_stop``
    is polled before every point (cooperative cancel); ``on_point(outcome, stroke)`` after each
    point's final outcome.

    Second pass: a point that did not converge with no first guess (the chunk's first point, or
    one with no solved point yet to start from) is solved once more after the chunk's other points,
    from its solved neighbour by the same rule.  It keeps its place in the outcomes; its ``order``
    (after the chunk's last) and ``guess_from`` say when and from what its reported attempt ran,
    and a solved retry's message keeps the first attempt's failure.

    The first attempt at such a point (in a chunk of more than one point) skips the last fallback
    of Push and Release 2, relaxation: it can take half a second, mostly to fail where shooting
    from straight lines failed, while the neighbour the second pass starts from usually solves it
    at once.  So the second pass has relaxation, and where no point it could start from has been
    solved it solves a point whose first attempt skipped relaxation alone again, with it; a point
    solved that way can be the neighbour another needs, so the pass goes on while it solves
    points.  Each point is tried at most once from a neighbour and once alone with relaxation: a
    point fails only where the rule solving it alone fails too and no neighbour leads to it."""
    rows = dict(zip(chunk.indices, space.rows(chunk.indices)))
    sampled = space.sampled() is not None
    shape = tuple(len(a.values) for a in space.axes)
    rebuild = tuple(i for i, a in enumerate(space.axes) if a.name in REBUILD_AXES)
    unit = None
    if sampled:
        low = np.array([a.values[0] for a in space.axes])
        span = np.array([a.values[1] for a in space.axes]) - low
        unit = {i: (row - low) / span for i, row in rows.items()}
    solved: dict[int, StrokeResult] = {}
    systems: dict[tuple, Any] = {}
    out = []
    last = -1

    def neighbour(index: int) -> int:
        return _nearest(unit, index, solved) if sampled else _grid_neighbour(shape, rebuild, index, solved)

    def solve_point(index: int, order: int, guess_from: int, relaxation: bool = True
                    ) -> tuple[PointOutcome, StrokeResult | None]:
        values = dict(zip(space.names, map(float, rows[index])))
        key = tuple(rows[index][i] for i in rebuild)
        S = systems.get(key)
        if S is None and not (sampled and rebuild):
            try:
                S = systems[key] = build_systems(*space.parameters(values))
            except StrokeParameterError:
                S = None
        guess = solved.get(guess_from)
        outcome, r = _solve(space, values, guess, S, index, characteristics,
                            relaxation=relaxation or guess is not None)
        return replace(outcome, chunk=chunk.number, order=order,
                       guess_from=-1 if outcome.restarted else guess_from), r

    retry = []            # places in out of the points the second pass solves again
    for order, index in enumerate(chunk.indices):
        if should_stop is not None and should_stop():
            return ChunkResult(chunk.number, tuple(out), False)
        guess_from = neighbour(index)
        one = len(chunk.indices) == 1                      # no second pass to leave relaxation to
        outcome, r = solve_point(index, order, last if guess_from < 0 else guess_from, relaxation=one)
        if r is not None and r.success:
            solved[index] = r
            last = index
        out.append(outcome)
        if outcome.kind == "not_converged" and outcome.guess_from < 0 and not outcome.restarted:
            deferred = not one and r is not None and any(not r.phases[k].success for k in _RELAXED if k in r.phases)
            retry.append((len(out) - 1, r, deferred))   # reported after its second attempt
        elif on_point is not None:
            on_point(outcome, r)
    order = len(chunk.indices)
    strokes = {k: r for k, r, _ in retry}                # the stroke each retried point reports with
    alone = {k for k, _, deferred in retry if deferred}  # to try alone again, now with relaxation
    pending = [k for k, _, _ in retry]
    while pending:
        if should_stop is not None and should_stop():
            return ChunkResult(chunk.number, tuple(out), False)
        k = next((k for k in pending if neighbour(out[k].index) >= 0), None)
        if k is None:
            k = next((k for k in pending if k in alone), None)
            if k is None:
                break
        first, guess_from = out[k], neighbour(out[k].index)
        outcome, again = solve_point(first.index, order, guess_from)     # with relaxation; -1: alone
        order += 1
        alone.discard(k)
        strokes[k] = again if again is not None else strokes[k]
        if outcome.kind == "solved":
            solved[first.index] = again
        if guess_from >= 0 or outcome.kind == "solved":        # its last attempt: reported now
            pending.remove(k)
            where = f"from point {guess_from}" if guess_from >= 0 else "alone, with relaxation"
            out[k] = replace(outcome, message=f"{outcome.message} (second pass, {where}; "
                                              f"with no first guess: {first.message})")
            if on_point is not None:
                on_point(out[k], strokes[k])
        else:      # failed alone with relaxation too; a neighbour solved later may still lead to it
            out[k] = outcome
    for k in pending:                                          # no attempt left: reported as they are
        if on_point is not None:
            on_point(out[k], strokes[k])
    return ChunkResult(chunk.number, tuple(out), True)


_RELAXED = ("push", "release2")
"""The phases whose last fallback is relaxation (:func:`.stroke.solve_stroke`'s ``relaxation``)."""


def _grid_neighbour(shape, rebuild, index, solved) -> int:
    """A solved grid neighbour of ``index``: along the fastest non-rebuilding axis (before, after),
    then the slower ones (today's Table 9.2 rule); -1 if none."""
    at = np.unravel_index(index, shape)
    for axis_ in reversed(range(len(shape))):
        if axis_ in rebuild:
            continue
        for step in (-1, 1):
            j = at[axis_] + step
            if 0 <= j < shape[axis_]:
                k = int(np.ravel_multi_index(tuple(j if i == axis_ else at[i] for i in range(len(shape))), shape))
                if k in solved:
                    return k
    return -1


def _nearest(unit, index, solved) -> int:
    """The solved point nearest to ``index`` in the unit cube (ties: the lowest index); -1 if none."""
    if not solved:
        return -1
    keys = sorted(solved)
    d = [float(np.sum((unit[k] - unit[index]) ** 2)) for k in keys]
    return keys[int(np.argmin(d))]


# ----------------------------------------------------------------------------------------------
# The search


@dataclass(frozen=True)
class Progress:
    """Where a running search stands (done/total points, failures so far, best objective)."""

    done: int
    total: int
    failures: int
    best_objective: float
    best_index: int
    elapsed_s: float


@dataclass(frozen=True)
class SearchResult(Result):
    """Every point's outcome in index order, the Pareto front (muscle energy vs impact loss of the
    solved points) and the best feasible points, best first.  ``success`` when every point
    solved; else PART_FAILED, or CANCELLED (``cancelled``)."""

    success: bool
    status: Status
    message: str
    space: SearchSpace
    objective: Objective
    limits: Limits
    outcomes: tuple[PointOutcome, ...]
    pareto: tuple[int, ...]
    best: tuple[int, ...]
    cancelled: bool
    cache_key: str = ""
    elapsed_s: float = math.nan

    def counts(self) -> dict[str, int]:
        """Points by kind."""
        return {k: sum(o.kind == k for o in self.outcomes) for k in KINDS}

    def table(self):
        """The table (pyarrow, :data:`wheelchair_ros.model.search_table.SCHEMA`)."""
        from wheelchair_ros.model.search_table import to_table

        return to_table(self)


def pareto_front(outcomes: Sequence[PointOutcome]) -> tuple[int, ...]:
    """Indices of the solved points no other solved point beats in both muscle energy and impact
    loss (minimised; equal pairs: the lowest index)."""
    pts = sorted((o.muscle_energy_J, o.impact_loss_J, o.index) for o in outcomes if o.kind == "solved")
    front, best_impact = [], math.inf
    for _, impact, index in pts:
        if impact < best_impact:
            front.append(index)
            best_impact = impact
    return tuple(sorted(front))


def assemble(space: SearchSpace, objective: Objective, limits: Limits, outcomes: Mapping[int, PointOutcome],
             *, cancelled: bool, keep_best: int, note: str = "", cache_key: str = "",
             elapsed_s: float = math.nan) -> SearchResult:
    """The SearchResult from the chunks' outcomes (missing points become kind "cancelled")."""
    missing = [i for i in range(space.size()) if i not in outcomes]
    rows = []
    fill = dict(zip(missing, space.rows(missing)))
    where = {i: (c.number, k) for c in space.chunks() for k, i in enumerate(c.indices) if i in fill} if fill else {}
    for i in range(space.size()):
        o = outcomes.get(i)
        if o is None:
            o = PointOutcome(False, Status.CANCELLED, note or "cancelled before this point", i,
                             dict(zip(space.names, map(float, fill[i]))), "cancelled", *where[i])
        rows.append(o.scored(objective, limits))
    ranked = sorted((o for o in rows if o.feasible and o.objective == o.objective), key=lambda o: (o.objective, o.index))
    best = tuple(o.index for o in ranked[:max(int(keep_best), 0)])
    keep = set(best)
    rows = [o if o.index in keep or o.wrist_path is None else replace(o, wrist_path=None) for o in rows]
    n_ok = sum(o.kind == "solved" for o in rows)
    status = (Status.CANCELLED if cancelled else Status.SUCCESS if n_ok == len(rows) else Status.PART_FAILED)
    message = f"{n_ok} of {len(rows)} points solved" + (f"; {len(missing)} not computed" if missing else "")
    if cancelled:
        message += " (cancelled)"
    if note and not cancelled:
        message += f": {note}"
    return SearchResult(status is Status.SUCCESS, status, message, space, objective, limits, tuple(rows),
                        pareto_front(rows), best, cancelled, cache_key, elapsed_s)


def run_search(space: SearchSpace, *, objective: Objective = Objective(), limits: Limits = Limits(),
               backend: str = "pool", workers: int | None = None, scheduler: str | None = None,
               cache_dir=None, progress: Callable[[Progress], None] | None = None,
               cancel: Callable[[], bool] | None = None, keep_best: int = 5,
               dashboard: bool = False) -> SearchResult:
    """Solve every point of ``space`` (module docstring).

    ``backend``: "serial", "pool" (a process pool of ``workers``, default the CPU count) or "dask"
    (``scheduler="tcp://HOST:PORT"`` uses a running scheduler; else a LocalCluster of ``workers``
    processes on 127.0.0.1, its dashboard on a free 127.0.0.1 port when ``dashboard``).  Giving
    ``scheduler`` selects "dask".  ``cache_dir``: finished chunks are read from and written to
    it (:mod:`.search_cache`).  ``progress`` is called after every point (serial) or chunk;
    ``cancel`` is polled as often, and every worker stops before its next point once it is True."""
    from wheelchair_ros.model import search_backends, search_cache

    t0 = time.monotonic()
    if scheduler is not None:
        backend = "dask"
    if backend not in search_backends.BACKENDS:
        raise SearchError(f"backend = {backend!r}: choose one of {', '.join(search_backends.BACKENDS)}")
    if workers is not None and int(workers) < 1:
        raise SearchError(f"workers = {workers}: must be >= 1")
    if scheduler is not None:
        search_backends.check_scheduler(scheduler)       # before anything is written
    key = search_cache.cache_key(space)
    cache = search_cache.ChunkCache(cache_dir, key) if cache_dir is not None else None
    chunks = space.chunks()
    outcomes: dict[int, PointOutcome] = {}
    todo = []
    for c in chunks:
        stored = cache.load(c.number) if cache is not None else None
        if stored is not None and len(stored.outcomes) == len(c.indices):
            outcomes.update((o.index, o) for o in stored.outcomes)
        else:
            todo.append(c)
    total = space.size()
    state = {"failures": sum(o.kind != "solved" for o in outcomes.values()), "best": (math.inf, -1)}

    top: list[tuple[float, int]] = []           # max-heap (negated) of the best feasible so far: they keep their paths

    def trimmed(o: PointOutcome) -> PointOutcome:
        """The outcome, its wrist path dropped unless it is among the best so far (memory: a path is
        about 3 kB; a ten-million-point search keeps only keep_best of them)."""
        if o.wrist_path is None:
            return o
        s = o.scored(objective, limits)
        if s.feasible and s.objective == s.objective and keep_best > 0:
            entry = (-s.objective, -o.index)
            if len(top) < keep_best:
                heapq.heappush(top, entry)
                return o
            if entry > top[0]:
                _, dropped = heapq.heappushpop(top, entry)
                old = outcomes.get(-dropped)
                if old is not None:
                    outcomes[-dropped] = replace(old, wrist_path=None)
                return o
        return replace(o, wrist_path=None)

    for o in list(outcomes.values()):
        _track(state, o, objective)
        outcomes[o.index] = trimmed(o)

    def record(o: PointOutcome) -> None:
        o = trimmed(o)
        outcomes[o.index] = o
        state["failures"] += o.kind != "solved"
        _track(state, o, objective)
        if progress is not None:
            b = state["best"]
            progress(Progress(len(outcomes), total, state["failures"], b[0] if b[1] >= 0 else math.nan, b[1],
                              time.monotonic() - t0))

    def finished(result: ChunkResult) -> None:
        if cache is not None and result.complete:
            cache.store(result)

    run = search_backends.run_chunks(space, todo, backend=backend, workers=workers, scheduler=scheduler,
                                     record=record, finished=finished, cancel=cancel, dashboard=dashboard)
    return assemble(space, objective, limits, outcomes, cancelled=run.cancelled, keep_best=keep_best,
                    note=run.note, cache_key=key, elapsed_s=time.monotonic() - t0)


def _track(state, o: PointOutcome, objective: Objective) -> None:
    if o.kind == "solved":
        v = objective.value(o.muscle_energy_J, o.impact_loss_J, o.cost_J_per_m)
        if v < state["best"][0]:
            state["best"] = (v, o.index)


# ----------------------------------------------------------------------------------------------
# Table 9.2 in degrees (today's interface)


def axis(spec: Sequence[float] | Mapping[str, float] | np.ndarray) -> np.ndarray:
    """Grid axis values: an explicit list, or a range ``{"start", "stop", "num"}`` (inclusive) or
    ``{"start", "stop", "step"}`` (inclusive of stop when it falls on the step)."""
    if isinstance(spec, Mapping):
        try:
            start, stop = float(spec["start"]), float(spec["stop"])
        except KeyError as exc:
            raise StrokeParameterError("axis", dict(spec), f"a range needs 'start' and 'stop' (missing {exc})") from None
        if "num" in spec:
            return np.linspace(start, stop, int(spec["num"]))
        if "step" in spec and float(spec["step"]) != 0.0:
            step = float(spec["step"])
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            if count < 1:
                raise StrokeParameterError("axis", dict(spec), "the step points away from stop")
            return start + step * np.arange(count)
        raise StrokeParameterError("axis", dict(spec), "a range needs 'num' or a non-zero 'step'")
    values = np.asarray(spec, dtype=float).ravel()
    if values.size == 0:
        raise StrokeParameterError("axis", list(values), "needs at least one value")
    return values


@dataclass(frozen=True)
class GridCell(Result):
    """One grid point and its outcome (energies in J, ``lock_time_s`` after release)."""

    release1_time_s: float
    upper_arm_end_deg: float
    elbow_limit_deg: float
    success: bool
    status: Status
    message: str
    muscle_energy_J: float = float("nan")
    impact_loss_J: float = float("nan")
    cost_J_per_m: float = float("nan")
    lock_time_s: float = float("nan")
    result: StrokeResult | None = field(default=None, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (missing numbers are None, not NaN)."""
        out = {k: getattr(self, k) for k in ("release1_time_s", "upper_arm_end_deg", "elbow_limit_deg", "success",
                                               "status", "message", "muscle_energy_J", "impact_loss_J", "cost_J_per_m",
                                               "lock_time_s")}
        out["status"] = int(self.status)
        return {k: (None if isinstance(v, float) and v != v else v) for k, v in out.items()}


@dataclass(frozen=True)
class GridResult(Result):
    """All cells of a search, in axis order (elbow limit, upper-arm angle, Release 1 time).
    ``success`` when every cell solved; else ``status`` CANCELLED or PART_FAILED."""

    release1_time_s: np.ndarray
    upper_arm_end_deg: np.ndarray
    elbow_limit_deg: np.ndarray
    cells: tuple[GridCell, ...]
    cancelled: bool
    success: bool
    status: Status
    message: str

    def cell(self, release1_time_s: float, upper_arm_end_deg: float, elbow_limit_deg: float | None = None) -> GridCell:
        for c in self.cells:
            if (abs(c.release1_time_s - release1_time_s) < 1e-9 and abs(c.upper_arm_end_deg - upper_arm_end_deg) < 1e-9
                    and (elbow_limit_deg is None or abs(c.elbow_limit_deg - elbow_limit_deg) < 1e-9)):
                return c
        raise KeyError((release1_time_s, upper_arm_end_deg, elbow_limit_deg))

    def failed(self) -> list[GridCell]:
        return [c for c in self.cells if not c.success]

    def table(self, elbow_limit_deg: float | None = None) -> str:
        """Muscle energy (impact loss) per cell, rows = upper-arm angle high to low, as Table 9.2."""
        elbow = self.elbow_limit_deg[0] if elbow_limit_deg is None else elbow_limit_deg
        head = f"elbow {elbow:g} deg | " + " ".join(f"{t:>15.3f}" for t in self.release1_time_s)
        lines = [head, "-" * len(head)]
        for ang in sorted(self.upper_arm_end_deg, reverse=True):
            row = []
            for t in self.release1_time_s:
                c = self.cell(t, ang, elbow)
                row.append(f"{c.muscle_energy_J:7.3f} ({c.impact_loss_J:5.3f})" if c.success else f"{'failed':>15}")
            lines.append(f"{ang:>12g} deg | " + " ".join(row))
        for c in self.failed():
            lines.append(f"failed: t1 = {c.release1_time_s:g} s, end angle {c.upper_arm_end_deg:g} deg, "
                         f"elbow {c.elbow_limit_deg:g} deg: {c.message}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {"success": self.success, "status": int(self.status), "message": self.message,
                "release1_time_s": self.release1_time_s.tolist(), "upper_arm_end_deg": self.upper_arm_end_deg.tolist(),
                "elbow_limit_deg": self.elbow_limit_deg.tolist(), "cancelled": self.cancelled,
                "cells": [c.as_dict() for c in self.cells]}


def table92_space(params: StrokeParameters, release1_time_s, upper_arm_end_deg, elbow_limit_deg=(160.0,), *,
                  system_config: Any = None, max_points: int | None = None) -> SearchSpace:
    """The Table 9.2-style space (axes elbow limit, upper-arm end angle, Release 1 time; degrees in)."""
    times, angles, elbows = axis(release1_time_s), axis(upper_arm_end_deg), axis(elbow_limit_deg)
    axes = [Axis("elbow_limit", tuple(np.radians(elbows))), Axis("upper_arm_end_angle", tuple(np.radians(angles))),
            Axis("release1_time", tuple(times))]
    n = len(times) * len(angles) * len(elbows)
    return make_space(params, axes, system_config=system_config, max_points=n if max_points is None else max_points)


def grid_search(params: StrokeParameters, release1_time_s, upper_arm_end_deg, elbow_limit_deg=(160.0,), *,
                progress: Callable[[int, int, GridCell], None] | None = None,
                cancel: Callable[[], bool] | None = None, keep_results: bool = False,
                system_config: Any = None) -> GridResult:
    """Table 9.2's grid through the engine (serial): one chunk per elbow limit, serpentine over the
    upper-arm rows with Release 1 time fastest; the other seven clinical parameters come from
    ``params``.  ``keep_results`` keeps each cell's full StrokeResult."""
    times, angles, elbows = axis(release1_time_s), axis(upper_arm_end_deg), axis(elbow_limit_deg)
    space = table92_space(params, times, angles, elbows, system_config=system_config)
    total = space.size()
    cells: dict[int, GridCell] = {}
    cancelled = False

    def degrees_of(index: int) -> tuple[float, float, float]:
        e, a, t = np.unravel_index(index, (len(elbows), len(angles), len(times)))
        return float(times[t]), float(angles[a]), float(elbows[e])

    def on_point(o: PointOutcome, r: StrokeResult | None) -> None:
        t, a, e = degrees_of(o.index)
        ok = o.kind == "solved"
        cell = GridCell(t, a, e, ok, o.status, o.message, o.muscle_energy_J, o.impact_loss_J, o.cost_J_per_m,
                        o.lock_time_s, r if keep_results else None)
        cells[o.index] = cell
        if progress is not None:
            progress(len(cells), total, cell)

    for chunk in space.chunks():
        result = solve_chunk(space, chunk, cancel, on_point, characteristics=False)   # GridCell has none
        if not result.complete:
            cancelled = True
            break
    out = tuple(cells.get(i) or GridCell(*degrees_of(i), False, Status.CANCELLED, "cancelled before this cell")
                for i in range(total))
    n_ok = sum(c.success for c in out)
    status = Status.CANCELLED if cancelled else Status.SUCCESS if n_ok == total else Status.PART_FAILED
    message = f"{n_ok} of {total} cells solved" + (" (cancelled)" if cancelled else "")
    return GridResult(times, angles, elbows, out, cancelled, status is Status.SUCCESS, status, message)
