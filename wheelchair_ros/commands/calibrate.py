"""`wheelchair-ros calibrate`: landmarks from technical clusters and a probe (CAST, analysis.cast)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from wheelchair_ros.commands._options import writable_file

NAME = "calibrate"
HELP = "calibrate technical clusters and probed landmarks (CAST) from a static and probing trials"
DESCRIPTION = """\
The cluster-and-probe protocol (CAST, Cappozzo et al. 1995) for a session whose landmarks were
pointed at with a probe instead of being taped (wheelchair_ros.analysis.cast):

1. --static: each cluster of --clusters gets its reference pose, the mean of its markers in a
   frame built from its first three (origin at the markers' centroid, x from the first to the
   second, z normal to the first three).
2. --probing LANDMARK=FILE, one per landmark of --clusters: the probe's geometry (--probe) is
   fitted to its markers in every frame; its tip (the probe frame's origin) is expressed in the
   frame of the cluster carrying the landmark; the median over the trial is the landmark, its
   spread (95th percentile of the distance from the median) must stay within tip_tolerance.
3. The calibration file (--out, YAML) holds each cluster's markers and reference pose and each
   landmark's cluster and local position; `analyze --calibration` and `launch --calibration` track
   the clusters (best-fit rigid transform of the visible markers, at least three) and give the
   landmarks per frame; a frame whose fit residual exceeds residual_threshold loses them.

The clusters file:
  side: R                                   # landmark labels NAME_R (optional)
  clusters: {ArmR: [ArmR1, ArmR2, ArmR3, LateralEpicondyleR], ForearmR: [ForearmR1, ForearmR2, ForearmR3]}
  landmarks: {acromion: ArmR, medial_epicondyle: ArmR, radial_styloid: ForearmR, ulnar_styloid: ForearmR}
  residual_threshold: 0.010                 # m (optional; default 10 mm)
  tip_tolerance: 0.005                      # m (optional; default 5 mm)
The probe file: markers: {Probe1: [x, y, z], ...} in metres in the probe's frame, the tip at 0.
The calibration lives in the clusters' own frames: it does not depend on the lab's axes.

Prints one line per trial (progress on stderr) and a summary; plots each cluster's fit residual
over each trial and the probe tip's distance from its median per probing trial (--plot, default
the output's name with .png).

Example (test/data/ktk):
  wheelchair-ros calibrate --static kinematics_racing_static.c3d --probe probe_ktk.yaml \\
      --clusters clusters_ktk.yaml --probing acromion=kinematics_racing_probing_acromion_R.c3d ... \\
      --out calibration.yaml
"""


def _probing(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"{text!r} is not LANDMARK=FILE")
    return name, path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--static", required=True, metavar="FILE", help="static trial (.c3d, .trc or .csv)")
    parser.add_argument("--probe", required=True, metavar="PROBE.yaml", help="probe geometry (tip at the origin)")
    parser.add_argument("--probing", required=True, type=_probing, action="append", metavar="LANDMARK=FILE",
                        help="probing trial of one landmark of --clusters (repeat for each)")
    parser.add_argument("--clusters", required=True, metavar="CLUSTERS.yaml",
                        help="clusters (marker lists) and the cluster carrying each landmark")
    parser.add_argument("--out", required=True, metavar="calibration.yaml", help="calibration file to write")
    parser.add_argument("--plot", metavar="PNG", help="residual and tip plot (default: --out with .png)")
    parser.add_argument("--no-plot", action="store_true", help="skip the plot")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros import __version__
    from wheelchair_ros.analysis import cast, io
    from wheelchair_ros.errors import OptionError

    writable_file("--out", args.out)
    plot = None if args.no_plot else (args.plot or str(Path(args.out).with_suffix(".png")))
    if plot:
        writable_file("--plot", plot)
    probing_files: dict[str, str] = {}
    for name, path in args.probing:
        if name in probing_files:
            raise OptionError("--probing", f"{name}={path}", f"landmark {name} given twice (also {probing_files[name]})")
        probing_files[name] = path
    spec = cast.read_clusters(args.clusters)
    probe = cast.read_probe(args.probe)
    cast.check_probing(spec, tuple(probing_files))       # before reading the trials
    static = io.read_trial(args.static, isolate=True)
    print(f"static {args.static}: {static.n_frames} frames at {static.rate:g} Hz", file=sys.stderr)
    probing = {}
    for name, path in probing_files.items():
        probing[name] = io.read_trial(path, isolate=True)
        print(f"probing {name} {path}: {probing[name].n_frames} frames", file=sys.stderr)
    result = cast.calibrate(static, probing, probe, spec, provenance={"software": f"wheelchair_ros {__version__}"})
    cal = result.calibration
    for c in cal.clusters:
        res = result.residual["static"][c.name]
        print(f"cluster {c.name} ({', '.join(c.markers)}): reference from {c.static_frames} static frames, "
              f"fit residual median {_mm(np.nanmedian(res))}, max {_mm(np.nanmax(res))}")
    for lm in cal.landmarks:
        r = result.probing[lm.name]
        print(f"landmark {lm.label} in {lm.cluster}: tip spread {_mm(lm.tip_spread)} over {lm.frames} of "
              f"{len(r.used)} frames (tolerance {_mm(cal.tip_tolerance)}); {lm.cluster} fit residual median "
              f"{_mm(np.nanmedian(r.cluster_residual))}, probe's {_mm(np.nanmedian(r.probe_residual))}")
    cast.write_calibration(cal, args.out)
    wrote = [args.out]
    if plot:
        _plot(result, static, probing, plot)
        wrote.append(plot)
    print(f"{len(cal.clusters)} clusters, {len(cal.landmarks)} landmarks "
          f"({', '.join(lm.label for lm in cal.landmarks)}); wrote {', '.join(wrote)}")
    return 0


def _mm(x: float) -> str:
    return f"{1000 * x:.2f} mm"


def _plot(result, static, probing: dict, path: str) -> None:
    """Per trial (rows): each cluster's fit residual (left) and, for a probing trial, the tip's
    distance from its median in the cluster's frame (right), over the capture frame numbers."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cal = result.calibration
    trials = {"static": static, **probing}
    fig, ax = plt.subplots(len(trials), 2, figsize=(11, 1.9 * len(trials) + 0.6), squeeze=False)
    for row, (key, trial) in enumerate(trials.items()):
        frames = trial.first_frame + np.arange(trial.n_frames)
        for name, res in result.residual[key].items():
            ax[row, 0].plot(frames, 1000 * res, lw=0.8, label=name)
        ax[row, 0].set_title(f"{'static' if key == 'static' else 'probing ' + key}: cluster fit residual (mm)",
                             fontsize=8)
        ax[row, 0].legend(fontsize=7)
        if key == "static":
            ax[0, 1].bar([lm.label for lm in cal.landmarks], [1000 * lm.tip_spread for lm in cal.landmarks])
            ax[0, 1].axhline(1000 * cal.tip_tolerance, color="r", lw=0.8, label="tip_tolerance")
            ax[0, 1].set_title("probe-tip spread per probing trial (mm, 95th percentile)", fontsize=8)
        else:
            r = result.probing[key]
            d = np.where(r.used, np.linalg.norm(r.tip_local - r.position, axis=-1), np.nan)
            ax[row, 1].plot(frames, 1000 * d, lw=0.8)
            ax[row, 1].axhline(1000 * r.spread, color="k", lw=0.6, ls="--", label="spread")
            ax[row, 1].set_title(f"probing {key}: tip distance from its median in its cluster (mm)", fontsize=8)
        ax[row, 1].legend(fontsize=7)
    for a in ax.ravel():
        a.tick_params(labelsize=6)
    ax[-1, 0].set_xlabel("frame")
    ax[-1, 1].set_xlabel("frame")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
