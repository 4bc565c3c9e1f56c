"""Shared set-up of the node-suite integration tests: the sample bag, offline references, a live pipeline.

The pipeline fixture starts filter_projection, kinematics, stroke_solver and the recorder as
separate processes (private ROS domain from conftest), waits until every subscription exists,
replays bags/sample_trial.mcap from the test process over DDS and captures every output.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from ros_helpers import spawn, stop

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "sample_trial.mcap"
PARAMS = ROOT / "config" / "pipeline.yaml"
GOLDEN = ROOT / "test" / "golden" / "sample_trial.json"
REPLAY_SPEED = 2.0


def node_args(module: str, *params: str) -> list[str]:
    args = ["-m", f"wheelchair_ros.nodes.{module}", "--ros-args", "--params-file", str(PARAMS)]
    for p in params:
        args += ["-p", p]
    return args


def bag_trial():
    """The sample bag's raw frames as a Trial (decoded from the bag itself, not regenerated)."""
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.analysis.trial import Trial
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays
    from wheelchair_ros.nodes.session import bag_frames

    frames = [marker_frame_to_arrays(deserialize_message(d, MarkerFrame)) for _, d in bag_frames(BAG)]
    return Trial(labels=frames[0].names, rate=120.0, positions=np.stack([f.positions for f in frames]),
                 valid=np.stack([f.valid for f in frames]), first_frame=frames[0].frame_number), frames


def stream_reference(trial, cutoff: float = 10.0, push_distance: float = 0.186):
    """The analysis library's own streaming chain (StreamingAnalyzer) over the same raw frames."""
    from wheelchair_ros.analysis.energies import BodyParameters
    from wheelchair_ros.analysis.markerset import load_marker_set
    from wheelchair_ros.analysis.streaming import StreamingAnalyzer, StreamOptions

    athlete = BodyParameters.from_config("athlete_piston")       # the kinematics node's `athlete` (pipeline.yaml)
    sa = StreamingAnalyzer(trial.labels, load_marker_set(), rate=trial.rate,
                           options=StreamOptions(cutoff=cutoff, push_distance=push_distance, params=athlete))
    return [sa.step(trial.positions[k], trial.valid[k]) for k in range(trial.n_frames)]


@dataclass
class PipelineRun:
    capture: object
    node: object
    executor: object
    procs: dict
    bag_dir: Path
    frames: list
    outputs: dict = field(default_factory=dict)     # process name -> its output, after stop


def start_pipeline(ctx, bag_dir: Path) -> PipelineRun:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes import session

    procs = {"recorder": spawn(node_args("recorder", f"output:={bag_dir}")),
             "filter_projection": spawn(node_args("filter_projection")),
             "kinematics": spawn(node_args("kinematics")),
             "stroke_solver": spawn(node_args("stroke_solver"))}
    try:     # a node that never comes up must not outlive the test (it would pollute later ones)
        node = Node("nodes_sci_test", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        qos = QoSProfile(depth=5000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        capture = session.Capture()
        capture.subscribe(node, session.OUTPUT_TOPICS, qos)
        pub = node.create_publisher(MarkerFrame, session.topic("markers/raw"), qos)
        extra = {session.topic(t): ("nodes_sci_test",) for t in session.OUTPUT_TOPICS}
        session.wait_for_subscribers(node, executor, session.pipeline_requirements(recorder=True, extra=extra), 60.0)
        session.wait_for_subscribers(node, executor, {session.topic("markers/raw"): ("filter_projection", "recorder")}, 30.0)
        session.spin_until(executor, lambda: False, session.MATCH_GRACE)
        frames = session.bag_frames(BAG)
        session.replay(executor, pub, frames, REPLAY_SPEED)
        n = len(frames)
        session.spin_until(executor, lambda: capture.count("energies") >= n - 2 and capture.count("sagittal") >= n, 30.0)
    except BaseException:
        for proc in procs.values():
            proc.kill()
            proc.wait()
        raise
    return PipelineRun(capture, node, executor, procs, bag_dir, frames)


def wait_for_late_outputs(executor, capture, reference, topics=("events", "cycles"), timeout: float = 10.0) -> None:
    """Spin until ``capture`` holds every event and/or cycle (``topics``) of the streaming
    ``reference``: kinematics publishes angles, energies, events and cycles in turn, each on its own
    reliable topic, so one found at the last frames can arrive after the last energies (a sample
    repaired late); a test that stopped at the energies missed a contact once. One that never
    comes still fails the test's own comparison."""
    from wheelchair_ros.nodes.session import spin_until

    want = {"events": sum(len(r.kinematics.events) for r in reference),
            "cycles": sum(r.kinematics.cycle is not None for r in reference)}
    spin_until(executor, lambda: all(capture.count(t) >= want[t] for t in topics), timeout)


def replay_through_chain(node, executor, outputs: tuple[str, ...], n_frames: int, done_topic: str,
                         done_count: int, speed: float = 4.0):
    """Capture ``outputs``, wait for filter_projection's and kinematics' inputs and a ``done_topic``
    publisher, replay the sample bag's first ``n_frames`` on markers/raw and spin until
    ``done_topic`` has ``done_count`` messages (30 s at most). Returns the capture."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes import session

    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    cap = session.Capture()
    cap.subscribe(node, {k: session.OUTPUT_TOPICS[k] for k in outputs}, qos)
    pub = node.create_publisher(MarkerFrame, session.topic("markers/raw"), qos)
    session.wait_for_subscribers(node, executor, {session.topic("markers/raw"): ("filter_projection",),
                                                  session.topic("sagittal"): ("kinematics",)}, 60.0)
    session.spin_until(executor, lambda: node.count_publishers(session.topic(done_topic)) >= 1, 10.0)
    session.spin_until(executor, lambda: False, session.MATCH_GRACE)
    session.replay(executor, pub, session.bag_frames(BAG)[:n_frames], speed)
    session.spin_until(executor, lambda: cap.count(done_topic) >= done_count, 30.0)
    return cap


def stop_pipeline(run: PipelineRun) -> None:
    for name in ("filter_projection", "kinematics", "stroke_solver", "recorder"):
        proc = run.procs[name]
        if name not in run.outputs:
            run.outputs[name] = stop(proc, signal.SIGINT, 20.0)


def wait_closed(bag_dir: Path, timeout: float = 10.0) -> list[Path]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not (bag_dir / "metadata.yaml").exists():
        time.sleep(0.1)
    return sorted(bag_dir.glob("*.mcap"))


def env_ok() -> bool:
    return bool(os.environ.get("ROS_DOMAIN_ID"))
