"""filter_projection node: raw markers -> normalisation -> gaps -> causal filter -> sagittal projection.

Subscribes ``markers/raw`` (MarkerFrame) and publishes, per frame, ``markers/filtered``
(MarkerFrame, z-up) and ``sagittal`` (SagittalFrame: plane of thesis 5.2 and every marker's
in-plane coordinates, Eq. 5.1). The node holds no science: it translates messages and runs the
analysis library's streaming stages :class:`~wheelchair_ros.analysis.normalise.FrameNormaliser`
(label alternatives, the marker set's ``up_axis``) and
:class:`~wheelchair_ros.analysis.projection.ProjectionStream` (gaps, filter, plane), as
:class:`~wheelchair_ros.analysis.streaming.StreamingAnalyzer` and ``analyze --causal`` do.

The sampling rate is the source's (:mod:`wheelchair_ros.nodes.chain_node`): announced on
``markers/capture_rate`` or timed from the first stamps; a configured ``rate`` is checked against it.

Parameters (``config/pipeline.yaml``): ``rate`` (Hz, 0 = the source's), ``cutoff`` (Hz),
``gap_mode``, ``max_gap`` (frames), ``marker_set`` (a file in config/ or a path; "" =
markers_thesis.yaml), ``calibration`` (a CAST calibration file, :mod:`~wheelchair_ros.analysis.cast`:
its landmarks tracked per frame become marker columns; "" = none), ``labels`` (the marker labels
in order; empty = those of the first frame),
and ``qos.<stream>.profile`` / ``.depth`` for ``markers_raw``, ``markers_filtered`` and ``sagittal``.

Bad input (:mod:`wheelchair_ros.nodes.guard`, counted on ``/diagnostics``): a NaN sample flagged
valid is treated as occluded; unknown labels are ignored (configured labels absent from a frame
are occluded); parallel arrays of different lengths, duplicate labels, stamps that do not
strictly increase and bytes that do not parse skip the frame; a stage that raises on a frame
skips that frame.

Messages are read and written as CDR directly (:mod:`wheelchair_ros.nodes.cdr`, a raw
subscription): at 1 kHz building Point objects would cost more than the filtering. The process
runs rclpy's EventsExecutor (many times the single-threaded one's message rate: bench/bench_executors.py).
"""

from __future__ import annotations

import functools
import sys
import threading

import numpy as np

from wheelchair_ros.analysis.markerset import MarkerSet, load_marker_set
from wheelchair_ros.nodes import guard as g
from wheelchair_ros.nodes.cdr import CdrError, MarkerFrameReader

DEFAULT_NAMESPACE = "/wheelchair"   # topics are relative: remap with --ros-args -r __ns:=/other
NODE_NAME = "filter_projection"


def marker_set_from_parameter(value: str) -> MarkerSet:
    """``""`` -> the default set; a bare file name -> the installed ``config/<name>``; else a path."""
    return load_marker_set(value or None)


@functools.lru_cache(maxsize=64)
def _distinct(names: tuple[str, ...]) -> bool:
    return len(set(names)) == len(names)


