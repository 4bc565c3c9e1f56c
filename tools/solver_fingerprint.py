"""Fingerprint of the stroke solver's results, to show that a refactor or a speed-up changed no number.

Solves fixed work and keeps the ``repr`` of every value, so two fingerprints are equal only if
every float is equal bit for bit:

* the search tables of two Table 9.2-style grids (bench/bench_search.py's 4 x 5 x 4 and 5 x 7 x 9,
  serial, continuation included) and of a 3 x 5 x 5 grid under the old lock rule
  (``lock_margin_deg`` None), every column;
* the cold Piston Cycle 1 stroke under both rules, ``StrokeResult.as_dict()`` (messages and notes
  included; the checkout's path masked);
* twelve two-phase cycles (Release 1 time 0.04-0.22 s x upper-arm end -51/-31/-20 deg).

    python tools/solver_fingerprint.py --out before.pkl          # on the old commit
    python tools/solver_fingerprint.py --compare before.pkl      # on the new one: exit 1 if anything differs

About 10 s with a warm numba cache (a kernel change recompiles first, 80-100 s).  A difference is
listed per table column (how many rows) or per stroke, with the largest numeric difference.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import pickle
import sys
from dataclasses import replace

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]


def fingerprint() -> dict:
    import numpy as np

    import bench_search
    from wheelchair_ros.model.search import run_search, table92_space
    from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke
    from wheelchair_ros.model.two_phase import solve_two_phase

    def columns(space) -> dict[str, list[str]]:
        table = run_search(space, backend="serial").table()
        return {name: [repr(v) for v in table.column(name).to_pylist()] for name in table.column_names}

    def as_json(result) -> str:
        d = result.as_dict()
        d.pop("files", None)
        return json.dumps(d, default=repr, sort_keys=True).replace(str(ROOT), "ROOT")

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    out = {f"grid {e}x{a}x{t}": columns(bench_search._space(e, a, t)) for e, a, t in ((4, 5, 4), (5, 7, 9))}
    old = replace(params, lock_margin_deg=None)
    out["grid 3x5x5, old rule"] = columns(table92_space(old, np.linspace(0.04, 0.22, 5), np.linspace(-51.0, -20.0, 5),
                                                       np.linspace(160.0, 180.0, 3)))
    out["stroke, admissible rule"] = as_json(solve_stroke(params))
    out["stroke, old rule"] = as_json(solve_stroke(old))
    for t1 in (0.04, 0.10, 0.17, 0.22):
        for upper in (-51.0, -31.0, -20.0):
            out[f"two-phase {t1}/{upper}"] = as_json(solve_two_phase(replace(params, release1_time_s=t1,
                                                                               upper_arm_end_deg=upper)))
    return out


def _largest(a: list[str], b: list[str]) -> str:
    worst = 0.0
    for x, y in zip(a, b):
        try:
            worst = max(worst, abs(float(x) - float(y)))
        except ValueError:
            return "not numbers"
    return f"largest difference {worst:.3g}"


def differences(ref: dict, new: dict) -> list[str]:
    found = []
    for key in sorted(set(ref) | set(new)):
        if key not in ref or key not in new:
            found.append(f"{key}: only in {'the new' if key in new else 'the reference'} fingerprint")
        elif isinstance(ref[key], dict):
            for col in sorted(set(ref[key]) | set(new[key])):
                a, b = ref[key].get(col, []), new[key].get(col, [])
                if a != b:
                    rows = sum(x != y for x, y in zip(a, b)) + abs(len(a) - len(b))
                    found.append(f"{key}, column {col}: {rows} of {len(a)} rows differ ({_largest(a, b)})")
        elif ref[key] != new[key]:
            found.append(f"{key}: differs")
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", type=pathlib.Path, help="write the fingerprint to this file")
    group.add_argument("--compare", type=pathlib.Path, help="compare with a fingerprint written by --out")
    args = ap.parse_args(argv)
    if args.compare is not None and not args.compare.is_file():
        print(f"solver_fingerprint: no fingerprint at {args.compare}: write one with --out on the reference commit")
        return 2
    new = fingerprint()
    if args.out is not None:
        args.out.write_bytes(pickle.dumps(new))
        print(f"wrote {args.out} ({len(new)} entries)")
        return 0
    found = differences(pickle.loads(args.compare.read_bytes()), new)
    for line in found:
        print(line)
    print(f"{'identical' if not found else f'{len(found)} differences'} ({len(new)} entries)")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
