"""The input guard of every node: bad input counted per kind, logged once per kind, the message skipped.

A node keeps running whatever arrives. The first fault of each kind (NaN positions, unknown
marker names, wrong array lengths, a stamp that does not increase, a stage that raised on one
frame, ...) is logged with its details; later ones are only counted. :meth:`InputGuard.summary`
(logged periodically and at shutdown) gives the counts, :meth:`InputGuard.diagnostic_values`
puts them on a node's ``/diagnostics`` status (built with :func:`diagnostic_array`).

One stamp rule for every topic (:meth:`InputGuard.stamp_ok`): stamps strictly increase. An equal
stamp is a duplicate (``duplicate_stamp``, skipped), an earlier one goes back in time
(``time_backwards``, skipped). Frame numbers jumping by more than one are a gap (``frame_gap``):
the frame is processed, the gap and the frames dropped are counted; a frame number that does not
increase while the stamp does is skipped (``frame_not_increasing``).

No rclpy import at module level: the logger is anything with ``warning``/``info``.
"""

from __future__ import annotations

import traceback
from collections import Counter
from collections.abc import Iterable

import numpy as np

NAN_POSITION = "nan_position"            # a sample flagged valid holds NaN/inf
UNKNOWN_NAME = "unknown_marker_name"     # a label the node was not configured with
WRONG_LENGTH = "wrong_array_length"      # parallel arrays of different lengths: message skipped
TIME_BACKWARDS = "time_backwards"        # stamp < the previous one: message skipped
DUPLICATE_STAMP = "duplicate_stamp"      # stamp == the previous one: message skipped
DUPLICATE_NAME = "duplicate_marker_name"  # a label twice in one message: message skipped
FRAME_GAP = "frame_gap"                   # frame numbers jump: rates span the gap (processed, reported)
FRAME_NOT_INCREASING = "frame_not_increasing"  # frame number repeated or going back, stamp later: skipped
MALFORMED = "malformed_message"           # bytes that do not parse as the topic's type: skipped
UNUSABLE_LABELS = "unusable_labels"      # the labels cannot serve the marker set's required roles
STAGE_ERROR = "stage_error"              # a processing stage raised on one frame: frame skipped, node goes on
CONFIG_ERROR = "config_error"            # the input contradicts the configuration (see runtime.ConfigError)

NOT_SKIPPED = frozenset({FRAME_GAP})     # kinds whose message is still processed (not bad input as such)
_WHAT = {FRAME_GAP: "frames missing on", STAGE_ERROR: "a stage failed on", CONFIG_ERROR: "configuration error on"}


