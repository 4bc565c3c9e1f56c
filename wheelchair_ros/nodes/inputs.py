"""Checking what arrives on a topic: bad input counted and logged once per kind, frame gaps, diagnostics.

A node never stops on bad input: it skips the message, logs the first one of each kind (with
what was wrong) and counts the rest; the counts go out on ``diagnostics``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable

import numpy as np

# kinds of bad input
NAN_POSITION = "nan_position"            # a marker flagged valid has a non-finite coordinate
UNKNOWN_MARKER = "unknown_marker"        # a name not in the configured marker set
LENGTH_MISMATCH = "length_mismatch"      # names/positions/valid of different lengths
DUPLICATE_MARKER = "duplicate_marker"    # one name twice in a frame
TIME_BACKWARDS = "time_backwards"        # header stamp earlier than the previous frame's
FRAME_NOT_INCREASING = "frame_not_increasing"  # frame number repeated or going back


class BadInputLog:
    """Counts bad input per kind; logs only the first occurrence of each kind.

    ``warn`` is a callable taking one string (e.g. ``node.get_logger().warning``).
    """

    def __init__(self, warn: Callable[[str], None], what: str = "message"):
        self._warn = warn
        self._what = what
        self.counts: Counter[str] = Counter()

    def report(self, kind: str, detail: str) -> None:
        self.counts[kind] += 1
        if self.counts[kind] == 1:
            self._warn(f"bad input ({kind}): {detail}; {self._what} skipped. Further {kind} "
                       f"input is skipped silently and counted on diagnostics")

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())) or "none"


class FrameGapCounter:
    """Dropped frames from gaps in the capture system's frame numbers."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.dropped = 0      # frames missing in total
        self.gaps = 0         # number of jumps > 1

    def update(self, frame_number: int) -> int:
        """Take the next frame number (strictly increasing); return how many frames were skipped."""
        missing = 0 if self.last is None else max(frame_number - self.last - 1, 0)
        if missing:
            self.dropped += missing
            self.gaps += 1
        self.last = frame_number
        return missing


class MarkerFrameGuard:
    """Checks of one marker stream, frame by frame (arrays: names, positions, valid, stamp, number).

    ``marker_names``: the configured marker set; empty accepts any name.
    :meth:`check` returns ``None`` for a good frame (and remembers its stamp and number) or
    ``(kind, detail)`` for the first problem found (the frame should be skipped).
    """

    def __init__(self, marker_names: Iterable[str] = ()):
        self.marker_names = frozenset(marker_names)
        self.last_stamp_ns: int | None = None
        self.last_frame: int | None = None

    def check(self, names, positions, valid, stamp_ns: int, frame_number: int) -> tuple[str, str] | None:
        if not len(names) == len(positions) == len(valid):
            return LENGTH_MISMATCH, (f"frame {frame_number}: {len(names)} names, {len(positions)} positions, "
                                     f"{len(valid)} valid flags")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if list(names).count(n) > 1})
            return DUPLICATE_MARKER, f"frame {frame_number}: {', '.join(dup)} more than once"
        if self.marker_names:
            unknown = sorted(set(names) - self.marker_names)
            if unknown:
                return UNKNOWN_MARKER, f"frame {frame_number}: {', '.join(unknown)} not in the marker set"
        pos = np.asarray(positions, dtype=np.float64).reshape(len(names), 3)
        bad = np.asarray(valid, dtype=bool) & ~np.isfinite(pos).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            return NAN_POSITION, f"frame {frame_number}: marker {names[i]} flagged valid at {tuple(pos[i].tolist())}"
        if self.last_stamp_ns is not None and stamp_ns < self.last_stamp_ns:
            return TIME_BACKWARDS, (f"frame {frame_number} stamped {(self.last_stamp_ns - stamp_ns) / 1e6:.3f} ms "
                                    f"before frame {self.last_frame}")
        if self.last_frame is not None and frame_number <= self.last_frame:
            return FRAME_NOT_INCREASING, f"frame number {frame_number} after {self.last_frame}"
        self.last_stamp_ns, self.last_frame = stamp_ns, frame_number
        return None

    def check_msg(self, msg) -> tuple[str, str] | None:
        """:meth:`check` of a ``MarkerFrame`` message."""
        from wheelchair_ros.nodes.convert import stamp_to_ns

        return self.check(msg.names, [(p.x, p.y, p.z) for p in msg.positions], msg.valid,
                          stamp_to_ns(msg.header.stamp), int(msg.frame_number))


def diagnostic_array(stamp_ns: int, name: str, message: str, values: dict, level: str = "ok",
                     hardware_id: str = ""):
    """A ``diagnostic_msgs/DiagnosticArray`` with one status; ``level`` is ok, warn, error or stale."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from wheelchair_ros.nodes.convert import ns_to_stamp

    levels = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
              "stale": DiagnosticStatus.STALE}
    status = DiagnosticStatus(level=levels[level], name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = ns_to_stamp(stamp_ns)
    return arr
