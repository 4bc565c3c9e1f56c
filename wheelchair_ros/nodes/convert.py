"""Messages <-> numpy, and time conversions, for every node.

Conventions (shared by all nodes of the project):

- ``MarkerFrame`` holds three parallel arrays. As numpy: ``positions`` (n, 3) float64 in metres,
  ``valid`` (n,) bool, ``names`` a tuple of str. Invalid (occluded) markers are NaN in the
  arrays and NaN in the message: never zeros, so they cannot be used by accident.
- Time is integer nanoseconds (``stamp_ns``) on the same clock as ``header.stamp``: capture time.
- ``sensor_msgs/JointState`` carries named angles [rad] and rates [rad/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int):
    """Integer nanoseconds (>= 0) -> ``builtin_interfaces/Time``."""
    from builtin_interfaces.msg import Time

    if ns < 0:
        raise ValueError(f"a ROS time stamp cannot be negative: {ns} ns")
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_ns(seconds: float) -> int:
    return int(round(seconds * NS_PER_S))


def ns_to_seconds(ns: int) -> float:
    return ns / NS_PER_S


@dataclass(frozen=True)
class MarkerArrays:
    """One marker frame as numpy arrays (see the module docstring for the conventions)."""

    names: tuple[str, ...]
    positions: np.ndarray
    valid: np.ndarray
    stamp_ns: int
    frame_number: int
    frame_id: str = "lab"

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        valid = np.asarray(self.valid, dtype=bool).reshape(-1)
        if len(self.names) != len(pos) or len(valid) != len(pos):
            raise ValueError(f"marker arrays differ in length: {len(self.names)} names, "
                             f"{len(pos)} positions, {len(valid)} valid flags")
        valid = valid & np.isfinite(pos).all(axis=1)
        pos = pos.copy()
        pos[~valid] = np.nan
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "valid", valid)

    def position(self, name: str) -> np.ndarray:
        """(3,) position of one marker (NaN when occluded)."""
        return self.positions[self.names.index(name)]


def marker_frame_to_arrays(msg) -> MarkerArrays:
    """``wheelchair_msgs/MarkerFrame`` -> :class:`MarkerArrays` (lengths must agree: ValueError)."""
    n = len(msg.positions)
    pos = np.fromiter((c for p in msg.positions for c in (p.x, p.y, p.z)), dtype=np.float64, count=3 * n)
    return MarkerArrays(names=tuple(msg.names), positions=pos.reshape(n, 3),
                        valid=np.fromiter(msg.valid, dtype=bool, count=len(msg.valid)),
                        stamp_ns=stamp_to_ns(msg.header.stamp), frame_number=int(msg.frame_number),
                        frame_id=msg.header.frame_id)


def arrays_to_marker_frame(frame: MarkerArrays):
    """:class:`MarkerArrays` -> ``wheelchair_msgs/MarkerFrame`` (invalid markers as NaN)."""
    from geometry_msgs.msg import Point

    from wheelchair_msgs.msg import MarkerFrame

    msg = MarkerFrame()
    msg.header.stamp = ns_to_stamp(frame.stamp_ns)
    msg.header.frame_id = frame.frame_id
    msg.frame_number = int(frame.frame_number)
    msg.names = list(frame.names)
    msg.positions = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in frame.positions]
    msg.valid = [bool(v) for v in frame.valid]
    return msg


def joint_state(names: Sequence[str], positions: Sequence[float], velocities: Sequence[float] = (),
                stamp_ns: int = 0, frame_id: str = "", efforts: Sequence[float] = ()):
    """A ``sensor_msgs/JointState``: named angles [rad], rates [rad/s] (optional), efforts (optional)."""
    from sensor_msgs.msg import JointState

    for label, values in (("positions", positions), ("velocities", velocities), ("efforts", efforts)):
        if len(values) not in (0, len(names)):
            raise ValueError(f"{len(values)} {label} for {len(names)} joint names")
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    msg.effort = [float(v) for v in efforts]
    return msg


def joint_state_arrays(msg) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, int]:
    """``sensor_msgs/JointState`` -> (names, positions, velocities, stamp_ns); missing rates are NaN."""
    names = tuple(msg.name)
    pos = np.asarray(msg.position, dtype=np.float64)
    vel = np.asarray(msg.velocity, dtype=np.float64) if len(msg.velocity) else np.full(len(names), math.nan)
    if len(pos) != len(names) or len(vel) != len(names):
        raise ValueError(f"JointState with {len(names)} names, {len(pos)} positions, {len(vel)} velocities")
    return names, pos, vel, stamp_to_ns(msg.header.stamp)


def stroke_parameters_msg(clinical, msg_cls):
    """:class:`~wheelchair_ros.analysis.clinical.ClinicalParameters` -> ``wheelchair_msgs/StrokeParameters``
    (``msg_cls``): the ten SI values, field for field; the model options keep their defaults."""
    from wheelchair_ros.analysis.clinical import FIELDS

    return msg_cls(**{name: float(getattr(clinical, name)) for name in FIELDS})


def clinical_from_msg(msg):
    """``wheelchair_msgs/StrokeParameters`` -> :class:`~wheelchair_ros.analysis.clinical.ClinicalParameters`
    (the ten SI values; the message does not name the wheel-speed definition, the default is assumed)."""
    from wheelchair_ros.analysis.clinical import FIELDS, ClinicalParameters

    return ClinicalParameters.from_si({name: getattr(msg, name) for name in FIELDS})
