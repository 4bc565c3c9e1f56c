"""Write bags/sample_trial.mcap: a deterministic ~10 s, 120 Hz synthetic trial as raw MarkerFrames.

The trial comes from the analysis library's lab in a box (:func:`wheelchair_ros.analysis.synth.generate`,
default configuration: Piston Cycle 1 timing, 1 mm noise, skin artefact, six short occlusions)
with a fixed seed. Every frame is one ``wheelchair_msgs/MarkerFrame`` on ``/wheelchair/markers/raw``,
stamped with its capture time (``START_NS`` + frame / rate), occluded markers flagged invalid (NaN).

    .venv/bin/python tools/make_sample_bag.py [--out bags/sample_trial.mcap] [--seed 1]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TOPIC = "/wheelchair/markers/raw"
START_NS = 1_700_000_000 * 1_000_000_000      # fixed capture clock origin: the bag is byte-for-byte reproducible
SEED = 1
DURATION = 10.0


def sample_trial(seed: int = SEED, duration: float = DURATION):
    """The synthetic trial and its truth (the same call the tests use to regenerate it)."""
    from wheelchair_ros.analysis import synth

    return synth.generate(synth.SynthConfig(duration=duration, seed=seed))


def frame_stamps(n: int, rate: float) -> np.ndarray:
    """Capture stamps (ns) of frames 0..n-1."""
    return START_NS + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)


def write_bag(out: Path, seed: int = SEED, duration: float = DURATION) -> int:
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.writer import BagWriter
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame
    from wheelchair_ros.nodes.qos import qos_list_to_yaml, qos_profile

    trial, _ = sample_trial(seed, duration)
    stamps = frame_stamps(trial.n_frames, trial.rate)
    out.unlink(missing_ok=True)
    with BagWriter(out) as bag:
        bag.add_topic(TOPIC, "wheelchair_msgs/msg/MarkerFrame", qos_list_to_yaml([qos_profile("reliable", 100)]))
        for k in range(trial.n_frames):
            frame = MarkerArrays(names=trial.labels, positions=trial.positions[k], valid=trial.valid[k],
                                 stamp_ns=int(stamps[k]), frame_number=trial.first_frame + k, frame_id="lab")
            bag.write(TOPIC, serialize_message(arrays_to_marker_frame(frame)), int(stamps[k]))
    return trial.n_frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "bags" / "sample_trial.mcap", help="output MCAP file")
    ap.add_argument("--seed", type=int, default=SEED, help="random seed of the generator (default 1)")
    ap.add_argument("--duration", type=float, default=DURATION, help="trial length in seconds (default 10)")
    args = ap.parse_args(argv)
    n = write_bag(args.out, args.seed, args.duration)
    print(f"wrote {n} frames to {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
