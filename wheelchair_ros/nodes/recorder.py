"""recorder: writes topics to a rosbag2 bag directory (MCAP files + metadata.yaml) from serialized messages.

Subscribes with ``raw=True`` (the CDR bytes are written as received, never deserialized), to
every topic matching ``topics`` (fnmatch patterns; default: everything under the node's namespace
and ``/diagnostics``) minus ``exclude``, including topics that appear later (checked every
``discovery_period`` s). Each channel stores the complete message definition (ros2msg) and the
publishers' offered QoS; the subscription QoS is adapted to them (reliable only if every publisher
is). Files are zstd-chunked and flushed every ``flush_interval`` s (default 0.5), so a SIGKILL loses
at most about that much (recover with ``wheelchair-ros bag recover DIR``); ``split_size_mb`` /
``split_duration`` start new files. SIGINT/SIGTERM close the bag cleanly.

The process runs rclpy's EventsExecutor: a pipeline at 1 kHz sends the recorder about 5000
messages/s, above what the single-threaded executor delivers. rclpy 9.1.2's EventsExecutor fails
("SystemError: null argument to internal routine") on a callback that takes the MessageInfo, so
each message's log and publish time is its receipt time here (``time.time_ns()`` in the callback,
microseconds after DDS received it), not the publisher's source timestamp. The process runs
with the CPU policy ``batch`` (``--cpu-policy``, :mod:`wheelchair_ros.nodes.runtime`): it keeps its
CPU share but never preempts the live chain; its deep queues absorb the wait.

Parameters: output (bag directory; never overwritten: an existing one gets ``_1``, ``_2``, ...),
topics, exclude, include_hidden (also record hidden topics such as an action's ``_action/status``;
default false, as ``ros2 bag record``), split_size_mb, split_duration, flush_interval, discovery_period, queue_depth.
"""

from __future__ import annotations

import fnmatch
import sys
import time

NODE_NAME = "recorder"
DEFAULT_NAMESPACE = "/wheelchair"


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


def make_node(stop, parameter_overrides=None):
    from rclpy.node import Node

    from wheelchair_ros.bags.definitions import DefinitionNotFound
    from wheelchair_ros.bags.recording import Recording
    from wheelchair_ros.nodes.cdr import capture_stamp_reader
    from wheelchair_ros.nodes.flow import ProgressReporter
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import qos_list_to_yaml, subscription_qos_for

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
            self.recording = Recording(
                p("output", "out/recording").value,
                split_size=int(float(p("split_size_mb", 0.0).value) * 1e6),
                split_duration=float(p("split_duration", 0.0).value),
                flush_interval=float(p("flush_interval", 0.5).value))
            self.subs = {}
            self.skipped: set[str] = set()
            self.frames_topic = self.resolve_topic_name("markers/raw")   # a report every REPORT_EVERY of these
            self.flow = ProgressReporter(self, NODE_NAME)
            self.get_logger().info(f"recording {', '.join(self.patterns)} to {self.recording.directory}")
            self.discover()
            self.create_timer(float(p("discovery_period", 0.5).value), self.discover)
            self.create_timer(0.1, self.recording.tick)

        def discover(self) -> None:
            for topic, types in self.get_topic_names_and_types():
                if topic in self.subs or topic in self.skipped or not topic_selected(
                        topic, self.patterns, self.exclude, self.include_hidden):
                    continue
                infos = self.get_publishers_info_by_topic(topic)
                if not infos:
                    continue  # only subscribers so far: the offered QoS is not known yet
                type_name = types[0]
                try:
                    cls = message_class(type_name)
                    offered = [i.qos_profile for i in infos]
                    self.recording.add_topic(topic, type_name, qos_list_to_yaml(offered))
                except (ImportError, AttributeError, DefinitionNotFound, ValueError) as exc:
                    self.get_logger().warning(f"not recording {topic} ({type_name}): {exc}")
                    self.skipped.add(topic)
                    continue
                qos = subscription_qos_for(offered, self.depth)
                self.flow.progress.expect(topic)
                self.subs[topic] = self.create_subscription(
                    cls, topic, lambda data, t=topic, s=capture_stamp_reader(cls): self.write(t, s, data), qos, raw=True)
                self.get_logger().info(f"recording {topic} ({type_name}, {qos.reliability.name.lower()})")

        def write(self, topic: str, stamp_of, data: bytes) -> None:
            self.recording.write(topic, data, time.time_ns())
            self.flow.took(topic, stamp_of(data))
            if topic == self.frames_topic:
                self.flow.frame_done()

        def destroy_node(self):
            for sub in self.subs.values():
                self.destroy_subscription(sub)
            directory = self.recording.close()
            self.get_logger().info(f"closed {directory}: {self.recording.message_count} messages")
            return super().destroy_node()

    return Recorder()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv, executor_kind="events",   # message rate: bench/bench_executors.py
                     cpu_policy="batch")   # buffered: must not preempt the live chain


if __name__ == "__main__":
    sys.exit(main())
