"""marker_source: publishes ``wheelchair_msgs/MarkerFrame`` on ``markers/raw``.

Sources (parameter ``source``): ``bag:FILE`` (MarkerFrame messages of an MCAP bag, paced by their
capture stamps), ``file:TRIAL`` (C3D/TRC/CSV at the capture rate), ``qtm:HOST[:PORT]`` (Qualisys
QTM, RT protocol 1.25 via qtm-rt), ``mocap4r2:TOPIC`` (relay of ``mocap4r2_msgs/Markers``).

Semantics: header stamp = capture time, the capture system's frame number, occluded markers
invalid (NaN, never zeros). Dropped frames (frame-number gaps) and bad input (NaN positions,
unknown markers, wrong lengths, time going backwards: logged once per kind, skipped) are counted
on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, once per ``diagnostics_period`` and at the end).
A bag or file source without ``loop`` ends the process (exit code 0, 3 with data missing) after
its last frame, once every reliable subscriber has acknowledged every frame (``ack_timeout``, 10 s:
a frame not acknowledged by then is named as possibly missing, exit code 3, never a silent 0); a
live source that cannot reach or loses its capture system ends it with exit code
1, so the launcher can restart it. A source that cannot be read (a bad source spec, a file or bag
that does not exist or does not parse, at the start or later in the replay) ends it with exit code
2 (``runtime.EXIT_CONFIG``) and one error line (at the start, counted on /diagnostics first):
reading it again cannot help, so it is not restarted. A trial file is read once (a C3D in a child
process, so a corrupt one cannot crash the node) and kept for every loop pass; its reader's notes
are logged once.

Parameters: source, rate (playback speed factor), loop, bag_topic, marker_names
(the marker set; empty accepts any), capture_rate (mocap4r2 restamping, Hz; 0 keeps the driver's
stamp), frame_id (empty: "lab" for file and QTM, the driver's frame for a relay),
wait_for_subscribers / wait_for_graph / match_grace / wait_timeout (see below), ack_timeout,
diagnostics_period, qos.markers_raw.{profile,depth} (default: reliable for bag/file, sensor_data
for live sources), qos.mocap4r2.{profile,depth}.

A bag/file stream is held until the pipeline is ready, so no node and no recording misses its
first frames: ``markers/raw`` has matched ``wait_for_subscribers`` subscriptions, every
``"TOPIC NODE"`` entry of ``wait_for_graph`` is a subscription in the ROS graph (the launcher lists
the downstream nodes' inputs and the recorder's topics), this node's own publishers have matched
the subscriptions listed for them, and then ``match_grace`` seconds more: the graph shows a
subscription before a publisher in another process has matched it (ROS2_PIP.md). After
``wait_timeout`` it streams anyway, naming what is missing.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from wheelchair_ros.nodes import flow
from wheelchair_ros.nodes.cdr import MarkerWriter, header_bytes
from wheelchair_ros.nodes.convert import ns_to_stamp, stamp_to_ns
from wheelchair_ros.nodes.guard import InputGuard, diagnostic_array
from wheelchair_ros.nodes.runtime import EXIT_CONFIG
from wheelchair_ros.nodes.sources import (QTM_PORT, Mocap4r2Relay, QtmStream, SourceError, SourceSpec, TrialFile,
                                          bag_capture_rate, bag_marker_frames)

NODE_NAME = "marker_source"
DEFAULT_NAMESPACE = "/wheelchair"
TOPIC = "markers/raw"
DIAGNOSTICS_TOPIC = "/diagnostics"


def make_node(stop, parameter_overrides=None):
    """Build the marker_source node; ``stop`` (a :class:`~wheelchair_ros.nodes.runtime.StopEvent`) ends the process."""
    from rclpy.duration import Duration
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from std_msgs.msg import Float64

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.chain_node import RATE_TOPIC
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import declare_qos, qos_profile

    class MarkerSource(Node):
        def __init__(self):
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            p = self.declare_parameter
            self.spec = SourceSpec.parse(p("source", "").value or "missing:")
            self.rate = float(p("rate", 1.0).value)
            self.loop = bool(p("loop", False).value)
            self.bag_topic = p("bag_topic", "").value
            self.frame_id = p("frame_id", "").value  # empty: "lab", or the driver's frame for a relay
            names = declare_string_list(self, "marker_names")
            self.capture_rate = float(p("capture_rate", 0.0).value)
            self.wait_for = int(p("wait_for_subscribers", 0).value)
            self.wait_timeout = float(p("wait_timeout", 10.0).value)
            self.wait_graph = [tuple(entry.split()) for entry in declare_string_list(self, "wait_for_graph")]
            bad = [" ".join(e) for e in self.wait_graph if len(e) != 2]
            if bad:
                raise SourceError(f"wait_for_graph entries are 'TOPIC NODE'; got {bad}")
            self.match_grace = float(p("match_grace", 1.0).value)
            consumers = [c for c in declare_string_list(self, "flow_consumers") if c]
            window = int(p("flow_window", flow.WINDOW).value)
            stall = float(p("flow_stall_timeout", flow.STALL_TIMEOUT).value)
            end_timeout = float(p("flow_end_timeout", flow.END_TIMEOUT).value)
            self.ack_timeout = float(p("ack_timeout", flow.ACK_TIMEOUT).value)
            period = float(p("diagnostics_period", 1.0).value)
            if self.rate <= 0:
                raise SourceError(f"rate must be > 0 (a playback speed factor), got {self.rate}")
            self.qos = declare_qos(self, "markers_raw", "sensor_data" if self.spec.live else "reliable")
            self.pub = self.create_publisher(MarkerFrame, TOPIC, self.qos)
            self.writer = MarkerWriter()
            self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
            self.rate_pub = self.create_publisher(Float64, RATE_TOPIC, qos_profile("latched", 1))
            self.announced = 0.0     # the capture rate announced on RATE_TOPIC [Hz]
            self.stop = stop
            self.interrupted = getattr(stop, "interrupted", threading.Event())
            self.gate = flow.FlowGate(self, consumers if not self.spec.live else [], TOPIC, window=window,
                                      stall_timeout=stall, end_timeout=end_timeout)
            if self.gate.active:
                stop.takes_interrupt = True     # Ctrl-C ends the stream; the pipeline still takes in what was sent
            self.guard = InputGuard(self.get_logger(), f"{self.spec.kind}:{self.spec.target}", names)
            self.published = 0
            self.missing: list[str] = []    # gaps named at the end of a replay
            self.idle: list[str] = []       # stages that took in frames and published nothing
            self._reported = (0, 0, 0)
            self._last_diag = (time.monotonic(), 0)
            self.stamp_rule = "capture time"
            self.create_timer(period, self.report)
            self._thread = None
            self._qtm = None
            try:
                getattr(self, f"_start_{self.spec.kind}")()
            except SourceError as exc:    # one line and exit code 2 (runtime); counted on /diagnostics first
                self.report_start_error(exc)
                raise

        # ---------------------------------------------------------------- publishing
        def announce_rate(self, hz: float) -> None:
            """The capture rate, once, latched: the chain's nodes take their sampling rate from it."""
            if not self.announced and math.isfinite(hz) and hz > 0:
                self.announced = hz
                self.rate_pub.publish(Float64(data=float(hz)))

        def checked(self, item) -> bool:
            """The input guard's verdict on one frame (a MarkerFrame, or arrays with ``stamp_ns``):
            False for bad input, which the guard counts and logs once per kind."""
            if hasattr(item, "stamp_ns"):
                return self.guard.frame_ok(item.names, item.positions, item.valid, item.stamp_ns,
                                           int(item.frame_number))
            return self.guard.marker_msg_ok(item)

        def send(self, item) -> None:
            """Publish one checked frame: a MarkerFrame as it is, arrays serialized directly (no
            Point objects: a live 1 kHz stream costs a few microseconds per frame)."""
            if hasattr(item, "stamp_ns"):
                self._publish_arrays(item)
                self.gate.sent(item.stamp_ns)
            else:
                self.pub.publish(item)
                self.published += 1
                self.gate.sent(stamp_to_ns(item.header.stamp))

        def emit_arrays(self, frame) -> bool:
            """Check, count and publish one live frame given as arrays; False if it was bad input (skipped)."""
            if not self.checked(frame):
                return False
            if self._qtm is not None:
                self.announce_rate(self._qtm.rate)     # QTM's General/Frequency, known before its first frame
            self.send(frame)
            return True

        def _publish_arrays(self, frame) -> None:
            self.pub.publish(self.writer.marker_frame(header_bytes(frame.stamp_ns, frame.frame_id),
                                                      int(frame.frame_number), tuple(frame.names),
                                                      frame.positions, frame.valid))
            self.published += 1

        def report(self, final: bool = False) -> None:
            now = time.monotonic()
            state = (self.guard.dropped, self.guard.total, self.published)
            t0, n0 = self._last_diag
            rate = (self.published - n0) / (now - t0) if now > t0 else 0.0
            worse = state[0] > self._reported[0] or state[1] > self._reported[1]
            values = {"source": f"{self.spec.kind}:{self.spec.target}", "frames_published": self.published,
                      "last_frame_number": self.guard.last_frame if self.guard.last_frame is not None else "",
                      "publish_rate_hz": f"{rate:.1f}", "stamp": self.stamp_rule,
                      **self.guard.diagnostic_values(),
                      **{f"missing.{i}": line for i, line in enumerate(self.missing)},
                      **{f"no_result.{i}": line for i, line in enumerate(self.idle)}}
            message = (f"{self.published} frames, {self.guard.dropped} dropped in {self.guard.gaps} gaps, "
                       f"bad input: {self.guard.counts_text()}" + ("; source ended" if final else "")
                       + (f"; data missing in {len(self.missing)} place(s)" if self.missing else ""))
            worse = worse or bool(self.missing) or bool(self.idle)
            self.diag_pub.publish(diagnostic_array(time.time_ns(), f"{self.get_fully_qualified_name()}: markers",
                                                   message, values, "warn" if worse else "ok",
                                                   hardware_id=values["source"]))
            self._reported, self._last_diag = state, (now, self.published)

        def report_start_error(self, exc: SourceError) -> None:
            """A source that cannot start, counted on /diagnostics (level error) once a subscriber
            has matched (within ``match_grace`` seconds at most), before the process ends."""
            deadline = time.monotonic() + self.match_grace
            while self.diag_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.02)
            values = {"source": f"{self.spec.kind}:{self.spec.target}", "source_errors": "1", "error": str(exc)}
            self.diag_pub.publish(diagnostic_array(time.time_ns(), f"{self.get_fully_qualified_name()}: markers",
                                                   f"source failed to start: {exc}", values, "error",
                                                   hardware_id=values["source"]))
            self.diag_pub.wait_for_all_acked(Duration(seconds=self.match_grace))

        # ---------------------------------------------------------------- paced sources (bag, file)
        def not_ready(self) -> list[str]:
            """What the stream still waits for (empty: ready)."""
            missing = [f"progress from {n}" for n in self.gate.unheard()]
            own = {self.pub.topic_name: self.pub, self.diag_pub.topic_name: self.diag_pub}
            needed = {self.pub.topic_name: self.wait_for}
            for topic, node in self.wait_graph:
                name = self.resolve_topic_name(topic)
                if node not in {i.node_name for i in self.get_subscriptions_info_by_topic(name)}:
                    missing.append(f"{name} <- {node}")
                if name in own:
                    needed[name] = max(needed.get(name, 0), sum(self.resolve_topic_name(t) == name
                                                                for t, _ in self.wait_graph))
            for name, n in needed.items():
                matched = own[name].get_subscription_count()
                if matched < n:
                    missing.append(f"{name}: {matched} of {n} subscribers matched")
            return missing

        def _wait_for_subscribers(self) -> None:
            if not self.wait_for and not self.wait_graph and not self.gate.active:
                return
            t0 = time.monotonic()
            deadline = t0 + self.wait_timeout
            while self.not_ready() and time.monotonic() < deadline and not self.stop.is_set():
                time.sleep(0.02)
            missing = self.not_ready()
            if missing:
                self.get_logger().warning(f"after {self.wait_timeout:g} s still waiting for {', '.join(missing)}; "
                                          f"streaming anyway (those will miss the first frames)")
                return
            if self.wait_graph and self.match_grace > 0:
                self.stop.wait(self.match_grace)
            self.get_logger().info(f"pipeline ready after {time.monotonic() - t0:.1f} s "
                                   f"({len(self.wait_graph)} subscriptions in place); streaming")

        def _pace(self, passes) -> None:
            """Publish frames at their capture spacing divided by ``rate``, never more than the flow
            window ahead of the slowest consumer; ``passes`` yields iterators. At the end (or on
            Ctrl-C) wait until the pipeline has taken in what was sent, and exit 0 when nothing is
            missing, 3 when something is (each gap named on /diagnostics and in the log).  A frame
            is checked before it is paced: bad input is skipped at once, so a wild stamp on a
            frame that is not published (a corrupt stamp a minute ahead) never stalls the replay."""
            try:
                self._wait_for_subscribers()
                t_wall0, t_cap0 = time.monotonic(), None
                for frames in passes:
                    for item in self._read(frames):
                        if not self.checked(item):
                            continue
                        t_cap = item.stamp_ns if hasattr(item, "stamp_ns") else stamp_to_ns(item.header.stamp)
                        t_cap0 = t_cap if t_cap0 is None else t_cap0
                        delay = t_wall0 + (t_cap - t_cap0) / 1e9 / self.rate - time.monotonic()
                        if self.interrupted.is_set() or (delay > 0 and self.interrupted.wait(delay)):
                            self.get_logger().info(f"stopped after {self.published} frames (interrupted)")
                            return self._end("interrupted")
                        if self.gate.active:
                            waited = self.gate.wait_to_send(self.interrupted, self.stop)
                            if waited is None:
                                self.get_logger().info(f"stopped after {self.published} frames (interrupted)")
                                return self._end("interrupted")
                            t_wall0 += waited          # the replay takes longer; no burst after
                        if self.stop.is_set():
                            return
                        self.send(item)
                self._end("source ended")
            except SourceError as exc:  # the same bytes would fail again: not restartable
                self.get_logger().error(f"source failed after {self.published} frames: {exc}; reading it "
                                        f"again cannot help (exit code {EXIT_CONFIG}, not restarted)")
                self.stop.finish(EXIT_CONFIG, str(exc))
            except Exception as exc:  # end the process with the reason instead of a silent thread death
                self.get_logger().error(f"source failed: {type(exc).__name__}: {exc}")
                self.stop.finish(1, str(exc))

        def _read(self, frames):
            """``frames``, an error of the reader (a bag or trial that does not parse) as :class:`SourceError`."""
            it = iter(frames)
            while True:
                try:
                    item = next(it)
                except StopIteration:
                    return
                except SourceError:
                    raise
                except Exception as exc:
                    raise SourceError(f"cannot read {self.spec.kind} {self.spec.target}: "
                                      f"{type(exc).__name__}: {exc}") from exc
                yield item

        def _end(self, how: str) -> None:
            """The end of a paced stream: wait for the pipeline, report what is missing, finish."""
            acked = not flow.unacknowledged({TOPIC: self.pub}, self.ack_timeout, self.stop)
            gaps = []
            if self.gate.active:
                complete, pending = self.gate.wait_for_end(self.stop)
                gaps = [g.line() for g in self.gate.gaps()]
                if not complete:
                    gaps.append(f"hang guard: nothing reported progress for {self.gate.end_timeout:g} s; "
                                f"not confirmed: {', '.join(pending)}")
            if not acked:
                gaps.append(f"{TOPIC}: not every subscriber acknowledged every frame within "
                            f"{self.ack_timeout:g} s (ack_timeout); frames may not have reached them")
            code = 3 if gaps else 0
            self.missing = gaps
            self.idle = self.gate.idle_stages()
            self.report(final=True)
            self.get_logger().info(f"{how} after {self.published} frames ({self.guard.dropped} dropped, "
                                   f"bad input: {self.guard.counts_text()})")
            if self.gate.active and not gaps:
                self.get_logger().info(f"complete: every stage took in every frame ({', '.join(self.gate.ledger.consumers)})")
            for line in self.idle:
                self.get_logger().warning(f"no result: {line}")
            for line in gaps:
                self.get_logger().warning(f"data missing: {line}")
            self.stop.finish(code, "data missing" if gaps else "")

        def _start_thread(self, passes) -> bool:
            self._thread = threading.Thread(target=self._pace, args=(passes,), name="marker_source", daemon=True)
            self._thread.start()
            return True

        def _start_bag(self) -> bool:
            path = self.spec.target
            topic, first = bag_marker_frames(path, self.bag_topic)
            self.announce_rate(bag_capture_rate(path, topic))
            self.get_logger().info(f"streaming {topic} of {path} at {self.rate:g}x" + (" in a loop" if self.loop else ""))
            origin: list[tuple[int, int]] = []

            def recorded(frames):
                for msg in frames:
                    if not origin:
                        origin.append((stamp_to_ns(msg.header.stamp), int(msg.frame_number)))
                    yield msg

            def continued(frames, base_t, base_n, period_ns):
                # a looped bag continues the stream: stamps and frame numbers keep increasing
                start = None
                for msg in frames:
                    t, n = stamp_to_ns(msg.header.stamp), int(msg.frame_number)
                    start = start or (t, n)
                    msg.header.stamp = ns_to_stamp(base_t + period_ns + t - start[0])
                    msg.frame_number = base_n + 1 + n - start[1]
                    yield msg

            def passes():
                yield recorded(first)
                while self.loop and self.guard.last_frame is not None and origin:
                    base_t, base_n = self.guard.last_stamp_ns, self.guard.last_frame
                    frames_spanned = max(base_n - origin[0][1], 1)
                    period_ns = (base_t - origin[0][0]) // frames_spanned
                    yield continued(bag_marker_frames(path, topic)[1], base_t, base_n, period_ns)

            return self._start_thread(passes())

        def _start_file(self) -> bool:
            start = time.time_ns()
            source = TrialFile(self.spec.target, self.frame_id or "lab")
            for note in source.notes:
                self.get_logger().info(f"note: {self.spec.target}: {note}")
            rate = source.rate
            self.announce_rate(rate)
            self.stamp_rule = f"capture time (file at {rate:g} Hz from {start} ns)"
            self.get_logger().info(f"streaming {self.spec.target} ({rate:g} Hz) at {self.rate:g}x"
                                   + (" in a loop" if self.loop else ""))

            def passes():
                k = 0
                yield source.frames(start)
                while self.loop:
                    k += 1
                    yield source.frames(start, loop_index=k)

            return self._start_thread(passes())

        # ---------------------------------------------------------------- live sources
        def _start_qtm(self) -> bool:
            host, _, port = self.spec.target.partition(":")
            self._qtm = QtmStream(host, int(port or QTM_PORT), self.emit_arrays, self._live_ended,
                                  frame_id=self.frame_id or "lab", log=self.get_logger().info)
            self.stamp_rule = "QTM capture timestamp anchored at the first packet's receipt"
            self._qtm.start()
            return True

        def _live_ended(self, code: int, reason: str) -> None:
            if self.stop.is_set():
                return
            (self.get_logger().error if code else self.get_logger().info)(f"source ended: {reason}")
            self.report(final=True)
            self.stop.finish(code, reason)

        def _start_mocap4r2(self) -> bool:
            try:
                from mocap4r2_msgs.msg import Markers
            except ImportError as exc:
                raise SourceError("source mocap4r2: the mocap4r2_msgs package is not importable "
                                  "(install MOCAP4ROS2 or build its interfaces)") from exc
            self.relay = Mocap4r2Relay(self.capture_rate, self.frame_id)
            self.announce_rate(self.capture_rate)      # 0: not known; the nodes time the stream by its stamps
            self.stamp_rule = self.relay.stamp_rule
            qos = declare_qos(self, "mocap4r2", "sensor_data")
            self.create_subscription(Markers, self.spec.target, self._relay, qos)
            self.get_logger().info(f"relaying {self.spec.target} (mocap4r2_msgs/Markers); stamp: {self.stamp_rule}")
            return True

        def _relay(self, msg) -> None:
            names, pos = self.relay.names_and_positions(msg)
            occluded = (pos == 0.0).all(axis=1)
            stamp = self.relay.stamp(msg)
            if not self.guard.frame_ok(names, pos, ~occluded, stamp, int(msg.frame_number)):
                return
            self._publish_arrays(self.relay.convert(names, pos, stamp, msg))

        def destroy_node(self):
            if self._qtm is not None:
                self._qtm.stop()
            if self._thread is not None:
                self._thread.join(timeout=2.0)
            return super().destroy_node()

    return MarkerSource()


def main(argv: list[str] | None = None) -> int:
    """The process: exit code 0 done, 3 data missing, 1 a live source lost (restartable), 2 a source
    that cannot be read (a :class:`SourceError`: one line ``marker_source: reason``, not restartable)."""
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv)


if __name__ == "__main__":
    sys.exit(main())
