"""filter_projection node: raw markers -> short-gap handling -> causal filter -> sagittal projection.

Subscribes ``markers/raw`` (MarkerFrame) and publishes, per frame, ``markers/filtered``
(MarkerFrame) and ``sagittal`` (SagittalFrame: plane of thesis 5.2 and every marker's in-plane
coordinates, Eq. 5.1). The science is the analysis library's streaming form:
:class:`~wheelchair_ros.analysis.gaps.StreamingGapFiller` (``gap_mode`` flag / hold / bridge, up
to ``max_gap`` frames), :class:`~wheelchair_ros.analysis.filters.StreamingButterworth` (causal
order 2, per-marker state) and the plane of :func:`~wheelchair_ros.analysis.sagittal.sagittal_plane`
(one frame: :func:`~wheelchair_ros.analysis.frame.frame_plane`) with the in-plane coordinates of
:func:`~wheelchair_ros.analysis.sagittal.planar` on the filtered frame.

Parameters (``config/pipeline.yaml``): ``rate`` (Hz), ``cutoff`` (Hz), ``gap_mode``, ``max_gap``
(frames), ``marker_set`` (a file in config/ or a path; "" = markers_thesis.yaml), ``labels``
(the marker labels in order; empty = those of the first frame), and ``qos.<stream>.profile`` /
``.depth`` for ``markers_raw``, ``markers_filtered`` and ``sagittal``.

Bad input (see :mod:`wheelchair_ros.nodes.guard`): a NaN sample flagged valid is treated as
occluded; unknown labels are ignored (configured labels absent from a frame are occluded);
parallel arrays of different lengths, duplicate labels, stamps that do not increase and bytes that
do not parse skip the frame.

Messages are read and written as CDR directly (:mod:`wheelchair_ros.nodes.cdr`, a raw
subscription): at 1 kHz building Point objects would cost more than the filtering. The process
runs rclpy's EventsExecutor (many times the single-threaded one's message rate: bench/bench_executors.py).
"""

from __future__ import annotations

import functools
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wheelchair_ros.analysis.fastframe import compile_now, filter_project_common
from wheelchair_ros.analysis.filters import StreamingButterworth
from wheelchair_ros.analysis.gaps import StreamingGapFiller
from wheelchair_ros.analysis.markerset import MarkerSet, config_path, load_marker_set, resolve
from wheelchair_ros.analysis.frame import frame_plane
from wheelchair_ros.analysis.sagittal import MIN_REFERENCE_ALIGNMENT, check_reference_alignment
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.nodes import guard as g
from wheelchair_ros.nodes.cdr import CdrError, MarkerFrameReader

DEFAULT_NAMESPACE = "/wheelchair"   # topics are relative: remap with --ros-args -r __ns:=/other
NODE_NAME = "filter_projection"


def marker_set_from_parameter(value: str) -> MarkerSet:
    """``""`` -> the default set; a bare file name -> ``config/<name>``; else a path."""
    if not value:
        return load_marker_set()
    path = Path(value)
    return load_marker_set(path if path.exists() or path.is_absolute() else config_path(value))


@dataclass
class Projected:
    """One processed frame: filtered lab positions and the sagittal projection of every marker."""

    filtered: np.ndarray        # (n, 3) m, NaN where unavailable
    valid: np.ndarray           # (n,) bool
    status: np.ndarray          # (n,) StreamingGapFiller status (MEASURED/HELD/BRIDGED/MISSING)
    origin: np.ndarray          # (3,) TubMid
    normal: np.ndarray          # (3,)
    e_x: np.ndarray             # (3,)
    e_y: np.ndarray             # (3,)
    xy: np.ndarray              # (n, 2) in-plane coordinates about TubMid
    out_of_plane: np.ndarray    # (n,) signed distance from the plane


