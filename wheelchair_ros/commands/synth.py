"""`wheelchair-ros synth --out DIR`: write a synthetic marker trial with its truth (lab in a box)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from wheelchair_ros.commands._options import finite, finite_nonnegative, finite_positive, whole, writable_file

NAME = "synth"
HELP = "write a synthetic 18-marker trial (C3D, TRC, CSV) with known truth beside it"
DESCRIPTION = """Generates a periodic arm and wheel motion in a tilted sagittal plane with markers on the
segments, noise, skin artefact and occlusions (wheelchair_ros.analysis.synth) and writes
<stem>.c3d, <stem>.trc, <stem>.csv, <stem>_truth.npz and <stem>_truth.yaml to --out."""

BYTES_PER_FRAME = 3600
"""Memory the generator takes per frame (measured: 256 MB for 72,000 frames)."""
MAX_FRAMES = 360_000
"""Most frames (--duration x --rate) generated: some 1.3 GB of memory, 50 min at 120 Hz."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--stem", default="synthetic", help="file name stem (default synthetic)")
    parser.add_argument("--duration", type=finite_positive, default=10.0,
                        help=f"seconds (default 10; duration x rate at most {MAX_FRAMES} frames)")
    parser.add_argument("--rate", type=finite_positive, default=120.0, help="frame rate, Hz (default 120)")
    parser.add_argument("--noise-mm", type=finite_nonnegative, default=1.0, help="marker noise RMS, mm (default 1)")
    parser.add_argument("--skin-mm", type=finite_nonnegative, default=1.0, help="skin artefact amplitude, mm (default 1)")
    parser.add_argument("--gaps", type=whole(0), default=6, help="number of short occlusions (default 6)")
    parser.add_argument("--tilt-deg", type=finite, nargs=2, default=(4.0, 3.0), metavar=("ROLL", "YAW"),
                        help="sagittal plane roll and yaw in the lab, degrees (default 4 3)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--plot", metavar="PNG", help="also plot the true horizon angles and wrist-hub distance")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.analysis import synth
    from wheelchair_ros.errors import OptionError

    frames = args.duration * args.rate
    if frames > MAX_FRAMES:
        raise OptionError("--duration", f"{args.duration:g}",
                          f"{frames:.3g} frames at {args.rate:g} Hz; at most {MAX_FRAMES} (the trial is built in "
                          f"memory, {BYTES_PER_FRAME / 1000:g} kB a frame: {MAX_FRAMES * BYTES_PER_FRAME / 1e9:.1f} GB)")
    if args.plot:
        writable_file("--plot", args.plot)            # before the work, not after it
    cfg = synth.SynthConfig(rate=args.rate, duration=args.duration, noise=args.noise_mm / 1000.0,
                            skin_artefact=args.skin_mm / 1000.0, n_gaps=args.gaps,
                            tilt=tuple(np.deg2rad(args.tilt_deg)), seed=args.seed)
    print(f"generating {cfg.duration:g} s at {cfg.rate:g} Hz", file=sys.stderr)
    trial, truth = synth.generate(cfg)
    print(f"writing {trial.n_frames} frames to {args.out}", file=sys.stderr)
    paths = synth.save(trial, truth, args.out, args.stem)
    if args.plot:
        _plot(truth, args.plot)
    if "c3d" not in paths:
        print(f"note: no C3D written: {trial.n_frames} frames exceed the format's 65535", file=sys.stderr)
    print(f"{trial.n_frames} frames, {len(truth.contacts)} pushes; wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _plot(truth, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    ax[0].plot(truth.times, np.degrees(truth.theta_up), label="theta_up")
    ax[0].plot(truth.times, np.degrees(truth.theta_fore), label="theta_fore")
    ax[0].set_ylabel("horizon angle (deg)")
    ax[0].legend(fontsize=7)
    ax[1].plot(truth.times, 1000 * np.linalg.norm(truth.wrist - truth.hub, axis=1))
    for c in truth.contacts:
        ax[1].axvline(truth.times[c], color="0.8", lw=0.8)
    ax[1].set_ylabel("wrist-hub distance (mm)")
    ax[1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
