"""The ten clinical stroke parameters of thesis 9.1 and the boundary configurations they imply.

A three-phase stroke (Release 1, Release 2, Push; thesis 9.1, Figure 9.2) is fixed by ten numbers a
clinician can read off a recording: wheel speed at release, hub distance D and hub angle theta_hub
(the athlete's seat, 6.5.2), cycle and recovery times, wheel contact and release angles, the elbow
limit during Release 1, the upper-arm horizon angle at the end of Release 1 and the Release 1 time.
:class:`StrokeParameters` holds them in clinical units (degrees, suffix ``_deg``);
:func:`boundary_configurations` turns them into the radians the BVPs need:

* pushrim contact and release: two-link inverse kinematics of the push chain (docs/modelling-choices.md#push-chain)
  ``hub = shoulder + L_up u(th_up) + L_fore u(th_fore) + R_p u(th_wheel)``, i.e. the wrist lies at
  ``D u(th_hub) - R_p u(th_wheel)``; the flexed branch (``th_fore < th_up``, docs/modelling-choices.md#joint-angle-form) is taken;
* the end of Release 1 lies on the elbow-lock manifold: the elbow angle is
  ``180 - (th_up - th_fore)`` degrees (docs/modelling-choices.md#joint-angle-form), so a limit alpha gives
  ``th_fore = th_up - (180 - alpha)``.

Every inconsistency raises :class:`StrokeParameterError` naming the parameter and its value: a
wrist that cannot reach the pushrim (and by how much), a recovery time not shorter than the cycle,
negative durations, a zero-length Push with different contact and release angles, a Push whose
release angle lies below its contact angle (the wheel would turn backwards; the message gives the
angle unwrapped past 180 deg), a wheel that would stop during the recovery.
"""

from __future__ import annotations

import math
import pathlib
import re
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import numpy as np

from wheelchair_ros.errors import WheelchairError

LIMIT_POLICIES = ("arm_from_inside", "strict")
"""How a phase treats a start state on or past a joint limit: arm the limit the first time the joint
comes back inside (docs/modelling-choices.md#limit-policy), or refuse."""
LOCK_MARGIN_DEG = 0.5
"""Inside excursion (deg) the elbow must make before a Release 1 lock counts as a return inside
the limit: about one standard deviation of a single frame's elbow angle under 1 mm RMS marker
noise per coordinate on the thesis's 0.275 / 0.253 m arm segments at a 160 deg elbow (0.527 deg;
docs/modelling-choices.md#lock-rule)."""


class StrokeParameterError(WheelchairError, ValueError):
    """A clinical parameter (or a combination) that cannot define a stroke."""

    def __init__(self, parameter: str, value: Any, problem: str) -> None:
        self.parameter = parameter
        self.value = value
        self.problem = problem
        super().__init__(f"{parameter} = {value!r}: {problem}")


class UnreachableRimError(StrokeParameterError):
    """The wrist cannot be put on the pushrim at a wheel angle: the arm is too short for the
    shoulder-to-rim-point distance, or that distance is shorter than the folded arm allows.
    Carries the numbers of the push chain (docs/modelling-choices.md#push-chain) so that a caller
    can say where the arm lengths came from (:func:`wheelchair_ros.model.stroke.solve_stroke`)."""

    def __init__(self, parameter: str, value: Any, problem: str, *, geometry: "ArmGeometry",
                 hub_distance: float, hub_angle: float, distance: float) -> None:
        self.geometry, self.hub_distance, self.hub_angle, self.distance = geometry, hub_distance, hub_angle, distance
        super().__init__(parameter, value, problem)


