"""Recorder restart gap: how long a killed recorder's bag goes without raw frames, warm standby vs cold restart.

    .venv/bin/python bench/bench_recorder_restart.py [--kills 5] [--rate 1000] [--modes standby cold]

This process publishes MarkerFrames on ``/wheelchair/markers/raw`` at ``--rate`` Hz, paced by the
wall clock (a live source: nothing waits for the recorder). The launcher (:class:`wheelchair_ros.launch.Launcher`,
its own process) runs the recorder, ``standby``: with a warm standby process (what ``launch
--record`` does), ``cold``: without one (a restart starts a new recorder process that continues
the bag: the baseline, measured in the same run). The recorder holding the bag's lock (from
``/proc/locks``) is SIGKILLed ``--kills`` times; each gap is the time from the kill to the log time
of the first raw frame in the file the successor writes. Prints every gap, the median per mode,
the ratio cold/standby, and checks that each run left one bag directory with every file listed.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TOPIC = "/wheelchair/markers/raw"


def lock_holder(directory: Path) -> int | None:
    """The pid holding the FLOCK on ``directory`` (the writing recorder), from /proc/locks."""
    st = directory.stat()
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if "FLOCK" in fields and dev in fields:
            return int(fields[fields.index("FLOCK") + 3])
    return None


def first_raw_log_time(path: Path) -> int | None:
    """Log time of the first raw frame in the flushed part of a file being written."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    channels = set()
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh, emit_chunks=False, record_size_limit=None).records:
                if isinstance(record, Channel) and record.topic == TOPIC:
                    channels.add(record.id)
                elif isinstance(record, Message) and record.channel_id in channels:
                    return record.log_time
        except Exception:       # the unflushed end of the file
            pass
    return None


def publisher(rate: float, stop: threading.Event) -> None:
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("restart_bench_source", namespace="/wheelchair", context=ctx)
    pub = node.create_publisher(MarkerFrame, "markers/raw", QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    names = tuple(f"M{i:02d}" for i in range(4))
    t0, k = time.monotonic(), 0
    while not stop.is_set():
        due = t0 + k / rate
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.publish(arrays_to_marker_frame(MarkerArrays(names, np.full((4, 3), 0.001 * k), np.ones(4, bool),
                                                        time.time_ns(), k)))
        k += 1
        if k % 100 == 0:
            ex.spin_once(timeout_sec=0)
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def run(mode: str, kills: int, rate: float, tmp: Path) -> list[float]:
    out_dir = tmp / mode
    bag = out_dir / "bag"
    code = ("import sys; from wheelchair_ros.launch import Launcher, NodeSpec; "
            f"sys.exit(Launcher([NodeSpec('recorder', {{'output': {str(bag)!r}}}, standby={mode == 'standby'}, "
            f"continues=True, max_restarts={kills + 2})]).run())")
    launcher = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(launcher.stdout), daemon=True).start()
    gaps = []
    try:
        for k in range(kills):
            deadline = time.monotonic() + 60
            standing_by = sum("standing by for " + TOPIC in ln for ln in list(lines))
            while time.monotonic() < deadline and not (
                    (bag / f"bag_{k}.mcap").exists() and first_raw_log_time(bag / f"bag_{k}.mcap")
                    and (mode == "cold" or standing_by > k)):
                time.sleep(0.2)
                standing_by = sum("standing by for " + TOPIC in ln for ln in list(lines))
            time.sleep(1.0)
            pid = lock_holder(bag)
            t_kill = time.time_ns()
            os.kill(pid, signal.SIGKILL)
            successor = bag / f"bag_{k + 1}.mcap"
            deadline = time.monotonic() + 60
            first = None
            while time.monotonic() < deadline and first is None:
                time.sleep(0.05)
                first = first_raw_log_time(successor) if successor.exists() else None
            if first is None:
                raise RuntimeError(f"{mode}: no raw frame in {successor} after kill {k + 1}:\n{''.join(lines)[-3000:]}")
            gaps.append((first - t_kill) / 1e9)
            print(f"  {mode} kill {k + 1}: pid {pid}, gap {gaps[-1]:.3f} s", flush=True)
    finally:
        os.killpg(launcher.pid, signal.SIGINT)
        launcher.wait(60)
    import yaml

    listed = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["relative_file_paths"]
    on_disk = sorted(p.name for p in bag.glob("*.mcap"))
    dirs = sorted(p.name for p in out_dir.iterdir())
    print(f"  {mode}: bag directories {dirs}; files on disk {len(on_disk)}, listed {len(listed)}"
          + ("" if sorted(listed) == on_disk else "  MISMATCH"))
    return gaps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--rate", type=float, default=1000.0, help="raw frames per second (live)")
    ap.add_argument("--modes", nargs="+", choices=["standby", "cold"], default=["standby", "cold"])
    args = ap.parse_args()
    from wheelchair_ros import rosenv

    domain, _lock = rosenv.reserve_private_domain_id()
    os.environ.update(rosenv.ros_environment(domain_id=domain))
    stop = threading.Event()
    source = threading.Thread(target=publisher, args=(args.rate, stop), daemon=True)
    source.start()
    results = {}
    try:
        with tempfile.TemporaryDirectory(prefix="bench_restart_") as tmp:
            for mode in args.modes:
                print(f"== {mode} ({args.rate:g} Hz live source, {args.kills} SIGKILLs)", flush=True)
                results[mode] = run(mode, args.kills, args.rate, Path(tmp))
    finally:
        stop.set()
        source.join(10)
    for mode, gaps in results.items():
        print(f"{mode}: gap from kill to first raw frame in the continued file: "
              f"{', '.join(f'{g:.3f}' for g in gaps)} s; median {statistics.median(gaps):.3f} s")
    if len(results) == 2:
        ratio = statistics.median(results["cold"]) / statistics.median(results["standby"])
        print(f"cold restart / warm standby (median gap): {ratio:.1f}x")


if __name__ == "__main__":
    main()
