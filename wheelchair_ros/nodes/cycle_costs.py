"""Each stroke's cost, live: the stroke_solver's ``solve_each_cycle`` option.

Every completed cycle on ``cycles`` (CycleSummary: the ten clinical parameters of thesis 9.1) is
solved as a model stroke (:func:`wheelchair_ros.model.stroke.solve_stroke`, thesis 9.2-9.3) on a
background worker thread, at the CPU policy ``batch`` (:mod:`wheelchair_ros.nodes.runtime`), and
the energy ledger's totals are published on ``cycle_solutions`` (CycleSolution), stamped with the
cycle's own header. The ``cycles`` callback only hands the cycle to the worker, so the live chain
is never delayed.

* **Live** (the default): a queue of one. A cycle that completes while the worker is still busy
  replaces the one waiting, which is skipped (the coach wants the latest push); the skips are
  counted on ``/diagnostics`` and in the next solution's ``skipped_before``.
* **Replay** (``replay: true``, which the launcher sets for a bag/file source): every cycle is
  queued, none is skipped, and the node reports on ``_flow/progress``
  (:class:`wheelchair_ros.nodes.flow.ProgressReporter`) as a consumer of ``cycles``: a cycle counts
  as taken in once its solution is published, so the source's flow window and the end of the
  replay wait for the solutions. The node reports only after its warm-up solve (the numba
  compile), so a cold compile delays the stream's start instead of the first solution.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

TOPIC = "cycle_solutions"
INPUT = "cycles"


class CycleQueue:
    """The cycles waiting for the worker. ``replay``: unbounded, never skips; live: at most one
    waits, a newer cycle replaces it (:attr:`skipped` counts the replaced ones). No ROS."""

    def __init__(self, *, replay: bool) -> None:
        self.replay = bool(replay)
        self._items: deque = deque()
        self._cond = threading.Condition()
        self.skipped = 0            # in total
        self._skipped_since = 0     # since the last item taken
        self.closed = False

    def put(self, item) -> bool:
        """Queue ``item``; True when it replaced one that was waiting (live only)."""
        with self._cond:
            replaced = not self.replay and bool(self._items)
            if replaced:
                self._items.clear()
                self.skipped += 1
                self._skipped_since += 1
            self._items.append(item)
            self._cond.notify()
            return replaced

    def get(self, timeout: float) -> tuple[object, int] | None:
        """(the oldest waiting item, how many were skipped before it), or None after ``timeout``
        seconds with nothing waiting or once closed."""
        with self._cond:
            if not self._items and not self.closed:
                self._cond.wait(timeout)
            if not self._items or self.closed:
                return None
            skipped, self._skipped_since = self._skipped_since, 0
            return self._items.popleft(), skipped

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()


def ledger_totals(result) -> dict[str, float]:
    """The energy ledger's totals of a solved stroke (thesis 9.2) [J, m, J/m, W/m]; NaN without a solution."""
    led = result.ledger if result is not None and result.success else None
    if led is None:
        return dict.fromkeys(("muscle_energy", "propulsive_energy", "braking_energy", "impact_loss", "dissipated",
                              "distance", "cost_per_metre", "power_per_metre"), math.nan)
    muscle = [e.delta for e in led.entries if e.kind == "muscle"]
    return {"muscle_energy": led.muscle_energy, "propulsive_energy": float(sum(d for d in muscle if d >= 0)),
            "braking_energy": float(-sum(d for d in muscle if d < 0)), "impact_loss": led.impact_loss,
            "dissipated": float(led.dissipated), "distance": float(led.distance),
            "cost_per_metre": led.cost_per_metre, "power_per_metre": led.power_per_metre}


def solution_of(cycle, result, message: str, configuration: str, seconds: float, skipped: int, msg_cls):
    """A CycleSolution of ``cycle`` (a CycleSummary) and its solve ``result`` (None: refused)."""
    return msg_cls(header=cycle.header, cycle_index=cycle.cycle_index, parameters=cycle.parameters,
                   configuration=configuration, converged=bool(result is not None and result.success),
                   message=message, solve_time=float(seconds), skipped_before=int(skipped), **ledger_totals(result))