@dataclass(frozen=True)
class StrokeParameters:
    """The ten clinical parameters of thesis 9.1 plus the solver's modelling choices.

    ``system`` names the athlete/chair configuration (a file in ``config/`` or a path);
    ``pushrim_radius_m`` overrides its pushrim radius (None keeps the file's value).
    ``lock_time_s`` fixes the Release 1 elbow-lock time (seconds after release); None selects the
    minimum-cost member of the one-parameter family (docs/modelling-choices.md#lock-rule) that is
    admissible: ``lock_margin_deg`` is the inside excursion the elbow must make before a lock
    (:data:`LOCK_MARGIN_DEG`; None: the family's edge is allowed, the rule before issue 15).
    ``limit_policy`` is one of :data:`LIMIT_POLICIES`.  ``files`` names the parameter file(s) the values were read from
    (the file, then its bases; empty when built in code), so that a result can name them; it takes
    no part in comparisons.
    """

    wheel_speed_deg_s: float = 1244.1
    hub_distance_m: float = 0.490
    hub_angle_deg: float = -41.971
    cycle_time_s: float = 0.483
    recovery_time_s: float = 0.450
    contact_angle_deg: float = 37.711
    release_angle_deg: float = 47.265
    elbow_limit_deg: float = 160.0
    upper_arm_end_deg: float = -31.0
    release1_time_s: float = 0.175
    system: str = "athlete_piston.yaml"
    pushrim_radius_m: float | None = None
    lock_time_s: float | None = None
    lock_margin_deg: float | None = LOCK_MARGIN_DEG
    limit_policy: str = "arm_from_inside"
    files: tuple[str, ...] = field(default=(), compare=False)

    CLINICAL = ("wheel_speed_deg_s", "hub_distance_m", "hub_angle_deg", "cycle_time_s",
                "recovery_time_s", "contact_angle_deg", "release_angle_deg", "elbow_limit_deg",
                "upper_arm_end_deg", "release1_time_s")

    @property
    def push_time_s(self) -> float:
        return self.cycle_time_s - self.recovery_time_s

    @property
    def release2_time_s(self) -> float:
        return self.recovery_time_s - self.release1_time_s

    def with_values(self, **changes: Any) -> "StrokeParameters":
        """A copy with some fields changed (unknown names raise StrokeParameterError)."""
        known = {f.name for f in fields(self)}
        for name in changes:
            if name not in known:
                raise StrokeParameterError(name, changes[name], f"unknown parameter; known: {', '.join(sorted(known))}")
        return replace(self, **changes)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "StrokeParameters":
        """Build from a mapping (e.g. the YAML file's ``parameters`` and ``solver`` sections merged)."""
        known = {f.name: f for f in fields(cls) if f.name != "files"}
        values: dict[str, Any] = {}
        for name, value in data.items():
            if name not in known:
                raise StrokeParameterError(name, value, f"unknown parameter; known: {', '.join(sorted(known))}")
            values[name] = value
        return cls(**values).coerced()

    def coerced(self) -> "StrokeParameters":
        """Numbers as floats (so YAML or command-line strings give clear errors, not TypeErrors)."""
        out = {}
        for name in self.CLINICAL:
            out[name] = _as_float(name, getattr(self, name))
        for name in ("pushrim_radius_m", "lock_time_s", "lock_margin_deg"):
            v = getattr(self, name)
            out[name] = None if v in (None, "none", "None", "null") else _as_float(name, v)
        return replace(self, **out)


def _as_float(name: str, value: Any) -> float:
    try:
        v = float(value)
    except OverflowError:                     # an integer beyond the float range
        raise StrokeParameterError(name, value, "must be finite") from None
    except (TypeError, ValueError):
        raise StrokeParameterError(name, value, "must be a number") from None
    if not math.isfinite(v):
        raise StrokeParameterError(name, value, "must be finite")
    return v


UNMEASURED = re.compile(r"^\s*#\s*(\w+): not measured \((.*)\); give it with --set \1=VALUE\s*$")
"""The comment ``analyze`` writes into stroke_parameters.yaml for a parameter it could not measure
(:func:`unmeasured_comment`, read back by :func:`unmeasured_reasons`): name and reason."""


def unmeasured_comment(name: str, reason: str) -> str:
    """The comment line (without indentation) that says ``name`` was not measured, and why."""
    return f"# {name}: not measured ({reason}); give it with --set {name}=VALUE"


def unmeasured_reasons(path: str | pathlib.Path) -> dict[str, str]:
    """Parameter -> why it was not measured, from the file's :func:`unmeasured_comment` lines."""
    try:
        lines = pathlib.Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return {}
    return {m.group(1): m.group(2) for m in map(UNMEASURED.match, lines) if m}


@dataclass(frozen=True)
class ArmGeometry:
    """What inverse kinematics needs from the system: segment lengths and the pushrim radius (m)."""

    upper_arm: float
    forearm: float
    pushrim_radius: float


