"""Push periods, stroke cycles and the ten clinical parameters (thesis 3.1.1, 9.1).

Push detection (3.1.1): the wrist centre rides on the pushrim during push, so its distance to
the hub is constant there and larger elsewhere. With ``d`` the wrist-hub distance in the sagittal
plane (lateral offsets between the hub marker and the pushrim drop out), ``d_push`` the push
distance (the pushrim radius if known, else the median of the per-dip minima of ``d``) and a
tolerance band, a *band visit* runs while d <= d_push + ``tolerance`` + ``hysteresis`` (a
non-finite d ends it); its first frame with d <= d_push + ``tolerance`` (the *core*) is the
candidate contact ``c``. A candidate is a push (issue 13: a pass near the rim is not one) when

* it lasts: the visit still holds at frame ``c + m - 1``, ``m = min_push_frames`` (>= 2), so a
  push spans at least m frames from contact to release; else "too short";
* the hand moves about the hub in the wheel's rolling sense: ``phi``, the hand's angle about the
  hub (atan2 of wrist - hub in the planar frame, :func:`hand_angle`), has turned by
  ``rolling_sense * delta > 0`` from frame ``c`` to frame ``c + m - 1``, with ``delta`` the
  difference wrapped to [-pi, pi) (the hand turns far less than half a turn in m frames); else
  "moves against the rolling sense". Only the sign is tested, never the speed: in racing the
  glove strikes the rim and slides, so no wheel speed is taken from the hand. ``rolling_sense``
  +1 is a forward-rolling wheel in the planar frame (e_x backwards, e_y up: counterclockwise).

Both tests are decided at frame ``c + m - 1``, from frames ``c`` .. ``c + m - 1`` only, so a
stream decides them as the frames arrive: :class:`OnlineCycleDetector` emits the contact then
(``m - 1`` frames late) with frame ``c`` and its time. *Contact* is ``c``; *release* is the
last frame of the visit (before d exceeds d_push + ``tolerance`` + ``hysteresis``). A cycle runs
from one contact to the next. Candidates that fail are kept (``PushDetection.rejected``) with the
reason. A visit under way at the first frame is no candidate (its contact is unknown); one still
open at the end is the open contact if it passed both tests, and is not listed otherwise (its
last frame is unknown). Without the hand's angle (``phi`` None: a distance alone) the sense is
not tested. The offline detector and :class:`OnlineCycleDetector` implement the same state
machine and give the same frames.

Clinical parameters per cycle (9.1; the thesis read 8-10 off a plot, these are the algorithms):

1. ``wheel_speed`` -- mean wheel angular speed over the cycle (rad/s); the thesis turns it into
   the Release 1 start speed with the free wheel's constant deceleration (Eq. 3.1) over half a
   cycle, ``wheel_speed_release_eq31`` = mean + deceleration * cycle_time / 2 (on the thesis's
   roller, ROLLER_DECELERATION: 1226.7 deg/s over 0.483 s -> 1244.1 deg/s). The deceleration is
   never assumed: without one stated (:mod:`deceleration`) that form is NaN with a note.
   ``wheel_speed_at_release`` is the measured speed at release;
2. ``hub_distance`` D and 3. ``hub_angle`` -- shoulder -> hub vector at release (length, horizon
   angle);
4. ``cycle_time`` contact to next contact; 5. ``recovery_time`` release to next contact;
6. ``wheel_contact_angle`` / 7. ``wheel_release_angle`` -- horizon angle of the wrist -> hub
   direction at contact / release;
8. ``elbow_limit`` -- the largest elbow angle (Eq. 5.3) in the first half of the recovery: the
   stiff-arm plateau of Release 1;
9. ``release1_upper_arm_angle`` and 10. ``release1_time`` -- Release 1 ends at the first frame
   after that maximum at which the elbow angle has dropped ``ELBOW_DROP`` below the limit (the
   arm is no longer stiff); the upper-arm horizon angle there and the time from release to it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from wheelchair_ros.analysis import deceleration as dec
from wheelchair_ros.analysis.angles import horizon_angle, unwrap
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.results import Result, Status

DEFAULT_TOLERANCE = 0.006     # m above the push distance that still counts as on the pushrim
DEFAULT_HYSTERESIS = 0.002    # m extra before a push ends (no chatter on noise)
ELBOW_DROP = np.deg2rad(5.0)
ROLLER_DECELERATION = np.deg2rad(72.19)   # rad/s^2, the thesis's CompuTrainer roller (3.1.2, Eq. 3.1): a reference
                                          # value for tests, never a default (config/athlete_piston.yaml states it)
STREAM_CYCLE_LIMIT = 4.0      # s: the longest cycle a stream buffers (a longer one is dropped)
DEFAULT_MIN_PUSH_FRAMES = 3   # frames a push spans at least (issue 13; pushes at 70-120 Hz: 4-8)


def estimate_push_distance(d: np.ndarray) -> float:
    """Median of the minima of the dips of ``d`` below halfway between its minimum and median."""
    d = np.asarray(d, float)
    ok = np.isfinite(d)
    lo, med = np.nanmin(d), np.nanmedian(d)
    below = ok & (d < lo + 0.5 * (med - lo))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(np.int8), [0]])))
    minima = [np.nanmin(d[a:b]) for a, b in zip(edges[::2], edges[1::2])]
    return float(np.median(minima))


def hand_angle(wrist: np.ndarray, hub: np.ndarray) -> np.ndarray:
    """``phi``: the hand's angle about the hub, atan2 of wrist - hub (planar points, radians,
    counterclockwise from e_x; the push test uses only its wrapped frame-to-frame differences)."""
    return horizon_angle(np.asarray(hub, float), np.asarray(wrist, float))


def _turn(phi0: float, phi1: float) -> float:
    """phi1 - phi0 wrapped to [-pi, pi) (rad): the turn about the hub between two frames."""
    return (phi1 - phi0 + math.pi) % (2 * math.pi) - math.pi


def _verdict(phi0: float | None, phi1: float | None, m: int, rolling_sense: int) -> str:
    """"" when the hand turned in the rolling sense from the contact to its m-th frame, else why not."""
    if phi0 is None:
        return ""
    turn = _turn(phi0, phi1)
    if rolling_sense * turn > 0:
        return ""
    how = "moves against the rolling sense" if turn else "does not turn about the hub"
    return f"{how} ({math.degrees(turn):+.1f} deg over {m} frames)"


def _too_short(n: int, m: int) -> str:
    return f"too short: {n} frame{'' if n == 1 else 's'} (min {m})"


@dataclass(frozen=True)
class RejectedPush:
    """A push candidate (a band visit that reached the core) that failed a test: its first core
    frame, the last frame of the visit (0-based indices) and why; frozen."""

    first: int
    last: int
    reason: str

    def shown(self, first_frame: int) -> str:
        """``frames A-B: reason`` in capture frame numbers (``first_frame + index``)."""
        return f"frames {self.first + first_frame}-{self.last + first_frame}: {self.reason}"


@dataclass(frozen=True)
class PushDetection(Result):
    """Pushes found by :func:`detect_pushes` (the result shape of :mod:`wheelchair_ros.results`:
    detection has no failure mode, ``message`` counts the pushes and the rejected candidates)."""

    contacts: np.ndarray      # frame indices
    releases: np.ndarray      # frame indices (last frame on the pushrim)
    push_distance: float
    threshold: float
    open_contact: int | None = None   # contact of a push still under way at the end of the trial
    success: bool = True
    status: Status = Status.SUCCESS
    message: str = ""
    rejected: tuple[RejectedPush, ...] = ()   # candidates that failed a test, in frame order
    min_push_frames: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "rejected", tuple(self.rejected))

    def events(self) -> list[tuple[str, int]]:
        """``(kind, frame)`` in the order :class:`OnlineCycleDetector` emits them: a ``cycle`` just
        before every contact after the first, a release after its contact, a last open contact."""
        out: list[tuple[str, int]] = []
        contacts = list(self.contacts) + ([] if self.open_contact is None else [self.open_contact])
        for i, c in enumerate(contacts):
            out += ([("cycle", int(c))] if i else []) + [("contact", int(c))]
            if i < len(self.releases):
                out.append(("release", int(self.releases[i])))
        return out

    def rejected_message(self, first_frame: int) -> str | None:
        """One line listing the rejected candidates in capture frame numbers (None without any)."""
        if not self.rejected:
            return None
        return (f"{len(self.rejected)} push candidate(s) rejected (min_push_frames {self.min_push_frames}): "
                + "; ".join(r.shown(first_frame) for r in self.rejected))


def check_min_push_frames(m) -> int:
    """``m`` as an int, or :class:`AnalysisError` unless it is a whole number >= 2."""
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 2:
        raise AnalysisError(f"min_push_frames must be a whole number >= 2 (a push spans at least two frames), "
                            f"got {m!r}")
    return int(m)


def detect_pushes(d: np.ndarray, *, phi: np.ndarray | None = None, push_distance: float | None = None,
                  tolerance: float = DEFAULT_TOLERANCE, hysteresis: float = DEFAULT_HYSTERESIS,
                  min_push_frames: int = DEFAULT_MIN_PUSH_FRAMES, rolling_sense: int = 1) -> PushDetection:
    """Contact and release frames from the wrist-hub distance ``d`` and the hand's angle about
    the hub ``phi`` (:func:`hand_angle`; None: the sense is not tested), and the rejected
    candidates (see module docstring). ``rolling_sense``: +1 (forward rolling in the planar
    frame) or -1.

    A push already under way in the first frame or still open at the end of the trial is dropped
    (its contact or release is unknown).
    """
    m = check_min_push_frames(min_push_frames)
    if rolling_sense not in (1, -1):
        raise AnalysisError(f"rolling_sense must be +1 or -1 (the wheel's rolling sense in the planar frame), "
                            f"got {rolling_sense!r}")
    d = np.asarray(d, float)
    angle = None if phi is None else np.asarray(phi, float).tolist()
    dp = estimate_push_distance(d) if push_distance is None else float(push_distance)
    enter, leave = dp + tolerance, dp + tolerance + hysteresis
    inside = np.where(np.isfinite(d), d <= leave, False)
    core = np.where(np.isfinite(d), d <= enter, False)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    contacts, releases, rejected, open_contact = [], [], [], None
    for a, b in zip(edges[::2], edges[1::2]):
        hit = np.flatnonzero(core[a:b])
        if not hit.size or a == 0:
            continue
        c = int(a + hit[0])
        if b - c < m:
            if b < len(d):
                rejected.append(RejectedPush(c, int(b - 1), _too_short(int(b - c), m)))
            continue
        why = "" if angle is None else _verdict(angle[c], angle[c + m - 1], m, rolling_sense)
        if why and b < len(d):
            rejected.append(RejectedPush(c, int(b - 1), why))
        elif not why and b < len(d):
            contacts.append(c)
            releases.append(int(b - 1))
        elif not why:
            open_contact = c
    short = sum(r.reason.startswith("too short") for r in rejected)
    message = f"{len(contacts)} push(es) detected (push distance {dp:.4f} m)" + (
        f", one still open from frame index {open_contact} (0-based)" if open_contact is not None else "") + (
        f"; {len(rejected)} candidate(s) rejected ({short} too short, {len(rejected) - short} not in the "
        f"rolling sense)" if rejected else "")
    return PushDetection(np.array(contacts, int), np.array(releases, int), dp, enter, open_contact, message=message,
                         rejected=tuple(rejected), min_push_frames=m)


class OnlineCycleDetector:
    """The push state machine frame by frame: ``step(t, wrist, hub)`` returns a list of events.

    Events are ``("contact", t_contact, frame)`` (emitted when the candidate is confirmed,
    ``min_push_frames - 1`` frames after its contact frame, with that frame's number and time),
    ``("release", t_last_on_rim, frame)`` and ``("cycle", t_contact, frame)`` (a new cycle starts at
    every contact after the first; emitted just before its contact). ``wrist`` and ``hub`` are
    planar (2,) points; ``push_distance`` must be given (the pushrim radius), since a stream cannot
    look ahead to estimate it. Same rule as :func:`detect_pushes`: a non-finite distance ends a
    push like a distance outside the band. ``rejected`` lists the failed candidates as their
    visits end.
    """

    def __init__(self, push_distance: float, tolerance: float = DEFAULT_TOLERANCE,
                 hysteresis: float = DEFAULT_HYSTERESIS, *, min_push_frames: int = DEFAULT_MIN_PUSH_FRAMES,
                 rolling_sense: int = 1) -> None:
        if rolling_sense not in (1, -1):
            raise AnalysisError(f"rolling_sense must be +1 or -1 (the wheel's rolling sense in the planar frame), "
                                f"got {rolling_sense!r}")
        self.enter = push_distance + tolerance
        self.leave = push_distance + tolerance + hysteresis
        self.min_frames = check_min_push_frames(min_push_frames)
        self.rolling_sense = rolling_sense
        self.in_band = False      # d <= leave since the band was entered
        self.partial = False      # the current band visit began in the stream's first frame
        self.first: int | None = None   # the visit's first core frame (the candidate contact)
        self.first_t = float("nan")
        self.first_phi: float | None = None
        self.verdict: str | None = None   # None: undecided; "": a push; else why it was rejected
        self.frame = -1
        self.last_t = float("nan")
        self.contacts = 0
        self.rejected: list[RejectedPush] = []

    def step(self, t: float, wrist: np.ndarray, hub: np.ndarray) -> list[tuple[str, float, int]]:
        """Events of the frame at time ``t`` from the planar wrist and hub points."""
        w, h = np.asarray(wrist, float).tolist(), np.asarray(hub, float).tolist()
        return self.update(t, math.dist(w, h), math.atan2(w[1] - h[1], w[0] - h[0]))

    def update(self, t: float, d: float, phi: float | None = None) -> list[tuple[str, float, int]]:
        """Events of the frame at time ``t`` from the wrist-hub distance ``d`` and the hand's angle
        about the hub ``phi`` (rad; None: the sense is not tested)."""
        self.frame += 1
        events: list[tuple[str, float, int]] = []
        if math.isfinite(d) and d <= self.leave:
            if not self.in_band:
                self.in_band, self.first, self.verdict = True, None, None
                self.partial = self.frame == 0      # under way before the stream began: not a push
            if self.first is None and d <= self.enter and not self.partial:
                self.first, self.first_t, self.first_phi = self.frame, t, phi
            if self.verdict is None and self.first is not None and self.frame - self.first + 1 == self.min_frames:
                self.verdict = _verdict(self.first_phi, phi, self.min_frames, self.rolling_sense)
                if not self.verdict:
                    if self.contacts:
                        events.append(("cycle", self.first_t, self.first))
                    events.append(("contact", self.first_t, self.first))
                    self.contacts += 1
        else:
            if self.in_band and self.first is not None:
                last = self.frame - 1
                if self.verdict == "":
                    events.append(("release", self.last_t, last))
                else:
                    why = self.verdict or _too_short(self.frame - self.first, self.min_frames)
                    self.rejected.append(RejectedPush(self.first, last, why))
            self.in_band = self.partial = False
            self.first = self.verdict = None
        self.last_t = t
        return events


@dataclass(frozen=True)
class CycleParameters:
    """The ten clinical parameters of one cycle (SI; ``as_dict`` adds ``_deg`` forms); frozen."""

    contact_frame: int
    release_frame: int
    next_contact_frame: int
    wheel_speed: float
    wheel_speed_release_eq31: float
    wheel_speed_at_release: float
    hub_distance: float
    hub_angle: float
    cycle_time: float
    recovery_time: float
    wheel_contact_angle: float
    wheel_release_angle: float
    elbow_limit: float
    release1_upper_arm_angle: float
    release1_time: float
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "notes", tuple(self.notes))

    def as_dict(self) -> dict:
        out = {}
        for k, v in vars(self).items():
            if k in ("hub_angle", "wheel_contact_angle", "wheel_release_angle", "elbow_limit",
                     "release1_upper_arm_angle"):
                out[f"{k}_deg"] = float(np.rad2deg(v))
            elif k.startswith("wheel_speed"):
                out[k] = float(v)
                out[f"{k}_deg_s"] = float(np.rad2deg(v))
            elif k == "notes":
                out[k] = list(v)
            else:
                out[k] = v if isinstance(v, int) else float(v)
        return out


def cycle_parameters(contact: int, release: int, next_contact: int, *, rate: float, shoulder: np.ndarray,
                     wrist: np.ndarray, hub: np.ndarray, theta_up: np.ndarray, elbow: np.ndarray,
                     wheel_omega: np.ndarray | None = None,
                     free_wheel_deceleration: dec.FreeWheelDeceleration | None = None) -> CycleParameters:
    """The ten parameters for the cycle [contact, next_contact) from planar trajectories.

    The three frame indices are positional, the rest keyword-only: ``rate`` (Hz);
    ``shoulder``, ``wrist``, ``hub`` are (n, 2) planar points of the whole trial (or of a buffer
    that holds the cycle), ``theta_up`` the upper-arm horizon angle, ``elbow`` the elbow angle
    (Eq. 5.3), ``wheel_omega`` the signed wheel speed (rad/s) or None when no rim marker exists,
    ``free_wheel_deceleration`` the Eq. 3.1 deceleration with its source (None: not stated, the
    Eq. 3.1 form is NaN with a note saying where to state it).
    """
    notes = []
    sh_hub = hub[release] - shoulder[release]
    if wheel_omega is None:
        speed = speed_rel = eq31 = float("nan")
        notes.append("wheel speed unavailable (no rim marker)")
    else:
        speed = float(np.nanmean(np.abs(wheel_omega[contact:next_contact])))
        speed_rel = float(abs(wheel_omega[release]))
        if free_wheel_deceleration is None:
            eq31 = float("nan")
            notes.append(dec.UNAVAILABLE)
        else:
            eq31 = speed + free_wheel_deceleration.value * (next_contact - contact) / rate / 2
            notes.append(free_wheel_deceleration.note)
    half = release + max(1, (next_contact - release) // 2)
    seg = elbow[release:half]
    if not np.isfinite(seg).any():
        notes.append("elbow angle unavailable in the first half of the recovery (unfilled gap): "
                     "parameters 8-10 unavailable")
        peak, limit, r1_end = release, float("nan"), None
    else:
        peak = release + int(np.nanargmax(seg))
        limit = float(elbow[peak])
        after = np.flatnonzero(elbow[peak:next_contact] < limit - ELBOW_DROP)
        if after.size:
            r1_end = peak + int(after[0])
        else:
            r1_end = next_contact - 1
            notes.append("elbow never left its Release 1 plateau; Release 1 taken as the whole recovery")
    return CycleParameters(
        contact_frame=int(contact), release_frame=int(release), next_contact_frame=int(next_contact),
        wheel_speed=speed, wheel_speed_release_eq31=eq31, wheel_speed_at_release=speed_rel,
        hub_distance=float(np.hypot(*sh_hub)), hub_angle=float(np.arctan2(sh_hub[1], sh_hub[0])),
        cycle_time=(next_contact - contact) / rate, recovery_time=(next_contact - release) / rate,
        wheel_contact_angle=float(horizon_angle(wrist[contact], hub[contact])),
        wheel_release_angle=float(horizon_angle(wrist[release], hub[release])),
        elbow_limit=limit,
        release1_upper_arm_angle=float("nan") if r1_end is None else float(theta_up[r1_end]),
        release1_time=float("nan") if r1_end is None else (r1_end - release) / rate, notes=notes)


def inverse_trajectory(cp: CycleParameters, rate: float, theta_up: np.ndarray, theta_fore: np.ndarray,
                       wheel_contact: np.ndarray, wheel_angle: np.ndarray) -> dict[str, np.ndarray | float]:
    """One cycle as the inverse solution (9.3) reads it: time from contact, the horizon angles and
    the wheel angle -- the wheel segment (wrist -> hub) angle up to release, then that angle turned on
    by the rim marker's rotation since release -- with the release time."""
    c, r, n = cp.contact_frame, cp.release_frame, cp.next_contact_frame
    frames = np.arange(c, n + 1)
    seg = unwrap(wheel_contact[c:r + 1])
    wheel = np.concatenate([seg, seg[-1] + (wheel_angle[r + 1:n + 1] - wheel_angle[r])])
    return {"t_s": (frames - c) / rate, "upper_arm": theta_up[frames], "forearm": theta_fore[frames],
            "wheel": wheel, "release_time_s": (r - c) / rate}



class CycleCollector:
    """Explicit state of the streaming cycle bookkeeping: frame-indexed rows, the open contact and
    release, and the clinical parameters when the next contact closes a cycle.

    ``add`` takes one row per frame (frames counted from 0). Each row holds shoulder, wrist and
    hub (planar points), upper-arm horizon angle, elbow angle and the wheel rate; rates arrive
    ``rate_lag`` frames late (1 for central differences, 0 for backward ones), so they are shifted
    back by that before :func:`cycle_parameters` reads them. Contacts arrive up to ``delay``
    frames after their frame (``min_push_frames - 1``: :class:`OnlineCycleDetector` confirms a push
    then), so the rows are kept from the contact frame on. A cycle longer than ``max_frames`` is
    dropped. ``free_wheel_deceleration``: as for :func:`cycle_parameters`.
    """

    def __init__(self, rate: float, max_frames: int, rate_lag: int = 1, delay: int = 0,
                 free_wheel_deceleration: dec.FreeWheelDeceleration | None = None):
        self.rate, self.max_frames, self.rate_lag = rate, max_frames, rate_lag
        self.free_wheel_deceleration = free_wheel_deceleration
        self._rows: deque[tuple] = deque(maxlen=max_frames + delay + 1)
        self.frame = -1                      # frame index of the last row
        self._contact: int | None = None
        self._release: int | None = None

    def add(self, row: tuple, events: list) -> CycleParameters | None:
        """Append this frame's row; handle its ``(kind, t, frame)`` events; return a closed cycle."""
        self.frame += 1
        self._rows.append(row)
        cycle = None
        for kind, _, f in events:
            if kind == "release":
                self._release = f
            elif kind == "contact":
                if self._contact is not None and self._release is not None and f - self._contact <= self.max_frames:
                    cycle = self._close(f)
                self._contact, self._release = f, None
        return cycle

    def _close(self, next_contact: int) -> CycleParameters:
        base = self.frame - (len(self._rows) - 1)          # frame index of the first row
        rows = list(self._rows)[self._contact - base:next_contact - base + 1]
        cols = list(zip(*rows))
        sh, wr, hub = (np.array(c) for c in cols[:3])
        th_up, elbow = np.array(cols[3]), np.array(cols[4])
        omega = np.array(cols[5])
        if self.rate_lag:
            omega[:-self.rate_lag] = omega[self.rate_lag:]
            omega[-self.rate_lag:] = np.nan
        has_wheel = np.isfinite(omega).any()
        c, r, n = 0, self._release - self._contact, next_contact - self._contact
        cp = cycle_parameters(c, r, n, rate=self.rate, shoulder=sh, wrist=wr, hub=hub, theta_up=th_up, elbow=elbow,
                              wheel_omega=omega if has_wheel else None,
                              free_wheel_deceleration=self.free_wheel_deceleration)
        return replace(cp, contact_frame=self._contact, release_frame=self._release, next_contact_frame=next_contact)
