"""Marker jumps and label swaps: cut out before gap filling, frame by frame, live and offline alike.

**The jump rule.** A marker cannot move faster than the fastest point of the athlete-chair system.
A sample of marker *k* at frame *f* is a *jump* when it lies farther from *k*'s last accepted
sample (frame *f_a*) than

    bound(f - f_a) = max_marker_speed * (f - f_a) / rate + jump_floor,

i.e. when the step implies a speed above ``max_marker_speed`` (m/s) once the noise floor
``jump_floor`` (m) is taken off. The bound grows with the frames elapsed, so a marker seen again
after an occlusion may have moved as far as it could have. ``max_marker_speed`` = 15 m/s is about
twice the fastest marker measured in the Kinetics Toolkit racing trial (7.2 m/s, a glove marker at
contact; ``test/data/ktk``) and nearly three times the thesis's fastest point, the pushrim at
Piston Cycle 1's release (1244 deg/s, thesis 9.1; 4.0 m/s at the 0.186 m pushrim, 5.4 m/s at the
synthetic rim marker's 0.25 m). An overground trial at racing speed, where the chair's own speed
adds to the hand's, needs a higher value. ``jump_floor`` = 10 mm is four times the RMS distance
between two samples of a still marker with 1 mm noise per coordinate (sqrt(6) mm), and keeps the
rule from firing on noise at high frame rates. The filter band says the same (Bernstein's
inequality, |x'| <= 2 pi B max|x|): a motion inside the 8-14 Hz cutoffs of thesis 3.2.1 with a
hand's +-0.25 m excursion about its mean moves at most 2 pi * 10 Hz * 0.25 m = 16 m/s; a sample
beyond the bound is not part of such a motion.

**Coming back.** After a jump the marker is *cut*: its samples are taken out (treated as missing)
until one comes back, that is until a sample lies within ``bound`` of the last accepted one (the
bound growing with the frames since then) *and* closer to it than to the last cut sample (it left
the track it jumped onto). A cut that has not come back after ``new_track_frames`` frames ends:
the current sample starts a new track, and the report says so. The last accepted sample is not
extrapolated, so a marker that keeps moving fast while cut may come back only as a new track.

**Swaps.** A cut sample of marker *i* that lies within ``swap_distance`` of another marker *j* --
*j*'s sample of the same frame if accepted, else *j*'s last accepted sample (*j* missing or cut
itself, as in a two-way swap) -- means *i* carried *j*'s track: the cut is a *swap* from that frame
on. Nothing is filled across a swap: a swapped marker's frames are marked ``no_fill`` until it
comes back, so the gap filler leaves them, and the gap they run into, open
(:func:`~wheelchair_ros.analysis.gaps.fill_gaps`, :func:`~wheelchair_ros.analysis.gaps.fill_gaps_causal`,
:class:`~wheelchair_ros.analysis.gaps.StreamingGapFiller`). Other jumps are ordinary gaps, filled
and reported like occlusions. The reference of *j* is not extrapolated: a swap between markers
moving faster than ``swap_distance * rate`` (6 m/s at 120 Hz) is reported as a jump.

Offline the report goes into ``report.yaml`` (``jumps_and_swaps``, capture frame numbers) and
one message per jump or swap. The rule is causal: :class:`JumpStream` decides frame by frame,
and :func:`find_jumps` (offline) runs it over a trial, so the live chain and both offline chains
cut the same samples. A frame
with no marker cut and no step beyond the bound (nearly every frame) is checked by one compiled
kernel (:func:`accept_common`, the same arithmetic as the numpy form it stands before).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.results import Result, Status

RETURNED, NEW_TRACK, AT_END = "returned", "new track", "still cut at the end"


@dataclass(frozen=True, kw_only=True)
class JumpOptions:
    """The jump and swap rule's parameters (see module docstring)."""

    max_marker_speed: float = 15.0    # m/s
    jump_floor: float = 0.010         # m
    swap_distance: float = 0.050      # m
    new_track_frames: int = 60        # frames a cut may last before the sample starts a new track

    def __post_init__(self) -> None:
        for name in ("max_marker_speed", "jump_floor", "swap_distance", "new_track_frames"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise AnalysisError(f"jump option {name} must be positive, got {value!r}")


@dataclass(frozen=True)
class Cut:
    """One run of cut samples of one marker (0-based frames ``first``..``last``, both cut)."""

    marker: str
    kind: str            # "jump" or "swap"
    first: int
    last: int
    step: float          # m: the step from the last accepted sample that opened the cut
    other: str | None    # a swap: the marker whose track this one carried
    ended: str           # RETURNED, NEW_TRACK or AT_END
    resumed: int | None  # the frame accepted again (back or a new track); None: still cut at the end

    def describe(self, first_frame: int) -> str:
        frames = f"frame {self.first + first_frame}" if self.first == self.last else \
            f"frames {self.first + first_frame}-{self.last + first_frame}"
        what = (f"carried {self.other}'s track (label swap), step {1000 * self.step:.0f} mm; not filled across"
                if self.kind == "swap" else f"jumped {1000 * self.step:.0f} mm; cut out and treated as a gap")
        end = {RETURNED: "", AT_END: "; still cut at the end of the trial",
               NEW_TRACK: f"; did not come back within the limit: a new track starts at frame "
                          f"{(self.resumed or 0) + first_frame}"}[self.ended]
        return f"{self.marker} {frames}: {what}{end}"


@dataclass(frozen=True)
class JumpReport(Result):
    """Jumps and swaps found (see module docstring). Cutting has no failure mode: ``success`` is
    True and ``message`` counts them. ``cut`` (n, m) marks the samples taken out, ``no_fill`` (n, m)
    the frames the gap filler must leave open (a swap)."""

    jumps: tuple[Cut, ...]
    swaps: tuple[Cut, ...]
    cut: np.ndarray
    no_fill: np.ndarray
    first_frame: int
    options: JumpOptions
    success: bool = True
    status: Status = Status.SUCCESS
    message: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.message:
            object.__setattr__(self, "message", f"{len(self.jumps)} marker jump(s) and {len(self.swaps)} label "
                                                f"swap(s) cut out")

    @property
    def messages(self) -> tuple[str, ...]:
        """One line per jump and swap, in capture frame numbers."""
        return tuple(c.describe(self.first_frame) for c in sorted(self.jumps + self.swaps, key=lambda c: c.first))

    def cut_out(self, trial: Trial) -> Trial:
        """``trial`` with the cut samples missing."""
        return trial.with_positions(np.where(self.cut[..., None], np.nan, trial.positions), trial.valid & ~self.cut)

    def as_dict(self) -> dict:
        o = self.options
        entry = lambda c: {"marker": c.marker, "first_frame": c.first + self.first_frame,  # noqa: E731
                           "last_frame": c.last + self.first_frame, "step_mm": round(1000 * c.step, 1),
                           **({"carried": c.other} if c.kind == "swap" else {}), "ended": c.ended,
                           "resumed_frame": None if c.resumed is None else c.resumed + self.first_frame}
        return {"rule": f"a sample farther from the marker's last accepted sample than "
                        f"{o.max_marker_speed:g} m/s times the elapsed time plus {1000 * o.jump_floor:g} mm is "
                        f"cut; a cut sample within {1000 * o.swap_distance:g} mm of another marker is a swap "
                        f"(never filled); a cut not back after {o.new_track_frames} frames starts a new track",
                "max_marker_speed_m_s": o.max_marker_speed, "jump_floor_mm": 1000 * o.jump_floor,
                "swap_distance_mm": 1000 * o.swap_distance, "new_track_frames": o.new_track_frames,
                "jumps": [entry(c) for c in self.jumps], "swaps": [entry(c) for c in self.swaps],
                "frame_numbering": "capture frame numbers (first_frame based)"}


@njit(cache=True)
def accept_common(x, valid, last, last_frame, frame, per_frame, floor, ok) -> bool:
    """The common frame of :meth:`JumpStream.step`: if no measured sample of ``x`` (m, 3) lies
    farther than ``per_frame * (frame - last_frame) + floor`` from ``last``, accept them all
    (``last`` and ``last_frame`` updated in place, ``ok`` (m,) set to the measured ones) and return
    True; otherwise return False and leave ``last`` and ``last_frame`` as they were (``ok`` is then
    partly written: :meth:`JumpStream.step` recomputes it)."""
    m = x.shape[0]
    for i in range(m):
        ok[i] = valid[i] and math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
        if ok[i] and last_frame[i] >= 0:
            d0, d1, d2 = x[i, 0] - last[i, 0], x[i, 1] - last[i, 1], x[i, 2] - last[i, 2]
            if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > per_frame * (frame - last_frame[i]) + floor:
                return False
    for i in range(m):
        if ok[i]:
            last[i, 0], last[i, 1], last[i, 2] = x[i, 0], x[i, 1], x[i, 2]
            last_frame[i] = frame
    return True


def compile_jump_check() -> None:
    """Compile (or load from numba's cache) :func:`accept_common` for frames held in writable arrays
    and read-only ones straight from a message buffer."""
    readonly = np.zeros((2, 3))
    readonly.flags.writeable = False
    for x in (np.zeros((2, 3)), readonly):
        accept_common(x, np.ones(2, dtype=np.bool_), np.zeros((2, 3)), np.full(2, -1, dtype=np.int64), 0, 0.1,
                      0.01, np.empty(2, dtype=np.bool_))


class JumpStream:
    """The jump and swap rule frame by frame, with explicit state (see module docstring).

    ``step(frame, valid)`` with (m, 3) positions and (m,) validity returns ``(valid, no_fill)``:
    the validity with this frame's cut samples removed, and the markers the gap filler must not
    fill in this frame (a swap under way). ``cuts`` lists the runs closed so far; :meth:`report`
    closes the open ones. ``record=False`` (a live stream) keeps no per-frame masks, so memory does
    not grow with the frames cut; :meth:`report` needs them.
    """

    def __init__(self, labels: tuple[str, ...], rate: float, *, options: JumpOptions = JumpOptions(),
                 record: bool = True) -> None:
        m = len(labels)
        self.labels, self.options, self.record = tuple(labels), options, record
        self._per_frame = options.max_marker_speed / float(rate)
        self.frame = -1
        self.last = np.full((m, 3), np.nan)           # last accepted sample
        self.last_frame = np.full(m, -1, dtype=np.int64)   # its frame (-1: none yet)
        self.track = np.full((m, 3), np.nan)          # last cut sample of an open cut
        self.cut_first = np.full(m, -1)               # first frame of the open cut (-1: not cut)
        self.cut_last = np.full(m, -1)
        self.cut_step = np.zeros(m)
        self.swap_with = np.full(m, -1)               # the other marker of an open swap
        self._open = False                            # some marker is cut
        self._none = np.zeros(m, dtype=bool)          # no_fill of a frame without swaps (read-only, shared)
        self._none.flags.writeable = False
        self.cuts: list[Cut] = []
        compile_jump_check()
        self.marked: list[tuple[int, np.ndarray, np.ndarray]] = []   # (frame, cut, no_fill) of frames with a cut

    def step(self, frame: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.frame = f = self.frame + 1
        x = np.asarray(frame, dtype=np.float64)
        if not self._open:                                        # the common frame: accept every sample
            ok = np.empty(len(x), dtype=np.bool_)
            if accept_common(x, np.asarray(valid, np.bool_), self.last, self.last_frame, f, self._per_frame,
                             self.options.jump_floor, ok):
                return ok, self._none
        ok = np.asarray(valid, bool) & np.isfinite(x).all(axis=1)
        bound = self._per_frame * (f - self.last_frame) + self.options.jump_floor
        dist = np.sqrt(((x - self.last) ** 2).sum(axis=1))        # NaN where never accepted or not finite
        cut = self.cut_first >= 0
        back = cut & ok & (dist <= bound) & (dist < np.sqrt(((x - self.track) ** 2).sum(axis=1)))
        new = cut & ok & ~back & (f - self.cut_first >= self.options.new_track_frames)
        for k in np.flatnonzero(back | new):
            self._close(k, RETURNED if back[k] else NEW_TRACK, f)
        cut = self.cut_first >= 0
        opened = ~cut & ok & (dist > bound) & ~new
        self.cut_first[opened], self.cut_step[opened] = f, dist[opened]
        cut = cut | opened
        now = cut & ok                                            # this frame's cut samples
        accepted = ok & ~now
        if now.any():
            ref = np.where(accepted[:, None], x, self.last)       # where each other marker is (last seen)
            for k in np.flatnonzero(now & (self.swap_with < 0)):
                d = np.sqrt(((ref - x[k]) ** 2).sum(axis=1))
                d[k] = np.inf
                j = int(np.argmin(np.where(np.isfinite(d), d, np.inf)))
                if d[j] <= self.options.swap_distance:
                    self.swap_with[k] = j
            self.track[now], self.cut_last[now] = x[now], f
        self.last[accepted], self.last_frame[accepted] = x[accepted], f
        self._open = bool(cut.any())
        if not self._open:
            return accepted, self._none
        no_fill = cut & (self.swap_with >= 0)
        if self.record:
            self.marked.append((f, now, no_fill))
        return accepted, no_fill

    def _cut(self, k: int, ended: str, resumed: int | None) -> Cut:
        j = int(self.swap_with[k])
        return Cut(self.labels[k], "swap" if j >= 0 else "jump", int(self.cut_first[k]), int(self.cut_last[k]),
                   float(self.cut_step[k]), self.labels[j] if j >= 0 else None, ended, resumed)

    def _close(self, k: int, ended: str, frame: int) -> None:
        self.cuts.append(self._cut(k, ended, frame))
        self.cut_first[k] = self.cut_last[k] = self.swap_with[k] = -1
        self.track[k] = np.nan

    def report(self, n_frames: int, *, first_frame: int = 0) -> JumpReport:
        """The report over the ``n_frames`` frames stepped so far (open cuts listed as still cut)."""
        if not self.record:
            raise AnalysisError("JumpStream.report needs the per-frame masks: construct it with record=True")
        cuts = self.cuts + [self._cut(k, AT_END, None) for k in np.flatnonzero(self.cut_first >= 0)]
        m = len(self.labels)
        cut, no_fill = np.zeros((n_frames, m), bool), np.zeros((n_frames, m), bool)
        for f, now, nf in self.marked:
            cut[f], no_fill[f] = now, nf
        cuts.sort(key=lambda c: (c.first, c.marker))
        return JumpReport(tuple(c for c in cuts if c.kind == "jump"), tuple(c for c in cuts if c.kind == "swap"),
                          cut, no_fill, int(first_frame), self.options)


def find_jumps(trial: Trial, *, options: JumpOptions = JumpOptions()) -> JumpReport:
    """The jump and swap rule over a whole trial (:class:`JumpStream` frame by frame)."""
    stream = JumpStream(trial.labels, trial.rate, options=options)
    for f in range(trial.n_frames):
        stream.step(trial.positions[f], trial.valid[f])
    return stream.report(trial.n_frames, first_frame=trial.first_frame)
