"""The Release 1 -> Release 2 velocity jump along Release 1 time (0.04 s to the recovery time) per
Table 9.2 row (elbow 160 deg): its smallest norm (refined by a bounded scalar minimisation), where
its energy changes sign, and the two-phase cycle seeded from the smallest jump (docs/table-9-3.md).

    PYTHONPATH=. .venv/bin/python tools/thesis_tables/sweep.py OUT.json MARGIN   (MARGIN: none, 0.5, ...)
"""
import json
import math
import pathlib
import sys
import time

import numpy as np
from scipy.optimize import minimize_scalar

from wheelchair_ros.model import mass_matrix
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke
from wheelchair_ros.model.two_phase import solve_two_phase

ROOT = pathlib.Path(__file__).resolve().parents[2]

ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]
out, margin = sys.argv[1], (None if sys.argv[2] == "none" else float(sys.argv[2]))
params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml").with_values(lock_margin_deg=margin, elbow_limit_deg=160.0)
S = build_systems(params)
T1 = np.round(np.arange(0.04, 0.4401, 0.01), 4)


def jump(r):
    e = r.ledger.entry("release 1 -> release 2")
    dv = np.asarray(e.velocities_after[:2]) - np.asarray(e.velocities_before[:2])
    M = mass_matrix(S.arm, r.boundaries.release1_end)
    return {"norm_deg_s": float(np.degrees(np.linalg.norm(dv))), "mnorm_sqrtJ": float(math.sqrt(dv @ M @ dv)),
            "dv_deg_s": np.degrees(dv).tolist(), "dE_J": e.delta, "muscle_J": r.ledger.muscle_energy,
            "impact_J": r.ledger.impact_loss, "lock_time_s": r.lock_time}


rows = {}
t0 = time.time()
for a in ANGLES:
    prev, pts = None, []
    for t1 in T1:
        r = solve_stroke(params.with_values(release1_time_s=float(t1), upper_arm_end_deg=float(a)), systems=S, guess=prev)
        if r.success:
            prev = r
            pts.append({"t1": float(t1), **jump(r)})
        else:
            pts.append({"t1": float(t1), "failed": r.message[:300]})
    ok = [p for p in pts if "failed" not in p]
    best = min(ok, key=lambda p: p["norm_deg_s"])
    cache = {}

    def f(t1):
        r = solve_stroke(params.with_values(release1_time_s=float(t1), upper_arm_end_deg=float(a)), systems=S)
        if not r.success:
            return 1e9
        cache[float(t1)] = r
        return jump(r)["norm_deg_s"]

    lo, hi = max(0.04, best["t1"] - 0.01), min(0.44, best["t1"] + 0.01)
    m = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
    rbest = cache.get(float(m.x))
    refined = {"t1": float(m.x), **jump(rbest)} if rbest is not None else None
    signs = [p["dE_J"] for p in ok]
    changes = [(ok[i]["t1"], ok[i + 1]["t1"]) for i in range(len(ok) - 1) if signs[i] * signs[i + 1] < 0]
    # the two-phase cycle seeded from the minimal-jump stroke's Release 1 velocities
    tp = solve_two_phase(params, systems=S, seeds=[rbest.phases["release1"].v0] if rbest is not None else [])
    rows[str(a)] = {"points": pts, "grid_min": best, "refined_min": refined, "energy_sign_changes": changes,
                    "two_phase_from_min": {"success": tp.success, "message": tp.message[:300], "notes": list(tp.notes),
                                           "muscle_J": tp.ledger.muscle_energy if tp.ledger else None,
                                           "impact_J": tp.ledger.impact_loss if tp.ledger else None,
                                           "v0_deg_s": np.degrees(tp.recovery.v0).tolist() if tp.recovery else None}}
    print(a, f"{time.time()-t0:.0f}s", "min norm", best["t1"], round(best["norm_deg_s"], 2), "refined", refined and
          (round(refined["t1"], 5), round(refined["norm_deg_s"], 3), round(refined["dE_J"], 4)), "sign changes", changes,
          "two-phase", tp.success, tp.ledger and round(tp.ledger.muscle_energy, 3), flush=True)
tp0 = solve_two_phase(params, systems=S)
rows["two_phase_default"] = {"success": tp0.success, "notes": list(tp0.notes), "ledger": tp0.ledger.as_dict() if tp0.ledger else None}
json.dump(rows, open(out, "w"), indent=1)
