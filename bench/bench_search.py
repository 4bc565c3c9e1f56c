"""Benchmark: the motion-space search (issue 15).

``throughput``: strokes per second of one Table 9.4-style grid (elbow limit x upper-arm end angle x
Release 1 time; one chunk per elbow limit) on every backend in the same run: serial, the process
pool with 2 workers, Dask with 1 and 2 workers.  "Warm": the fork server (the pool's and the
LocalCluster's workers are forked from it, the model already imported) and, for Dask, the
LocalCluster are started before the clock runs; the cold start-up is printed on its own.  Every
backend's table is checked equal to the serial one.

    PYTHONPATH=. python bench/bench_search.py [--elbows 4] [--angles 5] [--times 4]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _space(elbows: int, angles: int, times: int):
    from wheelchair_ros.model.search import table92_space
    from wheelchair_ros.model.stroke import load_stroke_parameters

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    return table92_space(params, np.linspace(0.04, 0.22, times), np.linspace(-51.0, -20.0, angles),
                         np.linspace(160.0, 180.0, elbows) if elbows > 1 else [160.0])


def _same(a, b) -> bool:
    return all(list(map(repr, a.column(n).to_pylist())) == list(map(repr, b.column(n).to_pylist()))
               for n in a.column_names)


def throughput(elbows: int = 4, angles: int = 5, times: int = 4) -> dict[str, float]:
    """Strokes/s per backend (module docstring); returns {backend: strokes/s}."""
    from distributed import Client

    from wheelchair_ros.model.search import run_search
    from wheelchair_ros.model.search_backends import local_cluster, worker_context

    space = _space(elbows, angles, times)
    n = space.size()
    print(f"throughput: {elbows} x {angles} x {times} = {n} strokes in {len(space.chunks())} chunks; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    worker_context()                                              # the fork server imports the model once
    run_search(_space(1, 1, 1), backend="serial")                 # JIT caches and imports warm here
    out, reference = {}, None

    def timed(label, **kw):
        nonlocal reference
        t0 = time.perf_counter()
        result = run_search(space, **kw)
        dt = time.perf_counter() - t0
        table = result.table()
        same = reference is None or _same(table, reference)
        reference = table if reference is None else reference
        out[label] = n / dt
        kinds = ", ".join(f"{k} {v}" for k, v in result.counts().items() if v)
        print(f"  {label:<10} {dt:8.2f} s  {n / dt:7.1f} strokes/s  {kinds}"
              f"{'' if same else '  TABLE DIFFERS FROM SERIAL'}")

    timed("serial", backend="serial")
    timed("pool 2", backend="pool", workers=2)
    for w in (1, 2):
        t0 = time.perf_counter()
        with local_cluster(w) as cluster, Client(cluster) as client:
            client.wait_for_workers(w)
            print(f"  LocalCluster({w}) start: {time.perf_counter() - t0:.2f} s")
            timed(f"dask {w}", scheduler=cluster.scheduler_address)
    if "pool 2" in out and "dask 2" in out:
        print(f"  dask 2 / pool 2 = {out['dask 2'] / out['pool 2']:.2f}")
    return out


SECTIONS = ("solve", "stroke", "throughput")
"""The bench's sections, in order (each a function of this module; those present run)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--elbows", type=int, default=4)
    ap.add_argument("--angles", type=int, default=5)
    ap.add_argument("--times", type=int, default=4)
    args = ap.parse_args(argv)
    for name in SECTIONS:
        section = globals().get(name)
        if name == "throughput":
            section(args.elbows, args.angles, args.times)
        elif section is not None:
            section()
    return 0


if __name__ == "__main__":
    sys.exit(main())
