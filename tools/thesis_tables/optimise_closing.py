"""The optimiser run of issue 15 (docs/search_optimise.md#the-closing-note-run): the cheapest stroke
under the impact-loss limit of Piston Cycle 1 and the envelope of Table 9.3's strokes, over the
three axes of thesis 9.4 and the contact and release angles, on ranges wider than 9.4's; warm-started
from the Table 9.2 grid (elbow 160 deg, 7 x 9) solved through the engine under the same limits.

    PYTHONPATH=. .venv/bin/python tools/thesis_tables/optimise_closing.py OUT_DIR [--margin 0.5|none]
                                  [--maxiter 40] [--popsize 10]

Writes OUT_DIR/summary.json (the optimum, its ten parameters, ledger, active limits, local check,
the best Table 9.2 cell), OUT_DIR/path.csv (every evaluation) and OUT_DIR/optimum.png (the wrist path
over the pushrim and the cost along the path)."""

from __future__ import annotations

import argparse
import dataclasses
import csv
import json
import math
import pathlib
import time

import numpy as np

from wheelchair_ros.model.optimise import optimise
from wheelchair_ros.model.search import Axis, Limits, make_space, run_search, table92_space
from wheelchair_ros.model.stroke import load_stroke_parameters

ROOT = pathlib.Path(__file__).resolve().parents[2]
TIMES = [0.04, 0.07, 0.10, 0.13, 0.16, 0.19, 0.22]
ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]
LIMITS = Limits(max_impact_loss_J=2.271, min_elbow_angle=math.radians(62.696),
                max_shoulder_extension=math.radians(25.211))
"""Piston Cycle 1's impact loss (thesis Table 9.3) and the envelope of Table 9.3's five strokes."""


def _ledger(result) -> list[dict]:
    return [{"boundary": e.boundary, "kind": e.kind, "time_s": e.time, "delta_J": e.delta}
            for e in result.ledger.entries]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--margin", default="0.5", help="lock_margin_deg of the Release 1 rule ('none': the old rule)")
    ap.add_argument("--maxiter", type=int, default=40)
    ap.add_argument("--popsize", type=int, default=10)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    margin = None if args.margin == "none" else float(args.margin)
    base = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml").with_values(lock_margin_deg=margin)
    t0 = time.monotonic()
    grid = run_search(table92_space(base, TIMES, ANGLES), limits=LIMITS, backend="serial")
    t_grid = time.monotonic() - t0
    c_deg, r_deg = base.contact_angle_deg, base.release_angle_deg
    space = make_space(base, [Axis("elbow_limit", (math.radians(150.0), math.radians(180.0))),
                              Axis("upper_arm_end_angle", (math.radians(-66.0), math.radians(-5.0))),
                              Axis("release1_time", (0.02, 0.31)),
                              Axis("wheel_contact_angle", (math.radians(c_deg - 10.0), math.radians(c_deg + 10.0))),
                              Axis("wheel_release_angle", (math.radians(r_deg - 10.0), math.radians(r_deg + 10.0)))],
                       max_points=10**6)
    t1 = time.monotonic()
    res = optimise(space, limits=LIMITS, warm_start=grid, seed=0, maxiter=args.maxiter, popsize=args.popsize,
                   polish_maxiter=40, refine=50)
    t_opt = time.monotonic() - t1
    with open(args.out / "path.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        names = list(space.names)
        w.writerow(["order", "stage", *names, "objective", "feasible", "kind", "violations", "guess_from",
                    "balance_residual_J"])
        for p in res.path:
            w.writerow([p.order, p.stage, *[p.x[n] for n in names], p.objective, p.feasible, p.kind,
                        "; ".join(p.violations), p.guess_from, p.balance_residual_J])
    kinds: dict[str, int] = {}
    for p in res.path:
        kinds[p.kind] = kinds.get(p.kind, 0) + 1
    cells = [o for o in grid.outcomes if o.kind == "solved"]
    feasible = [o for o in cells if o.feasible]
    best_cell = min(feasible, key=lambda o: o.cost_J_per_m) if feasible else None
    cheapest = min(cells, key=lambda o: o.cost_J_per_m) if cells else None
    o = res.outcome
    summary = {
        "margin_deg": margin, "grid_seconds": t_grid, "optimise_seconds": t_opt, "success": res.success,
        "message": res.message, "stages": list(res.stages), "nit": res.nit, "nfev": res.nfev, "strokes": res.strokes,
        "path_points": len(res.path), "path_kinds": kinds, "feasible_on_path": sum(p.feasible for p in res.path),
        "x": res.x, "x_deg": {k: (math.degrees(v) if k != "release1_time" else v) for k, v in res.x.items()},
        "active": [{"name": a.name, "value": a.value, "limit": a.limit, "margin": a.margin, "active": a.active}
                   for a in res.active],
        "local_check": None if res.local_check is None else {
            "success": res.local_check.success, "message": res.local_check.message,
            "skipped": list(res.local_check.skipped),
            "perturbations": [{k: (v if isinstance(v, (int, float, str, bool)) or v is None else str(v))
                               for k, v in vars(p).items()} for p in res.local_check.perturbations]},
        "table92": {"cells": len(grid.outcomes), "solved": len(cells), "within_limits": len(feasible),
                    "best_within_limits": None if best_cell is None else
                    {"values": best_cell.values, "cost_J_per_m": best_cell.cost_J_per_m,
                     "muscle_J": best_cell.muscle_energy_J, "impact_J": best_cell.impact_loss_J},
                    "cheapest": None if cheapest is None else
                    {"values": cheapest.values, "cost_J_per_m": cheapest.cost_J_per_m,
                     "muscle_J": cheapest.muscle_energy_J, "impact_J": cheapest.impact_loss_J}},
    }
    if o is not None:
        r = o.result
        summary["optimum"] = {
            "cost_J_per_m": o.cost_J_per_m, "muscle_J": o.muscle_energy_J, "impact_J": o.impact_loss_J,
            "lock_time_s": o.lock_time_s, "min_elbow_deg": math.degrees(o.min_elbow_angle),
            "max_shoulder_extension_deg": math.degrees(o.max_shoulder_extension),
            "balance_residual_J": o.balance_residual_J,
            "parameters": dataclasses.asdict(r.parameters),
            "ledger": _ledger(r), "release1_rule": r.phases["release1"].rule}
        _plot(args.out / "optimum.png", o, res)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    print(json.dumps({k: summary[k] for k in ("success", "message", "grid_seconds", "optimise_seconds", "strokes")},
                     indent=1))


def _plot(path: pathlib.Path, o, res) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    wp = np.asarray(o.wrist_path)
    a.plot(wp[:, 0], wp[:, 1], "-", label="wrist")
    th = np.linspace(0.0, 2.0 * math.pi, 200)
    a.plot(o.hub[0] + o.pushrim_radius_m * np.cos(th), o.hub[1] + o.pushrim_radius_m * np.sin(th), "k--", lw=0.8,
           label="pushrim")
    a.set_aspect("equal")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    a.legend()
    a.set_title(f"optimum: {o.cost_J_per_m:.3f} J/m")
    obj = np.array([p.objective if p.feasible else np.nan for p in res.path])
    b.plot(np.arange(len(obj)), obj, ".", ms=2)
    b.set_yscale("log")
    b.set_xlabel("evaluation")
    b.set_ylabel("cost of feasible points (J/m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
