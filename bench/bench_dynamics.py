"""Microseconds per right-hand-side evaluation: reference, fast path, sympy baseline.

Systems: the 2-segment arm (unconstrained, Eq. 6.24) and the 3-segment push system with the
fixed hub (KKT, Eq. 6.30). For each: the reference numpy matrix form, the numba fast path called
from Python and from inside a compiled loop, and a sympy-lambdified baseline (the test suite's
independent Lagrangian, lambdified M and bias plus a numpy solve) measured in the same run;
ratios are baseline time / time.

Run: PYTHONPATH=. python bench/bench_dynamics.py [--repeat N]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import timeit

import numpy as np
from numba import njit

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))  # the independent sympy derivation lives with the tests

from model_fixtures import config, sympy_model  # noqa: E402
from wheelchair_ros.model import (FixedHub, build_system, constrained_acceleration,  # noqa: E402
                                  unconstrained_acceleration)
from wheelchair_ros.model import fast  # noqa: E402
from wheelchair_ros.model.impact import tangent_basis  # noqa: E402


@njit(cache=False)  # a cached caller would keep stale copies of the kernels after edits
def _loop(p, theta, omega, count):
    out = np.empty(fast.output_size(p))
    work = np.empty(fast.work_size(p))
    th = theta.copy()
    acc = 0.0
    for i in range(count):
        th[0] = theta[0] + 1e-9 * (i & 1023)
        fast.accelerations_work(p, th, omega, out, work)
        acc += out[0]
    return acc


def per_call(fn, repeat: int) -> float:
    """Best-of-5 microseconds per call."""
    number = max(1, repeat)
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def in_loop(p, theta, omega, count: int) -> float:
    _loop(p, theta, omega, 10)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        _loop(p, theta, omega, count)
        best = min(best, time.perf_counter() - t0)
    return best / count * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20000,
                        help="calls per timing sample from Python (default 20000)")
    args = parser.parse_args(argv)
    cfg = config("athlete_piston")
    theta3 = np.radians([-43.575, -85.825, 37.711])

    arm = build_system(cfg, "none")
    th_a, om_a = theta3[:2].copy(), np.array([3.0, -4.0])
    push = build_system(cfg, "attached")
    hub = FixedHub.at_configuration(push, theta3)
    tangent = tangent_basis(hub.jacobian(theta3))[:, 0]
    om_p = tangent * (16.0 / tangent[2])

    print("building the sympy baseline ...", file=sys.stderr)
    sym_arm = sympy_model("athlete_piston", "none")
    sym_push = sympy_model("athlete_piston", "attached", True)
    p_arm, p_push = fast.pack(arm), fast.pack(push, [hub])
    out_a, out_p = np.empty(fast.output_size(p_arm)), np.empty(fast.output_size(p_push))
    fast.accelerations(p_arm, th_a, om_a, out_a)       # compile (or load the cache)
    fast.accelerations(p_push, theta3, om_p, out_p)

    rows = []
    for label, baseline, reference, p, th, om, out in [
        ("2-segment arm, unconstrained",
         lambda: sym_arm.free_acceleration(th_a, om_a),
         lambda: unconstrained_acceleration(arm, th_a, om_a), p_arm, th_a, om_a, out_a),
        ("3-segment push, fixed hub (KKT)",
         lambda: sym_push.hub_acceleration(theta3, om_p),
         lambda: constrained_acceleration(push, [hub], theta3, om_p, check=False),
         p_push, theta3, om_p, out_p),
    ]:
        print(f"timing {label} ...", file=sys.stderr)
        base = per_call(baseline, args.repeat // 10)
        ref = per_call(reference, args.repeat // 10)
        py = per_call(lambda: fast.accelerations(p, th, om, out), args.repeat)
        loop = in_loop(p, th, om, 2_000_000)
        rows.append((label, base, ref, py, loop))

    print(f"{'system':34s} {'variant':28s} {'us/call':>10s} {'vs sympy':>10s}")
    for label, base, ref, py, loop in rows:
        for variant, t in [("sympy lambdify baseline", base), ("reference numpy", ref),
                           ("fast path from Python", py), ("fast path in njit loop", loop)]:
            print(f"{label:34s} {variant:28s} {t:10.3f} {base / t:9.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