class EachCycleSolver:
    """The worker of ``solve_each_cycle`` inside the stroke_solver node.

    ``solve_cycle(cycle) -> (result or None, message, configuration)`` solves one CycleSummary
    (the node's own request path); ``unexpected(what, exc) -> message`` logs and counts an
    exception no cycle should raise; ``ready``: set when the node's warm-up solve is done.
    """

    def __init__(self, node, *, replay: bool, solve_cycle, unexpected, ready: threading.Event, stop) -> None:
        from wheelchair_msgs.msg import CycleSolution

        from wheelchair_ros.nodes.qos import declare_qos

        self.node = node
        self.msg_cls = CycleSolution
        self.queue = CycleQueue(replay=replay)
        self.solve_cycle, self.unexpected, self.ready, self.stop = solve_cycle, unexpected, ready, stop
        self.pub = node.create_publisher(CycleSolution, TOPIC, declare_qos(node, TOPIC, "reliable"))
        self.out_topic, self.in_topic = self.pub.topic_name, node.resolve_topic_name(INPUT)
        self.solved = self.failed = 0
        self.flow = None
        self._flow_timer = node.create_timer(0.1, self._start_reporting) if replay else None
        self._thread = threading.Thread(target=self._work, name="cycle_solutions", daemon=True)
        self._thread.start()
        node.get_logger().info(f"solving each cycle in the background on {self.out_topic} "
                               + ("(replay: every cycle, the source waits for the solutions)" if replay
                                  else "(live: a cycle that completes while one is solved waits; an older waiting "
                                       "one is skipped and counted)"))

    def _start_reporting(self) -> None:
        """Replay: join the flow control once the warm-up solve is done (on the executor's thread)."""
        from wheelchair_ros.nodes.flow import ProgressReporter, Tally

        if not self.ready.is_set():
            return
        self._flow_timer.cancel()
        self.flow = ProgressReporter(self.node, self.node.get_name(), inputs=[INPUT])
        self.flow.progress.published[self.out_topic] = Tally()   # both keys exist before the worker counts

    def take(self, cycle) -> None:
        """The ``cycles`` callback's part: hand the cycle over (never blocks)."""
        if self.queue.put(cycle):
            self._diagnostics()

    def _work(self) -> None:
        from wheelchair_ros.nodes.convert import stamp_to_ns
        from wheelchair_ros.nodes.runtime import apply_cpu_policy

        apply_cpu_policy("batch")        # this thread only: in --one-process the live chain keeps its policy
        while not self.stop.is_set() and not self.queue.closed:
            got = self.queue.get(0.2)
            if got is None:
                continue
            cycle, skipped = got
            t0 = time.monotonic()
            try:
                result, message, configuration = self.solve_cycle(cycle)
            except Exception as exc:           # noqa: BLE001 - logged with its traceback and counted by the node
                result, message, configuration = None, self.unexpected("cycle solution", exc), ""
            msg = solution_of(cycle, result, message, configuration, time.monotonic() - t0, skipped, self.msg_cls)
            if self.stop.is_set():
                return
            self.pub.publish(msg)
            self.solved += msg.converged
            self.failed += not msg.converged
            stamp = stamp_to_ns(cycle.header.stamp)
            if self.flow is not None:          # published first, then taken in: the end waits for the solution
                self.flow.gave(self.out_topic, stamp)
                self.flow.took(self.in_topic, stamp)
            self._diagnostics()

    def _diagnostics(self) -> None:
        from wheelchair_ros.nodes.guard import diagnostic_array

        q = self.queue
        values = {"solved": self.solved, "failed": self.failed, "skipped": q.skipped, "waiting": len(q),
                  "mode": "replay" if q.replay else "live"}
        message = (f"{self.solved} cycles solved, {self.failed} without a solution, {q.skipped} skipped "
                   f"(the solver fell behind)")
        self.node.diag_pub.publish(diagnostic_array(time.time_ns(), f"{self.node.get_fully_qualified_name()}: "
                                                    f"{TOPIC}", message, values,
                                                    "warn" if q.skipped or self.failed else "ok"))

    def close(self) -> None:
        self.queue.close()
        self._thread.join(timeout=1.0)
