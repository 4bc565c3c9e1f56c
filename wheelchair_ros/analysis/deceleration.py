"""Where the free-wheel deceleration of clinical parameter 1 comes from (thesis 3.1.2, Eq. 3.1; 9.1).

Parameter 1 in the thesis's form (``eq31``) advances the cycle's mean wheel speed by the coasting
wheel's constant deceleration over half a cycle. The thesis's value, 72.19 deg/s^2
(:data:`~wheelchair_ros.analysis.cycles.ROLLER_DECELERATION`), belongs to its CompuTrainer roller;
an overground trial or another roller has its own. So the value is never assumed. It is taken, in
this order, from

1. an option: ``analyze --set free_wheel_deceleration_deg_s2=X`` (origin ``"option"``);
2. the trial: ``Trial.meta["free_wheel_deceleration_deg_s2"]``; of the readers only the project's CSV
   states it, as a comment line ``# free_wheel_deceleration_deg_s2: X`` (origin ``"trial"``);
3. the athlete/chair file: ``wheel.free_wheel_deceleration_deg_s2``, the key the model reads too
   (``config/athlete_piston.yaml``, the thesis's roller, states 72.19; origin ``"athlete"``).

Without any of them the ``eq31`` form is unavailable (NaN) and its note says where to give it
(:data:`UNAVAILABLE`); ``at_release`` needs no deceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wheelchair_ros.analysis.errors import AnalysisError

KEY = "free_wheel_deceleration_deg_s2"
ORIGINS = ("option", "trial", "athlete")      # precedence, first wins
UNAVAILABLE = (f"wheel speed at Release 1 start by Eq. 3.1 (eq31) unavailable: no free-wheel deceleration given; "
               f"state wheel.{KEY} in the athlete/chair file (--athlete), a '# {KEY}: X' line in the trial, "
               f"or --set {KEY}=X (deg/s^2; the thesis's CompuTrainer roller: 72.19)")


@dataclass(frozen=True)
class FreeWheelDeceleration:
    """A stated free-wheel deceleration: ``value`` (rad/s^2, finite, >= 0), ``source`` (where it was
    stated, for the notes) and ``origin`` (one of :data:`ORIGINS`)."""

    value: float
    source: str
    origin: str

    def __post_init__(self) -> None:
        if self.origin not in ORIGINS:
            raise ValueError(f"origin {self.origin!r}: choose one of {', '.join(ORIGINS)}")
        if not (math.isfinite(self.value) and self.value >= 0.0):
            raise AnalysisError(f"{self.source}: {KEY} must be a finite deceleration >= 0 deg/s^2, got "
                                f"{math.degrees(self.value)!r}")

    @classmethod
    def from_text(cls, text, *, source: str, origin: str) -> FreeWheelDeceleration:
        """From a value in deg/s^2 as stated (a number or its text); a non-number raises
        :class:`AnalysisError` naming ``source``."""
        try:
            deg = float(text)
        except (TypeError, ValueError):
            raise AnalysisError(f"{source}: {KEY} must be a number (deg/s^2), got {text!r}") from None
        return cls(math.radians(deg), source, origin)

    @property
    def note(self) -> str:
        return f"Eq. 3.1 free-wheel deceleration {math.degrees(self.value):.2f} deg/s^2 from {self.source}"


def from_trial(trial) -> FreeWheelDeceleration | None:
    """The trial's own value (``trial.meta[KEY]``), or None."""
    if KEY not in trial.meta:
        return None
    return FreeWheelDeceleration.from_text(trial.meta[KEY], source=f"{trial.source or 'the trial'} ({KEY})",
                                           origin="trial")


def resolve(trial, given: FreeWheelDeceleration | None) -> FreeWheelDeceleration | None:
    """The deceleration for ``trial``: ``given`` when it is an option, else the trial's, else
    ``given`` (the athlete/chair file's), else None (see module docstring)."""
    if given is not None and given.origin == "option":
        return given
    return from_trial(trial) or given
