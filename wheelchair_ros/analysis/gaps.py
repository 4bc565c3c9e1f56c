"""Occlusion gaps: detection, filling up to a limit, and a report of every fill.

Offline (:func:`fill_gaps`): an interior gap of at most ``max_gap`` frames is filled

1. *rigid-body* when at least three other markers of the same segment (``SEGMENT_ROLES``) are
   valid throughout the gap and, together with the missing marker, in a frame before and/or after
   it (within ``REFERENCE_WINDOW`` frames): the marker's position relative to them in those
   reference frames is carried through the gap by the closest rigid motion (Appendix B),
   blending the before and after predictions linearly so the fill joins both ends;
2. otherwise by a *cubic spline* (``scipy.interpolate.CubicSpline``) through up to
   ``context`` valid samples on each side.

Longer gaps, and gaps touching the start or end of the trial without a rigid-body fill, stay
invalid and are reported. Every fill is recorded as a :class:`Fill` (marker, frames, method):
nothing is invented silently.

Streaming (:class:`StreamingGapFiller`): the same limit on a live stream, where the future is not
known. Modes: ``"flag"`` (pass the gap on as invalid), ``"hold"`` (repeat the last valid sample)
and ``"bridge"`` (rigid-body from the segment's other markers as seen in the last frame where all
were valid; falls back to hold). Each frame reports what it did per marker.

Nothing is filled across a label swap (:mod:`~wheelchair_ros.analysis.jumps`): ``no_fill`` marks
the frames of a swap. Offline, a gap holding any of them stays open, with the frames before the
swap in the same gap; live and in the causal twin, those frames are not held or bridged (MISSING):
the stream cannot take back the frames before the swap that it has already held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from wheelchair_ros.analysis.filters import true_runs
from wheelchair_ros.analysis.rigid import rigid_fit
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.results import Result, Status

DEFAULT_MAX_GAP = 12      # frames (0.1 s at 120 Hz)
DEFAULT_CONTEXT = 10      # valid samples each side used by the spline
REFERENCE_WINDOW = 240    # frames each side searched for a rigid-body reference frame


@dataclass(frozen=True)
class Gap:
    marker: str
    start: int    # first missing frame (0-based)
    stop: int     # one past the last missing frame

    @property
    def length(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class Fill:
    marker: str
    start: int
    stop: int
    method: str   # "rigid-body" or "cubic-spline"


@dataclass(frozen=True)
class GapReport(Result):
    """What was filled and what was left (with the reason).  Filling has no failure mode (a gap
    left open is reported, not an error): ``success`` is True and ``message`` counts the three."""

    fills: tuple[Fill, ...] = ()
    unfilled: tuple[tuple[Gap, str], ...] = ()
    missing_markers: tuple[str, ...] = ()
    success: bool = True
    status: Status = Status.SUCCESS
    message: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("fills", "unfilled", "missing_markers"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.message:
            object.__setattr__(self, "message", f"{len(self.fills)} gap(s) filled, {len(self.unfilled)} left open, "
                                                f"{len(self.missing_markers)} marker(s) missing for the whole trial")

    def as_dict(self, *, first_frame: int = 0) -> dict:
        """The report with frames numbered ``first_frame`` + index (``stop`` one past the last): give
        the trial's first frame for the capture frame numbers every output shows (0: indices)."""
        frames = lambda g: dict(vars(g), start=first_frame + g.start, stop=first_frame + g.stop)  # noqa: E731
        return {"fills": [frames(f) for f in self.fills],
                "unfilled": [dict(frames(g), reason=r) for g, r in self.unfilled],
                "missing_for_whole_trial": list(self.missing_markers),
                "frame_numbering": f"first_frame ({first_frame}) + index; stop is one past the last frame"}


def find_gaps(trial: Trial) -> list[Gap]:
    """Every run of invalid samples of every marker, in marker then frame order."""
    out = []
    for k, label in enumerate(trial.labels):
        out += [Gap(label, int(a), int(b)) for a, b in true_runs(~trial.valid[:, k])]
    return out


