"""`wheelchair-ros synth --out DIR`: write a synthetic marker trial with its truth (lab in a box)."""

from __future__ import annotations

import argparse

import numpy as np

NAME = "synth"
HELP = "write a synthetic 18-marker trial (C3D + CSV) with known truth beside it"
DESCRIPTION = """Generates a periodic arm and wheel motion in a tilted sagittal plane with markers on the
segments, noise, skin artefact and occlusions (wheelchair_ros.analysis.synth) and writes
<stem>.c3d, <stem>.csv, <stem>_truth.npz and <stem>_truth.yaml to --out."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--stem", default="synthetic", help="file name stem (default synthetic)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds (default 10)")
    parser.add_argument("--rate", type=float, default=120.0, help="frame rate, Hz (default 120)")
    parser.add_argument("--noise-mm", type=float, default=1.0, help="marker noise RMS, mm (default 1)")
    parser.add_argument("--skin-mm", type=float, default=1.0, help="skin artefact amplitude, mm (default 1)")
    parser.add_argument("--gaps", type=int, default=6, help="number of short occlusions (default 6)")
    parser.add_argument("--tilt-deg", type=float, nargs=2, default=(4.0, 3.0), metavar=("ROLL", "YAW"),
                        help="sagittal plane roll and yaw in the lab, degrees (default 4 3)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--plot", metavar="PNG", help="also plot the true horizon angles and wrist-hub distance")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.analysis import synth

    cfg = synth.SynthConfig(rate=args.rate, duration=args.duration, noise=args.noise_mm / 1000.0,
                            skin_artefact=args.skin_mm / 1000.0, n_gaps=args.gaps,
                            tilt=tuple(np.deg2rad(args.tilt_deg)), seed=args.seed)
    trial, truth = synth.generate(cfg)
    paths = synth.save(trial, truth, args.out, args.stem)
    if args.plot:
        _plot(truth, args.plot)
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
