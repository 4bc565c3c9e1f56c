"""Motion-space search (thesis 9.4): a grid of three-phase strokes over Release 1 time, upper-arm
angle at the end of Release 1 and elbow limit, as in Table 9.2.

Library entry point (used by the ROS action node)::

    from wheelchair_ros.model.search import grid_search, axis
    grid = grid_search(params,
                       release1_time_s=axis({"start": 0.04, "stop": 0.22, "num": 7}),
                       upper_arm_end_deg=[-51, -47, -43, -39, -35, -31, -27, -24, -20],
                       elbow_limit_deg=[160],
                       progress=lambda done, total, cell: ..., cancel=lambda: False)
    grid.cells[i].muscle_energy_J, grid.failed(), grid.table()

Axes are explicit value lists or ranges (:func:`axis`).  Cells are visited in a serpentine order so
that each one starts from its neighbour's solution (continuation, docs/modelling-choices.md#first-guesses); systems
are built once per elbow limit.  A cell that does not solve is kept with its reason; ``cancel()``
is polled before every cell and stops the search (``cancelled`` is then True and the remaining
cells say so).  Cells and the grid are frozen results (:mod:`wheelchair_ros.results`): a cell's
``status`` says why it failed (PART_FAILED, INVALID_INPUT, CANCELLED); the grid is a success when
every cell solved.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from wheelchair_ros.model.clinical import StrokeParameterError, StrokeParameters
from wheelchair_ros.model.stroke import StrokeResult, build_systems, solve_stroke
from wheelchair_ros.results import Result, Status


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


def grid_search(params: StrokeParameters, release1_time_s, upper_arm_end_deg, elbow_limit_deg=(160.0,), *,
                progress: Callable[[int, int, GridCell], None] | None = None,
                cancel: Callable[[], bool] | None = None, keep_results: bool = False,
                system_config: Any = None) -> GridResult:
    """Solve the three-phase stroke on the grid (module docstring); the other seven clinical
    parameters come from ``params``.  ``keep_results`` keeps each cell's full StrokeResult."""
    times, angles, elbows = axis(release1_time_s), axis(upper_arm_end_deg), axis(elbow_limit_deg)
    total = len(times) * len(angles) * len(elbows)
    order = []
    for e in elbows:
        for i, a in enumerate(angles):
            row = times if i % 2 == 0 else times[::-1]
            order += [(e, a, t) for t in row]
    done: dict[tuple[float, float, float], GridCell] = {}
    solved: dict[tuple[float, float, float], StrokeResult] = {}
    cancelled = False
    previous: StrokeResult | None = None
    for e in elbows:
        systems = build_systems(params.with_values(elbow_limit_deg=float(e)), system_config)
        for key in [k for k in order if k[0] == e]:
            if cancel is not None and cancel():
                cancelled = True
                break
            _, a, t = key
            guess = _neighbour(solved, key, times, angles) or previous
            cell = _solve_cell(params, systems, float(t), float(a), float(e), guess)
            if cell.result is not None and cell.result.success:
                solved[key] = previous = cell.result
            if not keep_results:
                cell = replace(cell, result=None)
            done[key] = cell
            if progress is not None:
                progress(len(done), total, cell)
        if cancelled:
            break
    cells = []
    for e in elbows:
        for a in angles:
            for t in times:
                cells.append(done.get((e, a, t)) or GridCell(float(t), float(a), float(e), False, Status.CANCELLED,
                                                             "cancelled before this cell"))
    n_ok = sum(c.success for c in cells)
    status = Status.CANCELLED if cancelled else Status.SUCCESS if n_ok == len(cells) else Status.PART_FAILED
    message = f"{n_ok} of {len(cells)} cells solved" + (" (cancelled)" if cancelled else "")
    return GridResult(times, angles, elbows, tuple(cells), cancelled, status is Status.SUCCESS, status, message)


def _neighbour(solved, key, times, angles):
    """A solved neighbouring cell (same row first, then the row before)."""
    e, a, t = key
    ti, ai = int(np.argmin(np.abs(times - t))), int(np.argmin(np.abs(angles - a)))
    for dt, da in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        j, k = ti + dt, ai + da
        if 0 <= j < len(times) and 0 <= k < len(angles) and (e, angles[k], times[j]) in solved:
            return solved[(e, angles[k], times[j])]
    return None


def _solve_cell(params, systems, t, a, e, guess) -> GridCell:
    p = params.with_values(release1_time_s=t, upper_arm_end_deg=a, elbow_limit_deg=e)
    try:
        r = solve_stroke(p, systems=systems, guess=guess)
    except StrokeParameterError as exc:
        return GridCell(t, a, e, False, Status.INVALID_INPUT, str(exc))
    if not r.success:
        return GridCell(t, a, e, False, r.status, r.message, result=r)
    led = r.ledger
    return GridCell(t, a, e, True, Status.SUCCESS, "converged", led.muscle_energy, led.impact_loss, led.cost_per_metre,
                    r.lock_time if r.lock_time is not None else float("nan"), r)