def _rigid_fill(pos: np.ndarray, valid: np.ndarray, k: int, others: list[int], gap: Gap,
                window: int) -> np.ndarray | None:
    ok = [o for o, whole in zip(others, valid[gap.start:gap.stop, others].all(axis=0)) if whole]
    if len(ok) < 3:
        return None
    lo, hi = max(0, gap.start - window), min(len(pos), gap.stop + window)
    all_ok = valid[lo:hi, ok].all(axis=1) & valid[lo:hi, k]
    left = np.flatnonzero(all_ok[:gap.start - lo])
    right = np.flatnonzero(all_ok[gap.stop - lo:])
    before = int(lo + left[-1]) if left.size else None
    after = int(gap.stop + right[0]) if right.size else None
    if before is None and after is None:
        return None
    frames = np.arange(gap.start, gap.stop)
    cur = pos[frames][:, ok]
    preds, weights = [], []
    for ref in (before, after):
        if ref is None:
            continue
        rot, t = rigid_fit(pos[ref, ok], cur)        # one reference cluster against every gap frame
        preds.append(np.einsum("fij,j->fi", rot, pos[ref, k]) + t)
        weights.append(np.abs(frames - ref).astype(float))
    if len(preds) == 1:
        return preds[0]
    wb = weights[1] / (weights[0] + weights[1])   # closer to 'before' -> weight on before
    return wb[:, None] * preds[0] + (1 - wb)[:, None] * preds[1]


def _spline_fill(pos: np.ndarray, valid: np.ndarray, k: int, gap: Gap, context: int) -> np.ndarray | None:
    if gap.start == 0 or gap.stop >= len(pos):
        return None
    left = np.flatnonzero(valid[:gap.start, k])[-context:]
    right = gap.stop + np.flatnonzero(valid[gap.stop:, k])[:context]
    if len(left) < 2 or len(right) < 2:
        return None
    t = np.concatenate([left, right])
    return CubicSpline(t, pos[t, k], axis=0)(np.arange(gap.start, gap.stop))


def fill_gaps(trial: Trial, *, max_gap: int = DEFAULT_MAX_GAP, segments: dict[str, tuple[str, ...]] | None = None,
              context: int = DEFAULT_CONTEXT, no_fill: np.ndarray | None = None) -> tuple[Trial, GapReport]:
    """Fill gaps of at most ``max_gap`` frames (see module docstring); return the trial and report.

    ``segments`` maps a segment name to the *labels* of its markers (used for rigid-body fills).
    ``no_fill`` (n_frames, n_markers): frames never filled; a gap holding one stays open (a swap).
    """
    pos = trial.positions.copy()
    valid = trial.valid.copy()
    fills: list[Fill] = []
    unfilled: list[tuple[Gap, str]] = []
    missing: list[str] = []
    seg_of: dict[int, list[int]] = {}
    for labels in (segments or {}).values():
        idx = [trial.labels.index(x) for x in labels if x in trial.labels]
        for i in idx:
            seg_of.setdefault(i, [])
            seg_of[i] += [j for j in idx if j != i and j not in seg_of[i]]
    for k, label in enumerate(trial.labels):
        if not trial.valid[:, k].any():
            missing.append(label)
    for gap in find_gaps(trial):
        k = trial.labels.index(gap.marker)
        if gap.marker in missing:
            continue
        if no_fill is not None and no_fill[gap.start:gap.stop, k].any():
            unfilled.append((gap, "holds a label swap: not filled across it"))
            continue
        if gap.length > max_gap:
            unfilled.append((gap, f"longer than the fill limit of {max_gap} frames"))
            continue
        filled, method = None, ""
        if seg_of.get(k):
            filled, method = _rigid_fill(trial.positions, trial.valid, k, seg_of[k], gap, REFERENCE_WINDOW), \
                "rigid-body"
        if filled is None:
            filled, method = _spline_fill(trial.positions, trial.valid, k, gap, context), "cubic-spline"
        if filled is None:
            unfilled.append((gap, "at the trial edge or without valid samples on both sides"))
            continue
        pos[gap.start:gap.stop, k] = filled
        valid[gap.start:gap.stop, k] = True
        fills.append(Fill(gap.marker, gap.start, gap.stop, method))
    return trial.with_positions(pos, valid), GapReport(fills, unfilled, missing)


MEASURED, HELD, BRIDGED, MISSING = 0, 1, 2, 3