def read_frame(raw: bytes, reader: MarkerFrameReader, guard: g.InputGuard):
    """Parse and validate a serialized MarkerFrame: (frame, valid (n,)) or None (skipped)."""
    try:
        msg = reader.read(raw)
    except CdrError as exc:
        guard.report(g.MALFORMED, str(exc))
        return None
    n = len(msg.names)
    if len(msg.positions) != n or len(msg.valid) != n:
        guard.report(g.WRONG_LENGTH, f"frame {msg.frame_number}: {n} names, {len(msg.positions)} positions, "
                                     f"{len(msg.valid)} valid flags")
        return None
    if not _distinct(msg.names):
        guard.report(g.DUPLICATE_NAME, f"frame {msg.frame_number}: labels {sorted(msg.names)}")
        return None
    if not guard.stamp_ok(msg.stamp_ns, msg.frame_number):
        return None
    usable = msg.valid & np.isfinite(msg.positions.sum(axis=1))
    if not usable.all():
        bad = msg.valid & ~usable
        if bad.any():
            guard.report(g.NAN_POSITION, f"frame {msg.frame_number}: non-finite positions flagged valid for "
                                         f"{[msg.names[i] for i in np.flatnonzero(bad)]}", int(bad.sum()))
    return msg, usable


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    from rclpy.node import Node

    from wheelchair_msgs.msg import MarkerFrame, SagittalFrame
    from wheelchair_ros.analysis.fastframe import compile_projection
    from wheelchair_ros.analysis.availability import availability, availability_messages, definitions_used
    from wheelchair_ros.analysis.cast import read_calibration
    from wheelchair_ros.analysis.normalise import FrameNormaliser
    from wheelchair_ros.analysis.projection import ProjectionStream
    from wheelchair_ros.nodes.cdr import MarkerWriter, capture_stamp_reader
    from wheelchair_ros.nodes.chain_node import ChainInput
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import declare_qos

    class FilterProjectionNode(Node):
        def __init__(self) -> None:
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            self.cutoff = float(self.declare_parameter("cutoff", 10.0).value)
            self.gap_mode = str(self.declare_parameter("gap_mode", "hold").value)
            self.max_gap = int(self.declare_parameter("max_gap", 12).value)
            self.markers = marker_set_from_parameter(str(self.declare_parameter("marker_set", "").value))
            path = str(self.declare_parameter("calibration", "").value)
            self.calibration = read_calibration(path) if path else None      # CAST landmarks (analysis.cast)
            self.labels = tuple(declare_string_list(self, "labels"))
            qos_in = declare_qos(self, "markers_raw", "reliable")
            self.pub_filtered = self.create_publisher(MarkerFrame, "markers/filtered",
                                                      declare_qos(self, "markers_filtered", "reliable"))
            self.pub_sagittal = self.create_publisher(SagittalFrame, "sagittal", declare_qos(self, "sagittal", "reliable"))
            self.input = ChainInput(self, stop, "markers/raw", setup=self.setup, process=self.process)
            self.guard = self.input.guard
            self.reader, self.writer = MarkerFrameReader(), MarkerWriter()
            self.normaliser: FrameNormaliser | None = None
            self.chain: ProjectionStream | None = None
            compile_projection()     # the compiled path is ready before the first frame arrives
            self.topics = [self.resolve_topic_name(t) for t in ("markers/raw", "markers/filtered", "sagittal")]
            self.stamp_of = capture_stamp_reader(MarkerFrame)
            self.flow = ProgressReporter(self, NODE_NAME, inputs=["markers/raw"])
            self.create_subscription(MarkerFrame, "markers/raw", self.on_frame, qos_in, raw=True)
            self.create_timer(10.0, self.guard.log_summary)

        def setup(self, rate: float) -> None:
            self.rate = rate

        def start_chain(self, labels: tuple[str, ...]) -> bool:
            """The stages for these labels (configured, or the first frame's); False if they cannot
            serve the marker set (reported; the next frame may)."""
            try:
                self.normaliser = FrameNormaliser(self.labels or labels, self.markers, calibration=self.calibration)
            except ValueError as exc:
                self.guard.report(g.UNUSABLE_LABELS, str(exc))
                return False
            self.chain = ProjectionStream(self.markers, self.normaliser.roles, len(self.normaliser.labels),
                                          rate=self.rate, cutoff=self.cutoff, max_gap=self.max_gap,
                                          gap_mode=self.gap_mode, labels=self.normaliser.labels)
            self.get_logger().info(f"processing {len(self.normaliser.labels)} markers at {self.rate:.6g} Hz, "
                                   f"up axis {self.markers.up_axis}, cutoff {self.cutoff} Hz, "
                                   f"gaps: {self.gap_mode} up to {self.max_gap} frames; "
                                   + "; ".join(f"{k}: {v}" for k, v in definitions_used(self.markers).items()))
            for line in availability_messages(availability(self.markers, self.normaliser.roles), self.normaliser.roles):
                self.get_logger().warning(line)
            return True

        def on_frame(self, raw: bytes) -> None:
            self.flow.took(self.topics[0], self.stamp_of(raw))
            frame = read_frame(raw, self.reader, self.guard)
            if frame is not None:
                self.input.offer(frame[0].stamp_ns, frame[0].frame_number, frame)
            self.flow.frame_done()

        def process(self, frame) -> None:
            msg, valid = frame
            if self.chain is None and not self.start_chain(msg.names):
                return
            pos, valid, unknown = self.normaliser.step(msg.names, msg.positions, valid)
            if unknown:
                self.guard.report(g.UNKNOWN_NAME, f"frame {msg.frame_number}: {list(unknown)} ignored", len(unknown))
            out = self.chain.step(pos, valid)
            labels, plane = self.normaliser.labels, out.plane
            self.pub_filtered.publish(self.writer.marker_frame(msg.header, msg.frame_number, labels, out.filtered,
                                                               out.valid))
            self.pub_sagittal.publish(self.writer.sagittal_frame(msg.header, msg.frame_number, plane.origin,
                                                                 plane.normal, plane.e_x, plane.e_y, labels, out.xy,
                                                                 out.out_of_plane, out.valid))
            self.flow.gave(self.topics[1], msg.stamp_ns)
            self.flow.gave(self.topics[2], msg.stamp_ns)

        def destroy_node(self):
            self.guard.log_summary(False)
            self.input.publish_diagnostics()
            return super().destroy_node()

    return FilterProjectionNode()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv, executor_kind="events")   # message rate: bench/bench_executors.py


if __name__ == "__main__":
    sys.exit(main())