@dataclass(frozen=True)
class BoundaryConfigurations:
    """The stroke's boundary configurations (radians) and timing (seconds), thesis Figure 9.2.

    ``release`` and ``contact`` are (th_up, th_fore, th_wheel) of the push chain; ``release1_end``
    is (th_up, th_fore) on the elbow-lock manifold; ``wheel_speed`` (rad/s) is the free wheel's
    speed at the start of Release 1; ``elbow_limit`` is the maximal elbow angle (rad)."""

    release: np.ndarray
    contact: np.ndarray
    release1_end: np.ndarray
    release1_time: float
    release2_time: float
    push_time: float
    wheel_speed: float
    elbow_limit: float
    hub_distance: float
    hub_angle: float


def elbow_angle(th_up: float, th_fore: float) -> float:
    """Elbow angle (rad) from horizon angles: pi - (th_up - th_fore) (docs/modelling-choices.md#joint-angle-form)."""
    return math.pi - (th_up - th_fore)


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def push_chain_ik(geometry: ArmGeometry, hub_distance: float, hub_angle: float, th_wheel: float,
                  *, name: str) -> np.ndarray:
    """(th_up, th_fore, th_wheel) putting the wrist on the pushrim at wheel angle ``th_wheel``.

    Solves the push chain (docs/modelling-choices.md#push-chain) for the flexed elbow branch (th_fore < th_up).  ``name`` (the clinical
    parameter behind ``th_wheel``) is quoted when the wrist cannot reach the rim."""
    L1, L2 = geometry.upper_arm, geometry.forearm
    wx = hub_distance * math.cos(hub_angle) - geometry.pushrim_radius * math.cos(th_wheel)
    wy = hub_distance * math.sin(hub_angle) - geometry.pushrim_radius * math.sin(th_wheel)
    r = math.hypot(wx, wy)
    reach, inner = L1 + L2, abs(L1 - L2)
    deg = math.degrees(th_wheel)
    arm = (f"upper arm {L1:g} m + forearm {L2:g} m; hub at {hub_distance:g} m (hub_distance_m), "
           f"{math.degrees(hub_angle):g} deg (hub_angle_deg); pushrim radius {geometry.pushrim_radius:g} m (pushrim_radius_m)")
    numbers = dict(geometry=geometry, hub_distance=hub_distance, hub_angle=hub_angle, distance=r)
    if r > reach:
        raise UnreachableRimError(
            name, round(deg, 6),
            f"the wrist cannot reach the pushrim: shoulder-to-rim-point distance {r:.4f} m exceeds the "
            f"arm's reach {reach:.4f} m by {1000 * (r - reach):.1f} mm ({arm})", **numbers)
    if r < inner:
        raise UnreachableRimError(
            name, round(deg, 6),
            f"the pushrim point is {r:.4f} m from the shoulder, {1000 * (inner - r):.1f} mm closer than the "
            f"folded arm allows ({inner:.4f} m; {arm})", **numbers)
    phi = math.atan2(wy, wx)
    beta = math.acos(max(-1.0, min(1.0, (L1 * L1 + r * r - L2 * L2) / (2 * L1 * r))))
    for th_up in (phi + beta, phi - beta):
        ex, ey = L1 * math.cos(th_up), L1 * math.sin(th_up)
        th_fore = math.atan2(wy - ey, wx - ex)
        flex = wrap_angle(th_up - th_fore)
        if flex >= 0.0:
            th_up = wrap_angle(th_up)
            return np.array([th_up, th_up - flex, th_wheel])
    raise StrokeParameterError(name, round(deg, 6), "no flexed-elbow solution (arm fully extended)")