class FilterProjection:
    """The per-frame chain with its state (gap handler and filter); no ROS in here.

    ``fast=False`` keeps every frame on the numpy classes (the reference the compiled path of
    common frames is tested against).
    """

    def __init__(self, labels: tuple[str, ...], rate: float, markers: MarkerSet, cutoff: float,
                 max_gap: int, gap_mode: str, fast: bool = True) -> None:
        probe = Trial(labels=tuple(labels), rate=rate, positions=np.zeros((1, len(labels), 3)),
                      valid=np.ones((1, len(labels)), bool))
        roles = resolve(markers, probe)
        self.labels = tuple(labels)
        self.markers = markers
        self._plane_idx = [roles.index[r] for r in ("LTUB", "RTUB", "C7", "L5")]
        segments = [[roles.index[r] for r in members if roles.has(r)] for members in markers.segments.values()]
        self.gaps = StreamingGapFiller(len(labels), max_gap, gap_mode, [s for s in segments if len(s) >= 4])
        self.filter = StreamingButterworth(len(labels), rate, cutoff)
        ref = np.asarray(markers.horizon_reference, float)
        self._reference, self._reference_unit = ref.tolist(), (ref / np.linalg.norm(ref)).tolist()
        self._ref_array, self._idx_array = ref.copy(), np.array(self._plane_idx)
        sos = self.filter.design.sos
        self._b, self._a = np.ascontiguousarray(sos[:, :3]), np.ascontiguousarray(sos[:, 4:])
        self.fast = fast
        if fast:
            compile_now()

    def step(self, positions: np.ndarray, valid: np.ndarray) -> Projected:
        """One frame: gaps, filter, then the plane of the filtered frame (5.2) and every marker's
        coordinates in it (Eq. 5.1): one product with the basis (e_x, e_y, normal). A frame with
        every marker measured takes the compiled path (:mod:`~wheelchair_ros.analysis.fastframe`)."""
        if self.fast and valid.all() and self.filter.started.all():
            out = self._common(np.asarray(positions, dtype=np.float64))
            if out is not None:
                return out
        x, ok, status = self.gaps.step(positions, valid)
        y = self.filter.step(x, ok)
        ok = ok & np.isfinite(y).all(axis=1)
        origin, normal, e_x, e_y = frame_plane(*y[self._plane_idx].tolist(), self._reference)
        self._check_alignment(e_x)
        local = (y - origin) @ np.array([e_x, e_y, normal]).T
        xy = local[:, :2]
        ok = ok & np.isfinite(xy).all(axis=1)
        return Projected(y, ok, status, np.array(origin), np.array(normal), np.array(e_x), np.array(e_y), xy,
                         local[:, 2])

    def _check_alignment(self, e_x: list[float]) -> None:
        """AnalysisError when the horizon reference is nearly perpendicular to this frame's e_x."""
        along = sum(a * b for a, b in zip(e_x, self._reference_unit))
        if abs(along) < MIN_REFERENCE_ALIGNMENT:
            check_reference_alignment(along, self._reference)

    def _common(self, x: np.ndarray) -> Projected | None:
        n = len(x)
        y, local, plane, ok = np.empty((n, 3)), np.empty((n, 3)), np.empty((4, 3)), np.empty(n, dtype=bool)
        if not filter_project_common(x, self._b, self._a, self.filter.state, self._idx_array, self._ref_array,
                                     y, local, plane, ok):
            return None
        self.gaps.pass_through(x)
        self._check_alignment(plane[2].tolist())
        return Projected(y, ok, np.zeros(n, dtype=int), plane[0], plane[1], plane[2], plane[3], local[:, :2],
                         local[:, 2])