class InputGuard:
    """Counts faults per kind; logs the first of each kind through ``logger.warning``.

    ``topic`` names what is guarded in the log lines (a topic, or a source). ``marker_names``:
    the configured marker set for :meth:`markers_ok` (empty accepts any name). The last accepted
    stamp and frame number (:meth:`stamp_ok`) are kept in :attr:`last_stamp_ns` / :attr:`last_frame`.
    """

    def __init__(self, logger, topic: str, marker_names: Iterable[str] = ()) -> None:
        self.logger = logger
        self.topic = topic
        self.marker_names = frozenset(marker_names)
        self.counts: Counter[str] = Counter()
        self._reported: Counter[str] = Counter()
        self.last_stamp_ns: int | None = None
        self.last_frame: int | None = None
        self.dropped = 0          # frames missing from frame-number jumps, in total

    # ---------------------------------------------------------------- counting
    def report(self, kind: str, detail: str, n: int = 1) -> None:
        """Record ``n`` faults of ``kind``; the first one of a kind is logged with ``detail``."""
        if kind not in self.counts:
            self.logger.warning(f"{_WHAT.get(kind, 'bad input on')} {self.topic} ({kind}): {detail}; "
                                f"further {kind} faults are counted, not logged")
        self.counts[kind] += n

    def stage_failed(self, stage: str, exc: BaseException, frame_number=None) -> None:
        """A stage raised on one frame (:data:`STAGE_ERROR`): logged once with where it was raised."""
        where = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        at = f" at {where[0].filename}:{where[0].lineno}" if where else ""
        frame = f" on frame {frame_number}" if frame_number is not None else ""
        self.report(STAGE_ERROR, f"{stage} raised {type(exc).__name__}: {exc}{at}{frame}; the frame is "
                                 f"skipped and the node goes on")

    @property
    def total(self) -> int:
        """Faults whose message was skipped or degraded (every kind except :data:`NOT_SKIPPED`)."""
        return sum(v for k, v in self.counts.items() if k not in NOT_SKIPPED)

    @property
    def gaps(self) -> int:
        """Frame-number jumps seen (each counted once as :data:`FRAME_GAP`)."""
        return self.counts[FRAME_GAP]

    # ---------------------------------------------------------------- the one stamp rule
    def stamp_ok(self, stamp_ns: int, frame_number: int | None = None) -> bool:
        """True when a message with this stamp (and frame number) is to be processed; then it
        becomes the last one. Stamps strictly increase: an equal stamp is a duplicate, an earlier
        one goes back (both skipped). A frame-number jump > 1 is a gap (counted, processed); a
        frame number that does not increase is skipped. ``frame_number`` None: stamps only."""
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:
                self.report(DUPLICATE_STAMP, f"frame {frame_number} has the stamp of frame {self.last_frame} "
                                             f"({stamp_ns} ns): skipped")
            else:
                self.report(TIME_BACKWARDS, f"frame {frame_number} stamped {(last - stamp_ns) / 1e6:.3f} ms "
                                            f"before frame {self.last_frame}: skipped")
            return False
        if frame_number is not None and self.last_frame is not None:
            jump = frame_number - self.last_frame
            if jump <= 0:
                self.report(FRAME_NOT_INCREASING, f"frame number {frame_number} after {self.last_frame} "
                                                  f"(stamp later): skipped")
                return False
            if jump > 1:
                self.dropped += jump - 1
                self.report(FRAME_GAP, f"frame {frame_number} after {self.last_frame}: {jump - 1} frame(s) "
                                       f"dropped; processed, rates span the gap")
        self.last_stamp_ns = stamp_ns
        if frame_number is not None:
            self.last_frame = frame_number
        return True

    # ---------------------------------------------------------------- marker frames
    def markers_ok(self, names, positions, valid, frame_number=None) -> bool:
        """The checks of one marker frame given as arrays; False (reported) for the first problem:
        arrays of different lengths, a name twice, a name outside the configured marker set, a
        marker flagged valid with a non-finite coordinate."""
        n = len(names)
        if not n == len(positions) == len(valid):
            self.report(WRONG_LENGTH, f"frame {frame_number}: {n} names, {len(positions)} positions, "
                                      f"{len(valid)} valid flags")
            return False
        if len(set(names)) != n:
            dup = sorted({x for x in names if list(names).count(x) > 1})
            self.report(DUPLICATE_NAME, f"frame {frame_number}: {', '.join(dup)} more than once")
            return False
        if self.marker_names:
            unknown = sorted(set(names) - self.marker_names)
            if unknown:
                self.report(UNKNOWN_NAME, f"frame {frame_number}: {', '.join(unknown)} not in the marker set")
                return False
        pos = np.asarray(positions, dtype=np.float64).reshape(n, 3)
        bad = np.asarray(valid, dtype=bool) & ~np.isfinite(pos).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            self.report(NAN_POSITION, f"frame {frame_number}: marker {names[i]} flagged valid at "
                                      f"{tuple(pos[i].tolist())}")
            return False
        return True

    def frame_ok(self, names, positions, valid, stamp_ns: int, frame_number: int) -> bool:
        """:meth:`markers_ok` and then :meth:`stamp_ok` (a frame is remembered only when both pass)."""
        return self.markers_ok(names, positions, valid, frame_number) and self.stamp_ok(stamp_ns, frame_number)

    def marker_msg_ok(self, msg) -> bool:
        """:meth:`frame_ok` of a ``MarkerFrame`` message."""
        from wheelchair_ros.nodes.convert import stamp_to_ns

        return self.frame_ok(msg.names, [(p.x, p.y, p.z) for p in msg.positions], msg.valid,
                             stamp_to_ns(msg.header.stamp), int(msg.frame_number))

    # ---------------------------------------------------------------- reporting
    def counts_text(self) -> str:
        """``"kind: count, ..."`` or ``"none"``."""
        return ", ".join(f"{k}: {v}" for k, v in sorted(self.counts.items())) or "none"

    def diagnostic_values(self) -> dict[str, str]:
        """Every count for a ``/diagnostics`` status: ``bad_input_total``, ``bad_input.<kind>``,
        ``frames_dropped`` and ``gap_events``."""
        return {"frames_dropped": str(self.dropped), "gap_events": str(self.gaps),
                "bad_input_total": str(self.total),
                **{f"bad_input.{k}": str(v) for k, v in sorted(self.counts.items())}}

    def summary(self, only_new: bool = False) -> str | None:
        """``"kind: count, ..."`` (None when nothing, or nothing new since the last summary)."""
        if not self.counts or (only_new and self.counts == self._reported):
            return None
        self._reported = Counter(self.counts)
        return f"bad input on {self.topic}: " + self.counts_text()

    def log_summary(self, only_new: bool = True) -> None:
        text = self.summary(only_new)
        if text:
            self.logger.info(text)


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
