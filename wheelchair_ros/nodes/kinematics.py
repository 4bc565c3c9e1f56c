"""kinematics node: sagittal points -> angles, rates, energies, stroke events, cycles, stick figure.

Subscribes ``sagittal`` (SagittalFrame from filter_projection) and publishes

* ``angles`` (sensor_msgs/JointState): the horizon angles of upper arm and forearm (5.4.1),
  the wheel rotation angle, the shoulder and elbow angles (Eq. 5.3), the pushrim contact angle
  alpha_wh (Eq. 5.4) and the wheel contact angle (wrist -> hub direction, clinical parameters
  6-7), with their rates (central differences, Eq. 5.5/5.7);
* ``energies`` (SegmentEnergies): Table 5.1 point-mass upper arm and forearm, and the wheel
  (4.5.1/5.5.1, Eq. 5.6);
* ``events`` (StrokeEvent): contact, release and cycle from the wrist-hub distance (3.1.1) and the
  hand's turn about the hub (:mod:`~wheelchair_ros.analysis.cycles`); a contact is published when
  confirmed, ``min_push_frames - 1`` frames late, with its own frame's stamp and number;
* ``cycles`` (CycleSummary): the ten clinical parameters of each closed cycle (9.1), by the one
  converter :func:`~wheelchair_ros.analysis.clinical.clinical_parameters` (``wheel_speed``
  parameter: its definition of parameter 1; the ``athlete`` parameter's file gives the energies'
  masses and the free-wheel deceleration of its Eq. 3.1 form);
* ``stick_figure`` (visualization_msgs/MarkerArray): arm, wheel, pushrim and wrist path in the
  sagittal plane, in the lab frame, for RViz / Foxglove.

The node holds no science: it runs the analysis library's
:class:`~wheelchair_ros.analysis.kinematics.KinematicsStream` on each frame's in-plane coordinates,
as :class:`~wheelchair_ros.analysis.streaming.StreamingAnalyzer` and ``analyze --causal`` do. A
trial whose wheel does not roll forward in the planar frame (``horizon_reference`` along the
athlete's facing direction, :mod:`~wheelchair_ros.analysis.signs`) is reported once, as a
``config_error`` (logged once, counted on ``/diagnostics``); the node keeps running.
Central differences need the next frame, so ``angles`` and ``energies`` of frame k are published
when frame k+1 arrives (one frame late; the message's stamp and frame_number are frame k's).
With ``rate_estimate: backward`` they are published at frame k itself, from a first-order backward
difference (a live display's choice; the rates then differ from the thesis's by about
(dt/2)|theta''|). The sampling rate is the source's (:mod:`wheelchair_ros.nodes.chain_node`).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque

import numpy as np

from wheelchair_ros.analysis.angles import ANGLE_KEYS
from wheelchair_ros.analysis.cycles import DEFAULT_MIN_PUSH_FRAMES, DEFAULT_TOLERANCE, check_min_push_frames
from wheelchair_ros.analysis.derivatives import STREAMING_DIFFERENCES
from wheelchair_ros.analysis.kinematics import SEGMENTS, wrist_path

DEFAULT_NAMESPACE = "/wheelchair"   # topics are relative: remap with --ros-args -r __ns:=/other
NODE_NAME = "kinematics"
ANGLE_NAMES = ("upper_arm_horizon", "forearm_horizon", "wheel_rotation", "shoulder", "elbow",
               "pushrim_contact", "wheel_contact")          # JointState names of ANGLE_KEYS, in order
assert len(ANGLE_NAMES) == len(ANGLE_KEYS)
STICK_STYLE = (("arm", (0.9, 0.6, 0.1), 0.02), ("wheel", (0.3, 0.3, 0.3), 0.01), ("pushrim", (0.2, 0.5, 0.9), 0.01),
               ("wrist_path", (0.8, 0.2, 0.2), 0.005))   # marker namespace, colour, line width [m]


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


def athlete_parameters(name: str):
    """The ``athlete`` parameter's :class:`~wheelchair_ros.analysis.energies.BodyParameters` (Tables
    4.2-4.3 with no free-wheel deceleration for ""); a file that cannot serve raises ConfigError."""
    from wheelchair_ros.analysis.energies import BodyParameters
    from wheelchair_ros.errors import WheelchairError
    from wheelchair_ros.nodes.runtime import ConfigError

    if not name:
        return BodyParameters()
    try:
        return BodyParameters.from_config(name)
    except WheelchairError as exc:
        raise ConfigError(f"parameter athlete {name!r}: {exc}") from None


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    from visualization_msgs.msg import MarkerArray

    from wheelchair_msgs.msg import CycleSummary, SagittalFrame, SegmentEnergies, StrokeEvent, StrokeParameters
    from wheelchair_ros.analysis.clinical import WHEEL_SPEED_DEFINITIONS, DEFAULT_WHEEL_SPEED, clinical_parameters
    from wheelchair_ros.analysis.fastframe import compile_kinematics
    from wheelchair_ros.analysis.kinematics import KinematicsStream
    from wheelchair_ros.analysis.normalise import FrameNormaliser
    from wheelchair_ros.analysis.projection import Plane
    from wheelchair_ros.nodes import guard as g
    from wheelchair_ros.nodes.cdr import (CdrError, MarkerWriter, PointListsWriter, SagittalFrameReader,
                                          capture_stamp_reader, header_fields)
    from wheelchair_ros.nodes.chain_node import ChainInput
    from wheelchair_ros.nodes.convert import ns_to_stamp, stamp_to_ns, stroke_parameters_msg
    from wheelchair_ros.nodes.filter_projection import marker_set_from_parameter
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.qos import declare_qos
    from wheelchair_ros.nodes.runtime import ConfigError

    def header_of(raw: bytes) -> Header:
        stamp, frame_id = header_fields(raw)
        return Header(stamp=ns_to_stamp(stamp), frame_id=frame_id)

    kinds = {"contact": StrokeEvent.CONTACT, "release": StrokeEvent.RELEASE, "cycle": StrokeEvent.CYCLE}

    class KinematicsNode(Node):
        def __init__(self) -> None:
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            self.markers = marker_set_from_parameter(str(self.declare_parameter("marker_set", "").value))
            self.push_distance = float(self.declare_parameter("push_distance", 0.186).value)
            self.tolerance = float(self.declare_parameter("tolerance", DEFAULT_TOLERANCE).value)
            self.min_push_frames = self.declare_parameter("min_push_frames", DEFAULT_MIN_PUSH_FRAMES).value
            try:
                check_min_push_frames(self.min_push_frames)
            except ValueError as exc:
                raise ConfigError(f"parameter {exc}") from None
            self.rate_estimate = str(self.declare_parameter("rate_estimate", "central").value)
            self.wheel_speed = str(self.declare_parameter("wheel_speed", DEFAULT_WHEEL_SPEED).value)
            self.params = athlete_parameters(str(self.declare_parameter("athlete", "").value))
            for name, value, choices in (("rate_estimate", self.rate_estimate, STREAMING_DIFFERENCES),
                                         ("wheel_speed", self.wheel_speed, WHEEL_SPEED_DEFINITIONS)):
                if value not in choices:
                    raise ConfigError(f"parameter {name} {value!r}: choose one of {', '.join(choices)}")
            self.stick_rate = float(self.declare_parameter("stick_figure_rate", 30.0).value)
            self.path = deque(maxlen=int(self.declare_parameter("wrist_path_frames", 120).value))
            qos_in = declare_qos(self, "sagittal", "reliable")
            self.pub_angles = self.create_publisher(JointState, "angles", declare_qos(self, "angles", "reliable"))
            self.pub_energies = self.create_publisher(SegmentEnergies, "energies", declare_qos(self, "energies", "reliable"))
            self.pub_events = self.create_publisher(StrokeEvent, "events", declare_qos(self, "events", "reliable"))
            self.pub_cycles = self.create_publisher(CycleSummary, "cycles", declare_qos(self, "cycles", "reliable"))
            self.pub_stick = self.create_publisher(MarkerArray, "stick_figure", declare_qos(self, "stick_figure", "reliable"))
            self.input = ChainInput(self, stop, "sagittal", setup=self.setup, process=self.process)
            self.guard = self.input.guard
            self.reader, self.writer = SagittalFrameReader(), MarkerWriter()
            self.stick_writer = PointListsWriter(stick_figure_message)
            self.stream: KinematicsStream | None = None
            self.labels: FrameNormaliser | None = None
            # (CDR header, frame_number, angles, distance) of the last frames: a contact comes min_push_frames-1 late
            self.recent: deque = deque(maxlen=max(2, self.min_push_frames))
            self.marks: dict[str, tuple] = {}          # "contact"/"release" -> (stamp, frame_number)
            self.cycle_index = -1
            self.test_delay = float(self.declare_parameter("test_delay_per_frame", 0.0).value)  # [s] tests only
            compile_kinematics()     # ready before the first frame
            self.stamp_of = capture_stamp_reader(SagittalFrame)
            self.sagittal_topic = self.resolve_topic_name("sagittal")
            self.flow = ProgressReporter(self, NODE_NAME, inputs=["sagittal"])
            self.create_subscription(SagittalFrame, "sagittal", self.on_frame, qos_in, raw=True)
            self.create_timer(10.0, self.guard.log_summary)

        def setup(self, rate: float) -> None:
            self.rate = rate
            self.stick_every = max(1, int(round(rate / self.stick_rate))) if self.stick_rate > 0 else 0
            self.stamps: deque = deque(maxlen=int(4 * rate) + 1 + self.min_push_frames)   # the frames a cycle spans

        def publish(self, pub, msg, stamp_ns: int) -> None:
            """Publish and count (flow control: :mod:`wheelchair_ros.nodes.flow`)."""
            pub.publish(msg)
            self.flow.gave(pub.topic_name, stamp_ns)

        def on_frame(self, raw: bytes) -> None:
            self.flow.took(self.sagittal_topic, self.stamp_of(raw))
            if self.test_delay:
                time.sleep(self.test_delay)     # a slow consumer, for the flow-control tests
            msg = self.read(raw)
            if msg is not None:
                self.input.offer(msg.stamp_ns, msg.frame_number, msg)
            self.flow.frame_done()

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
            return msg if self.guard.stamp_ok(msg.stamp_ns, msg.frame_number) else None

        def start_stream(self, names: tuple[str, ...]) -> bool:
            try:
                self.labels = FrameNormaliser(names, self.markers)
            except ValueError as exc:
                self.guard.report(g.UNUSABLE_LABELS, str(exc))
                return False
            self.stream = KinematicsStream(self.markers, self.labels.roles, rate=self.rate,
                                           push_distance=self.push_distance, tolerance=self.tolerance,
                                           params=self.params, rate_estimate=self.rate_estimate,
                                           min_push_frames=self.min_push_frames)
            return True

        def process(self, msg) -> None:
            if self.stream is None and not self.start_stream(msg.names):
                return
            xy = np.empty((len(msg.names), 2))
            xy[:, 0], xy[:, 1] = msg.x, msg.y
            valid, xy, oop, unknown = self.labels.map.take(msg.names, msg.valid, xy, msg.out_of_plane)
            if unknown:
                self.guard.report(g.UNKNOWN_NAME, f"frame {msg.frame_number}: {list(unknown)} ignored", len(unknown))
            usable = valid & np.isfinite(xy.sum(axis=1) + oop)
            if not usable.all() and (valid & ~usable).any():
                self.guard.report(g.NAN_POSITION, f"frame {msg.frame_number}: non-finite coordinates flagged valid",
                                  int((valid & ~usable).sum()))
            plane = Plane(np.array(msg.plane))                    # writable copies: the kernel's one layout
            out = self.stream.step(xy, usable, np.array(oop, dtype=float), plane)
            if out.problem:                                       # the sign convention (signs.py), said once
                self.guard.report(g.CONFIG_ERROR, out.problem)
            self.stamps.append(msg.stamp_ns)
            self.recent.append((msg.header, msg.frame_number, out.angles, out.wrist_hub_distance))
            if out.rates is not None:
                header0, number0, _, _ = self.recent[-1 - self.stream.lag]
                stamp0 = header_fields(header0)[0]
                self.publish(self.pub_angles, self.writer.joint_state(header0, ANGLE_NAMES, out.rated, out.rates), stamp0)
                self.publish_energies(header0, number0, out.energies, stamp0)
            for kind, _, f in out.events:
                self.publish_event(kind, out.step - f)
            if out.cycle is not None:         # stamped with the closing contact's frame (confirmed m-1 later)
                closing = self.recent[-1 - (out.step - out.cycle.next_contact_frame)][0]
                self.publish_cycle(header_of(closing), out.cycle, out.step)
            self.path.append((out.points[2], msg.plane))          # planar wrist, drawn in its own frame's plane
            if self.stick_every and out.step % self.stick_every == 0:
                self.publish_stick(msg.header, plane.to_lab(out.points[:4]), plane)

        def publish_energies(self, raw_header: bytes, number: int, energies: np.ndarray, stamp_ns: int) -> None:
            rows = energies.tolist()[:3 if self.stream.has_wheel else 2]
            ok = [all(map(math.isfinite, r)) for r in rows]
            self.publish(self.pub_energies, self.writer.segment_energies(
                raw_header, number, SEGMENTS[:len(rows)], [r[0] for r in rows], [r[1] for r in rows],
                [r[2] for r in rows], ok, sum(sum(r) for r, v in zip(rows, ok) if v)), stamp_ns)

        def publish_event(self, kind: str, back: int) -> None:
            raw_header, number, angles, distance = self.recent[-1 - back]
            header = header_of(raw_header)
            stamp = stamp_to_ns(header.stamp)
            duration = 0.0
            if kind == "contact":
                self.cycle_index += 1
                self.marks["contact"] = (stamp, number)
            elif "contact" in self.marks:             # release, or a cycle closed just before its contact
                duration = (stamp - self.marks["contact"][0]) * 1e-9
            index = self.cycle_index
            self.publish(self.pub_events, StrokeEvent(
                header=header, kind=kinds[kind], cycle_index=max(index, 0), frame_number=number,
                wheel_angle=float(angles[ANGLE_KEYS.index("wheel_contact_angle")]),
                pushrim_contact_angle=float(angles[ANGLE_KEYS.index("pushrim_contact_angle")]),
                wrist_hub_distance=distance, duration=duration), stamp)

        def publish_cycle(self, header, cp, step: int) -> None:
            def stamp_at(frame: int) -> int:
                return self.stamps[len(self.stamps) - 1 - (step - frame)]

            clinical = clinical_parameters(cp, wheel_speed=self.wheel_speed)
            self.publish(self.pub_cycles, CycleSummary(
                header=header, cycle_index=max(self.cycle_index - 1, 0), contact_stamp=ns_to_stamp(stamp_at(cp.contact_frame)),
                release_stamp=ns_to_stamp(stamp_at(cp.release_frame)), next_contact_stamp=header.stamp,
                parameters=stroke_parameters_msg(clinical, StrokeParameters), notes=list(clinical.notes)),
                stamp_to_ns(header.stamp))

        def publish_stick(self, raw_header: bytes, lab: np.ndarray, plane) -> None:
            hub = lab[3]
            path = wrist_path(self.path)
            lists = [lab[:3], plane.circle(hub, self.stream.params.wheel_radius), plane.circle(hub, self.push_distance),
                     path[np.isfinite(path).all(axis=1)]]
            stamp, frame_id = header_fields(raw_header)
            self.publish(self.pub_stick, self.stick_writer.serialize(frame_id, stamp, lists), stamp)

        def destroy_node(self):
            self.guard.log_summary(False)
            self.input.publish_diagnostics()
            return super().destroy_node()

    return KinematicsNode()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv, executor_kind="events")   # message rate: bench/bench_executors.py


if __name__ == "__main__":
    sys.exit(main())