class LabelAligner:
    """Maps a message's labels onto the configured order (cached per distinct label tuple)."""

    def __init__(self, labels: tuple[str, ...]) -> None:
        self.labels = labels
        self._index = {name: i for i, name in enumerate(labels)}
        self._cache: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, tuple[str, ...]]] = {}

    def plan(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(source rows, target rows, unknown names) for a message with ``names``."""
        if names not in self._cache:
            src, dst = [], []
            for i, name in enumerate(names):
                j = self._index.get(name)
                if j is not None:
                    src.append(i)
                    dst.append(j)
            unknown = tuple(n for n in names if n not in self._index)
            self._cache[names] = (np.array(src, int), np.array(dst, int), unknown)
        return self._cache[names]

    def align(self, names: tuple[str, ...], positions: np.ndarray, valid: np.ndarray):
        if names == self.labels:            # the usual stream: already in the configured order
            return positions, valid, ()
        src, dst, unknown = self.plan(names)
        pos = np.full((len(self.labels), 3), np.nan)
        ok = np.zeros(len(self.labels), bool)
        pos[dst] = positions[src]
        ok[dst] = valid[src]
        return pos, ok, unknown


@functools.lru_cache(maxsize=64)
def _distinct(names: tuple[str, ...]) -> bool:
    return len(set(names)) == len(names)


def read_frame(raw: bytes, reader: MarkerFrameReader, guard: g.InputGuard, last_stamp_ns: int | None):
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
    if last_stamp_ns is not None and msg.stamp_ns <= last_stamp_ns:
        guard.report(g.TIME_BACKWARDS, f"frame {msg.frame_number}: stamp {msg.stamp_ns} ns after {last_stamp_ns} ns")
        return None
    finite = np.isfinite(msg.positions).all(axis=1)
    bad = msg.valid & ~finite
    if bad.any():
        guard.report(g.NAN_POSITION, f"frame {msg.frame_number}: non-finite positions flagged valid for "
                                     f"{[msg.names[i] for i in np.flatnonzero(bad)]}", int(bad.sum()))
    return msg, msg.valid & finite


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    from rclpy.node import Node

    from wheelchair_msgs.msg import MarkerFrame, SagittalFrame
    from wheelchair_ros.nodes.cdr import MarkerWriter, capture_stamp_reader
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import declare_qos

    class FilterProjectionNode(Node):
        def __init__(self) -> None:
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            self.rate = float(self.declare_parameter("rate", 120.0).value)
            self.cutoff = float(self.declare_parameter("cutoff", 10.0).value)
            self.gap_mode = str(self.declare_parameter("gap_mode", "hold").value)
            self.max_gap = int(self.declare_parameter("max_gap", 12).value)
            self.markers = marker_set_from_parameter(str(self.declare_parameter("marker_set", "").value))
            labels = declare_string_list(self, "labels")
            qos_in = declare_qos(self, "markers_raw", "reliable")
            self.pub_filtered = self.create_publisher(MarkerFrame, "markers/filtered",
                                                      declare_qos(self, "markers_filtered", "reliable"))
            self.pub_sagittal = self.create_publisher(SagittalFrame, "sagittal", declare_qos(self, "sagittal", "reliable"))
            self.guard = g.InputGuard(self.get_logger(), "markers/raw")
            self.reader, self.writer = MarkerFrameReader(), MarkerWriter()
            self.chain: FilterProjection | None = None
            self.last_stamp: int | None = None
            if labels:
                self.setup(tuple(labels))
            compile_now()        # the compiled path is ready before the first frame arrives
            self.topics = [self.resolve_topic_name(t) for t in ("markers/raw", "markers/filtered", "sagittal")]
            self.stamp_of = capture_stamp_reader(MarkerFrame)
            self.flow = ProgressReporter(self, NODE_NAME, inputs=["markers/raw"])
            self.create_subscription(MarkerFrame, "markers/raw", self.on_frame, qos_in, raw=True)
            self.create_timer(10.0, self.guard.log_summary)

        def setup(self, labels: tuple[str, ...]) -> None:
            self.chain = FilterProjection(labels, self.rate, self.markers, self.cutoff, self.max_gap, self.gap_mode)
            self.aligner = LabelAligner(labels)
            self.get_logger().info(f"processing {len(labels)} markers at {self.rate} Hz, cutoff {self.cutoff} Hz, "
                                   f"gaps: {self.gap_mode} up to {self.max_gap} frames")

        def on_frame(self, raw: bytes) -> None:
            self.flow.took(self.topics[0], self.stamp_of(raw))
            self.process(raw)
            self.flow.frame_done()

        def process(self, raw: bytes) -> None:
            frame = read_frame(raw, self.reader, self.guard, self.last_stamp)
            if frame is None:
                return
            msg, valid = frame
            if self.chain is None:
                try:
                    self.setup(msg.names)
                except ValueError as exc:   # the first frame lacks a required role: wait for a usable one
                    self.guard.report(g.UNUSABLE_LABELS, str(exc))
                    return
            pos, valid, unknown = self.aligner.align(msg.names, msg.positions, valid)
            if unknown:
                self.guard.report(g.UNKNOWN_NAME, f"frame {msg.frame_number}: {list(unknown)} ignored", len(unknown))
            self.last_stamp = msg.stamp_ns
            out = self.chain.step(pos, valid)
            labels = self.chain.labels
            self.pub_filtered.publish(self.writer.marker_frame(msg.header, msg.frame_number, labels, out.filtered,
                                                               out.valid))
            self.pub_sagittal.publish(self.writer.sagittal_frame(msg.header, msg.frame_number, out.origin, out.normal,
                                                                 out.e_x, out.e_y, labels, out.xy, out.out_of_plane,
                                                                 out.valid))
            self.flow.gave(self.topics[1], msg.stamp_ns)
            self.flow.gave(self.topics[2], msg.stamp_ns)

        def destroy_node(self):
            self.guard.log_summary(False)
            return super().destroy_node()

    return FilterProjectionNode()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv, executor_kind="events")   # message rate: bench/bench_executors.py


if __name__ == "__main__":
    sys.exit(main())
