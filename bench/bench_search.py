"""Benchmark: the motion-space search and its building blocks (issue 15, "Performance"); each
section prints its figures with a ratio against a baseline measured in the same run (medians of
repeats; the machine is shared, so the ratio is the figure to compare).

* ``solve_end_to_end``: ``wheelchair-ros solve --params config/piston_cycle_1.yaml`` as a fresh
  process, warm (the compiled model loaded from its cache), against a bare interpreter that only
  imports numpy, SciPy's optimisers and numba (the floor any solve pays; numba without the
  ``coverage`` package, as the command runs it, see ``wheelchair_ros.cli.run``) and against the same
  solve through ``cli.main`` in a plain interpreter (without run's start-up and exit savings); then the first solve
  after ``make setup`` (an empty numba cache, setup's warm-up step, then the solve) and the
  warm-up step itself when the cache is already fresh (what every later ``make setup`` pays).
* ``one_stroke``: one cold Piston Cycle 1 stroke (straight-line first guesses, the min-cost
  lock-time search included) against the thesis-style baseline of bench/bench_solver.py (its code
  unchanged), interleaved so both see the same load; the same stroke with its lock time given (the
  baseline's work: one Release 1 member, where the stroke searches the lock times and judges
  admissibility; context only, the target is the stroke's); then the part of the stroke spent in
  compiled code (what the ratio would be with no Python around it).
* ``throughput``: strokes per second of one Table 9.4-style grid (elbow limit x upper-arm end angle x
  Release 1 time; one chunk per elbow limit) on every backend in the same run: serial, the process
  pool with 2 workers, Dask with 1 and 2 workers.  "Warm": the fork server (the pool's and the
  LocalCluster's workers are forked from it, the model already imported) and, for Dask, the
  LocalCluster are started before the clock runs; the cold start-up is printed on its own.  Every
  backend's table is checked equal to the serial one.  The backends take turns for ``--rounds`` rounds
  (this machine's speed drifts by tens of percent within a minute) and the medians are compared.

    PYTHONPATH=. python bench/bench_search.py [--sections one_stroke,...] [--repeats 5] [--no-cold] [--rounds 3]
                                              [--elbows 4] [--angles 5] [--times 4]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench"), str(ROOT / "tools")]

SOLVE = [sys.executable, "-m", "wheelchair_ros.cli", "solve", "--params", "config/piston_cycle_1.yaml"]
SOLVE_MAIN = [sys.executable, "-c", "import sys; from wheelchair_ros.cli import main; "
              "sys.exit(main(['solve', '--params', 'config/piston_cycle_1.yaml']))"]
FLOOR = [sys.executable, "-c", "import sys; sys.modules['coverage'] = None; import numpy, scipy.optimize, numba"]


def _child(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall-clock and CPU seconds (user + system) of one child process run to its end."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, env=env or _env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _env(**extra: str) -> dict[str, str]:
    """The children's environment: this tree on the path, and Python's bytecode cache on as on a
    user's machine (a sandbox may set PYTHONDONTWRITEBYTECODE, which recompiles every project module
    from source at each start)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), **extra)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _medians(samples: list[tuple[float, float]]) -> tuple[float, float, float]:
    wall, cpu = np.array(samples).T
    return float(np.median(wall)), float(np.median(cpu)), float(np.min(wall))


def _load() -> str:
    return f"load (1-min average) {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores"


