"""What the chain's nodes share: the source's sampling rate, a stage run guarded per frame, diagnostics.

* **Rate.** The source announces its capture rate on ``markers/capture_rate`` (std_msgs/Float64,
  latched; :data:`RATE_TOPIC`). A node holds its first frames until the rate is settled
  (:class:`~wheelchair_ros.analysis.normalise.StreamRate`: announced, or timed from the stamps of
  the first frames when nothing is announced); a configured ``rate`` parameter is only checked
  against it. A contradiction ends the node with :data:`EXIT_CONFIG`, both rates named.
* **A stage error on one frame** is logged once, counted (``bad_input.stage_error``) and the frame
  skipped: the node keeps running.
* **Diagnostics.** Every node publishes its input guard's counts, the rate and where it came from,
  on ``/diagnostics`` once a second and at the end.
"""

from __future__ import annotations

import time

from wheelchair_ros.analysis.normalise import RateMismatchError, StreamRate
from wheelchair_ros.nodes import guard as g
from wheelchair_ros.nodes.runtime import EXIT_CONFIG

RATE_TOPIC = "markers/capture_rate"
DIAGNOSTICS_TOPIC = "/diagnostics"


class ChainInput:
    """One node's input side: the rate gate, frames held until it opens, the guard, diagnostics.

    ``process(item)`` is called for every frame once the rate is known (frames that waited first,
    in order). ``setup(rate)`` is called once, when it becomes known.
    """

    def __init__(self, node, stop, topic: str, *, setup, process) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Float64

        from wheelchair_ros.nodes.qos import qos_profile

        self.node, self.stop = node, stop
        self.guard = g.InputGuard(node.get_logger(), topic)
        configured = float(node.declare_parameter("rate", 0.0).value)
        self.rate = StreamRate(configured=configured)
        self._setup, self._process = setup, process
        self._held: list = []
        self.frames = 0
        self.diag_pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        node.create_subscription(Float64, RATE_TOPIC, self.on_rate, qos_profile("latched", 1))
        node.create_timer(1.0, lambda: self.publish_diagnostics())

    def on_rate(self, msg) -> None:
        self._settle(lambda: self.rate.announce(float(msg.data)))

    def offer(self, stamp_ns: int, number: int, item) -> None:
        """A frame that passed the guard: processed now, or held until the rate is known."""
        if self.rate.rate is not None:
            self.run(item)
            return
        self._held.append(item)
        self._settle(lambda: self.rate.frame(stamp_ns, number))

    def _settle(self, settle) -> None:
        if self.rate.rate is not None or self.stop.is_set():
            return
        try:
            rate = settle()
        except RateMismatchError as exc:
            self.fail(str(exc))
            return
        if rate is None:
            return
        self.node.get_logger().info(f"sampling rate {rate:.6g} Hz, {self.rate.origin}")
        self._setup(rate)
        held, self._held = self._held, []
        for item in held:
            self.run(item)

    def run(self, item) -> None:
        """One frame through the node's stages; an exception skips the frame, counted and logged once."""
        try:
            self._process(item)
            self.frames += 1
        except Exception as exc:   # a stage that cannot take this frame: the next may be fine
            self.guard.stage_failed(self.node.get_name(), exc, getattr(item, "frame_number", None))

    def fail(self, reason: str) -> None:
        """A configuration the data contradicts: say so once, on the log and /diagnostics, and end."""
        self.node.get_logger().error(reason)
        self.publish_diagnostics(level="error", message=reason)
        self.stop.finish(EXIT_CONFIG, reason)

    def publish_diagnostics(self, level: str = "", message: str = "") -> None:
        from wheelchair_ros.nodes.guard import diagnostic_array

        values = {"frames": self.frames, "rate_hz": f"{self.rate.rate:.9g}" if self.rate.rate else "unknown",
                  "rate_origin": self.rate.origin or "waiting for the source's rate", "frames_waiting": len(self._held),
                  **self.guard.diagnostic_values()}
        bad = bool(sum(self.guard.counts.values()))
        self.diag_pub.publish(diagnostic_array(time.time_ns(), f"{self.node.get_fully_qualified_name()}: input",
                                               message or ("bad input counted" if bad else "ok"), values,
                                               level or ("warn" if bad else "ok")))
