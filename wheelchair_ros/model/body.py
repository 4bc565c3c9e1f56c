"""The immutable mechanical model: relation matrix, mass matrix and ones-vector (thesis 6.2-6.4).

A :class:`System` is built once from a :class:`~wheelchair_ros.model.config.BodyConfig` and never
changes; functions in :mod:`~wheelchair_ros.model.dynamics` take it plus a per-call state. Its
generalized coordinates are the segments' horizon angles (radians, counterclockwise from the
frame's x axis, each the direction from the segment's proximal to its distal end; y is up).

Three wheel modes cover the systems the thesis uses:

* ``"none"``: the body segments alone (e.g. the 2-segment arm pendulum).
* ``"free"`` (recovery, thesis 6.4 and 3.1): the body plus a decoupled wheel coordinate spinning
  about the fixed hub. The wheel segment runs from the pushrim contact point to the hub, so its
  origin is its distal end; its kinetic energy is the disk spin m_wh R_wh^2 w^2 / 4.
* ``"attached"`` (push, Eq. 6.12-6.13): the wheel segment hangs from the distal end of
  ``attached_to`` (the wrist) with length R_p (pushrim radius) and carries the hub point mass
  m_wh + m_rest / 2; a pseudo-point row R_wh / sqrt(2) with mass m_wh adds the disk's spin. Fix
  the hub with :class:`~wheelchair_ros.model.constraints.FixedHub`.

Point masses: one per body segment at its centre of mass, the hub, and the disk pseudo-point
(``ones_tilde`` = 0 there, so gravity ignores it: Eq. 6.14, 6.22, docs/modelling-choices.md#gravity-row).
A root whose origin is its distal end (the free wheel) has signed entries in its column
(com - L for its point, -L for points beyond it), so every angle keeps the proximal-to-distal
convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from wheelchair_ros.model.config import BodyConfig, WheelSpec, load_config
from wheelchair_ros.model.errors import InvalidParameterError, StateShapeError, UnknownSegmentError

WheelMode = Literal["none", "free", "attached"]
WHEEL = "wheel"


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class System:
    """Immutable n-segment point-mass / disk system (Table 6.1's constant parts).

    Attributes (s coordinates, p point masses):
        coordinates: names of the generalized coordinates, in state-vector order.
        parent: index of each segment's parent, -1 for a root (a fixed pivot).
        relation: R, p x s (Eq. 6.1, 6.12).
        lengths_matrix: R-tilde, s x s; row i locates the far end of segment i (6.5.2).
        point_masses: the diagonal of the p x p mass matrix (Eq. 6.7, 6.13), kg.
        ones_tilde: the p ones-vector with zeros at pseudo-points (Eq. 6.14).
        point_origin: p x 2 fixed pivot each point's chain starts from, m.
        segment_origin: s x 2 fixed pivot of each segment's chain, m.
        mass_coupling: C = R^T M R, s x s (Eq. 6.9), kg m^2.
        gamma: Gamma = g R^T M ones_tilde, s (Eq. 6.22), N m.
        viscosity: s x s joint viscous matrix B; Q_visc = -B Theta-dot (Eq. 6.20, sec. 6.6), N m s.
        wheel_index: position of the wheel coordinate, -1 without a wheel.
        rolling_torque: constant resistive torque on the wheel coordinate, N m (Eq. 3.1).
        hub: configured fixed hub position relative to the origin (D, theta_hub), m, or None.
    """

    name: str
    wheel_mode: WheelMode
    coordinates: tuple[str, ...]
    parent: tuple[int, ...]
    point_names: tuple[str, ...]
    relation: np.ndarray
    lengths_matrix: np.ndarray
    point_masses: np.ndarray
    ones_tilde: np.ndarray
    point_origin: np.ndarray
    segment_origin: np.ndarray
    gravity: float
    viscosity: np.ndarray
    wheel_index: int
    rolling_torque: float
    hub: np.ndarray | None
    wheel: WheelSpec | None
    config: BodyConfig = field(repr=False)
    mass_coupling: np.ndarray = field(init=False, repr=False)
    gamma: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        weighted = self.relation.T * self.point_masses
        object.__setattr__(self, "mass_coupling", _frozen(weighted @ self.relation))
        object.__setattr__(self, "gamma", _frozen(self.gravity * weighted @ self.ones_tilde))

    @property
    def n(self) -> int:
        """Number of generalized coordinates s."""
        return len(self.coordinates)

    @property
    def real_points(self) -> np.ndarray:
        """Indices of the physical point masses (excludes the disk pseudo-point)."""
        return np.flatnonzero(self.ones_tilde)

    def index(self, name: str) -> int:
        """Position of a coordinate (segment name or ``"wheel"``) in the state vector."""
        try:
            return self.coordinates.index(name)
        except ValueError:
            raise UnknownSegmentError(name, self.coordinates) from None

    def check_state(self, theta: np.ndarray, omega: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return theta (and omega) as float arrays of shape (s,), or raise StateShapeError."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n,):
            raise StateShapeError("theta", theta.shape, self.n)
        if omega is not None:
            omega = np.asarray(omega, dtype=float)
            if omega.shape != (self.n,):
                raise StateShapeError("omega", omega.shape, self.n)
        return theta, omega


def build_system(config: BodyConfig | str, wheel: WheelMode = "none", *,
                 rolling_resistance: bool = True) -> System:
    """Build R, R-tilde, the mass matrix and the ones-vector from a configuration (6.1-6.14).

    ``config`` is a :class:`BodyConfig`, a path or a name in ``config/``. ``rolling_resistance``
    switches the wheel's constant resistive torque (set so that the free wheel decelerates at
    the configured rate, Eq. 3.1) on or off.
    """
    cfg = config if isinstance(config, BodyConfig) else load_config(config)
    if wheel not in ("none", "free", "attached"):
        raise InvalidParameterError("wheel", wheel, "must be 'none', 'free' or 'attached'")
    if wheel != "none" and cfg.wheel is None:
        raise InvalidParameterError("wheel", wheel, f"configuration {cfg.name!r} has no wheel")
    segs = list(cfg.segments)
    names = [s.name for s in segs]
    parent = [-1 if s.parent is None else names.index(s.parent) for s in segs]
    lengths = [s.length for s in segs]
    # Signed position of a point along its own segment, and the reach of a segment's far end,
    # both measured from the segment's end nearer the origin.
    near = [s.com if s.origin_end == "proximal" else s.com - s.length for s in segs]
    reach = [s.length if s.origin_end == "proximal" else -s.length for s in segs]
    origins = [np.zeros(2) for _ in segs]
    point_rows: list[tuple[int, float]] = [(i, near[i]) for i in range(len(segs))]
    point_names = list(names)
    masses = [s.mass for s in segs]
    ones = [1.0] * len(segs)
    w = cfg.wheel
    hub = None
    wheel_index = -1
    if w is not None:
        hub = w.hub_distance * np.array([math.cos(w.hub_angle), math.sin(w.hub_angle)])
    if wheel != "none":
        wheel_index = len(names)
        names.append(WHEEL)
        lengths.append(w.pushrim_radius)
        if wheel == "attached":
            parent.append(names.index(w.attached_to))
            reach.append(w.pushrim_radius)
            origins.append(np.zeros(2))
            point_rows.append((wheel_index, w.pushrim_radius))
        else:
            parent.append(-1)
            reach.append(-w.pushrim_radius)
            origins.append(hub)
            point_rows.append((wheel_index, 0.0))
        point_names.append("hub")
        masses.append(w.hub_mass)
        ones.append(1.0)
    s, p = len(names), len(point_rows) + (wheel != "none")
    relation = np.zeros((p, s))
    point_origin = np.zeros((p, 2))

    def chain(i: int) -> list[int]:
        out = []
        while parent[i] >= 0:
            i = parent[i]
            out.append(i)
        return out

    for row, (seg, z) in enumerate(point_rows):
        relation[row, seg] = z
        for a in chain(seg):
            relation[row, a] = reach[a]
        point_origin[row] = origins[seg] if parent[seg] < 0 else origins[chain(seg)[-1]]
    lengths_matrix = np.zeros((s, s))
    segment_origin = np.zeros((s, 2))
    for i in range(s):
        lengths_matrix[i, i] = reach[i]
        for a in chain(i):
            lengths_matrix[i, a] = reach[a]
        segment_origin[i] = origins[i] if parent[i] < 0 else origins[chain(i)[-1]]
    if wheel != "none":
        relation[-1, wheel_index] = w.radius / math.sqrt(2.0)
        point_origin[-1] = point_origin[-2]
        point_names.append("disk")
        masses.append(w.mass)
        ones.append(0.0)
    viscosity = np.zeros((s, s))
    for i, seg in enumerate(segs):
        e = np.zeros(s)
        e[i] = 1.0
        if parent[i] >= 0:
            e[parent[i]] = -1.0
        viscosity += seg.joint_viscosity * np.outer(e, e)
    rolling = 0.0
    if wheel != "none" and rolling_resistance:
        rolling = 0.5 * w.mass * w.radius**2 * w.free_deceleration
    return System(
        name=f"{cfg.name}:{wheel}", wheel_mode=wheel, coordinates=tuple(names),
        parent=tuple(parent), point_names=tuple(point_names), relation=_frozen(relation),
        lengths_matrix=_frozen(lengths_matrix), point_masses=_frozen(masses),
        ones_tilde=_frozen(ones), point_origin=_frozen(point_origin),
        segment_origin=_frozen(segment_origin), gravity=cfg.gravity, viscosity=_frozen(viscosity),
        wheel_index=wheel_index, rolling_torque=rolling,
        hub=None if hub is None else _frozen(hub), wheel=w, config=cfg)


def arm_system(config: BodyConfig | str = "athlete_piston") -> System:
    """The body segments alone (no wheel coordinate)."""
    return build_system(config, "none")


def recovery_system(config: BodyConfig | str = "athlete_piston", *,
                    rolling_resistance: bool = True) -> System:
    """Recovery: the body pendulum plus a free wheel decelerating at a constant rate (3.1-3.2)."""
    return build_system(config, "free", rolling_resistance=rolling_resistance)


def push_system(config: BodyConfig | str = "athlete_piston", *,
                rolling_resistance: bool = True) -> System:
    """Push: the wheel attached at the wrist (Eq. 6.12); fix its hub with ``FixedHub``."""
    return build_system(config, "attached", rolling_resistance=rolling_resistance)
