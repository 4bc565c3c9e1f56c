"""Bad input on a topic: counted per kind, logged once per kind, the message skipped.

A node keeps running whatever arrives. The first message of each kind of fault (NaN positions,
unknown marker names, wrong array lengths, time going backwards, ...) is logged with its details;
later ones are only counted, and :meth:`InputGuard.summary` (logged periodically and at shutdown)
gives the counts. No rclpy import: the logger is anything with ``warning``/``info``.
"""

from __future__ import annotations

from collections import Counter

NAN_POSITION = "nan_position"            # a sample flagged valid holds NaN/inf: treated as occluded
UNKNOWN_NAME = "unknown_marker_name"     # a label the node was not configured with: ignored
WRONG_LENGTH = "wrong_array_length"      # parallel arrays of different lengths: message skipped
TIME_BACKWARDS = "time_not_increasing"   # stamp <= the previous one: message skipped
DUPLICATE_NAME = "duplicate_marker_name"  # a label twice in one message: message skipped
FRAME_GAP = "frame_gap"                   # frame numbers jump: rates span the gap (processed, reported)
MALFORMED = "malformed_message"           # bytes that do not parse as the topic's type: skipped
UNUSABLE_LABELS = "unusable_labels"      # the labels cannot serve the marker set's required roles
DUPLICATE_STAMP = "duplicate_stamp"      # TEMP shim until the guard is merged
STAGE_ERROR = "stage_error"

from wheelchair_ros.nodes.inputs import diagnostic_array  # noqa: E402  TEMP shim


class InputGuard:
    """Counts faults per kind; logs the first of each kind through ``logger.warning``."""

    def __init__(self, logger, topic: str) -> None:
        self.logger = logger
        self.topic = topic
        self.counts: Counter[str] = Counter()
        self._reported: Counter[str] = Counter()

    last_stamp_ns = None
    last_frame = None

    def stamp_ok(self, stamp_ns: int, frame_number: int) -> bool:   # TEMP shim
        if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            self.report(DUPLICATE_STAMP if stamp_ns == self.last_stamp_ns else TIME_BACKWARDS,
                        f"frame {frame_number}: stamp {stamp_ns} ns after {self.last_stamp_ns} ns")
            return False
        if self.last_frame is not None and frame_number > self.last_frame + 1:
            self.report(FRAME_GAP, f"frame {frame_number} after {self.last_frame}", frame_number - self.last_frame - 1)
        self.last_stamp_ns, self.last_frame = stamp_ns, frame_number
        return True

    def diagnostic_values(self) -> dict:   # TEMP shim
        return {f"bad_input.{k}": str(v) for k, v in sorted(self.counts.items())}

    def report(self, kind: str, detail: str, n: int = 1) -> None:
        """Record ``n`` faults of ``kind``; the first one of a kind is logged with ``detail``."""
        if kind not in self.counts:
            self.logger.warning(f"bad input on {self.topic} ({kind}): {detail}; further {kind} faults "
                                f"are counted, not logged")
        self.counts[kind] += n

    def summary(self, only_new: bool = False) -> str | None:
        """``"kind: count, ..."`` (None when nothing, or nothing new since the last summary)."""
        if not self.counts or (only_new and self.counts == self._reported):
            return None
        self._reported = Counter(self.counts)
        return f"bad input on {self.topic}: " + ", ".join(f"{k}: {v}" for k, v in sorted(self.counts.items()))

    def log_summary(self, only_new: bool = True) -> None:
        text = self.summary(only_new)
        if text:
            self.logger.info(text)
