"""recorder: writes topics to a rosbag2 bag directory (MCAP files + metadata.yaml) from serialized messages.

Subscribes with ``raw=True`` (the CDR bytes are written as received, never deserialized), to
every topic matching ``topics`` (fnmatch patterns; default: everything under the node's namespace
and ``/diagnostics``) minus ``exclude``, including topics that appear later (checked every
``discovery_period`` s). Each channel stores the complete message definition (ros2msg) and the
publishers' offered QoS; the subscription QoS is adapted to them (reliable only if every publisher
is). Files are zstd-chunked and flushed every ``flush_interval`` s (default 0.5), so a SIGKILL loses
at most about that much (recover with ``wheelchair-ros bag recover DIR``); ``split_size_mb`` /
``split_duration`` start new files. SIGINT/SIGTERM close the bag cleanly.

A full disk (ENOSPC, EDQUOT, or EFBIG under ``RLIMIT_FSIZE``; SIGXFSZ is ignored) closes the bag
with everything written so far (:mod:`wheelchair_ros.bags.writer` keeps space reserved for that),
says ``disk full`` with the path in one error line and on ``/diagnostics`` (ERROR), and ends the
process with ``runtime.EXIT_CONFIG``: a restart could not write either, so the launcher does not
restart it.

Warm standby (``--standby``, how the launcher runs a second recorder process): the process builds
the same node but does not spin it; a watcher node (``recorder_standby``) subscribes it to each
topic the recording bag lists in its ``metadata.yaml`` (so it never matches a publisher before
the recorder it backs up) and tries the bag directory's lock every :data:`TAKEOVER_POLL` s. The
kernel frees that lock the moment the writing process dies, however it dies: the standby then
continues the same bag with its next file (``DIR_1.mcap`` after ``DIR_0.mcap``), keeping what its
subscriptions received after the takeover, and starts spinning the node. A bag that was closed
(cleanly, or by a full disk) is not continued. The standby's node has the recorder's name, so the
params file applies to it as to the recorder.

The process runs rclpy's EventsExecutor: a pipeline at 1 kHz sends the recorder about 5000
messages/s, above what the single-threaded executor delivers. rclpy 9.1.2's EventsExecutor fails
("SystemError: null argument to internal routine") on a callback that takes the MessageInfo, so
each message's log and publish time is its receipt time here (``time.time_ns()`` in the callback,
microseconds after DDS received it), not the publisher's source timestamp. The process runs
with the CPU policy ``batch`` (``--cpu-policy``, :mod:`wheelchair_ros.nodes.runtime`): it keeps its
CPU share but never preempts the live chain; its deep queues absorb the wait.

Parameters: output (bag directory; never overwritten: an existing one gets ``_1``, ``_2``, ...),
topics, exclude, include_hidden (also record hidden topics such as an action's ``_action/status``;
default false, as ``ros2 bag record``), split_size_mb, split_duration, flush_interval, discovery_period, queue_depth,
standby_warn_after (a standby names each topic the bag lists that it has not subscribed to after this
many seconds; default 10).
"""

from __future__ import annotations

import fnmatch
import signal
import sys
import time

NODE_NAME = "recorder"
DEFAULT_NAMESPACE = "/wheelchair"
STANDBY_OPTION = "--standby"
TAKEOVER_POLL = 0.02     # [s] how often a standby tries the bag's lock


def is_hidden(topic: str) -> bool:
    """A hidden topic has a name token starting with ``_`` (an action's ``_action/feedback``, ...)."""
    return any(token.startswith("_") for token in topic.split("/"))


def topic_selected(topic: str, patterns, exclude=(), include_hidden: bool = False) -> bool:
    """fnmatch selection (``*`` also matches ``/``); hidden topics only with ``include_hidden``, as
    ``ros2 bag record`` does."""
    return ((include_hidden or not is_hidden(topic))
            and any(fnmatch.fnmatchcase(topic, p) for p in patterns)
            and not any(fnmatch.fnmatchcase(topic, p) for p in exclude))


