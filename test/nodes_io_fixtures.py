"""Shared pieces of the node-suite I/O tests: sample marker bags and trials, subprocess helpers."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MARKERS = ("SHO", "ELB", "WRI", "HUB")
T0_NS = 1_700_000_000_000_000_000  # capture stamps of the sample bags (a fixed past instant)

# A reliable MarkerFrame subscriber (``python -c``) that prints a line per frame: a test freezes it
# with SIGSTOP after its first frame to stand for a process starved on a busy machine.
STALLED_SUBSCRIBER = """
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from wheelchair_msgs.msg import MarkerFrame
rclpy.init()
node = rclpy.create_node("stalled_subscriber")
node.create_subscription(MarkerFrame, "/wheelchair/markers/raw", lambda m: print("frame", m.frame_number, flush=True),
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
rclpy.spin(node)
"""


def marker_positions(k: int) -> np.ndarray:
    """Deterministic positions of frame k (metres)."""
    phase = 2 * math.pi * k / 120.0
    return np.array([[0.1 * i + 0.05 * math.cos(phase), 0.2, 1.0 + 0.05 * math.sin(phase + i)]
                     for i in range(len(MARKERS))])


def marker_frame(k: int, frame_number: int, stamp_ns: int, occluded: tuple[int, ...] = ()):
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame

    valid = np.ones(len(MARKERS), bool)
    valid[list(occluded)] = False
    return arrays_to_marker_frame(MarkerArrays(MARKERS, marker_positions(k), valid, stamp_ns, frame_number))


def write_marker_bag(path: Path, n: int = 120, rate: float = 120.0, topic: str = "/wheelchair/markers/raw",
                     skip_frames: tuple[int, ...] = (), occluded_at: dict | None = None,
                     extra: list | None = None) -> list:
    """An MCAP bag of ``n`` MarkerFrames at ``rate``; frame numbers in ``skip_frames`` are left out
    (a dropped-frame gap). ``extra``: (index, msg) pairs inserted after frame index (bad input).
    Returns the messages written, in order."""
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.writer import BagWriter

    written = []
    extra = dict(extra or [])
    with BagWriter(path, flush_interval=None) as w:
        w.add_topic(topic, "wheelchair_msgs/msg/MarkerFrame")
        for k in range(n):
            number = 1000 + k
            if number in skip_frames:
                continue
            stamp = T0_NS + round(k * 1e9 / rate)
            msg = marker_frame(k, number, stamp, (occluded_at or {}).get(k, ()))
            w.write(topic, serialize_message(msg), stamp)
            written.append(msg)
            if k in extra:
                w.write(topic, serialize_message(extra[k]), stamp + 1)
    return written


class OutputWatcher:
    """Collects a process's output lines in a thread, so tests can wait for a line."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()

    def wait_for(self, text: str, timeout: float = 20.0, count: int = 1) -> bool:
        deadline = time.monotonic() + timeout
        with self._cv:
            while sum(text in ln for ln in self.lines) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
            return True

    def wait(self, timeout: float) -> int:
        """The exit code; a process still running after ``timeout`` fails the test with its output."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"still running after {timeout:g} s:\n{self.text}") from None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Signal the process group (if still running), wait, read the rest; return the exit code."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._t.join(5.0)
        return self.proc.returncode

    @property
    def text(self) -> str:
        with self._cv:
            return "\n".join(self.lines)


def node_cmd(module: str, *params: str, params_file: str | None = None) -> list[str]:
    """``-m wheelchair_ros.nodes.<module> --ros-args [-p a:=b ...]`` for :func:`ros_helpers.spawn`."""
    cmd = ["-m", f"wheelchair_ros.nodes.{module}", "--ros-args"]
    if params_file:
        cmd += ["--params-file", params_file]
    for p in params:
        cmd += ["-p", p]
    return cmd


def read_bag_messages(path: Path, topic: str, msg_type):
    """All messages of ``topic`` in a bag (file or directory), deserialized, in log-time order."""
    from rclpy.serialization import deserialize_message

    from wheelchair_ros.bags.reading import iter_messages

    return [deserialize_message(m.data, msg_type) for m in iter_messages(path, {topic})]


def launch_pipeline(*args: str) -> OutputWatcher:
    """``wheelchair-ros launch pipeline ARGS`` as its own process, its output collected."""
    from ros_helpers import spawn

    return OutputWatcher(spawn(["-m", "wheelchair_ros.cli", "launch", "pipeline", *args]))


def run_pipeline(*args: str, timeout: float) -> tuple[int, str]:
    """Launch the pipeline and wait for its end: (exit code, output). Still running after
    ``timeout`` fails the test with the output."""
    out = launch_pipeline(*args)
    try:
        rc = out.wait(timeout)
    finally:
        out.stop()
    return rc, out.text
