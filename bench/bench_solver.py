"""Benchmark: one three-phase stroke and the 63-cell Table 9.2 grid, library solver vs a
thesis-style baseline measured in the same run.

Baseline (thesis 7.2): finite-difference Newton on the initial velocities, one scipy solve_ivp
(DOP853, rtol 1e-10) run of the model's reference equations per column of the Jacobian, with step
halving; Release 1 is solved at the lock time the library's rule chose (the baseline does not
search the family, which favours it), Release 2 is seeded by solve_bvp as the scipy prototype
(docs/modelling-choices.md#ledger-choices) had to be.  Both get the same straight-line first guesses for a cold stroke;
for the grid both walk the cells in the same serpentine order from the neighbouring solution.

JIT compilation is excluded from the medians and reported separately: a child process with an
empty numba cache times its first stroke.

    PYTHONPATH=. python bench/bench_solver.py [--repeats 5] [--baseline-repeats 5] [--baseline-cells 9]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_bvp, solve_ivp

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wheelchair_ros.model import mass_matrix, project_velocity, state_derivative, tangent_basis  # noqa: E402
from wheelchair_ros.model.clinical import ArmGeometry, boundary_configurations  # noqa: E402
from wheelchair_ros.model.search import grid_search  # noqa: E402
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke  # noqa: E402

TIMES = [0.04, 0.07, 0.10, 0.13, 0.16, 0.19, 0.22]
ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]


def _ivp(system, cons, y0, t0, t1):
    sol = solve_ivp(lambda t, y: state_derivative(system, y, cons), (t0, t1), y0, method="DOP853",
                    rtol=1e-10, atol=1e-11)
    return sol.y[:, -1]


def _fd_newton(residual, x0, tol=1e-9, max_iter=30):
    x = np.array(x0, float)
    r = residual(x)
    for it in range(max_iter):
        if np.max(np.abs(r)) < tol:
            return x, True, it
        J = np.empty((len(r), len(x)))
        for j in range(len(x)):
            h = 1e-6 * max(1.0, abs(x[j]))
            xp = x.copy()
            xp[j] += h
            J[:, j] = (residual(xp) - r) / h
        dx = -np.linalg.lstsq(J, r, rcond=None)[0]
        alpha = 1.0
        for _ in range(12):
            r_new = residual(x + alpha * dx)
            if np.all(np.isfinite(r_new)) and np.max(np.abs(r_new)) < np.max(np.abs(r)):
                break
            alpha *= 0.5
        x, r = x + alpha * dx, r_new
    return x, np.max(np.abs(r)) < tol, max_iter


def baseline_stroke(params, S, t_lock, guess=None):
    """Thesis-style solution of the three phases; returns (initial velocities per phase, ok)."""
    w = S.config.wheel
    bc = boundary_configurations(params, ArmGeometry(0.275, 0.253, w.pushrim_radius), w.free_deceleration)
    n = 2
    # Push: one tangent speed aimed at the wheel angle
    basis = tangent_basis(S.hub.jacobian(bc.contact))
    basis = basis if basis[2, 0] > 0 else -basis
    s0 = guess["push"] if guess else np.array([(bc.release[2] - bc.contact[2]) / bc.push_time / basis[2, 0]])
    push, ok1, _ = _fd_newton(lambda s: _ivp(S.push, (S.hub,), np.concatenate([bc.contact, basis @ s]), 0,
                                             bc.push_time)[2:3] - bc.release[2:3], s0)
    # Release 1 with the lock at t_lock
    q0, qf, T = bc.release[:2], bc.release1_end, bc.release1_time

    def r1(v):
        y = _ivp(S.arm, (), np.concatenate([q0, v]), 0.0, t_lock)
        g = S.limit.g(y[:n])
        vp = project_velocity(mass_matrix(S.arm, y[:n]), S.elbow.jacobian(y[:n]), y[n:])
        z = _ivp(S.arm, (S.elbow.__class__(S.arm, "upper_arm", "forearm", S.elbow.angle(y[:n]), "max"),),
                 np.concatenate([y[:n], vp]), t_lock, T)
        return np.array([g, z[0] - qf[0]])

    rel1, ok2, _ = _fd_newton(r1, guess["release1"] if guess else (qf - q0) / T)
    # Release 2, seeded by relaxation unless a neighbour's solution is given
    q0, qf, T = bc.release1_end, bc.contact[:2], bc.release2_time
    if guess:
        v2 = guess["release2"]
    else:
        tau = np.linspace(0, 1, 30)
        Y = np.vstack([q0[:, None] + (qf - q0)[:, None] * tau, np.repeat(((qf - q0) / T)[:, None], 30, 1)])
        relax = solve_bvp(lambda s, Y: T * np.array([state_derivative(S.arm, y) for y in Y.T]).T,
                          lambda a, b: np.concatenate([a[:n] - q0, b[:n] - qf]), tau, Y, tol=1e-6)
        v2 = relax.sol(0.0)[n:]
    rel2, ok3, _ = _fd_newton(lambda v: _ivp(S.arm, (), np.concatenate([q0, v]), 0.0, T)[:n] - qf, v2)
    return {"push": push, "release1": rel1, "release2": rel2}, ok1 and ok2 and ok3


def _interleaved(fns_repeats, rounds):
    """Median wall-clock and CPU seconds and the best wall-clock time per function, the functions
    taking turns for ``rounds`` rounds (each round calls function i ``repeats_i`` times), so that
    both see the same load from the other processes sharing the machine; CPU time is the less
    load-sensitive figure, the best time what an idle machine gives."""
    wall = [[] for _ in fns_repeats]
    cpu = [[] for _ in fns_repeats]
    for _ in range(rounds):
        for i, (fn, repeats) in enumerate(fns_repeats):
            for _ in range(repeats):
                t, c = time.perf_counter(), time.process_time()
                fn()
                wall[i].append(time.perf_counter() - t)
                cpu[i].append(time.process_time() - c)
    return [(float(np.median(w)), float(np.median(c)), float(np.min(w))) for w, c in zip(wall, cpu)]


def jit_first_call() -> float:
    """Seconds for import + first stroke in a child process with an empty numba cache."""
    code = ("import time; t = time.perf_counter(); "
            "from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke; "
            "solve_stroke(load_stroke_parameters('piston_cycle_1.yaml')); print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5,
                    help="library strokes per round, between two baseline strokes (default 5)")
    ap.add_argument("--baseline-repeats", type=int, default=5,
                    help="rounds, i.e. baseline strokes (default 5)")
    ap.add_argument("--baseline-cells", type=int, default=9,
                    help="grid cells the baseline solves (its grid time is the per-cell median x 63; default 9)")
    args = ap.parse_args()
    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    print("JIT: import + first stroke with an empty numba cache ...", file=sys.stderr)
    first = jit_first_call()
    ref = solve_stroke(params, systems=S)
    t_lock = ref.lock_time
    load_start = os.getloadavg()[0]
    (ours, ours_cpu, ours_best), (base, base_cpu, base_best) = _interleaved(
        [(lambda: solve_stroke(params, systems=S), args.repeats), (lambda: baseline_stroke(params, S, t_lock), 1)],
        args.baseline_repeats)
    vel, ok = baseline_stroke(params, S, t_lock)
    basis = tangent_basis(S.hub.jacobian(ref.boundaries.contact))
    basis = basis if basis[2, 0] > 0 else -basis
    agree = max(np.max(np.abs(basis @ vel["push"] - ref.phases["push"].v0)),
                *(np.max(np.abs(vel[k] - ref.phases[k].v0)) for k in ("release1", "release2")))
    print("one three-phase stroke, cold (straight-line first guesses; median):")
    print(f"  library  {ours * 1e3:9.2f} ms wall, {ours_cpu * 1e3:8.2f} ms CPU, best {ours_best * 1e3:7.2f} ms   "
          f"(min-cost lock-time search included)")
    print(f"  baseline {base * 1e3:9.2f} ms wall, {base_cpu * 1e3:8.2f} ms CPU, best {base_best * 1e3:7.2f} ms   "
          f"(converged: {ok}; initial velocities agree to {agree:.1e} rad/s)")
    print(f"  ratio    {base / ours:9.1f} x wall, {base_cpu / ours_cpu:6.1f} x CPU, {base_best / ours_best:6.1f} x best")
    print(f"  machine load (1-min average) {load_start:.2f} at the start, {os.getloadavg()[0]:.2f} at the end, "
          f"{os.cpu_count()} cores")
    print(f"  JIT compile + import (first call, empty cache, excluded above): {first:.2f} s")
    t, c = time.perf_counter(), time.process_time()
    grid = grid_search(params, TIMES, ANGLES, [160.0], keep_results=True)
    t_grid, c_grid = time.perf_counter() - t, time.process_time() - c
    failed = len(grid.failed())
    # baseline: a spread of cells, each warm-started from the library's neighbouring solution
    idx = np.linspace(1, len(grid.cells) - 1, args.baseline_cells).astype(int)
    per_cell = []
    for i in idx:
        c = grid.cells[i]
        neighbour = grid.cells[i - 1].result
        guess = {k: neighbour.phases[k].v0 for k in ("release1", "release2")}
        basis = tangent_basis(S.hub.jacobian(neighbour.boundaries.contact))
        basis = basis if basis[2, 0] > 0 else -basis
        guess["push"] = basis.T @ neighbour.phases["push"].v0
        p = params.with_values(release1_time_s=c.release1_time_s, upper_arm_end_deg=c.upper_arm_end_deg)
        t = time.perf_counter()
        baseline_stroke(p, S, c.lock_time_s, guess)
        per_cell.append(time.perf_counter() - t)
    base_grid = float(np.median(per_cell)) * len(grid.cells)
    print("Table 9.2 grid, 63 cells, warm starts from neighbouring cells:")
    print(f"  library  {t_grid:9.2f} s wall, {c_grid:6.2f} s CPU   ({failed} cells failed; min-cost lock "
          f"search in every cell, the baseline is given the lock times)")
    print(f"  baseline {base_grid:9.2f} s    (median of {len(per_cell)} warm-started cells x 63)")
    print(f"  ratio    {base_grid / t_grid:9.1f} x")


if __name__ == "__main__":
    main()