def message_class(type_name: str):
    """``pkg/msg/Name`` -> the Python message class (ImportError/AttributeError when not installed)."""
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def make_node(stop, parameter_overrides=None, standby: bool = False):
    """The recorder node; ``standby``: a warm standby (a watcher node that holds the recorder)."""
    from rclpy.node import Node

    from diagnostic_msgs.msg import DiagnosticArray
    from wheelchair_ros.bags.definitions import DefinitionNotFound, complete_definition
    from wheelchair_ros.bags.recording import RECORDING, BagLock, Recording, recording_state
    from wheelchair_ros.bags.writer import DiskFull
    from wheelchair_ros.nodes.cdr import capture_stamp_reader
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.guard import diagnostic_array
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import qos_list_to_yaml, subscription_qos_for
    from wheelchair_ros.nodes.runtime import EXIT_CONFIG

    class Recorder(Node):
        def __init__(self):
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            p = self.declare_parameter
            ns = self.get_namespace().rstrip("/")
            self.patterns = declare_string_list(self, "topics") or [f"{ns}/*", "/diagnostics"]
            self.exclude = declare_string_list(self, "exclude")
            self.depth = int(p("queue_depth", 1000).value)
            self.include_hidden = bool(p("include_hidden", False).value)
            self.output = p("output", "out/recording").value
            self.options = dict(split_size=int(float(p("split_size_mb", 0.0).value) * 1e6),
                                split_duration=float(p("split_duration", 0.0).value),
                                flush_interval=float(p("flush_interval", 0.5).value))
            self.discovery_period = float(p("discovery_period", 0.5).value)
            self.standby_warn_after = float(p("standby_warn_after", 10.0).value)   # read by a standby only
            self.recording: Recording | None = None
            self.topics: dict[str, tuple[str, str]] = {}     # topic -> (type, offered QoS YAML)
            self.subs = {}
            self.skipped: set[str] = set()
            self.frames_topic = self.resolve_topic_name("markers/raw")   # a report every REPORT_EVERY of these
            self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.flow = None
            if not standby:
                self.start(Recording(self.output, **self.options))

        def start(self, recording: Recording) -> None:
            """Write from now on: the topics subscribed so far into ``recording``, discovery and flushes."""
            self.recording = recording
            for topic, (type_name, qos) in self.topics.items():
                recording.add_topic(topic, type_name, qos)
            self.flow = ProgressReporter(self, NODE_NAME)
            for topic in self.subs:
                self.flow.progress.expect(topic)
            self.get_logger().info(f"recording {', '.join(self.patterns)} to {recording.directory}"
                                   + (f" as {recording.files[-1].name}, after {', '.join(recording.continued_from)}"
                                      if recording.continued_from else ""))
            self.discover()
            self.create_timer(self.discovery_period, lambda: self.discover())
            self.create_timer(0.1, self.tick)

        def discover(self, allowed: set[str] | None = None) -> None:
            """Subscribe to new selected topics (only those in ``allowed``, when given)."""
            for topic, types in self.get_topic_names_and_types():
                if topic in self.subs or topic in self.skipped or not topic_selected(
                        topic, self.patterns, self.exclude, self.include_hidden):
                    continue
                if allowed is not None and topic not in allowed:
                    continue
                infos = self.get_publishers_info_by_topic(topic)
                if not infos:
                    continue  # only subscribers so far: the offered QoS is not known yet
                type_name = types[0]
                offered = [i.qos_profile for i in infos]
                try:
                    cls = message_class(type_name)
                    complete_definition(type_name)
                    qos_yaml = qos_list_to_yaml(offered)
                    if self.recording is not None:
                        self.recording.add_topic(topic, type_name, qos_yaml)
                except (ImportError, AttributeError, DefinitionNotFound, ValueError) as exc:
                    self.get_logger().warning(f"not recording {topic} ({type_name}): {exc}")
                    self.skipped.add(topic)
                    continue
                except DiskFull as fault:
                    self.disk_full(fault)
                    return
                self.topics[topic] = (type_name, qos_yaml)
                qos = subscription_qos_for(offered, self.depth)
                if self.flow is not None:
                    self.flow.progress.expect(topic)
                self.subs[topic] = self.create_subscription(
                    cls, topic, lambda data, t=topic, s=capture_stamp_reader(cls): self.write(t, s, data), qos, raw=True)
                self.get_logger().info(f"{'recording' if self.recording else 'standing by for'} {topic} "
                                       f"({type_name}, {qos.reliability.name.lower()})")

        def write(self, topic: str, stamp_of, data: bytes, log_time_ns: int | None = None) -> None:
            if self.recording is None or self.recording.fault is not None:
                return
            try:
                self.recording.write(topic, data, log_time_ns or time.time_ns())
            except DiskFull as fault:
                self.disk_full(fault)
                return
            self.flow.took(topic, stamp_of(data))
            if topic == self.frames_topic:
                self.flow.frame_done()

        def tick(self) -> None:
            if self.recording is not None and self.recording.fault is None:
                try:
                    self.recording.tick()
                except DiskFull as fault:
                    self.disk_full(fault)

        def disk_full(self, fault: DiskFull) -> None:
            """Stop for good: the bag is closed; the reason in one error line and on /diagnostics."""
            message = str(fault)
            self.get_logger().error(message)
            self.diagnostics.publish(diagnostic_array(
                time.time_ns(), NODE_NAME, message, {"path": fault.path, "messages_in_file": fault.messages,
                                                     "file_complete": fault.finished,
                                                     "bag_messages": self.recording.message_count},
                level="error"))
            stop.finish(EXIT_CONFIG, message)

        def destroy_node(self):
            for sub in self.subs.values():
                self.destroy_subscription(sub)
            if self.recording is not None and self.recording.fault is None:
                try:    # a teardown after a crash leaves the bag open for the standby to continue
                    directory = self.recording.close(final=stop.is_set())
                except DiskFull as fault:
                    self.get_logger().error(str(fault))
                else:
                    self.get_logger().info(f"closed {directory}: {self.recording.message_count} messages")
            return super().destroy_node()

    class Standby(Node):
        """Holds a :class:`Recorder` that is subscribed but not spun, until the bag's lock is free."""

        def __init__(self):
            super().__init__(f"{NODE_NAME}_standby", namespace=DEFAULT_NAMESPACE)
            self.recorder = Recorder()
            self.spinning = False
            self.unsubscribed: dict[str, float | None] = {}   # listed topic -> first seen listed (None: said)
            self.get_logger().info(f"warm standby for {self.recorder.output}")
            self.poll = self.create_timer(TAKEOVER_POLL, self.try_takeover)
            self.create_timer(self.recorder.discovery_period, self.follow)

        def follow(self) -> None:
            """Subscribe to what the recording bag lists (while standing by)."""
            if self.recorder.recording is None:
                listed = listed_topics(self.recorder.output)
                self.recorder.discover(allowed=listed)
                self.name_unsubscribed(listed)

        def name_unsubscribed(self, listed: set[str]) -> None:
            """A topic the bag lists that this standby has not subscribed to after ``standby_warn_after``
            s (its publisher not in this process's view of the DDS graph) would be missing from the
            bag after a takeover: said once per topic, in a warning and on /diagnostics (WARN)."""
            now = time.monotonic()
            r = self.recorder
            for topic in sorted(listed - set(r.subs) - r.skipped):
                since = self.unsubscribed.setdefault(topic, now)
                if since is not None and now - since >= r.standby_warn_after:
                    self.unsubscribed[topic] = None       # said
                    seen = len(r.get_publishers_info_by_topic(topic))
                    message = (f"standby not subscribed to {topic} after {now - since:.0f} s, although the bag "
                               f"lists it ({seen} publishers visible to the standby): if the recorder dies, the "
                               f"continued bag will miss this topic")
                    self.get_logger().warning(message)
                    r.diagnostics.publish(diagnostic_array(time.time_ns(), f"{NODE_NAME}_standby", message,
                                                           {"topic": topic, "publishers_visible": seen},
                                                           level="warn"))

        def try_takeover(self) -> None:
            out = self.recorder.output
            if self.recorder.recording is not None or not _bag_started(out):
                return
            lock = BagLock.take(out)
            if lock is None:
                return
            self.poll.cancel()
            taken_ns = time.time_ns()
            state = recording_state(out)
            if state != RECORDING:
                lock.release()
                self.get_logger().info(f"{out} was {state or 'not recorded here'}; not continuing it")
                stop.finish(0)
                return
            try:
                recording = Recording(out, continue_bag=True, lock=lock, **self.recorder.options)
            except DiskFull as fault:
                self.get_logger().error(str(fault))
                stop.finish(EXIT_CONFIG, str(fault))
                return
            self.recorder.start(recording)
            kept = self.take_queued(taken_ns)
            self.executor.add_node(self.recorder)
            self.spinning = True
            self.get_logger().info(f"took over {out} (its writer ended); {kept} messages received since kept")

        def take_queued(self, since_ns: int) -> int:
            """Write what the subscriptions received since ``since_ns`` (DDS receipt time); drop the
            rest, which the previous writer had (or lost within its flush interval)."""
            kept = 0
            for topic, sub in list(self.recorder.subs.items()):
                stamp_of = capture_stamp_reader(sub.msg_type)
                while True:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    data, info = taken
                    received = info.get("received_timestamp", 0) if isinstance(info, dict) else 0
                    if received >= since_ns:
                        self.recorder.write(topic, stamp_of, data, received)
                        kept += 1
            return kept

        def destroy_node(self):
            if self.spinning and self.recorder.executor is not None:
                self.recorder.executor.remove_node(self.recorder)
            self.recorder.destroy_node()
            return super().destroy_node()

    return Standby() if standby else Recorder()


def listed_topics(directory) -> set[str]:
    """The topics a bag directory's ``metadata.yaml`` lists (empty while it has none)."""
    from pathlib import Path

    import yaml

    try:
        info = yaml.safe_load((Path(directory) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"] for t in info.get("topics_with_message_count") or []}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return set()


def _bag_started(directory) -> bool:
    """A standby continues a bag only once its first writer has begun it (a file is there)."""
    from pathlib import Path

    return any(Path(directory).glob("*.mcap"))


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    argv = list(sys.argv if argv is None else argv)
    standby = STANDBY_OPTION in argv
    argv = [a for a in argv if a != STANDBY_OPTION]
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # past RLIMIT_FSIZE a write fails with EFBIG: a full disk

    def recorder(stop):
        return make_node(stop, standby=standby)

    return run_nodes([recorder], argv, executor_kind="events",   # message rate: bench/bench_executors.py
                     cpu_policy="batch")   # buffered: must not preempt the live chain


if __name__ == "__main__":
    sys.exit(main())
