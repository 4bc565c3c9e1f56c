"""Flow control and the end of a replayed stream: ``StreamProgress`` on ``<namespace>/_flow/progress``.

A bag or file replay is not real time: the source must never outrun its slowest consumer, or a
reliable KEEP_LAST queue overwrites what that consumer has not taken yet (a deeper history only
moves the point of loss; ROS2_PIP.md section 3 measured RELIABLE + KEEP_ALL losing 3000 of 8000
messages while ``publish()`` raised nothing). So every consumer reports how far it is and the
source waits:

* **Reports.** Each consumer (filter_projection, kinematics, the recorder; the stroke solver when it
  solves each cycle, :mod:`wheelchair_ros.nodes.cycle_costs`) counts, per topic, the
  messages it took in and published, with the capture stamps of the first and last
  (:class:`Progress`), and sends them every :data:`REPORT_EVERY` frames and at least every
  :data:`HEARTBEAT` seconds. Reports are cumulative per session; a restarted node starts a new one.
* **Window.** Before sending frame ``i`` the source checks, for every consumer it waits for that is
  alive, and every topic that consumer takes in, that the consumer has taken in that topic up to
  frame ``i - window`` (or everything published of it so far, for a sparse topic such as
  ``events``). Every stage therefore holds at most ``window`` frames of backlog, at any machine
  speed; a slow consumer just makes the replay take longer (:meth:`FlowLedger.may_send`).
* **Liveness.** A consumer silent for ``stall_timeout`` seconds (killed) is not waited for; when it
  is restarted, its new session rejoins the window at its first report. The frames it never
  received are its gap.
* **End.** After the last frame the source announces it (``end``) and waits until every consumer
  has taken in the last message its producers published (:meth:`FlowLedger.complete`), then
  compares counts: every message published and not taken in is a :class:`Gap`. The wait is guarded:
  when no report changes for ``end_timeout`` seconds, what is not confirmed is reported as gaps.
* **Acknowledgement.** A replay that ends (gated or not: a source or player started on its own
  has no reports to count) first waits for every reliable subscriber to acknowledge every message
  it was sent (:func:`unacknowledged`); one that has not after :data:`ACK_TIMEOUT` is named, never
  passed over with exit code 0.

This module holds the bookkeeping (no ROS); :class:`ProgressReporter` and :class:`FlowGate` are the
thin rclpy sides.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field

TOPIC = "_flow/progress"
WINDOW = 64              # [frames] the source's lead over its slowest consumer (below every queue depth)
REPORT_EVERY = 16        # [frames] a consumer reports at least this often while frames arrive
HEARTBEAT = 0.25         # [s] and at least this often in any case (its liveness)
STALL_TIMEOUT = 3.0      # [s] a consumer silent this long is not waited for until it reports again
END_TIMEOUT = 10.0       # [s] hang guard of the end: no report changed for this long
ACK_TIMEOUT = 10.0       # [s] how long the end waits for reliable subscribers to acknowledge every message
FLOW_NODES = ("recorder", "filter_projection", "kinematics")   # the consumers a replay waits for
EACH_CYCLE_NODE = "stroke_solver"   # waited for too when it solves each cycle (solve_each_cycle)


@dataclass
class Tally:
    """Messages of one topic: how many, and the capture stamps of the first and last [ns]."""

    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    def add(self, stamp_ns: int) -> None:
        if not self.count:
            self.first_ns = stamp_ns
        self.count += 1
        self.last_ns = max(self.last_ns, stamp_ns)


@dataclass
class Progress:
    """One node's own counts (its current session)."""

    node: str
    session: str = field(default_factory=lambda: f"{os.getpid()}-{time.time_ns()}")
    received: dict[str, Tally] = field(default_factory=dict)
    published: dict[str, Tally] = field(default_factory=dict)
    end: bool = False

    def expect(self, topic: str) -> None:
        """Declare an input before its first message (the window holds from the start)."""
        self.received.setdefault(topic, Tally())

    def took(self, topic: str, stamp_ns: int) -> None:
        self.received.setdefault(topic, Tally()).add(stamp_ns)

    def gave(self, topic: str, stamp_ns: int) -> None:
        self.published.setdefault(topic, Tally()).add(stamp_ns)


