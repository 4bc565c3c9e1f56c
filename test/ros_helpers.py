"""Helpers for tests that run real nodes in separate processes over DDS."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def spawn(args: list[str], **kw) -> subprocess.Popen:
    """Start ``python args...`` as its own process group, inheriting the test environment."""
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, start_new_session=True,
                            stdout=kw.pop("stdout", subprocess.PIPE), stderr=kw.pop("stderr", subprocess.STDOUT),
                            text=True, **kw)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0) -> tuple[int, str]:
    """Signal a process started by ``spawn``, wait for it (kill after ``timeout``), return rc and output."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return proc.returncode, out or ""


def spin_until(executor, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def clean_fastdds_shm() -> None:
    """Remove Fast DDS shared-memory files whose owners are gone (``fastdds shm clean``)."""
    tool = Path(sys.prefix) / "bin" / "fastdds"
    if not tool.exists():
        return
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    subprocess.run([str(tool), "shm", "clean"], env=env, capture_output=True, timeout=60)
