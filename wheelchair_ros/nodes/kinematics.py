"""kinematics node: sagittal points -> angles, rates, energies, stroke events, cycles, stick figure.

Subscribes ``sagittal`` (SagittalFrame from filter_projection) and publishes

* ``angles`` (sensor_msgs/JointState): the horizon angles of upper arm and forearm (5.4.1),
  the wheel rotation angle, the shoulder and elbow angles (Eq. 5.3), the pushrim contact angle
  alpha_wh (Eq. 5.4) and the wheel contact angle (wrist -> hub direction, clinical parameters
  6-7), with their rates (central differences, Eq. 4.2/5.7);
* ``energies`` (SegmentEnergies): Table 5.1 point-mass upper arm and forearm, and the wheel
  (4.5.1/5.5.1, Eq. 5.6);
* ``events`` (StrokeEvent): contact, release and cycle from the wrist-hub distance (3.1.1);
* ``cycles`` (CycleSummary): the ten clinical parameters of each closed cycle (9.1);
* ``stick_figure`` (visualization_msgs/MarkerArray): arm, wheel, pushrim and wrist path in the lab
  frame for RViz / Foxglove.

Central differences need the next frame, so ``angles`` and ``energies`` of frame k are published
when frame k+1 arrives (one frame late; the message's stamp and frame_number are frame k's).
With ``rate_estimate: backward`` they are published at frame k itself, from a first-order backward
difference (a live display's choice; the rates then differ from the thesis's by about
(dt/2)|theta''|, and no longer equal the offline analysis).
:class:`KinematicsStream` is the computation without ROS; it calls the analysis library
(:func:`~wheelchair_ros.analysis.frame.frame_geometry`, :func:`~wheelchair_ros.analysis.energies.table51`,
:class:`~wheelchair_ros.analysis.cycles.OnlineCycleDetector`,
:func:`~wheelchair_ros.analysis.cycles.cycle_parameters`) in the same way as
:class:`~wheelchair_ros.analysis.pipeline.StreamingAnalyzer`, so a replayed trial gives the same
numbers as that analyzer run on the same raw frames.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.cycles import (DEFAULT_TOLERANCE, CycleParameters, OnlineCycleDetector,
                                            CycleCollector)
from wheelchair_ros.analysis.derivatives import STREAMING_DIFFERENCES
from wheelchair_ros.analysis.frame import ROW_ORDER, frame_geometry
from wheelchair_ros.analysis.markerset import MarkerSet, resolve
from wheelchair_ros.analysis.trial import Trial

DEFAULT_NAMESPACE = "/wheelchair"   # topics are relative: remap with --ros-args -r __ns:=/other
NODE_NAME = "kinematics"
ANGLE_NAMES = ("upper_arm_horizon", "forearm_horizon", "wheel_rotation", "shoulder", "elbow",
               "pushrim_contact", "wheel_contact")
_KEYS = ("theta_up", "theta_fore", "wheel_angle", "shoulder_angle", "elbow_angle",
         "pushrim_contact_angle", "wheel_contact_angle")
SEGMENTS = ("upper_arm", "forearm", "wheel")
CONTINUOUS = ("theta_up", "theta_fore", "wheel_angle")
STICK_STYLE = (("arm", (0.9, 0.6, 0.1), 0.02), ("wheel", (0.3, 0.3, 0.3), 0.01), ("pushrim", (0.2, 0.5, 0.9), 0.01),
               ("wrist_path", (0.8, 0.2, 0.2), 0.005))   # marker namespace, colour, line width [m]   # unwrapped frame to frame before differencing


class ParameterError(ValueError):
    """A node parameter outside its choices."""


@dataclass
class Plane:
    """The sagittal plane of one frame (lab frame): origin, unit normal, in-plane basis."""

    origin: np.ndarray
    normal: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray

    def to_lab(self, xy: np.ndarray, out_of_plane: np.ndarray | float = 0.0) -> np.ndarray:
        """Lab points from in-plane coordinates (and the distance from the plane)."""
        xy = np.asarray(xy, float)
        return (self.origin + xy[..., :1] * self.e_x + xy[..., 1:2] * self.e_y
                + np.asarray(out_of_plane, float)[..., None] * self.normal)


@dataclass
class KinematicsFrame:
    """What one :meth:`KinematicsStream.step` returns (``step`` counts frames from 0).

    ``angles``/``points`` are the current frame's. ``rates`` and ``energies`` belong to the frame
    ``step - lag`` (``lag`` 1 with central differences: the previous frame; 0 with backward ones:
    this frame), whose angles are ``rated``; all three are None until the difference has its frames.
    ``rows`` are the current frame's lab points in :data:`~wheelchair_ros.analysis.frame.ROW_ORDER`.
    """

    step: int
    angles: dict[str, float]
    points: dict[str, tuple[float, float]]      # planar shoulder, elbow, wrist, hub, l5
    rows: list[list[float]]
    wrist_hub_distance: float
    rated: dict[str, float] | None
    rates: dict[str, float] | None
    energies: dict[str, en.SegmentEnergy] | None
    events: list[tuple[str, float, int]]
    cycle: CycleParameters | None

    def lab(self) -> dict[str, np.ndarray]:
        """Shoulder, elbow, wrist (joint centres, 3.1.1) and hub in the lab frame (for drawing)."""
        r = np.asarray(self.rows, float)
        return {"shoulder": r[4], "elbow": 0.5 * (r[5] + r[6]), "wrist": 0.5 * (r[7] + r[8]), "hub": r[9]}


class KinematicsStream:
    """Angles, rates, energies, events and cycles frame by frame, with explicit state.

    Each frame's geometry is :func:`~wheelchair_ros.analysis.frame.frame_geometry` on the lab
    points rebuilt from the sagittal frame (origin + x e_x + y e_y + d n: exact up to rounding),
    so the numbers are those of :class:`~wheelchair_ros.analysis.pipeline.StreamingAnalyzer`
    (wheel angle about the sagittal normal, as there by default).

    ``rate_estimate``: ``central`` (Eq. 4.2/5.7, the thesis and the offline analysis; rates and
    energies one frame late) or ``backward`` (causal, no wait, first order: see
    :class:`~wheelchair_ros.analysis.derivatives.StreamingBackwardDifference`).
    """

    def __init__(self, labels: tuple[str, ...], rate: float, markers: MarkerSet, push_distance: float,
                 tolerance: float = DEFAULT_TOLERANCE, params: en.BodyParameters = en.BodyParameters(),
                 buffer_frames: int | None = None, rate_estimate: str = "central") -> None:
        if rate_estimate not in STREAMING_DIFFERENCES:
            raise ValueError(f"rate_estimate {rate_estimate!r}: choose one of {', '.join(STREAMING_DIFFERENCES)}")
        probe = Trial(labels=tuple(labels), rate=rate, positions=np.zeros((1, len(labels), 3)),
                      valid=np.ones((1, len(labels)), bool))
        roles = resolve(markers, probe)
        self.labels = tuple(labels)
        self.markers = markers
        names = [markers.role(r) for r in ROW_ORDER]
        self.has_wheel = roles.has(names[-1])
        self._rows = np.array([roles.index[r] for r in (names if self.has_wheel else names[:-1])])
        self.rate, self.dt = rate, 1.0 / rate
        self.params = params
        self.detector = OnlineCycleDetector(push_distance, tolerance)
        self.diff = STREAMING_DIFFERENCES[rate_estimate](self.dt)
        self.lag = self.diff.lag
        self.frame = -1
        self._prev: dict[str, float] | None = None
        self._prev_heights = (math.nan, math.nan)      # shoulder and hub height of the previous frame
        self._cycles = CycleCollector(rate, buffer_frames or int(4 * rate), self.lag)

    def step(self, xy: np.ndarray, plane: Plane, out_of_plane: np.ndarray) -> KinematicsFrame:
        """One frame: ``xy`` (n, 2) in-plane coordinates of the markers (NaN = unavailable)."""
        self.frame += 1
        rows = plane.to_lab(xy[self._rows], out_of_plane[self._rows]).tolist()
        pts, ang, height = frame_geometry(rows, self.markers.horizon_reference)
        ang.setdefault("wheel_angle", math.nan)
        prev = self._prev
        if prev is not None:                      # keep angles continuous for differencing
            for k in CONTINUOUS:
                if math.isfinite(prev[k]):
                    ang[k] = prev[k] + (ang[k] - prev[k] + math.pi) % (2 * math.pi) - math.pi
        d = self.diff.step(np.array([ang[k] for k in _KEYS]))
        heights = (height, rows[9][2])             # shoulder and hub height of this frame
        rated = rates = energies = None
        if d is not None:
            rated, (h_shoulder, h_hub) = (prev, self._prev_heights) if self.lag else (ang, heights)
            rates = dict(zip(_KEYS, d.tolist()))
            v_up, t_up, v_fo, t_fo = en.table51(rated["theta_up"], rated["theta_fore"], rates["theta_up"],
                                                rates["theta_fore"], self.params, h_shoulder)
            energies = {"upper_arm": en.SegmentEnergy(v_up, t_up, 0.0), "forearm": en.SegmentEnergy(v_fo, t_fo, 0.0)}
            if self.has_wheel:
                w = en.wheel_energy(h_hub, rates["wheel_angle"], self.params)
                energies["wheel"] = en.SegmentEnergy(float(w.potential), float(w.kinetic), float(w.rotational))
        wr, hub = pts["wrist"], pts["hub"]
        events = self.detector.step(self.frame * self.dt, wr, hub)
        cycle = self._cycles.add((pts["shoulder"], wr, hub, ang["theta_up"], ang["elbow_angle"],
                                  rates["wheel_angle"] if rates and self.has_wheel else math.nan), events)
        self._prev, self._prev_heights = ang, heights
        return KinematicsFrame(step=self.frame, angles=ang, points=pts, rows=rows,
                               wrist_hub_distance=math.hypot(wr[0] - hub[0], wr[1] - hub[1]), rated=rated,
                               rates=rates, energies=energies, events=events, cycle=cycle)


def stroke_parameters_fields(cp: CycleParameters) -> dict[str, float]:
    """The fields of ``wheelchair_msgs/StrokeParameters`` (SI) from a cycle's parameters.

    Parameter 1 of thesis 9.1 is the wheel speed at the start of Release 1, i.e. at release.
    """
    return {"wheel_speed": cp.wheel_speed_at_release, "hub_distance": cp.hub_distance, "hub_angle": cp.hub_angle,
            "cycle_time": cp.cycle_time, "recovery_time": cp.recovery_time,
            "wheel_contact_angle": cp.wheel_contact_angle, "wheel_release_angle": cp.wheel_release_angle,
            "elbow_limit": cp.elbow_limit, "upper_arm_end_angle": cp.release1_upper_arm_angle,
            "release1_time": cp.release1_time}


def circle(centre: np.ndarray, radius: float, plane: Plane, n: int = 36) -> np.ndarray:
    """(n+1, 3) closed circle of ``radius`` about a lab point, in the sagittal plane."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    return centre + radius * (np.cos(a)[:, None] * plane.e_x + np.sin(a)[:, None] * plane.e_y)