@dataclass(frozen=True)
class Report:
    """A received progress report, with the monotonic time it arrived."""

    node: str
    session: str
    received: dict[str, Tally]
    published: dict[str, Tally]
    at: float = 0.0

    @property
    def key(self) -> tuple:
        return (tuple((t, x.count, x.last_ns) for t, x in sorted(self.received.items())),
                tuple((t, x.count, x.last_ns) for t, x in sorted(self.published.items())))


@dataclass(frozen=True)
class Gap:
    """Messages of ``topic`` that ``node`` never took in, and why."""

    topic: str
    node: str
    missing: int
    of: int
    why: str
    frames: str = ""            # the frame ranges (of the source's stream), when they are known
    affects: tuple[str, ...] = ()   # the node's outputs that lack them too

    def line(self) -> str:
        where = f" (frames {self.frames})" if self.frames else ""
        hit = f"; so {', '.join(self.affects)} lack them too" if self.affects else ""
        return f"{self.topic} -> {self.node}: {self.missing} of {self.of} messages missing{where}: {self.why}{hit}"


class FlowLedger:
    """The source's view of the pipeline: the window rule, the end, the gaps. No ROS.

    ``consumers``: node names the source waits for; ``topic``: the source's own stream (resolved
    name, as the consumers report it).
    """

    def __init__(self, consumers, topic: str, *, window: int = WINDOW, stall_timeout: float = STALL_TIMEOUT) -> None:
        self.consumers = tuple(consumers)
        self.topic = topic
        self.window = int(window)
        self.stall_timeout = float(stall_timeout)
        self.stamps: list[int] = []              # capture stamps of the frames sent, in order
        self.sessions: dict[str, dict[str, Report]] = {}   # node -> session -> its last report
        self.latest: dict[str, Report] = {}
        self.changed_at = time.monotonic()
        self.moved_at: dict[tuple[str, str], float] = {}   # (node, topic) -> when its tally last changed
        self.offers: dict[str, deque] = {}      # topic -> (last stamp published, when first reported), oldest first

    # ------------------------------------------------------------------ input
    def sent(self, stamp_ns: int) -> None:
        self.stamps.append(int(stamp_ns))

    def update(self, report: Report) -> None:
        """Take a report: it is its node's latest state (a restarted node's new session replaces
        the old one, whose last report stays for the counts)."""
        book = self.sessions.setdefault(report.node, {})
        old = book.get(report.session)
        book[report.session] = report
        self.latest[report.node] = report
        for topic, t in report.received.items():
            before = old.received.get(topic) if old is not None else None
            if before is None or (before.count, before.last_ns) != (t.count, t.last_ns):
                self.moved_at[(report.node, topic)] = report.at
        if old is None or old.key != report.key:
            self.changed_at = report.at
        for topic in report.published:
            last = self._published_last(topic)
            offers = self.offers.setdefault(topic, deque())
            if not offers or last > offers[-1][0]:
                offers.append((last, report.at))
            taken = [r.received[topic].last_ns for r in self.latest.values() if topic in r.received]
            while len(offers) > 1 and taken and offers[0][0] <= min(taken):
                offers.popleft()           # every consumer has it: no one can be behind since then

    def stuck(self, node: str, topic: str, now: float) -> bool:
        """``node`` has taken in nothing more of ``topic`` for ``stall_timeout`` s since it fell
        behind (killed, starved, or a message of a sparse topic lost while it matched a restarted
        producer): not waited for.

        "Since it fell behind": since the first report of a message it lacks, if that is later than
        its own last change. A consumer of a sparse topic (the stroke solver's ``cycles``, one a
        second) is idle between messages, and idle is not stuck: each message gives it the full
        ``stall_timeout`` (its solve) from the moment the message was reported."""
        since = self.moved_at.get((node, topic), now)
        r = self.latest.get(node)
        t = r.received.get(topic) if r is not None else None
        if t is not None:
            behind = next((at for last, at in self.offers.get(topic, ()) if last > t.last_ns), None)
            if behind is not None:
                since = max(since, behind)
        return now - since >= self.stall_timeout

    # ------------------------------------------------------------------ queries
    def _all(self):
        return (r for book in self.sessions.values() for r in book.values())

    def _published_last(self, topic: str) -> int:
        """The last capture stamp of ``topic`` published so far, over every producer and session."""
        if topic == self.topic:
            return self.stamps[-1] if self.stamps else 0
        return max((r.published[topic].last_ns for r in self._all() if topic in r.published), default=0)

    def _published_count(self, topic: str) -> int:
        if topic == self.topic:
            return len(self.stamps)
        return sum(r.published[topic].count for r in self._all() if topic in r.published)

    def alive(self, node: str, now: float) -> bool:
        r = self.latest.get(node)
        return r is not None and now - r.at < self.stall_timeout

    def unheard(self) -> list[str]:
        """Consumers that have not reported yet."""
        return [n for n in self.consumers if n not in self.latest]

    def holding(self, now: float) -> list[str]:
        """``"node topic"`` of every consumer that keeps the next frame from being sent (one that
        has taken in nothing more of a topic for ``stall_timeout``, killed included, does not)."""
        i = len(self.stamps)
        if i < self.window:
            return []
        bound = self.stamps[i - self.window]
        held = []
        for node in self.consumers:
            if node not in self.latest:
                continue
            restarted = len(self.sessions[node]) > 1
            for topic, t in self.latest[node].received.items():
                last = self._published_last(topic)      # 0: nothing of it published (or not yet reported)
                if restarted and not t.count:
                    continue                            # a new session takes what comes; it has nothing to catch up
                if last and t.last_ns < min(bound, last) and not self.stuck(node, topic, now):
                    held.append(f"{node} {topic}")
        return held

    def may_send(self, now: float) -> bool:
        """The window rule for the next frame (see the module docstring)."""
        return not self.holding(now)

    def _caught_up(self, node: str, now: float, seen: frozenset = frozenset()) -> list[str]:
        """After the end: the topics ``node`` has not yet taken in completely.

        A topic is complete for a node when nothing of it was published, or its producers are
        complete themselves and the node has its last message (or, joining after the stream, none;
        or it has taken in nothing more of it for ``stall_timeout``: what it lacks is a gap).
        """
        r = self.latest.get(node)
        if r is None:
            return ["(never reported)"]
        out = []
        for topic, t in r.received.items():
            last = self._published_last(topic)
            if not last:
                continue
            if not t.count and len(self.sessions[node]) > 1:
                continue        # restarted after the stream's end: it will receive nothing more
            producers = {p.node for p in self._all() if topic in p.published} - seen - {node}
            upstream_done = all(not self._caught_up(p, now, seen | {node}) for p in producers)
            if not upstream_done or (t.last_ns < last and not self.stuck(node, topic, now)):
                out.append(topic)
        return out

    def pending(self, now: float) -> list[str]:
        """After the end: ``"node topic"`` of everything a consumer has not yet taken in."""
        return [f"{node} {topic}" for node in self.consumers for topic in self._caught_up(node, now)]

    def complete(self, now: float) -> bool:
        return not self.pending(now)

    def idle_stages(self) -> list[str]:
        """One line per consumer that took in messages but published nothing (every frame refused as
        bad input, say): the stream is complete, yet that stage produced no result."""
        out = []
        for node in self.consumers:
            runs = list(self.sessions.get(node, {}).values())
            took = {t: sum(r.received[t].count for r in runs if t in r.received) for r in runs for t in r.received}
            gave = sum(x.count for r in runs for x in r.published.values())
            if node != "recorder" and any(took.values()) and not gave:
                out.append(f"{node} took in {', '.join(f'{n} of {t}' for t, n in took.items() if n)} and published "
                           f"nothing (its bad-input warnings say why)")
        return out

    def uncovered(self, spans: list[tuple[int, int]], until_ns: int) -> str:
        """The source's frames (1-based ranges) up to ``until_ns`` whose stamps lie in none of
        ``spans`` (first, last): the frames a consumer's sessions never received."""
        missing = [k + 1 for k, s in enumerate(self.stamps)
                   if s <= until_ns and not any(first <= s <= last for first, last in spans)]
        runs = []
        for k in missing:
            if runs and k == runs[-1][1] + 1:
                runs[-1][1] = k
            else:
                runs.append([k, k])
        return ", ".join(f"{a}-{b}" for a, b in runs)

    def gaps(self) -> list[Gap]:
        """Every topic a consumer took in fewer messages of than were published, over all sessions."""
        out = []
        for node in self.consumers:
            book = self.sessions.get(node, {})
            if not book:
                out.append(Gap(self.topic, node, len(self.stamps), len(self.stamps), "it never reported"))
                continue
            runs = sorted(book.values(), key=lambda r: r.at)
            topics = {t for r in runs for t in r.received}
            affects = tuple(sorted({t for r in runs for t in r.published}))
            for topic in sorted(topics):
                want = self._published_count(topic)
                got = sum(r.received[topic].count for r in runs if topic in r.received)
                if got >= want:
                    continue
                spans = [(r.received[topic].first_ns, r.received[topic].last_ns) for r in runs
                         if topic in r.received and r.received[topic].count]
                frames = self.uncovered(spans, self._published_last(topic)) if spans else "all"
                why = (f"{node} was restarted ({len(runs)} sessions) and never received them" if len(runs) > 1
                       else f"{node} did not take them in")
                out.append(Gap(topic, node, want - got, want, why, frames, affects if node != "recorder" else ()))
        return out


