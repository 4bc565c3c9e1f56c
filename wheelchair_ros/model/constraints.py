"""Holonomic constraints G(Theta) = 0 (thesis 6.4-6.5): joint range of motion and fixed hub.

Every constraint is a small object bound to a :class:`~wheelchair_ros.model.body.System` that
exposes G (``residual``), dG/dTheta (``jacobian``, s x k, element (i, j) = dG_j/dtheta_i as in the
thesis), the Hessian term H_j = Theta-dot^T (d^2 G_j / dTheta^2) Theta-dot (``hessian_term``,
Eq. 6.29) and the multipliers as physical quantities (``reactions``). New constraints subclass
:class:`Constraint` and plug into the dynamics and the projection unchanged.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np

from wheelchair_ros.model.body import System
from wheelchair_ros.model.errors import (ConstraintViolationError, FastPathUnsupportedError,
                                         InvalidParameterError, SingularConstraintError)

DEFAULT_POSITION_TOLERANCE = 1e-3          # m
DEFAULT_ANGLE_TOLERANCE = math.radians(0.1)  # rad
RANK_TOLERANCE = 1e-9                      # on column-normalized singular values

# Row kinds for the compiled fast path (wheelchair_ros.model.fast): every row here is
# LINEAR: G = a . Theta + c (wrapped into [-pi, pi)),  COS: G = c - a . cos(Theta),
# SIN: G = c - a . sin(Theta).
LINEAR, COS, SIN = 0, 1, 2


class Constraint(ABC):
    """k scalar constraint equations G(Theta) = 0 on one system."""

    name: str
    size: int
    units: tuple[str, ...]
    tolerance: tuple[float, ...]

    def __init__(self, system: System) -> None:
        self.system = system

    @abstractmethod
    def residual(self, theta: np.ndarray) -> np.ndarray:
        """G(Theta), shape (k,)."""

    @abstractmethod
    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """dG/dTheta, shape (s, k)."""

    @abstractmethod
    def hessian_term(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """H, shape (k,): d^2 G / dt^2 = H + (dG/dTheta)^T Theta-ddot (Eq. 6.29)."""

    reaction_units: tuple[str, ...]

    @abstractmethod
    def reactions(self, theta: np.ndarray, multipliers: np.ndarray) -> dict[str, float]:
        """The multipliers as named physical quantities (units in ``reaction_units``).

        Applied to impulse multipliers (:mod:`~wheelchair_ros.model.impact`) the same entries are
        impulses: N becomes N s and N m becomes N m s.
        """

    def fast_rows(self) -> list[tuple[int, np.ndarray, float]]:
        """(kind, a, c) per row for :func:`wheelchair_ros.model.fast.pack` (see LINEAR, COS, SIN).

        Constraints of another form are not supported by the fast path.
        """
        raise FastPathUnsupportedError(self.name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class JointLimit(Constraint):
    """A joint held at one end of its range (6.5.1): alpha(Theta) - alpha_limit = 0.

    The joint angle between a segment ``proximal`` and its child ``distal`` is
    alpha = pi - (theta_proximal - theta_distal) (docs/modelling-choices.md#joint-angle-form; the absolute values of
    6.5.1 only hold for positive horizon angles). dG/dtheta is -1 at the proximal and +1 at the
    distal segment; the Hessian is zero. The multiplier is the lock torque in N m acting on the
    distal segment (its opposite acts on the proximal one). At a ``"max"`` limit the lock can
    only push the joint closed (torque <= 0), at ``"min"`` only open (>= 0); :meth:`holds` says
    whether a multiplier has the sign that keeps the lock engaged.
    """

    size = 1
    units = ("rad",)
    reaction_units = ("N m",)

    def __init__(self, system: System, proximal: str, distal: str, limit: float,
                 bound: str = "max", *, tolerance: float = DEFAULT_ANGLE_TOLERANCE) -> None:
        super().__init__(system)
        self.proximal = system.index(proximal)
        self.distal = system.index(distal)
        if system.parent[self.distal] != self.proximal:
            raise InvalidParameterError("distal", distal, f"is not a child of {proximal!r}")
        if bound not in ("max", "min"):
            raise InvalidParameterError("bound", bound, "must be 'max' or 'min'")
        if not math.isfinite(limit):
            raise InvalidParameterError("limit", limit, "must be finite")
        self.limit = float(limit)
        self.bound = bound
        self.tolerance = (float(tolerance),)
        self.name = f"{distal}_{bound}_limit"

    def angle(self, theta: np.ndarray) -> float:
        """Joint angle alpha in [0, 2 pi), rad (pi when the two segments are aligned)."""
        return (math.pi - (float(theta[self.proximal]) - float(theta[self.distal]))) % (2 * math.pi)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """alpha - limit, wrapped into [-pi, pi) (horizon angles are periodic)."""
        raw = math.pi - (float(theta[self.proximal]) - float(theta[self.distal])) - self.limit
        return np.array([(raw + math.pi) % (2 * math.pi) - math.pi])

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        j = np.zeros((self.system.n, 1))
        j[self.proximal, 0] = -1.0
        j[self.distal, 0] = 1.0
        return j

    def hessian_term(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        return np.zeros(1)

    def reactions(self, theta: np.ndarray, multipliers: np.ndarray) -> dict[str, float]:
        return {"lock_torque": float(multipliers[0])}

    def fast_rows(self) -> list[tuple[int, np.ndarray, float]]:
        return [(LINEAR, self.jacobian(np.zeros(self.system.n))[:, 0], math.pi - self.limit)]

    def holds(self, multiplier: float) -> bool:
        """True while the lock torque has the sign the limit can supply (else: release it)."""
        return multiplier <= 0.0 if self.bound == "max" else multiplier >= 0.0

    def holds_all(self, multipliers: np.ndarray) -> bool:
        """:meth:`holds` for every one of ``multipliers`` (False if any is NaN), by the one extreme
        that can break it."""
        return self.holds(float(multipliers.max() if self.bound == "max" else multipliers.min()))


class JointRange:
    """Anatomical range [minimum, maximum] of one joint (6.5.1); hands out :class:`JointLimit`."""

    def __init__(self, system: System, proximal: str, distal: str, minimum: float,
                 maximum: float) -> None:
        if not minimum < maximum:
            raise InvalidParameterError("minimum", minimum, f"must be below maximum {maximum}")
        self.lower = JointLimit(system, proximal, distal, minimum, "min")
        self.upper = JointLimit(system, proximal, distal, maximum, "max")

    @classmethod
    def from_config(cls, system: System) -> list["JointRange"]:
        """The joint ranges listed in the system's configuration."""
        return [cls(system, r.proximal, r.distal, r.minimum, r.maximum)
                for r in system.config.joint_ranges]

    def angle(self, theta: np.ndarray) -> float:
        return self.upper.angle(theta)

    def limit_reached(self, theta: np.ndarray) -> JointLimit | None:
        """The limit the joint is at or beyond (within its tolerance), or None inside the range."""
        a = self.angle(theta)
        if a >= self.upper.limit - self.upper.tolerance[0]:
            return self.upper
        if a <= self.lower.limit + self.lower.tolerance[0]:
            return self.lower
        return None


