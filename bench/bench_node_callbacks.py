"""Per-frame cost of the science nodes' callbacks, in process (no DDS delivery): what 1 kHz costs.

Feeds pre-serialized frames of an 18-marker synthetic trial straight into
``FilterProjectionNode.on_frame`` and ``KinematicsNode.on_frame`` (real nodes, real publishers
with no subscribers) and prints microseconds per frame. Baselines measured in the same run:

* filter_projection with every frame on the numpy chain (``FilterProjection.fast = False``);
* rclpy's own ``deserialize_message`` + ``serialize_message`` of the same messages, i.e. what a
  node spends just reading and writing them as Python message objects.

    .venv/bin/python bench/bench_node_callbacks.py [--rate 1000] [--seconds 3] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def per_frame_us(make, items, repeat: int) -> float:
    """Best of ``repeat`` passes over ``items`` (microseconds per item), each pass with a fresh
    callback from ``make()`` (the nodes keep state: a second pass would be frames going back in time)."""
    best = float("inf")
    for _ in range(repeat):
        fn = make()
        t0 = time.perf_counter()
        for item in items:
            fn(item)
        best = min(best, (time.perf_counter() - t0) / len(items))
    return best * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=1000.0, help="capture rate in Hz (default 1000)")
    ap.add_argument("--seconds", type=float, default=3.0, help="trial length (default 3 s)")
    ap.add_argument("--repeat", type=int, default=3, help="passes per figure, best taken (default 3)")
    args = ap.parse_args(argv)

    from wheelchair_ros.nodes import runtime

    _, stop = runtime.init([sys.argv[0]])
    import numpy as np
    import rclpy
    import rclpy.logging
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from wheelchair_msgs.msg import MarkerFrame, SagittalFrame, SegmentEnergies
    from wheelchair_ros.analysis import synth
    from wheelchair_ros.nodes import filter_projection, kinematics
    from wheelchair_ros.nodes.cdr import MarkerWriter, header_bytes

    try:
        trial, _ = synth.generate(synth.SynthConfig(rate=args.rate, duration=args.seconds, n_gaps=0, seed=3))
        writer, labels = MarkerWriter(), tuple(trial.labels)
        valid = np.ones(len(labels), bool)
        raws = [writer.marker_frame(header_bytes(10**18 + k * round(1e9 / args.rate), "lab"), k + 1, labels,
                                    trial.positions[k], valid) for k in range(trial.n_frames)]
        params = [Parameter("rate", value=args.rate)]

        nodes = []
        for name in ("filter_projection", "kinematics"):
            rclpy.logging.set_logger_level(f"wheelchair.{name}", rclpy.logging.LoggingSeverity.WARN)

        def retire() -> None:
            """One node of a name at a time (rcl warns about a second one)."""
            while nodes:
                nodes.pop().destroy_node()

        def filter_node(fast: bool):
            retire()
            node = filter_projection.make_node(stop, params)
            node.input.on_rate(Float64(data=args.rate))     # the source's announcement (markers/capture_rate)
            node.on_frame(raws[0])            # the first frame sets the chain up
            node.chain.fast = fast
            nodes.append(node)
            return node

        first = filter_node(True)
        sagittal: list[bytes] = []
        publish = first.pub_sagittal.publish
        first.pub_sagittal.publish = lambda data: (sagittal.append(data), publish(data))
        for raw in raws[1:]:
            first.on_frame(raw)
        first.pub_sagittal.publish = publish
        t_fast = per_frame_us(lambda: filter_node(True).on_frame, raws[1:], args.repeat)
        t_numpy = per_frame_us(lambda: filter_node(False).on_frame, raws[1:], args.repeat)

        def kinematics_node():
            retire()
            node = kinematics.make_node(stop, params)
            node.input.on_rate(Float64(data=args.rate))
            nodes.append(node)
            return node.on_frame

        t_kin = per_frame_us(kinematics_node, sagittal, args.repeat)

        energies = serialize_message(SegmentEnergies(segment_names=["upper_arm", "forearm", "wheel"],
                                                     potential=[1.0] * 3, kinetic_translational=[1.0] * 3,
                                                     kinetic_rotational=[1.0] * 3, valid=[True] * 3))
        angles = serialize_message(JointState(name=[f"j{i}" for i in range(7)], position=[0.0] * 7, velocity=[0.0] * 7))

        def rclpy_filter(raw):
            m = deserialize_message(raw, MarkerFrame)
            serialize_message(m)
            serialize_message(deserialize_message(sagittal[0], SagittalFrame))

        def rclpy_kinematics(raw):
            deserialize_message(raw, SagittalFrame)
            serialize_message(deserialize_message(angles, JointState))
            serialize_message(deserialize_message(energies, SegmentEnergies))

        b_fp = per_frame_us(lambda: rclpy_filter, raws, args.repeat)
        b_kin = per_frame_us(lambda: rclpy_kinematics, sagittal, args.repeat)
        print(f"{len(labels)} markers at {args.rate:g} Hz, {trial.n_frames} frames, best of {args.repeat}")
        print(f"filter_projection.on_frame: {t_fast:6.1f} us/frame (numpy chain only: {t_numpy:.1f}, "
              f"{t_numpy / t_fast:.2f}x; rclpy (de)serialization of its messages alone: {b_fp:.1f}, {b_fp / t_fast:.2f}x)")
        print(f"kinematics.on_frame:        {t_kin:6.1f} us/frame (rclpy (de)serialization of its messages alone: "
              f"{b_kin:.1f}, {b_kin / t_kin:.2f}x)")
        print(f"both at {args.rate:g} Hz: {(t_fast + t_kin) * args.rate / 1e4:.1f} % of one core before DDS delivery")
        retire()
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