class StreamingGapFiller:
    """Short-gap handling on a stream, with explicit state (see module docstring).

    ``step(frame, valid)`` with (n_markers, 3) positions and (n_markers,) validity returns
    ``(positions, valid, status)`` where status per marker is MEASURED, HELD, BRIDGED or MISSING.
    A gap is handled for at most ``max_gap`` consecutive frames, then reported MISSING.
    """

    def __init__(self, n_markers: int, max_gap: int = DEFAULT_MAX_GAP, mode: str = "hold",
                 segments: list[list[int]] | None = None) -> None:
        if mode not in ("flag", "hold", "bridge"):
            raise ValueError(f"mode must be 'flag', 'hold' or 'bridge', got {mode!r}")
        self.mode = mode
        self.max_gap = max_gap
        self.last = np.full((n_markers, 3), np.nan)
        self.gap_length = np.zeros(n_markers, dtype=int)
        self._in_gap = False        # some gap_length is not zero
        self.segments = [list(s) for s in (segments or [])]
        self.reference = [None] * len(self.segments)   # per segment: the last frame in which it was whole

    def pass_through(self, x: np.ndarray) -> np.ndarray:
        """The state update of a frame in which every marker is measured (and finite); returns it."""
        if self._in_gap:
            self.gap_length, self._in_gap = np.zeros_like(self.gap_length), False
        self.last = np.array(x, dtype=np.float64)    # replaced, never modified in place: safe to share
        self.reference = [self.last] * len(self.segments)
        return self.last

    def step(self, frame: np.ndarray, valid: np.ndarray | None = None, no_fill: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame; ``no_fill`` (n_markers,) marks markers not to be held or bridged (a swap)."""
        x = np.asarray(frame, dtype=np.float64)
        valid = np.isfinite(x).all(axis=1) if valid is None else np.asarray(valid, bool) & np.isfinite(x).all(axis=1)
        if valid.all():                       # nothing to bridge
            return self.pass_through(x), valid, np.zeros(len(x), dtype=int)
        out = np.where(valid[:, None], x, np.nan)
        status = np.where(valid, MEASURED, MISSING)
        self.gap_length, self._in_gap = np.where(valid, 0, self.gap_length + 1), True
        usable = ~valid & (self.gap_length <= self.max_gap) & np.isfinite(self.last).all(axis=1)
        if no_fill is not None:
            usable &= ~np.asarray(no_fill, bool)
        if self.mode != "flag" and usable.any():
            if self.mode == "bridge":
                for s, members in enumerate(self.segments):
                    ref = self.reference[s]
                    for k in members:
                        if not usable[k] or ref is None:
                            continue
                        others = [o for o in members if o != k and valid[o]]
                        if len(others) >= 3:
                            rot, t = rigid_fit(ref[others], x[others])
                            out[k] = rot @ ref[k] + t
                            status[k] = BRIDGED
                            usable[k] = False
            out[usable] = self.last[usable]
            status[usable] = HELD
        current = x.copy()
        for s, members in enumerate(self.segments):
            if valid[members].all():
                self.reference[s] = current
        self.last = np.where(valid[:, None], x, self.last)
        return out, status != MISSING, status


def fill_gaps_causal(positions: np.ndarray, valid: np.ndarray, *, mode: str, max_gap: int,
                     segments: list[list[int]] | None = None, no_fill: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offline twin of :class:`StreamingGapFiller` over a whole trial: (positions, valid, status).

    ``"flag"`` and ``"hold"`` are vectorised (hold: the last valid sample, for at most ``max_gap``
    frames after it); ``"bridge"`` needs each frame's rigid fit, so it runs the streaming filler.
    ``no_fill`` (n_frames, n_markers): frames not held or bridged (a swap).
    """
    if mode == "bridge":
        filler = StreamingGapFiller(positions.shape[1], max_gap, mode, segments)
        out = [filler.step(positions[f], valid[f], None if no_fill is None else no_fill[f])
               for f in range(len(positions))]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out]), np.stack([o[2] for o in out])
    if mode not in ("flag", "hold"):
        raise ValueError(f"mode must be 'flag', 'hold' or 'bridge', got {mode!r}")
    ok = np.asarray(valid, bool) & np.isfinite(positions).all(axis=-1)
    frames = np.arange(len(positions))[:, None]
    last = np.maximum.accumulate(np.where(ok, frames, -1), axis=0)
    held = ~ok & (last >= 0) & (frames - last <= max_gap) & (mode == "hold")
    if no_fill is not None:
        held &= ~np.asarray(no_fill, bool)
    out = np.where(ok[..., None], positions, np.nan)
    rows, cols = np.nonzero(held)
    out[rows, cols] = positions[last[rows, cols], cols]
    status = np.where(ok, MEASURED, np.where(held, HELD, MISSING))
    return out, ok | held, status