def unacknowledged(publishers: dict, timeout: float, stop: threading.Event) -> list[str]:
    """The topics of ``publishers`` (name -> rclpy publisher) whose reliable subscribers have not
    all acknowledged every message within ``timeout`` seconds (DDS acks: the messages reached the
    subscriber's process). A best-effort publisher never waits; ``stop`` ends the wait unconfirmed."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    pending = {topic: pub for topic, pub in publishers.items() if pub.qos_profile.reliability.name == "RELIABLE"}
    while pending and not stop.is_set():
        left = deadline - time.monotonic()
        slice_ = Duration(seconds=max(0.0, min(0.5, left)))
        pending = {topic: pub for topic, pub in pending.items() if not pub.wait_for_all_acked(slice_)}
        if left <= 0:
            break
    return sorted(pending)


def report_from_msg(msg, now: float) -> Report:
    """A :class:`Report` from a ``wheelchair_msgs/StreamProgress`` message."""
    rec = {t: Tally(int(c), int(f), int(la)) for t, c, f, la in
           zip(msg.received, msg.received_count, msg.received_first_ns, msg.received_last_ns)}
    pub = {t: Tally(int(c), 0, int(la)) for t, c, la in zip(msg.published, msg.published_count, msg.published_last_ns)}
    return Report(msg.node, msg.session, rec, pub, now)


def progress_msg(progress: Progress):
    """A ``wheelchair_msgs/StreamProgress`` message of ``progress``, stamped now."""
    from wheelchair_msgs.msg import StreamProgress
    from wheelchair_ros.nodes.convert import ns_to_stamp

    rec, pub = progress.received, progress.published
    return StreamProgress(stamp=ns_to_stamp(time.time_ns()), node=progress.node, session=progress.session,
                          end=progress.end, received=list(rec), received_count=[t.count for t in rec.values()],
                          received_first_ns=[t.first_ns for t in rec.values()],
                          received_last_ns=[t.last_ns for t in rec.values()],
                          published=list(pub), published_count=[t.count for t in pub.values()],
                          published_last_ns=[t.last_ns for t in pub.values()])


def progress_qos():
    """Reliable, transient-local (a late joiner gets each node's last reports), depth 50."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ProgressReporter:
    """A consumer's side: count what the node takes in and publishes, report it on :data:`TOPIC`.

    Call :meth:`took` / :meth:`gave` with resolved topic names and capture stamps, and
    :meth:`frame_done` at the end of each callback (it reports every ``REPORT_EVERY`` frames);
    a timer sends the state at least every :data:`HEARTBEAT` s.
    """

    def __init__(self, node, name: str, inputs=()) -> None:
        from wheelchair_msgs.msg import StreamProgress

        self.progress = Progress(name)
        for topic in inputs:
            self.progress.expect(node.resolve_topic_name(topic))
        self._pub = node.create_publisher(StreamProgress, TOPIC, progress_qos())
        self._since = 0
        node.create_timer(HEARTBEAT, self.send)
        self.send()

    def took(self, topic: str, stamp_ns: int) -> None:
        self.progress.took(topic, stamp_ns)

    def gave(self, topic: str, stamp_ns: int) -> None:
        self.progress.gave(topic, stamp_ns)

    def frame_done(self) -> None:
        self._since += 1
        if self._since >= REPORT_EVERY:
            self.send()

    def send(self) -> None:
        self._since = 0
        self._pub.publish(progress_msg(self.progress))


class FlowGate:
    """The source's side: the :class:`FlowLedger` fed by the reports, and waits on it.

    ``wait_to_send`` blocks the source's thread until the window admits the next frame;
    ``wait_for_end`` until the pipeline has taken in everything or the hang guard fires.
    """

    def __init__(self, node, consumers, topic: str, *, window: int = WINDOW, stall_timeout: float = STALL_TIMEOUT,
                 end_timeout: float = END_TIMEOUT) -> None:
        from wheelchair_msgs.msg import StreamProgress

        self.ledger = FlowLedger(consumers, node.resolve_topic_name(topic), window=window, stall_timeout=stall_timeout)
        self.end_timeout = float(end_timeout)
        self.log = node.get_logger()
        self.own = Progress(node.get_name())
        self._cond = threading.Condition()
        self._pub = node.create_publisher(StreamProgress, TOPIC, progress_qos())
        self._said_stalled: set[str] = set()
        node.create_subscription(StreamProgress, TOPIC, self._on_report, progress_qos())

    @property
    def active(self) -> bool:
        return bool(self.ledger.consumers)

    def _on_report(self, msg) -> None:
        if msg.session == self.own.session:
            return
        with self._cond:
            self.ledger.update(report_from_msg(msg, time.monotonic()))
            self._cond.notify_all()

    def sent(self, stamp_ns: int) -> None:
        with self._cond:
            self.ledger.sent(stamp_ns)
        self.own.gave(self.ledger.topic, stamp_ns)

    def announce(self, end: bool = False) -> None:
        self.own.end = end
        self._pub.publish(progress_msg(self.own))

    def unheard(self) -> list[str]:
        with self._cond:
            return self.ledger.unheard()

    def wait_to_send(self, *stops: threading.Event) -> float | None:
        """Block until the window admits the next frame: the seconds waited (0 when it was free),
        or None if one of ``stops`` was set meanwhile."""
        start = time.monotonic()
        with self._cond:
            while not any(e.is_set() for e in stops):
                now = time.monotonic()
                self._say_stalled(now)
                if self.ledger.may_send(now):
                    return now - start if now - start > 0.001 else 0.0
                self._cond.wait(0.05)
        return None

    def _say_stalled(self, now: float) -> None:
        for node in self.ledger.consumers:
            if node in self.ledger.latest and not self.ledger.alive(node, now):
                if node not in self._said_stalled:
                    self._said_stalled.add(node)
                    self.log.warning(f"{node} has not reported for {self.ledger.stall_timeout:g} s; not waiting for "
                                     f"it (a restarted {node} rejoins; the frames it misses are a gap)")
            elif node in self._said_stalled:
                self._said_stalled.discard(node)
                self.log.info(f"{node} reports again; the window waits for it")

    def wait_for_end(self, stop: threading.Event) -> tuple[bool, list[str]]:
        """After the last frame: announce the end and wait until the pipeline has taken in
        everything. Returns (complete, what is still pending). The hang guard: it gives up when no
        report has changed for ``end_timeout`` s (or ``stop`` is set)."""
        self.announce(end=True)
        last_announce = time.monotonic()
        with self._cond:
            self.ledger.changed_at = max(self.ledger.changed_at, last_announce)
            while not self.ledger.complete(time.monotonic()):
                now = time.monotonic()
                if stop.is_set() or now - self.ledger.changed_at >= self.end_timeout:
                    return False, self.ledger.pending(now)
                if now - last_announce >= HEARTBEAT:
                    self.announce(end=True)
                    last_announce = now
                self._cond.wait(0.05)
            return True, []

    def gaps(self) -> list[Gap]:
        with self._cond:
            return self.ledger.gaps()

    def idle_stages(self) -> list[str]:
        with self._cond:
            return self.ledger.idle_stages() if self.active else []
