"""QoS as a parameter per stream, and QoS <-> the YAML rosbag2 stores in a bag.

A node declares one parameter pair per stream it publishes or subscribes:
``qos.<stream>.profile`` (one of ``PROFILES``) and ``qos.<stream>.depth`` (0: the profile's
default depth). In a params file::

    marker_source:
      ros__parameters:
        qos:
          markers_raw: {profile: sensor_data, depth: 5}
"""

from __future__ import annotations

import yaml

PROFILES = ("reliable", "best_effort", "sensor_data", "latched", "system_default")
DEFAULT_DEPTHS = {"reliable": 100, "best_effort": 10, "sensor_data": 5, "latched": 1, "system_default": 10}


def qos_profile(profile: str, depth: int = 0):
    """The ``rclpy.qos.QoSProfile`` of a profile name.

    ``reliable``: RELIABLE, KEEP_LAST; ``best_effort``: BEST_EFFORT, KEEP_LAST; ``sensor_data``:
    rclpy's sensor-data profile (BEST_EFFORT); ``latched``: RELIABLE, TRANSIENT_LOCAL (late joiners
    get the last message); ``system_default``: the middleware's defaults.
    """
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data, qos_profile_system_default)

    if profile not in PROFILES:
        raise ValueError(f"QoS profile {profile!r}: choose one of {', '.join(PROFILES)}")
    if depth < 0:
        raise ValueError(f"QoS depth must be >= 0 (0 = profile default), got {depth}")
    depth = depth or DEFAULT_DEPTHS[profile]
    if profile == "sensor_data":
        qos = QoSProfile(**{k: getattr(qos_profile_sensor_data, k) for k in ("reliability", "durability", "history")},
                         depth=depth)
    elif profile == "system_default":
        qos = QoSProfile(reliability=qos_profile_system_default.reliability,
                         durability=qos_profile_system_default.durability, history=HistoryPolicy.KEEP_LAST,
                         depth=depth)
    else:
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT if profile == "best_effort"
                         else ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if profile == "latched"
                         else DurabilityPolicy.VOLATILE)
    return qos


def declare_qos(node, stream: str, profile: str = "reliable", depth: int = 0):
    """Declare ``qos.<stream>.profile`` / ``.depth`` on ``node`` and return the resulting profile."""
    name = node.declare_parameter(f"qos.{stream}.profile", profile).value
    size = node.declare_parameter(f"qos.{stream}.depth", depth).value
    return qos_profile(name, int(size))


def _duration(d) -> dict:
    return {"sec": int(d.nanoseconds // 1_000_000_000), "nsec": int(d.nanoseconds % 1_000_000_000)}


def qos_to_dict(qos) -> dict:
    """A QoS profile in rosbag2's metadata layout (version 9: policy names in lower case)."""
    return {"history": qos.history.name.lower(), "depth": int(qos.depth),
            "reliability": qos.reliability.name.lower(), "durability": qos.durability.name.lower(),
            "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
            "liveliness": qos.liveliness.name.lower(),
            "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


def qos_list_to_yaml(profiles) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel: a YAML list of :func:`qos_to_dict`."""
    return yaml.safe_dump([qos_to_dict(q) for q in profiles], sort_keys=False).strip() if profiles else ""


def qos_from_dict(d: dict):
    """Inverse of :func:`qos_to_dict` (policy names or rosbag2 v8 integer values)."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    def policy(enum, key, default):
        value = d.get(key, default)
        if isinstance(value, int):
            return enum(value)
        return enum[str(value).upper()]

    def duration(key):
        v = d.get(key) or {}
        sec, nsec = int(v.get("sec", 0)), int(v.get("nsec", 0))
        # rosbag2 writes "infinite" durations as the largest values; rclpy treats 0 as "unset"
        if sec >= 0x7FFFFFFF:
            return Duration()
        return Duration(seconds=sec, nanoseconds=nsec)

    history = policy(HistoryPolicy, "history", "keep_last")
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    qos = QoSProfile(history=history, depth=max(int(d.get("depth", 10)), 1))
    qos.reliability = policy(ReliabilityPolicy, "reliability", "reliable")
    qos.durability = policy(DurabilityPolicy, "durability", "volatile")
    qos.liveliness = policy(LivelinessPolicy, "liveliness", "system_default")
    qos.deadline, qos.lifespan = duration("deadline"), duration("lifespan")
    qos.liveliness_lease_duration = duration("liveliness_lease_duration")
    return qos


def qos_list_from_yaml(text: str) -> list:
    """Parse an ``offered_qos_profiles`` string (empty -> [])."""
    items = yaml.safe_load(text) if text and text.strip() else []
    return [qos_from_dict(d) for d in items or []]


def subscription_qos_for(offered, depth: int = 1000):
    """The QoS a recorder subscribes with so that it matches every offering publisher.

    Reliable only if every publisher offers reliable, transient-local only if every publisher does
    (the rule rosbag2 uses); KEEP_LAST with a deep queue so a burst is not overwritten.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offered = list(offered)
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
