"""Speed of the marker analysis (issue 5).

Prints, for a 10-minute 120 Hz synthetic 18-marker trial:
  * frames/s of the full offline chain (gap fill, filter, projection, 2D+3D angles, energies,
    cycles) with a fixed cutoff, and the automatic (residual) cutoff selection timed separately;
  * microseconds per frame of the streaming chain (StreamingAnalyzer.step);
  * a naive per-frame pure-Python loop doing the streaming chain's work (biquads, plane,
    projection, angles, rates, Table 5.1 energies, push band), measured in this run on a slice,
    with the ratios (the offline chain does more: gap fill, 3D frames and energies, cycles).
Every figure is the median of ``--repeat`` timings (default 3).
Run: PYTHONPATH=. python bench/bench_analysis.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from wheelchair_ros.analysis import filters, markerset, pipeline, streaming, synth
from wheelchair_ros.analysis.energies import BodyParameters


def naive_chain(pos: np.ndarray, labels: tuple[str, ...], fs: float, cutoff: float, push_distance: float) -> list:
    """The per-frame loop a first implementation would write, doing the streaming chain's work:
    causal biquad per channel, sagittal plane and projection, five planar angles, central
    differences one frame late, Table 5.1 energies and the wrist-hub push band."""
    prm = BodyParameters()
    up, fo = prm.upper_arm, prm.forearm
    sos = filters.design_lowpass(fs, cutoff).sos[0]
    b0, b1, b2, _, a1, a2 = (float(v) for v in sos)
    n, m, _ = pos.shape
    z1 = [[0.0] * 3 for _ in range(m)]
    z2 = [[0.0] * 3 for _ in range(m)]
    names = ("LTUB", "RTUB", "C7", "L5", "LLEP", "LMEP", "LRAD", "LULN", "LHUB")
    idx = {k: labels.index(k) for k in names}
    hist: list[tuple[float, float]] = []
    on_rim, out = False, []
    for f in range(n):
        y = [[0.0] * 3 for _ in range(m)]
        for k in range(m):
            for a in range(3):
                x = float(pos[f, k, a])
                v = b0 * x + z1[k][a]
                z1[k][a] = b1 * x - a1 * v + z2[k][a]
                z2[k][a] = b2 * x - a2 * v
                y[k][a] = v
        tl, tr, c7, l5 = (y[idx[k]] for k in ("LTUB", "RTUB", "C7", "L5"))
        mid = [(tl[i] + tr[i]) / 2 for i in range(3)]
        u = [c7[i] - mid[i] for i in range(3)]
        w = [l5[i] - mid[i] for i in range(3)]
        nrm = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
        nn = math.sqrt(sum(c * c for c in nrm))
        nrm = [c / nn for c in nrm]
        ey = [-nrm[2] * nrm[0], -nrm[2] * nrm[1], 1.0 - nrm[2] * nrm[2]]
        ny = math.sqrt(sum(c * c for c in ey))
        ey = [c / ny for c in ey]
        ex = [ey[1] * nrm[2] - ey[2] * nrm[1], ey[2] * nrm[0] - ey[0] * nrm[2], ey[0] * nrm[1] - ey[1] * nrm[0]]

        def flat(p):
            v = [p[i] - mid[i] for i in range(3)]
            return (sum(v[i] * ex[i] for i in range(3)), sum(v[i] * ey[i] for i in range(3)))

        def mean(a, b):
            return [(y[idx[a]][i] + y[idx[b]][i]) / 2 for i in range(3)]

        sh, el, wr, hub, lo = flat(tl), flat(mean("LLEP", "LMEP")), flat(mean("LRAD", "LULN")), \
            flat(y[idx["LHUB"]]), flat(l5)

        def ang(o, p, q):
            ax, ay, bx, by = p[0] - o[0], p[1] - o[1], q[0] - o[0], q[1] - o[1]
            return math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)

        th_up = math.atan2(el[1] - sh[1], el[0] - sh[0])
        th_fo = math.atan2(wr[1] - el[1], wr[0] - el[0])
        angles = (th_up, th_fo, math.atan2(hub[1] - wr[1], hub[0] - wr[0]), ang(sh, el, lo), ang(el, sh, wr),
                  ang(wr, el, hub))
        hist.append((th_up, th_fo))
        energy = None
        if len(hist) >= 3:
            (u0, f0), (u1, f1) = hist[-3], hist[-2]
            wu, wf = (th_up - u0) * fs / 2, (th_fo - f0) * fs / 2
            energy = (0.5 * up.mass * up.com_from_proximal ** 2 * wu ** 2,
                      0.5 * fo.mass * (fo.com_from_proximal ** 2 * wf ** 2 + up.length ** 2 * wu ** 2
                                       + 2 * up.length * fo.com_from_proximal * math.cos(u1 - f1) * wu * wf),
                      up.mass * prm.g * up.com_from_proximal * math.sin(u1))
        d = math.hypot(wr[0] - hub[0], wr[1] - hub[1])
        contact = not on_rim and d <= push_distance + 0.006
        on_rim = d <= push_distance + 0.008 if on_rim else contact
        out.append((angles, energy, contact))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0, help="trial length in minutes (default 10)")
    ap.add_argument("--stream-frames", type=int, default=6000, help="frames timed for streaming (default 6000)")
    ap.add_argument("--naive-frames", type=int, default=3000, help="frames timed for the naive loop (default 3000)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of each timing, median taken (default 3)")
    args = ap.parse_args()

    trial, _ = synth.generate(synth.SynthConfig(duration=60.0 * args.minutes, n_gaps=int(20 * args.minutes)))
    ms = markerset.load_marker_set()
    n = trial.n_frames
    print(f"trial: {n} frames x {trial.n_markers} markers at {trial.rate:g} Hz ({args.minutes:g} min)")

    offline = lambda: pipeline.analyze(trial, ms, pipeline.AnalysisOptions(cutoff=10.0))
    offline()      # untimed: loads the compiled kernels (numba cache) once per process
    t_offline = _median(offline, args.repeat)
    offline_fps = n / t_offline
    t_cut = _timed(lambda: filters.residual_cutoff(trial.positions, trial.rate, valid=trial.valid))
    k = min(args.stream_frames, n)

    def stream() -> None:
        sa = streaming.StreamingAnalyzer(trial.labels, ms, rate=trial.rate,
                                         options=streaming.StreamOptions(cutoff=10.0, push_distance=0.186))
        for f in range(k):
            sa.step(trial.positions[f], trial.valid[f])

    stream_us = _median(stream, args.repeat) / k * 1e6
    kn = min(args.naive_frames, n)
    pos = np.nan_to_num(trial.positions[:kn])
    t_naive = _median(lambda: naive_chain(pos, trial.labels, trial.rate, 10.0, 0.186), args.repeat)
    naive_fps = kn / t_naive
    naive_us = t_naive / kn * 1e6

    print(f"timings: median of {args.repeat} repeats each (offline after one untimed warm-up run)")
    print(f"offline chain (fixed 10 Hz cutoff): {t_offline:.3f} s = {offline_fps:,.0f} frames/s (target >= 50,000)")
    print(f"automatic cutoff (Winter residual, 54 channels x {len(np.arange(1.0, 0.4 * trial.rate + 1e-9))} "
          f"trial cutoffs): {t_cut:.2f} s")
    print(f"streaming chain: {stream_us:.1f} us/frame (target <= 200) over {k} frames")
    print(f"naive per-frame Python loop (filter, plane, 6 angles, rates, Table 5.1, push band; no gaps, no 3D): "
          f"{naive_fps:,.0f} frames/s = {naive_us:.1f} us/frame")
    print(f"ratios: offline / naive = {offline_fps / naive_fps:.1f}x faster; "
          f"streaming / naive per frame = {naive_us / stream_us:.2f}x")


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _median(fn, repeat: int) -> float:
    """Median wall time (s) of ``repeat`` calls of ``fn``."""
    return statistics.median(_timed(fn) for _ in range(repeat))


if __name__ == "__main__":
    main()