def validate_timing(p: StrokeParameters) -> None:
    """Durations and angles that cannot define a three-phase cycle (raises StrokeParameterError)."""
    for name in ("cycle_time_s", "recovery_time_s", "release1_time_s"):
        v = getattr(p, name)
        if v <= 0.0:
            raise StrokeParameterError(name, v, "durations must be positive")
    if p.recovery_time_s > p.cycle_time_s:
        raise StrokeParameterError("recovery_time_s", p.recovery_time_s,
                                   f"must not exceed cycle_time_s = {p.cycle_time_s} (Push would have "
                                   f"negative duration {p.push_time_s:.6g} s)")
    if p.recovery_time_s == p.cycle_time_s and p.contact_angle_deg != p.release_angle_deg:
        raise StrokeParameterError(
            "recovery_time_s", p.recovery_time_s,
            f"equals cycle_time_s, so Push has zero length (instantaneous projection only), which "
            f"requires contact_angle_deg ({p.contact_angle_deg}) = release_angle_deg ({p.release_angle_deg})")
    if p.recovery_time_s < p.cycle_time_s and p.release_angle_deg < p.contact_angle_deg:
        unwrapped = p.release_angle_deg + 360.0 * math.ceil((p.contact_angle_deg - p.release_angle_deg) / 360.0)
        raise StrokeParameterError(
            "release_angle_deg", p.release_angle_deg,
            f"below contact_angle_deg = {p.contact_angle_deg}, so the wheel would turn backwards during Push: the "
            f"model's forward push turns the wheel (and the hand about the hub) from the contact angle up to the "
            f"release angle; if the recorded angles wrapped at +-180 deg, the release angle is {unwrapped:.6g} deg "
            f"(--set release_angle_deg={unwrapped:.6g})")
    if p.release1_time_s >= p.recovery_time_s:
        raise StrokeParameterError("release1_time_s", p.release1_time_s,
                                   f"must be shorter than recovery_time_s = {p.recovery_time_s} "
                                   f"(Release 2 needs a positive duration)")
    if not 0.0 < p.elbow_limit_deg <= 180.0:
        raise StrokeParameterError("elbow_limit_deg", p.elbow_limit_deg, "must lie in (0, 180]")
    if p.hub_distance_m <= 0.0:
        raise StrokeParameterError("hub_distance_m", p.hub_distance_m, "must be positive")
    if p.wheel_speed_deg_s <= 0.0:
        raise StrokeParameterError("wheel_speed_deg_s", p.wheel_speed_deg_s,
                                   "the wheel must turn forward (positive speed)")
    if p.lock_time_s is not None and not 0.0 < p.lock_time_s < p.release1_time_s:
        raise StrokeParameterError("lock_time_s", p.lock_time_s,
                                   f"must lie strictly inside Release 1 (0, {p.release1_time_s}) s")
    if p.lock_margin_deg is not None and not 0.0 <= p.lock_margin_deg < 90.0:
        raise StrokeParameterError("lock_margin_deg", p.lock_margin_deg,
                                   "must lie in [0, 90) degrees (or null: the family's edge is admissible)")
    if p.limit_policy not in LIMIT_POLICIES:
        raise StrokeParameterError("limit_policy", p.limit_policy, f"must be one of {LIMIT_POLICIES}")


def boundary_configurations(p: StrokeParameters, geometry: ArmGeometry,
                            free_deceleration: float) -> BoundaryConfigurations:
    """All boundary configurations and durations of the three-phase stroke (thesis 9.1).

    ``free_deceleration`` (rad/s^2, Eq. 3.1) is used to refuse a wheel that would stop before
    contact."""
    validate_timing(p)
    if geometry.pushrim_radius <= 0.0:
        raise StrokeParameterError("pushrim_radius_m", geometry.pushrim_radius, "must be positive")
    D, th_hub = p.hub_distance_m, math.radians(p.hub_angle_deg)
    release = push_chain_ik(geometry, D, th_hub, math.radians(p.release_angle_deg), name="release_angle_deg")
    contact = push_chain_ik(geometry, D, th_hub, math.radians(p.contact_angle_deg), name="contact_angle_deg")
    lock_gap = math.pi - math.radians(p.elbow_limit_deg)
    th_up_end = math.radians(p.upper_arm_end_deg)
    r1_end = np.array([th_up_end, th_up_end - lock_gap])
    w0 = math.radians(p.wheel_speed_deg_s)
    w_contact = w0 - free_deceleration * p.recovery_time_s
    if w_contact <= 0.0:
        raise StrokeParameterError("wheel_speed_deg_s", p.wheel_speed_deg_s,
                                   f"the coasting wheel would stop before contact (deceleration "
                                   f"{math.degrees(free_deceleration):.2f} deg/s^2 over {p.recovery_time_s} s)")
    return BoundaryConfigurations(release=release, contact=contact, release1_end=r1_end,
                                  release1_time=p.release1_time_s, release2_time=p.release2_time_s,
                                  push_time=p.push_time_s, wheel_speed=w0,
                                  elbow_limit=math.radians(p.elbow_limit_deg), hub_distance=D,
                                  hub_angle=th_hub)