class FixedHub(Constraint):
    """The wheel hub held at a fixed point relative to the origin (6.5.2).

    G = hub - (origin + sum_j r~_kj (cos theta_j, sin theta_j)) with k the wheel row of R-tilde.
    The multipliers are minus the Cartesian force (N) the axle exerts on the system at the hub,
    reported as ``hub_x`` and ``hub_y``.
    """

    size = 2
    units = ("m", "m")
    reaction_units = ("N", "N")

    def __init__(self, system: System, hub: Sequence[float] | None = None, *,
                 segment: str = "wheel", tolerance: float = DEFAULT_POSITION_TOLERANCE) -> None:
        super().__init__(system)
        self.segment = system.index(segment)
        if hub is None:
            if system.hub is None:
                raise InvalidParameterError("hub", None, f"system {system.name!r} has no hub")
            hub = system.hub
        self.hub = np.array(hub, dtype=float)
        if self.hub.shape != (2,) or not np.all(np.isfinite(self.hub)):
            raise InvalidParameterError("hub", hub, "must be two finite coordinates (m)")
        self.row = np.array(system.lengths_matrix[self.segment])
        self.origin = np.array(system.segment_origin[self.segment])
        self.tolerance = (float(tolerance),) * 2
        self.name = "fixed_hub"

    @classmethod
    def at_configuration(cls, system: System, theta: np.ndarray, **kwargs) -> "FixedHub":
        """A fixed hub placed where the chain ends in configuration ``theta``."""
        theta = np.asarray(theta, dtype=float)
        row = system.lengths_matrix[system.index(kwargs.get("segment", "wheel"))]
        origin = system.segment_origin[system.index(kwargs.get("segment", "wheel"))]
        end = origin + np.array([row @ np.cos(theta), row @ np.sin(theta)])
        return cls(system, end, **kwargs)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return self.hub - self.origin - np.array([self.row @ np.cos(theta),
                                                  self.row @ np.sin(theta)])

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        return np.column_stack((self.row * np.sin(theta), -self.row * np.cos(theta)))

    def hessian_term(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        w2 = omega * omega
        return np.array([self.row @ (np.cos(theta) * w2), self.row @ (np.sin(theta) * w2)])

    def reactions(self, theta: np.ndarray, multipliers: np.ndarray) -> dict[str, float]:
        return {"hub_x": -float(multipliers[0]), "hub_y": -float(multipliers[1])}

    def fast_rows(self) -> list[tuple[int, np.ndarray, float]]:
        target = self.hub - self.origin
        return [(COS, self.row.copy(), float(target[0])), (SIN, self.row.copy(), float(target[1]))]


def check_satisfied(constraints: Sequence[Constraint], theta: np.ndarray) -> np.ndarray:
    """Stacked residuals; raises ConstraintViolationError if any exceeds its tolerance."""
    out = []
    for c in constraints:
        r = c.residual(theta)
        if np.any(~(np.abs(r) <= np.asarray(c.tolerance))):
            raise ConstraintViolationError(c.name, r, c.tolerance, c.units)
        out.append(r)
    return np.concatenate(out) if out else np.zeros(0)


def stack(constraints: Sequence[Constraint], theta: np.ndarray, omega: np.ndarray, *,
          check_rank: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """dG/dTheta (s x k) and H (k) of a constraint set; SingularConstraintError if dependent."""
    jac = np.column_stack([c.jacobian(theta) for c in constraints])
    h = np.concatenate([c.hessian_term(theta, omega) for c in constraints])
    if check_rank:
        check_independent(constraints, jac)
    return jac, h


def check_independent(constraints: Sequence[Constraint], jac: np.ndarray) -> None:
    """Raise SingularConstraintError unless the Jacobian's columns are independent."""
    norms = np.linalg.norm(jac, axis=0)
    names = [c.name for c in constraints]
    if jac.shape[1] > jac.shape[0] or np.any(norms == 0.0):
        sv = np.linalg.svd(jac, compute_uv=False)
        rank = int(np.sum(sv > RANK_TOLERANCE * max(sv.max(initial=0.0), 1e-300)))
        raise SingularConstraintError(names, rank, jac.shape[1], sv)
    sv = np.linalg.svd(jac / norms, compute_uv=False)
    if sv[-1] < RANK_TOLERANCE * sv[0]:
        raise SingularConstraintError(names, int(np.sum(sv >= RANK_TOLERANCE * sv[0])),
                                      jac.shape[1], sv)
