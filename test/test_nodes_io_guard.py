"""The one input guard of every node (no ROS): one stamp rule, marker-frame checks, counts, log once per kind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelchair_ros.nodes import guard as g

MARKERS = ("SHO", "ELB", "WRI", "HUB")
T0 = 1_700_000_000_000_000_000


class Log:
    def __init__(self):
        self.warnings: list[str] = []
        self.infos: list[str] = []

    def warning(self, text):
        self.warnings.append(text)

    def info(self, text):
        self.infos.append(text)


@pytest.fixture
def log():
    return Log()


def arrays(n=4):
    return list(MARKERS[:n]), np.arange(12, dtype=float).reshape(4, 3)[:n], np.ones(n, bool)


def test_equal_stamp_is_a_duplicate_and_skipped(log):
    guard = g.InputGuard(log, "sagittal")
    assert guard.stamp_ok(T0, 10)
    assert not guard.stamp_ok(T0, 11)                      # same stamp, another frame number: still a duplicate
    assert not guard.stamp_ok(T0)
    assert guard.counts == {g.DUPLICATE_STAMP: 2}
    assert (guard.last_stamp_ns, guard.last_frame) == (T0, 10)  # the duplicate is not remembered
    assert guard.stamp_ok(T0 + 1, 11)
    assert len(log.warnings) == 1 and "(duplicate_stamp)" in log.warnings[0] and "frame 11" in log.warnings[0]


def test_earlier_stamp_goes_backwards_and_is_skipped(log):
    guard = g.InputGuard(log, "markers/raw")
    assert guard.stamp_ok(T0, 1) and guard.stamp_ok(T0 + 10_000_000, 2)
    assert not guard.stamp_ok(T0 + 5_000_000, 3)
    assert guard.counts == {g.TIME_BACKWARDS: 1} and guard.last_frame == 2
    assert "5.000 ms before frame 2" in log.warnings[0] and "(time_backwards)" in log.warnings[0]
    assert guard.stamp_ok(T0 + 20_000_000, 3)             # the stream goes on, no gap: 3 follows 2


def test_frame_gap_is_counted_with_dropped_frames_and_processed(log):
    guard = g.InputGuard(log, "markers/raw")
    accepted = [guard.stamp_ok(T0 + n, n) for n in (1, 2, 5, 6, 10)]
    assert accepted == [True] * 5
    assert (guard.dropped, guard.gaps, guard.counts[g.FRAME_GAP]) == (5, 2, 2)
    assert guard.total == 0                                # a gap is reported, nothing was skipped
    assert len(log.warnings) == 1 and "2 frame(s) dropped" in log.warnings[0]
    assert not guard.stamp_ok(T0 + 11, 10)                 # later stamp, frame number repeated: skipped
    assert guard.counts[g.FRAME_NOT_INCREASING] == 1 and guard.last_frame == 10
    assert guard.stamp_ok(T0 + 12)                         # without frame numbers: the stamp rule alone


def test_first_of_each_kind_logged_once_then_counted(log):
    guard = g.InputGuard(log, "markers/raw")
    for _ in range(3):
        guard.report(g.NAN_POSITION, "x", 2)
    guard.report(g.UNKNOWN_NAME, "y")
    assert guard.counts == {g.NAN_POSITION: 6, g.UNKNOWN_NAME: 1} and guard.total == 7
    assert len(log.warnings) == 2
    assert log.warnings[0].startswith("bad input on markers/raw (nan_position): x; further")
    assert guard.summary() == "bad input on markers/raw: nan_position: 6, unknown_marker_name: 1"
    assert guard.summary(only_new=True) is None            # nothing new since
    guard.log_summary()
    assert log.infos == []
    guard.report(g.UNKNOWN_NAME, "z")
    guard.log_summary()
    assert log.infos == ["bad input on markers/raw: nan_position: 6, unknown_marker_name: 2"]
    assert len(log.warnings) == 2


def test_marker_frame_checks(log):
    guard = g.InputGuard(log, "qtm:host", MARKERS)
    names, pos, valid = arrays()
    assert guard.frame_ok(names, pos, valid, T0, 10)
    assert not guard.frame_ok(names[:3], pos, valid, T0 + 1, 11)
    assert not guard.frame_ok(["SHO", "SHO", "WRI", "HUB"], pos, valid, T0 + 1, 11)
    assert not guard.frame_ok([*MARKERS[:3], "TOE"], pos, valid, T0 + 1, 11)
    nan = pos.copy()
    nan[2] = math.nan
    assert not guard.frame_ok(names, nan, valid, T0 + 1, 11)
    occluded = valid.copy()
    occluded[2] = False
    assert guard.frame_ok(names, nan, occluded, T0 + 1, 11)           # NaN on an occluded marker is fine
    assert not guard.frame_ok(names, pos, valid, T0 - 1, 12)
    assert not guard.frame_ok(names, pos, valid, T0 + 1, 12)
    assert guard.counts == {g.WRONG_LENGTH: 1, g.DUPLICATE_NAME: 1, g.UNKNOWN_NAME: 1, g.NAN_POSITION: 1,
                            g.TIME_BACKWARDS: 1, g.DUPLICATE_STAMP: 1}
    assert len(log.warnings) == 6 and (guard.last_stamp_ns, guard.last_frame) == (T0 + 1, 11)
    assert "TOE not in the marker set" in " ".join(log.warnings)
    assert "marker WRI flagged valid" in " ".join(log.warnings)
    assert g.InputGuard(log, "any").markers_ok([*MARKERS[:3], "TOE"], pos, valid)   # no marker set: any name


def test_stage_error_is_logged_once_with_where(log):
    guard = g.InputGuard(log, "sagittal")
    for k in range(3):
        try:
            1 / 0
        except ZeroDivisionError as exc:
            guard.stage_failed("energies", exc, k)
    assert guard.counts == {g.STAGE_ERROR: 3} and len(log.warnings) == 1
    text = log.warnings[0]
    assert text.startswith("a stage failed on sagittal (stage_error): energies raised ZeroDivisionError")
    assert "test_nodes_io_guard.py:" in text and "on frame 0" in text


def test_diagnostic_values_hold_every_count(log):
    guard = g.InputGuard(log, "markers/raw")
    for n in (1, 2, 6):
        guard.stamp_ok(T0 + n, n)
    guard.stamp_ok(T0 + 6, 7)
    guard.report(g.MALFORMED, "bytes")
    values = guard.diagnostic_values()
    assert values == {"frames_dropped": "3", "gap_events": "1", "bad_input_total": "2",
                      "bad_input.duplicate_stamp": "1", "bad_input.frame_gap": "1",
                      "bad_input.malformed_message": "1"}
    assert all(isinstance(v, str) for v in values.values())
    assert guard.counts_text() == "duplicate_stamp: 1, frame_gap: 1, malformed_message: 1"
    assert g.InputGuard(log, "x").counts_text() == "none"


def test_guard_module_imports_no_rclpy():
    import subprocess
    import sys

    code = ("import sys; import wheelchair_ros.nodes.guard; "
            "sys.exit(1 if any(m.startswith('rclpy') for m in sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
