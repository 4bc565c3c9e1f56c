"""Recorder throughput: MarkerFrames at 1000 Hz (and 120 Hz) from the player into the recorder.

    .venv/bin/python bench/bench_recorder.py [--seconds 10]

Three processes over DDS (reliable QoS): the player replays a generated bag of 15-marker frames, the
recorder records them, and this process counts them with a bare subscriber (the baseline: a Python
subscriber that does nothing but count). Prints, per rate, frames sent / recorded / counted and the
ratio recorded/counted, and the recorder's CPU time per second of stream.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TOPIC = "/wheelchair/markers/raw"


def make_bag(path: Path, rate: float, seconds: float, n_markers: int = 15) -> int:
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.writer import BagWriter
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame

    n = int(rate * seconds)
    names = tuple(f"M{i:02d}" for i in range(n_markers))
    t0 = time.time_ns()
    with BagWriter(path, flush_interval=None) as w:
        w.add_topic(TOPIC, "wheelchair_msgs/msg/MarkerFrame")
        for k in range(n):
            t = t0 + round(k * 1e9 / rate)
            msg = arrays_to_marker_frame(MarkerArrays(names, np.full((n_markers, 3), 0.001 * k), np.ones(n_markers, bool), t, k))
            w.write(TOPIC, serialize_message(msg), t)
    return n


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(rate: float, seconds: float, tmp: Path) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.bags.reading import bag_info

    bag = tmp / f"in_{rate:g}.mcap"
    sent = make_bag(bag, rate, seconds)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_counter", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    counted = [0]
    node.create_subscription(MarkerFrame, TOPIC, lambda m: counted.__setitem__(0, counted[0] + 1),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    py = [sys.executable, "-m"]
    out = tmp / f"rec_{rate:g}"
    rec = subprocess.Popen(py + ["wheelchair_ros.nodes.recorder", "--ros-args", "-p", f"output:={out}"],
                           cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.5)
    player = subprocess.Popen(py + ["wheelchair_ros.nodes.player", "--ros-args", "-p", f"bag:={bag}",
                                    "-p", "wait_for_subscribers:=2"], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cpu0 = cpu_seconds(rec.pid)
    deadline = time.monotonic() + seconds * 3 + 20
    while player.poll() is None and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    cpu = cpu_seconds(rec.pid) - cpu0
    rec.send_signal(2)
    rec.wait(30)
    node.destroy_node()
    ex.shutdown()
    rclpy.shutdown(context=ctx)
    recorded = bag_info(next(tmp.glob(f"rec_{rate:g}*"))).topics.get(TOPIC)
    return {"rate": rate, "sent": sent, "counted": counted[0], "recorded": recorded.message_count if recorded else 0,
            "recorder_cpu_per_s": cpu / seconds}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each stream (default: 10 s)")
    args = parser.parse_args()
    from wheelchair_ros import rosenv

    rosenv.apply(domain_id=int(os.environ.get("ROS_DOMAIN_ID", "42")),
                 log_dir=os.environ.get("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_logs_")))
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (120.0, 1000.0):
            r = run(rate, args.seconds, Path(tmp))
            ratio = r["recorded"] / r["counted"] if r["counted"] else float("nan")
            print(f"{r['rate']:6.0f} Hz: sent {r['sent']}, counted by a bare subscriber {r['counted']}, "
                  f"recorded {r['recorded']} (ratio recorded/counted {ratio:.4f}), "
                  f"recorder CPU {100 * r['recorder_cpu_per_s']:.0f}% of one core", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
