"""The ten clinical stroke parameters of thesis 9.1, one type and one converter from a cycle.

:func:`clinical_parameters` turns a detected cycle (:class:`~wheelchair_ros.analysis.cycles.CycleParameters`)
into :class:`ClinicalParameters`: SI units (rad, rad/s, m, s), the field names of the message
``wheelchair_msgs/StrokeParameters``. ``analyze``, the kinematics node's ``cycles`` topic and the
stroke solver's ``solve_last_cycle`` all go through it, so they give the solver the same numbers
for the same cycle; :meth:`ClinicalParameters.to_stroke_parameters` gives the solver's degree form.

Parameter 1 is the wheel speed at the start of Release 1 (9.1). Two definitions, chosen by name:

* ``"eq31"`` (the default, as the thesis does it): the cycle's mean wheel speed advanced by the
  free wheel's constant deceleration (3.1.2, Eq. 3.1) over half a cycle, mean + a * cycle_time / 2.
  On the thesis's roller (a = 72.19 deg/s^2) Piston Cycle 1 gives 1226.7 deg/s over 0.483 s ->
  1244.1 deg/s. ``a`` is never assumed: it comes from an option, the trial or the athlete/chair file
  (:mod:`~wheelchair_ros.analysis.deceleration`); without one this form is NaN and the notes say
  where to give it.
* ``"at_release"``: the wheel speed measured at the release frame (one noisy sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from wheelchair_ros.analysis.cycles import CycleParameters

WHEEL_SPEED_DEFINITIONS = ("eq31", "at_release")
DEFAULT_WHEEL_SPEED = "eq31"
WHEEL_SPEED_MEANING = {"eq31": "the cycle's mean speed plus the free-wheel deceleration (Eq. 3.1) over half a cycle",
                       "at_release": "the speed measured at pushrim release"}


def check_wheel_speed_definition(name: str) -> str:
    """``name`` if it is one of :data:`WHEEL_SPEED_DEFINITIONS`, else ValueError naming the choices."""
    if name not in WHEEL_SPEED_DEFINITIONS:
        raise ValueError(f"wheel speed definition {name!r}: choose one of {', '.join(WHEEL_SPEED_DEFINITIONS)}")
    return name


@dataclass(frozen=True)
class ClinicalParameters:
    """The ten clinical parameters of one stroke (thesis 9.1), SI, named as in StrokeParameters.msg.

    ``wheel_speed_definition`` is one of :data:`WHEEL_SPEED_DEFINITIONS`; ``notes`` say how
    parameters were obtained and which are unavailable (NaN).
    """

    wheel_speed: float            # 1) wheel speed at the start of Release 1 [rad/s]
    hub_distance: float           # 2) shoulder-hub distance D [m]
    hub_angle: float              # 3) horizon angle of shoulder -> hub [rad]
    cycle_time: float             # 4) contact to next contact [s]
    recovery_time: float          # 5) release to next contact [s]
    wheel_contact_angle: float    # 6) wheel segment horizon angle at pushrim contact [rad]
    wheel_release_angle: float    # 7) wheel segment horizon angle at pushrim release [rad]
    elbow_limit: float            # 8) maximal elbow angle in Release 1 [rad]
    upper_arm_end_angle: float    # 9) upper-arm horizon angle at the end of Release 1 [rad]
    release1_time: float          # 10) Release 1 time t1 [s]
    wheel_speed_definition: str = DEFAULT_WHEEL_SPEED
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_wheel_speed_definition(self.wheel_speed_definition)

    @classmethod
    def from_si(cls, values, *, wheel_speed_definition: str = DEFAULT_WHEEL_SPEED,
                notes: tuple[str, ...] = ()) -> ClinicalParameters:
        """From a mapping of the ten SI values by :data:`FIELDS` name (e.g. a message's fields)."""
        return cls(**{name: float(values[name]) for name in FIELDS},
                   wheel_speed_definition=wheel_speed_definition, notes=tuple(notes))

    def to_stroke_parameters(self, **solver_options):
        """The stroke solver's :class:`wheelchair_ros.model.clinical.StrokeParameters` (degrees);
        ``solver_options`` (``system``, ``lock_time_s``, ``limit_policy``, ...) pass through."""
        from wheelchair_ros.model.clinical import StrokeParameters

        deg = math.degrees
        return StrokeParameters(
            wheel_speed_deg_s=deg(self.wheel_speed), hub_distance_m=self.hub_distance,
            hub_angle_deg=deg(self.hub_angle), cycle_time_s=self.cycle_time, recovery_time_s=self.recovery_time,
            contact_angle_deg=deg(self.wheel_contact_angle), release_angle_deg=deg(self.wheel_release_angle),
            elbow_limit_deg=deg(self.elbow_limit), upper_arm_end_deg=deg(self.upper_arm_end_angle),
            release1_time_s=self.release1_time, **solver_options)

    def as_dict(self) -> dict:
        """SI values, with ``_deg`` copies of the angles and a ``_deg_s`` copy of the wheel speed."""
        out: dict = {}
        for name in FIELDS:
            value = getattr(self, name)
            out[name] = value
            if name == "wheel_speed":
                out["wheel_speed_deg_s"] = math.degrees(value)
            elif name in _ANGLES:
                out[f"{name}_deg"] = math.degrees(value)
        out["wheel_speed_definition"] = self.wheel_speed_definition
        out["notes"] = list(self.notes)
        return out


FIELDS = tuple(f.name for f in fields(ClinicalParameters) if f.name not in ("wheel_speed_definition", "notes"))
_ANGLES = ("hub_angle", "wheel_contact_angle", "wheel_release_angle", "elbow_limit", "upper_arm_end_angle")


def clinical_parameters(cycle: CycleParameters, *, wheel_speed: str = DEFAULT_WHEEL_SPEED) -> ClinicalParameters:
    """The ten clinical parameters (thesis 9.1) of a detected cycle; ``wheel_speed`` names the
    definition of parameter 1 (see the module docstring). An unknown name raises ValueError."""
    if check_wheel_speed_definition(wheel_speed) == "eq31":
        speed = cycle.wheel_speed_release_eq31
    else:
        speed = cycle.wheel_speed_at_release
    note = (f"wheel_speed ({wheel_speed}): {WHEEL_SPEED_MEANING[wheel_speed]}; the mean over the cycle is "
            f"{cycle.wheel_speed:.6g} rad/s ({math.degrees(cycle.wheel_speed):.1f} deg/s)")
    values = {"wheel_speed": speed, "hub_distance": cycle.hub_distance, "hub_angle": cycle.hub_angle,
              "cycle_time": cycle.cycle_time, "recovery_time": cycle.recovery_time,
              "wheel_contact_angle": cycle.wheel_contact_angle, "wheel_release_angle": cycle.wheel_release_angle,
              "elbow_limit": cycle.elbow_limit, "upper_arm_end_angle": cycle.release1_upper_arm_angle,
              "release1_time": cycle.release1_time}
    return ClinicalParameters.from_si(values, wheel_speed_definition=wheel_speed, notes=(*cycle.notes, note))