def stick_figure_message(frame_id: str, stamp_ns: int, lists: list[np.ndarray]):
    """visualization_msgs/MarkerArray: arm, wheel, pushrim and wrist path (``lists``: (k, 3) lab
    points each, in :data:`STICK_STYLE` order) as LINE_STRIP markers."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA, Header
    from visualization_msgs.msg import Marker, MarkerArray

    from wheelchair_ros.nodes.convert import ns_to_stamp

    header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)
    markers = []
    for mid, (ns, rgb, width) in enumerate(STICK_STYLE):
        m = Marker(header=header, ns=ns, id=mid, type=Marker.LINE_STRIP, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.scale.x = width
        m.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)
        m.points = [Point(x=a, y=b, z=c) for a, b, c in np.asarray(lists[mid], float).tolist()]
        markers.append(m)
    return MarkerArray(markers=markers)


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    from visualization_msgs.msg import MarkerArray

    from wheelchair_msgs.msg import CycleSummary, SagittalFrame, SegmentEnergies, StrokeEvent, StrokeParameters
    from wheelchair_ros.nodes import guard as g
    from wheelchair_ros.nodes.cdr import (CdrError, MarkerWriter, PointListsWriter, SagittalFrameReader,
                                          capture_stamp_reader, header_fields)
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.convert import ns_to_stamp, stamp_to_ns
    from wheelchair_ros.nodes.filter_projection import marker_set_from_parameter
    from wheelchair_ros.nodes.qos import declare_qos

    def header_of(raw: bytes) -> Header:
        stamp, frame_id = header_fields(raw)
        return Header(stamp=ns_to_stamp(stamp), frame_id=frame_id)

    kinds = {"contact": StrokeEvent.CONTACT, "release": StrokeEvent.RELEASE, "cycle": StrokeEvent.CYCLE}

    class KinematicsNode(Node):
        def __init__(self) -> None:
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            self.rate = float(self.declare_parameter("rate", 120.0).value)
            self.markers = marker_set_from_parameter(str(self.declare_parameter("marker_set", "").value))
            self.push_distance = float(self.declare_parameter("push_distance", 0.186).value)
            self.tolerance = float(self.declare_parameter("tolerance", DEFAULT_TOLERANCE).value)
            self.rate_estimate = str(self.declare_parameter("rate_estimate", "central").value)
            if self.rate_estimate not in STREAMING_DIFFERENCES:
                raise ParameterError(f"parameter rate_estimate {self.rate_estimate!r}: choose one of "
                                 f"{', '.join(STREAMING_DIFFERENCES)}")
            stick_rate = float(self.declare_parameter("stick_figure_rate", 30.0).value)
            self.stick_every = max(1, int(round(self.rate / stick_rate))) if stick_rate > 0 else 0
            self.path = deque(maxlen=int(self.declare_parameter("wrist_path_frames", 120).value))
            qos_in = declare_qos(self, "sagittal", "reliable")
            self.pub_angles = self.create_publisher(JointState, "angles", declare_qos(self, "angles", "reliable"))
            self.pub_energies = self.create_publisher(SegmentEnergies, "energies", declare_qos(self, "energies", "reliable"))
            self.pub_events = self.create_publisher(StrokeEvent, "events", declare_qos(self, "events", "reliable"))
            self.pub_cycles = self.create_publisher(CycleSummary, "cycles", declare_qos(self, "cycles", "reliable"))
            self.pub_stick = self.create_publisher(MarkerArray, "stick_figure", declare_qos(self, "stick_figure", "reliable"))
            self.guard = g.InputGuard(self.get_logger(), "sagittal")
            self.reader, self.writer = SagittalFrameReader(), MarkerWriter()
            self.stick_writer = PointListsWriter(stick_figure_message)
            self.stream: KinematicsStream | None = None
            self.last_stamp: int | None = None
            self.last_number: int | None = None
            self.recent: deque = deque(maxlen=2)       # (CDR header, frame_number, angles, distance) of the last frames
            self.marks: dict[str, tuple] = {}          # "contact"/"release" -> (stamp, frame_number)
            self.cycle_index = -1
            self.test_delay = float(self.declare_parameter("test_delay_per_frame", 0.0).value)  # [s] tests only
            self.stamp_of = capture_stamp_reader(SagittalFrame)
            self.sagittal_topic = self.resolve_topic_name("sagittal")
            self.flow = ProgressReporter(self, NODE_NAME, inputs=["sagittal"])
            self.create_subscription(SagittalFrame, "sagittal", self.on_frame, qos_in, raw=True)
            self.create_timer(10.0, self.guard.log_summary)

        def publish(self, pub, msg, stamp_ns: int) -> None:
            """Publish and count (flow control: :mod:`wheelchair_ros.nodes.flow`)."""
            pub.publish(msg)
            self.flow.gave(pub.topic_name, stamp_ns)

        def read(self, raw: bytes):
            try:
                msg = self.reader.read(raw)
            except CdrError as exc:
                self.guard.report(g.MALFORMED, str(exc))
                return None
            n = len(msg.names)
            if not (len(msg.x) == len(msg.y) == len(msg.out_of_plane) == len(msg.valid) == n):
                self.guard.report(g.WRONG_LENGTH, f"frame {msg.frame_number}: {n} names, {len(msg.x)} x, {len(msg.y)} y, "
                                                  f"{len(msg.out_of_plane)} out_of_plane, {len(msg.valid)} valid")
                return None
            if self.last_stamp is not None and msg.stamp_ns <= self.last_stamp:
                self.guard.report(g.TIME_BACKWARDS, f"frame {msg.frame_number}: stamp {msg.stamp_ns} ns after "
                                                    f"{self.last_stamp} ns")
                return None
            if self.stream is None:
                try:
                    self.stream = KinematicsStream(msg.names, self.rate, self.markers, self.push_distance, self.tolerance,
                                                   rate_estimate=self.rate_estimate)
                except ValueError as exc:
                    self.guard.report(g.UNUSABLE_LABELS, str(exc))
                    return None
            xy = np.empty((n, 2))
            xy[:, 0], xy[:, 1] = msg.x, msg.y
            oop, valid = msg.out_of_plane, msg.valid
            if msg.names != self.stream.labels:
                index = {name: i for i, name in enumerate(msg.names)}
                unknown = [x for x in msg.names if x not in self.stream.labels]
                if unknown:
                    self.guard.report(g.UNKNOWN_NAME, f"frame {msg.frame_number}: {unknown} ignored", len(unknown))
                rows = [index.get(x, -1) for x in self.stream.labels]
                take = np.array([r if r >= 0 else 0 for r in rows])
                missing = np.array([r < 0 for r in rows])
                xy, oop, valid = xy[take], oop[take], valid[take] & ~missing
            usable = np.isfinite(xy).all(axis=1) & np.isfinite(oop)
            bad = valid & ~usable
            if bad.any():
                self.guard.report(g.NAN_POSITION, f"frame {msg.frame_number}: non-finite coordinates flagged valid",
                                  int(bad.sum()))
            usable &= valid
            if not usable.all():
                xy[~usable] = np.nan
            return msg.stamp_ns, msg.frame_number, msg.header, xy, oop, Plane(msg.origin, msg.normal, msg.e_x, msg.e_y)

        def on_frame(self, raw: bytes) -> None:
            self.flow.took(self.sagittal_topic, self.stamp_of(raw))
            if self.test_delay:
                time.sleep(self.test_delay)     # a slow consumer, for the flow-control tests
            self.process(raw)
            self.flow.frame_done()

        def process(self, raw: bytes) -> None:
            got = self.read(raw)
            if got is None:
                return
            stamp, number, raw_header, xy, oop, plane = got
            if self.last_number is not None and number != self.last_number + 1:
                self.guard.report(g.FRAME_GAP, f"frame {number} after {self.last_number}: rates span the gap")
            self.last_stamp, self.last_number = stamp, number
            out = self.stream.step(xy, plane, oop)
            self.recent.append((raw_header, number, out.angles, out.wrist_hub_distance))
            if out.rates is not None:
                header0, number0, angles, _ = self.recent[-1 - self.stream.lag]
                stamp0 = header_fields(header0)[0]
                self.publish(self.pub_angles, self.writer.joint_state(header0, ANGLE_NAMES, [angles[k] for k in _KEYS],
                                                                      [out.rates[k] for k in _KEYS]), stamp0)
                self.publish_energies(header0, number0, out.energies, stamp0)
            for kind, _, f in out.events:
                self.publish_event(kind, 0 if f == out.step else 1)
            if out.cycle is not None:
                self.publish_cycle(header_of(raw_header), out.cycle)
            wrist = [0.5 * (a + b) for a, b in zip(out.rows[7], out.rows[8])]    # RAD, ULN (3.1.1)
            if all(map(math.isfinite, wrist)):
                self.path.append(wrist)
            if self.stick_every and out.step % self.stick_every == 0:
                self.publish_stick(raw_header, out.lab(), plane)

        def publish_energies(self, raw_header: bytes, number: int, energies, stamp_ns: int) -> None:
            names = SEGMENTS if len(energies) == len(SEGMENTS) else tuple(s for s in SEGMENTS if s in energies)
            terms = [(float(e.potential), float(e.kinetic), float(e.rotational)) for e in map(energies.get, names)]
            ok = [math.isfinite(v + t + r) for v, t, r in terms]
            self.publish(self.pub_energies, self.writer.segment_energies(
                raw_header, number, names, [t[0] for t in terms], [t[1] for t in terms], [t[2] for t in terms], ok,
                float(sum(sum(t) for t, v in zip(terms, ok) if v))), stamp_ns)

        def publish_event(self, kind: str, back: int) -> None:
            raw_header, number, angles, distance = self.recent[-1 - back]
            header = header_of(raw_header)
            stamp = stamp_to_ns(header.stamp)
            duration = 0.0
            if kind == "contact":
                self.cycle_index += 1
                index = self.cycle_index
                self.marks["contact"] = (stamp, number)
            elif kind == "release":
                index = self.cycle_index
                if "contact" in self.marks:
                    duration = (stamp - self.marks["contact"][0]) * 1e-9
                self.marks["release"] = (stamp, number)
            else:                                   # fired just before the contact that closes it
                index = self.cycle_index
                if "contact" in self.marks:
                    duration = (stamp - self.marks["contact"][0]) * 1e-9
            self.publish(self.pub_events, StrokeEvent(
                header=header, kind=kinds[kind], cycle_index=max(index, 0), frame_number=number,
                wheel_angle=angles["wheel_contact_angle"], pushrim_contact_angle=angles["pushrim_contact_angle"],
                wrist_hub_distance=distance, duration=duration), stamp)

        def publish_cycle(self, header, cp: CycleParameters) -> None:
            first = stamp_to_ns(header.stamp) - round((cp.next_contact_frame - cp.contact_frame) * 1e9 / self.rate)
            rel = first + round((cp.release_frame - cp.contact_frame) * 1e9 / self.rate)
            notes = list(cp.notes) + [f"mean wheel speed over the cycle {cp.wheel_speed:.6g} rad/s; "
                                      f"wheel_speed is the speed at release (Release 1 start)"]
            self.publish(self.pub_cycles, CycleSummary(
                header=header, cycle_index=max(self.cycle_index - 1, 0), contact_stamp=ns_to_stamp(first),
                release_stamp=ns_to_stamp(rel), next_contact_stamp=header.stamp,
                parameters=StrokeParameters(**stroke_parameters_fields(cp)), notes=notes), stamp_to_ns(header.stamp))

        def publish_stick(self, raw_header: bytes, lab: dict[str, np.ndarray], plane: Plane) -> None:
            hub = lab["hub"]
            lists = [np.stack([lab["shoulder"], lab["elbow"], lab["wrist"]]),
                     circle(hub, self.stream.params.wheel_radius, plane), circle(hub, self.push_distance, plane),
                     np.array(self.path, float).reshape(-1, 3)]
            stamp, frame_id = header_fields(raw_header)
            self.publish(self.pub_stick, self.stick_writer.serialize(frame_id, stamp, lists), stamp)

        def destroy_node(self):
            self.guard.log_summary(False)
            return super().destroy_node()

    return KinematicsNode()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    try:
        return run_nodes([make_node], argv, executor_kind="events")   # message rate: bench/bench_executors.py
    except ParameterError as exc:      # say which parameter, exit like a CLI error
        print(f"kinematics: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
