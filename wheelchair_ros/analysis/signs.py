"""The planar frame's sign convention, and the check that a trial keeps it (thesis 5.2, Eq. 5.2).

**Convention.** A marker set's ``horizon_reference`` is the lab direction that horizon angle 0
points along, and it points BACKWARDS: opposite to the direction the athlete faces. Eq. 5.2
measures horizon angles from the lab's -x axis with the athlete facing +x. With e_y up and e_x
backwards, a forward-rolling wheel turns counterclockwise in the planar frame: the wheel angle
increases (positive wheel speed, rolling sense +1) and during a push the hand's angle about the
hub increases with it (Piston Cycle 1, 9.1: the wheel segment's angle goes from 37.7 deg at
contact to 47.3 deg at release). The synthetic generator keeps it (its truth wheel speed is
positive with horizon_reference [-1, 0, 0]).

**Why check.** A ``horizon_reference`` along the facing direction mirrors the frame: every
horizon angle theta becomes 180 deg - theta and every turn changes sign. A forward-rolling wheel
then has a negative speed and a recorded cycle a negative distance and cost. Nothing else in the
chain fails, so the check decides from what a trial shows whether its wheel rolls forward in the
planar frame:

* the wheel (rim marker): the sign of its mean speed, when at least :data:`MIN_WHEEL_SPEED`
  (:func:`wheel_sense`);
* the chair's forward axis in the lab (from chair markers): the athlete faces along it, so it
  must point along -e_x (when within :data:`MIN_FORWARD_ALIGNMENT` of the plane's horizontal);
* the hub's travel in the lab (overground): a chair propelled forward travels along -e_x, when it
  travels at least :data:`MIN_TRAVEL` along e_x.

The frame's forward direction comes from the chair axis when given, else from the hub's travel.
:func:`rolling_sense` combines the evidence; :func:`check_rolling_sense` raises
:class:`RollingSenseError` naming ``horizon_reference``, the marker-set file and the value to set
when (a) the forward direction points along e_x (the reference points the way the athlete
faces), (b) the wheel turns clockwise and nothing says which way is forward (the likely cause is
the same reference), or (c) the wheel turns clockwise while the reference agrees with the chair's
forward axis (the wheel turns against the chair's forward direction: the chair rolled backwards
or its forward axis is reversed). Offline (:func:`pipeline.analyze`) the evidence is the whole
trial's; live and in the causal twin it is what the stream has seen every :data:`DECISION_TIME`
(:class:`StreamCheck`): the mean wheel speed since the start and the hub's travel since its
first sample, reported once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.results import Result, Status

MIN_WHEEL_SPEED = 0.5        # rad/s (29 deg/s): a slower mean says nothing about the rolling sense
MIN_TRAVEL = 0.25            # m along e_x: a roller's hub sways by centimetres, a propelled chair moves metres
MIN_FORWARD_ALIGNMENT = 0.5  # |cos| between the chair's forward axis and e_x (60 deg): else no vote
DECISION_TIME = 1.0          # s: a stream is judged every this long (about two cycles) until a vote decides


class RollingSenseError(AnalysisError):
    """The trial's wheel does not roll forward in the planar frame (see module docstring)."""


@dataclass(frozen=True)
class RollingSense(Result):
    """The decision: ``sense`` +1 (the convention holds), -1 (it does not: ``message`` says why and
    what to set) or 0 (no evidence); ``wheel`` and ``frame`` are the two votes (+1, -1 or 0),
    ``evidence`` one line per vote."""

    sense: int
    wheel: int
    frame: int
    evidence: tuple[str, ...]
    success: bool
    status: Status
    message: str


def wheel_sense(omega: np.ndarray | None) -> int:
    """+1 / -1: the sign of the mean of the finite wheel speeds ``omega`` (rad/s); 0 when there are
    none or their mean is below :data:`MIN_WHEEL_SPEED` in size."""
    if omega is None:
        return 0
    w = np.asarray(omega, float)
    w = w[np.isfinite(w)]
    if not w.size:
        return 0
    return _mean_sense(float(w.mean()))