def solve_end_to_end(repeats: int = 5, cold: bool = True) -> dict[str, float]:
    """`wheelchair-ros solve` as a fresh process, warm and after `make setup` (see module)."""
    from setup_env import WARM_SCRIPT

    print(f"== solve_end_to_end: {' '.join(SOLVE[1:])}  ({_load()})")
    _child(SOLVE)                                  # make sure this tree's cache is fresh
    solve, plain, floor = [], [], []
    for _ in range(repeats):                       # interleaved: all see the same load
        solve.append(_child(SOLVE))
        plain.append(_child(SOLVE_MAIN))
        floor.append(_child(FLOOR))
    (sw, sc, sb), (pw, pc, pb), (fw, fc, fb) = _medians(solve), _medians(plain), _medians(floor)
    print(f"  solve, warm        {sw:7.2f} s wall, {sc:6.2f} s CPU, best {sb:6.2f} s   (target <= 1 s wall)")
    print(f"  through cli.main   {pw:7.2f} s wall, {pc:6.2f} s CPU, best {pb:6.2f} s   "
          f"(coverage imported, the exit's full collection: run() saves {pw - sw:.2f} s)")
    print(f"  floor (imports)    {fw:7.2f} s wall, {fc:6.2f} s CPU, best {fb:6.2f} s   "
          f"(python -c 'import numpy, scipy.optimize, numba', without coverage)")
    print(f"  ratio solve/floor  {sw / fw:7.2f} x wall, {sc / fc:6.2f} x CPU")
    out = {"solve_warm_wall_s": sw, "solve_warm_cpu_s": sc, "solve_main_wall_s": pw, "floor_wall_s": fw,
           "floor_cpu_s": fc}
    warm = [sys.executable, "-c", WARM_SCRIPT]
    fresh = [_child(warm) for _ in range(max(1, repeats // 2))]
    ww, wc, _ = _medians(fresh)
    print(f"  setup's warm-up step, cache fresh: {ww:6.2f} s wall, {wc:6.2f} s CPU (every later make setup)")
    out.update(setup_warm_fresh_wall_s=ww)
    if cold:
        with tempfile.TemporaryDirectory() as cache:
            env = _env(NUMBA_CACHE_DIR=cache)       # an empty cache: a fresh checkout's make setup
            cw, cc = _child(warm, env)
            first = _child(SOLVE, env)
        print(f"  setup's warm-up step, empty cache: {cw:6.2f} s wall, {cc:6.2f} s CPU (compiles the model once)")
        print(f"  first solve after make setup      {first[0]:6.2f} s wall, {first[1]:6.2f} s CPU   (target <= 2 s wall)")
        out.update(setup_warm_cold_wall_s=cw, first_solve_wall_s=first[0], first_solve_cpu_s=first[1])
    return out


def one_stroke(repeats: int = 5, rounds: int = 5) -> dict[str, float]:
    """One cold stroke, library vs the thesis-style baseline of bench_solver (see module)."""
    from bench_solver import _interleaved, baseline_stroke

    from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke

    print(f"== one_stroke: Piston Cycle 1, straight-line first guesses  ({_load()})")
    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    ref = solve_stroke(params, systems=S)
    t_lock = ref.lock_time
    baseline_stroke(params, S, t_lock)              # warm both (SciPy's first calls)
    fixed = replace(params, lock_time_s=t_lock)    # the baseline's work: one Release 1 member, its lock time given
    (ours, ours_cpu, ours_best), (base, base_cpu, base_best), (one, one_cpu, _) = _interleaved(
        [(lambda: solve_stroke(params, systems=S), repeats), (lambda: baseline_stroke(params, S, t_lock), 1),
         (lambda: solve_stroke(fixed, systems=S), repeats)], rounds)
    print(f"  library  {ours * 1e3:9.2f} ms wall, {ours_cpu * 1e3:8.2f} ms CPU, best {ours_best * 1e3:7.2f} ms   "
          f"(muscle {ref.ledger.muscle_energy:.9f} J, impact {ref.ledger.impact_loss:.9f} J)")
    print(f"  baseline {base * 1e3:9.2f} ms wall, {base_cpu * 1e3:8.2f} ms CPU, best {base_best * 1e3:7.2f} ms")
    print(f"  ratio    {base / ours:9.1f} x wall, {base_cpu / ours_cpu:6.1f} x CPU, {base_best / ours_best:6.1f} x best"
          f"   (target >= 100 x)")
    print(f"  like for like: the library with the lock time given ({t_lock:.6f} s, lock_time_s) {one * 1e3:.2f} ms, "
          f"{base / one:.1f} x the baseline (the baseline solves that one Release 1 member; the stroke above "
          f"searches the lock times and judges each member's admissibility)")
    compiled, kernels = _compiled_share(lambda: solve_stroke(params, systems=S), repeats)
    print(f"  of which compiled code {compiled * 1e3:6.2f} ms a stroke ({', '.join(kernels)}): with no Python "
          f"around it the ratio would be {base / compiled:.1f} x")
    return {"stroke_wall_ms": ours * 1e3, "stroke_cpu_ms": ours_cpu * 1e3, "baseline_wall_ms": base * 1e3,
            "ratio_wall": base / ours, "ratio_cpu": base_cpu / ours_cpu, "compiled_ms": compiled * 1e3,
            "fixed_lock_wall_ms": one * 1e3, "fixed_lock_ratio": base / one}


def _compiled_share(stroke, repeats: int) -> tuple[float, list[str]]:
    """Seconds a stroke spends inside the compiled entry points (integrate.entry_point: every call
    from Python into compiled code goes through one), and the dearest of them (ms a stroke)."""
    from wheelchair_ros.model import integrate

    spent: dict[str, float] = {}
    call = integrate._Entry.__call__

    def timed(entry, *args):
        t = time.perf_counter()
        try:
            return entry.call(*args)
        finally:
            name = entry.dispatcher.py_func.__name__
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t

    integrate._Entry.__call__ = timed
    try:
        for _ in range(repeats):
            stroke()
    finally:
        integrate._Entry.__call__ = call
    top = sorted(spent.items(), key=lambda kv: -kv[1])[:3]
    return sum(spent.values()) / repeats, [f"{k} {v / repeats * 1e3:.2f}" for k, v in top]


def _space(elbows: int, angles: int, times: int):
    from wheelchair_ros.model.search import table92_space
    from wheelchair_ros.model.stroke import load_stroke_parameters

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    return table92_space(params, np.linspace(0.04, 0.22, times), np.linspace(-51.0, -20.0, angles),
                         np.linspace(160.0, 180.0, elbows) if elbows > 1 else [160.0])


def _same(a, b) -> bool:
    return all(list(map(repr, a.column(n).to_pylist())) == list(map(repr, b.column(n).to_pylist()))
               for n in a.column_names)


def throughput(elbows: int = 4, angles: int = 5, times: int = 4, rounds: int = 3) -> dict[str, float]:
    """Strokes/s per backend (module docstring), the backends taking turns for ``rounds`` rounds so
    that each sees the same load (this machine's speed drifts by tens of percent within a minute);
    returns {backend: median strokes/s}."""
    from distributed import Client

    from wheelchair_ros.model.search import run_search
    from wheelchair_ros.model.search_backends import local_cluster, worker_context

    space = _space(elbows, angles, times)
    n = space.size()
    print(f"== throughput: {elbows} x {angles} x {times} = {n} strokes in {len(space.chunks())} chunks, "
          f"{rounds} rounds  ({_load()})")
    worker_context()                                              # the fork server imports the model once
    run_search(_space(1, 1, 1), backend="serial")                 # JIT caches and imports warm here
    rates: dict[str, list[float]] = {}
    reference = None

    def timed(label, **kw):
        nonlocal reference
        t0 = time.perf_counter()
        result = run_search(space, **kw)
        dt = time.perf_counter() - t0
        table = result.table()
        same = reference is None or _same(table, reference)
        reference = table if reference is None else reference
        rates.setdefault(label, []).append(n / dt)
        kinds = ", ".join(f"{k} {v}" for k, v in result.counts().items() if v)
        print(f"  {label:<10} {dt:8.2f} s  {n / dt:7.1f} strokes/s  {kinds}"
              f"{'' if same else '  TABLE DIFFERS FROM SERIAL'}")

    for k in range(rounds):
        print(f"  round {k + 1}")
        timed("serial", backend="serial")
        timed("pool 2", backend="pool", workers=2)
        for w in (1, 2):      # a cluster only while it runs: its scheduler's threads would slow the others
            t0 = time.perf_counter()
            with local_cluster(w) as cluster, Client(cluster) as client:
                client.wait_for_workers(w)
                print(f"  LocalCluster({w}) start: {time.perf_counter() - t0:.2f} s (before the clock runs)")
                timed(f"dask {w}", scheduler=cluster.scheduler_address)
    out = {label: float(np.median(r)) for label, r in rates.items()}
    print("  medians: " + ", ".join(f"{label} {r:.1f}/s" for label, r in out.items()))
    print(f"  pool 2 / serial = {out['pool 2'] / out['serial']:.2f};  dask 1 / serial = "
          f"{out['dask 1'] / out['serial']:.2f};  dask 2 / pool 2 = {out['dask 2'] / out['pool 2']:.2f} "
          f"(target >= 0.90: Dask's overhead under 10 %);  pool 2: {out['pool 2']:.1f} strokes/s (target >= 130)")
    per_round = [d / p for d, p in zip(rates["dask 2"], rates["pool 2"])]
    print(f"  dask 2 / pool 2 per round: {', '.join(f'{x:.2f}' for x in per_round)}")
    return out


SECTIONS = ("solve_end_to_end", "one_stroke", "throughput")
"""The bench's sections, in order (each a function of this module)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated sections to run (default: all: {', '.join(SECTIONS)})")
    ap.add_argument("--repeats", type=int, default=5, help="repeats per figure (medians; default 5)")
    ap.add_argument("--no-cold", action="store_true",
                    help="solve_end_to_end: skip the first solve with an empty cache (it compiles, ~80 s of CPU)")
    ap.add_argument("--elbows", type=int, default=4)
    ap.add_argument("--angles", type=int, default=5)
    ap.add_argument("--times", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3, help="throughput: rounds of all backends in turn (medians)")
    args = ap.parse_args(argv)
    chosen = [s.strip() for s in args.sections.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        ap.error(f"--sections: unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    for name in chosen:
        if name == "solve_end_to_end":
            solve_end_to_end(args.repeats, cold=not args.no_cold)
        elif name == "one_stroke":
            one_stroke(args.repeats, args.repeats)
        else:
            throughput(args.elbows, args.angles, args.times, args.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
