"""Client-side helpers for driving the pipeline over DDS: graph readiness, bag replay, output capture.

Used by ``wheelchair-ros demo``, the integration tests and ``bench/bench_pipeline.py``. A
reliable, volatile topic delivers nothing to a subscriber that matched late, so a replay starts
only when every node downstream (and the recorder) has subscribed: :func:`wait_for_subscribers`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

NAMESPACE = "/wheelchair"
OUTPUT_TOPICS = {"markers/filtered": "wheelchair_msgs/msg/MarkerFrame", "sagittal": "wheelchair_msgs/msg/SagittalFrame",
                 "angles": "sensor_msgs/msg/JointState", "energies": "wheelchair_msgs/msg/SegmentEnergies",
                 "events": "wheelchair_msgs/msg/StrokeEvent", "cycles": "wheelchair_msgs/msg/CycleSummary",
                 "stick_figure": "visualization_msgs/msg/MarkerArray"}
MATCH_GRACE = 1.0   # [s] after the graph shows a subscription, for the publisher of another process to match it
PIPELINE_SUBSCRIPTIONS = {"markers/raw": ("filter_projection",), "sagittal": ("kinematics",),
                          "cycles": ("stroke_solver",)}


def topic(name: str, namespace: str = NAMESPACE) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def message_class(type_name: str):
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def spin_until(executor, predicate: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()


def missing_subscribers(node, required: Mapping[str, Iterable[str]]) -> list[str]:
    """``"topic <- node"`` for every required (topic, subscriber node name) not yet in the graph."""
    missing = []
    for name, subscribers in required.items():
        present = {info.node_name for info in node.get_subscriptions_info_by_topic(name)}
        missing += [f"{name} <- {s}" for s in subscribers if s not in present]
    return missing


def wait_for_subscribers(node, executor, required: Mapping[str, Iterable[str]], timeout: float = 30.0) -> None:
    """Spin until every (topic, node) subscription in ``required`` exists; TimeoutError names the missing.

    This process's graph view does not prove that a publisher in another process has matched the
    subscription yet: give it :data:`MATCH_GRACE` before streaming (the demo and the tests do).
    """
    ok = spin_until(executor, lambda: not missing_subscribers(node, required), timeout, 0.05)
    if not ok:
        raise TimeoutError(f"after {timeout:g} s still missing: {', '.join(missing_subscribers(node, required))}")


def pipeline_requirements(namespace: str = NAMESPACE, recorder: bool = False,
                          extra: Mapping[str, Iterable[str]] | None = None) -> dict[str, tuple[str, ...]]:
    """Subscriptions that must exist before a replay: the nodes' inputs (and the recorder's topics).

    The recorder subscribes to a topic once it has a publisher, so ``markers/raw`` is left to the
    source (marker_source's ``wait_for_subscribers``, or a client that created its publisher first).
    """
    req = {topic(t, namespace): tuple(s) for t, s in PIPELINE_SUBSCRIPTIONS.items()}
    if recorder:
        for t in OUTPUT_TOPICS:
            req[topic(t, namespace)] = req.get(topic(t, namespace), ()) + ("recorder",)
    for t, s in (extra or {}).items():
        req[t] = req.get(t, ()) + tuple(s)
    return req


def bag_frames(path: str | Path, name: str = "markers/raw") -> list[tuple[int, bytes]]:
    """(log time ns, serialized MarkerFrame) of every message of the bag's marker topic."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [(m.log_time, m.data) for _, ch, m in make_reader(fh).iter_messages()
                if ch.topic.endswith(name)]


@dataclass
class Capture:
    """Every message received per topic (deserialized), with its receive time (time.time_ns)."""

    messages: dict[str, list] = field(default_factory=dict)
    received_ns: dict[str, list[int]] = field(default_factory=dict)

    def subscribe(self, node, topics: Mapping[str, str], qos, namespace: str = NAMESPACE) -> None:
        for name, type_name in topics.items():
            self.messages[name], self.received_ns[name] = [], []

            def cb(msg, name=name):
                self.messages[name].append(msg)
                self.received_ns[name].append(time.time_ns())

            node.create_subscription(message_class(type_name), topic(name, namespace), cb, qos)

    def count(self, name: str) -> int:
        return len(self.messages.get(name, ()))


def replay(executor, publisher, frames: list[tuple[int, bytes]], speed: float = 1.0) -> None:
    """Publish serialized frames at ``speed`` x their recorded pace, spinning ``executor`` in between."""
    t0_wall = time.monotonic()
    t0_bag = frames[0][0]
    for log_ns, data in frames:
        due = t0_wall + (log_ns - t0_bag) * 1e-9 / speed
        while True:
            left = due - time.monotonic()
            if left <= 0:
                break
            executor.spin_once(timeout_sec=min(left, 0.01))
        publisher.publish(data)
        executor.spin_once(timeout_sec=0)