def _mean_sense(mean: float) -> int:
    return 0 if abs(mean) < MIN_WHEEL_SPEED else (1 if mean > 0 else -1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def forward_along_e_x(forward: np.ndarray, e_x: np.ndarray) -> float:
    """Median over frames of the cosine between the chair's forward axis and e_x ((3,) or (n, 3)
    each; NaN frames skipped; NaN when none is finite)."""
    c = np.sum(_unit(np.asarray(forward, float)) * np.asarray(e_x, float), axis=-1)
    c = np.atleast_1d(c)
    return float(np.median(c[np.isfinite(c)])) if np.isfinite(c).any() else math.nan


def travel_along_e_x(hub: np.ndarray, e_x: np.ndarray) -> float:
    """The hub's displacement (m) along e_x from its first to its last finite sample (lab (n, 3);
    ``e_x`` (n, 3) or (3,), taken at that last sample; frames without a plane are skipped); 0 with
    fewer than two samples."""
    hub = np.asarray(hub, float)
    e = np.broadcast_to(np.asarray(e_x, float), hub.shape)
    ok = np.flatnonzero(np.isfinite(hub).all(axis=1) & np.isfinite(e).all(axis=1))
    if ok.size < 2:
        return 0.0
    return float((hub[ok[-1]] - hub[ok[0]]) @ e[ok[-1]])


def _fix(markers) -> str:
    ref = tuple(float(x) for x in markers.horizon_reference)
    where = markers.source or "the marker set"
    flipped = [0.0 - x for x in ref]
    return (f"horizon_reference {list(ref)} in {where} must point backwards, opposite to the direction the "
            f"athlete faces (Eq. 5.2: lab -x for an athlete facing +x; docs/modelling-choices.md#planar-frame): "
            f"set it to {flipped}")


def rolling_sense(markers, *, wheel: int = 0, forward_cos: float = math.nan, travel: float = 0.0) -> RollingSense:
    """Combine the votes (module docstring): ``wheel`` the wheel's rolling sense (:func:`wheel_sense`),
    ``forward_cos`` the chair's forward axis against e_x (:func:`forward_along_e_x`), ``travel`` the
    hub's travel along e_x (:func:`travel_along_e_x`). ``markers`` (the marker set) is named in the
    message."""
    evidence = []
    if wheel:
        evidence.append(f"the wheel turns {'counter' if wheel > 0 else ''}clockwise in the planar frame")
    frame = 0
    if math.isfinite(forward_cos) and abs(forward_cos) >= MIN_FORWARD_ALIGNMENT:
        frame = -1 if forward_cos > 0 else 1
        evidence.append(f"the chair's forward axis points {'along' if forward_cos > 0 else 'against'} e_x "
                        f"(cos {forward_cos:+.2f})")
    elif abs(travel) >= MIN_TRAVEL:
        frame = -1 if travel > 0 else 1
        evidence.append(f"the hub travelled {travel:+.2f} m along e_x")
    text = "; ".join(evidence)
    if frame < 0:
        message = f"{text}: e_x, so horizon_reference, points the way the athlete faces; {_fix(markers)}"
    elif wheel < 0 and frame > 0:
        message = (f"{text}: the wheel turns against the chair's forward direction although horizon_reference "
                   f"agrees with it; the chair rolled backwards, or the chair markers give a reversed forward axis "
                   f"(a forward-rolling wheel turns counterclockwise, Eq. 5.2)")
    elif wheel < 0:
        message = (f"{text}: a forward-rolling wheel turns counterclockwise when horizon_reference points "
                   f"backwards; most likely {_fix(markers)} (or the chair rolled backwards over the whole trial)")
    else:
        sense = 1 if (wheel or frame) else 0
        return RollingSense(sense, wheel, frame, tuple(evidence), True, Status.SUCCESS,
                            f"rolling sense +1: {text}" if sense else "rolling sense undecided (no wheel speed, "
                            "chair axis or hub travel)")
    return RollingSense(-1, wheel, frame, tuple(evidence), False, Status.INVALID_INPUT, message)


def check_rolling_sense(markers, **votes) -> RollingSense:
    """:func:`rolling_sense`, raising :class:`RollingSenseError` with its message when the sense is -1."""
    result = rolling_sense(markers, **votes)
    if result.sense < 0:
        raise RollingSenseError(result.message)
    return result


class StreamCheck:
    """The check on a stream, causal and cheap: every frame adds the wheel speed the stream has
    (:meth:`add`, a sum and a count) and, until one is seen, the first finite lab hub
    (:meth:`hub`); every :data:`DECISION_TIME` of frames (:meth:`due`) the votes so far are judged
    (:meth:`decide`: the mean wheel speed since the start, the hub's travel since its first
    sample) until one gives evidence. Not tied to cycles: with the convention broken the push
    detector, which tests the hand's turn in the rolling sense +1, finds no push at all."""

    def __init__(self, markers, rate: float) -> None:
        self.markers = markers
        self.window = max(2, int(round(DECISION_TIME * rate)))
        self.frames = 0
        self.total = 0.0
        self.count = 0
        self.first_hub: np.ndarray | None = None
        self.result: RollingSense | None = None

    def add(self, omega: float) -> bool:
        """One frame's wheel speed (rad/s; NaN: none); True when a decision is due at this frame."""
        self.frames += 1
        if math.isfinite(omega):
            self.total += omega
            self.count += 1
        return not (self.result is not None and self.result.sense) and self.frames % self.window == 0

    def hub(self, lab: np.ndarray) -> None:
        if self.first_hub is None and np.isfinite(lab).all():
            self.first_hub = np.array(lab, float)

    def decide(self, hub_lab: np.ndarray, e_x: np.ndarray) -> str | None:
        """Judge the votes with this frame's lab hub and e_x; the problem's message, or None."""
        wheel = _mean_sense(self.total / self.count if self.count else 0.0)
        travel = 0.0
        if self.first_hub is not None and np.isfinite(hub_lab).all() and np.isfinite(e_x).all():
            travel = float((np.asarray(hub_lab, float) - self.first_hub) @ np.asarray(e_x, float))
        self.result = rolling_sense(self.markers, wheel=wheel, travel=travel)
        return None if self.result.success else self.result.message


def stream_problem(markers, rate: float, omega_seen: np.ndarray, hub_lab: np.ndarray, e_x: np.ndarray) -> str | None:
    """:class:`StreamCheck` over whole arrays (the causal twin): ``omega_seen`` (n,) the wheel speed
    the stream has at each frame (rates arrive ``lag`` frames late: shift them), ``hub_lab`` and
    ``e_x`` (n, 3) per frame. The problem's message, or None."""
    check = StreamCheck(markers, rate)
    hubs = np.flatnonzero(np.isfinite(hub_lab).all(axis=1))
    for k, omega in enumerate(np.asarray(omega_seen, float).tolist()):
        due = check.add(omega)
        if check.first_hub is None and hubs.size and hubs[0] <= k:
            check.hub(hub_lab[hubs[0]])
        if due:
            problem = check.decide(hub_lab[k], e_x[k])
            if problem or check.result.sense:
                return problem
    return None
