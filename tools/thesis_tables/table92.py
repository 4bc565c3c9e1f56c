"""Table 9.2 and Table 9.3's five strokes (elbow 160 deg) under the lock rule before issue 15
(lock_margin_deg None: the Release 1 family's edge allowed) and the admissible rule (margins 0.5 and
1.0 deg), for docs/table-9-3.md.  Writes OUTDIR/table92.json (then: table93.py OUTDIR).

    PYTHONPATH=. .venv/bin/python tools/thesis_tables/table92.py OUTDIR [none 0.5 1.0]
"""
import json
import math
import pathlib
import sys
import time

import numpy as np

from wheelchair_ros.model.characteristics import stroke_characteristics
from wheelchair_ros.model.search import grid_search
from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

ROOT = pathlib.Path(__file__).resolve().parents[2]

TIMES = [0.04, 0.07, 0.10, 0.13, 0.16, 0.19, 0.22]
ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]
FIVE = {"piston": (0.04, -51), "roundest": (0.04, -20), "pc1_like": (0.17, -31), "elliptical": (0.22, -20),
        "pendulum": (0.22, -51)}
JUMPS = ("release (push -> release 1)", "release 1 -> release 2", "braking at contact (-> push)")


def characteristics(r):
    """Table 9.3's columns of a solved stroke, by the engine's one implementation (model.characteristics)."""
    ch = stroke_characteristics(r)
    rel = np.asarray(ch.wrist_path) - np.asarray(ch.wrist_path_hub)
    return {"max_shoulder_extension_deg": math.degrees(ch.max_shoulder_extension),
            "min_elbow_deg": math.degrees(ch.min_elbow_angle), "peak_wrist_height_m": float(ch.peak_wrist_height),
            "wrist_path_m": rel.tolist(), "pushrim_radius_m": float(ch.pushrim_radius)}


def cell_dict(c, r=None):
    d = c if isinstance(c, dict) else c.as_dict()
    r = r if r is not None else c.result
    if r is not None and r.success:
        led = r.ledger
        d["entries"] = {e.boundary: e.delta for e in led.entries}
        d["jumps"] = [led.entry(j).delta for j in JUMPS]
        d["dissipated_J"] = led.dissipated
        d["balance_residual_J"] = led.balance_residual
        e = led.entry("release 1 -> release 2")
        dv = np.asarray(e.velocities_after) - np.asarray(e.velocities_before)
        d["r1r2_dv_deg_s"] = np.degrees(dv).tolist()
        d["rule"] = r.phases["release1"].rule
        d["notes"] = list(r.phases["release1"].notes)
        if (d["release1_time_s"], d["upper_arm_end_deg"]) in [tuple(v) for v in FIVE.values()]:
            d["characteristics"] = characteristics(r)
    return d


def main():
    out = pathlib.Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    margins = [None if m == "none" else float(m) for m in (sys.argv[2:] or ["none", "0.5", "1.0"])]
    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    res = {}
    for m in margins:
        p = params.with_values(lock_margin_deg=m)
        t0 = time.time()
        g = grid_search(p, TIMES, ANGLES, [160.0], keep_results=True)
        secs = time.time() - t0
        # the Piston Cycle 1-like stroke (0.17 s) is off the grid: seeded by its 0.16 s neighbour
        nb = g.cell(0.16, -31).result
        r = solve_stroke(p.with_values(release1_time_s=0.17, upper_arm_end_deg=-31.0, elbow_limit_deg=160.0),
                         systems=nb.systems, guess=nb)
        extra = {"release1_time_s": 0.17, "upper_arm_end_deg": -31.0, "elbow_limit_deg": 160.0,
                 "success": r.success, "message": r.message,
                 "muscle_energy_J": r.ledger.muscle_energy if r.success else None,
                 "impact_loss_J": r.ledger.impact_loss if r.success else None, "lock_time_s": r.lock_time}
        res[str(m)] = {"seconds": secs, "message": g.message, "table": g.table(),
                       "cells": [cell_dict(c) for c in g.cells] + [cell_dict(extra, r)]}
        print(m, res[str(m)]["seconds"], g.message, flush=True)
        print(g.table(), flush=True)
    (out / "table92.json").write_text(json.dumps(res, indent=1))


main()
