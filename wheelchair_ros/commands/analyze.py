"""`wheelchair-ros analyze TRIAL`: the offline marker analysis of thesis chapters 3-5."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "analyze"
HELP = "analyse a marker trial (C3D/TRC/CSV): angles, energies, cycles, clinical parameters"
DESCRIPTION = """Reads a trial, fills short gaps, chooses the filter cutoff, filters, projects into the
sagittal plane and writes angles.csv, energies.csv, cycles.csv/.yaml (the ten clinical
parameters per cycle), report.yaml (gaps, filter, detection, messages) and plots to --out."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trial", help="trial file (.c3d, .trc or .csv)")
    parser.add_argument("--markers", help="marker-set YAML (default config/markers_thesis.yaml)")
    parser.add_argument("--out", default="out/analysis", help="output directory (default out/analysis)")
    parser.add_argument("--cutoff", default="residual",
                        help="filter cutoff in Hz, or 'residual' (Winter) or 'spectrum' (default residual)")
    parser.add_argument("--max-gap", type=int, default=12, help="longest gap filled, frames (default 12)")
    parser.add_argument("--push-distance", type=float, default=None,
                        help="wrist-hub distance on the pushrim, m (default: estimated from the trial)")
    parser.add_argument("--expected-rate", type=float, default=None,
                        help="fail if the trial's frame rate differs from this (Hz)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.analysis import io, markerset, pipeline
    from wheelchair_ros.analysis.errors import AnalysisError
    from wheelchair_ros.analysis.report.tables import write_tables

    try:
        ms = markerset.load_marker_set(args.markers)
        print(f"reading {args.trial}", file=sys.stderr)
        trial = io.read_trial(args.trial, up_axis=ms.up_axis, expected_rate=args.expected_rate, isolate=True)
        cutoff = args.cutoff if args.cutoff in ("residual", "spectrum") else float(args.cutoff)
        print(f"analysing {trial.n_frames} frames of {trial.n_markers} markers at {trial.rate:g} Hz", file=sys.stderr)
        result = pipeline.analyze(trial, ms, pipeline.AnalysisOptions(cutoff=cutoff, max_gap=args.max_gap,
                                                                      push_distance=args.push_distance))
    except (AnalysisError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = Path(args.out)
    paths = write_tables(result, out)
    if not args.no_plots:
        from wheelchair_ros.analysis.report.plots import write_plots
        paths.update(write_plots(result, out))
    for m in result.messages:
        print(f"note: {m}", file=sys.stderr)
    print(f"{len(result.pushes.contacts)} pushes, {len(result.cycles)} cycles; wrote {len(paths)} files to {out}")
    return 0
