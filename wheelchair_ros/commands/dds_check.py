"""`wheelchair-ros dds-check`: two processes exchange MarkerFrame messages over DDS.

Starts an echo node in a second process, measures how long discovery takes (from starting that
process to the first echoed message) and the round-trip latency of MarkerFrame messages, and
prints both. Use it to check that DDS works on a machine, or across machines with
``--dds-discovery subnet``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

from wheelchair_ros.commands._options import finite_positive, whole

NAME = "dds-check"
HELP = "check DDS between two processes: discovery time and MarkerFrame round-trip latency"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", type=whole(1), default=200, help="round trips to time (default: 200)")
    parser.add_argument("--markers", type=whole(1), default=18, help="markers per MarkerFrame (default: 18)")
    parser.add_argument("--timeout", type=finite_positive, default=20.0,
                        help="give up when no echo arrives within this many seconds (default: 20)")


def _frame(n_markers: int, frame_number: int):
    from geometry_msgs.msg import Point

    from wheelchair_msgs.msg import MarkerFrame

    msg = MarkerFrame()
    msg.header.frame_id = "lab"
    msg.frame_number = frame_number
    msg.names = [f"M{i:02d}" for i in range(n_markers)]
    msg.positions = [Point(x=0.01 * i, y=0.5, z=1.0) for i in range(n_markers)]
    msg.valid = [True] * n_markers
    return msg


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros import rosenv
    from wheelchair_ros.nodes.echo import PING_TOPIC, PONG_TOPIC

    rclpy.init()
    node = Node("dds_check")
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    received: dict[int, float] = {}
    node.create_subscription(MarkerFrame, PONG_TOPIC,
                             lambda m: received.setdefault(m.frame_number, time.perf_counter()), qos)
    pub = node.create_publisher(MarkerFrame, PING_TOPIC, qos)
    echo_cmd = [sys.executable, "-m", "wheelchair_ros.nodes.echo",
                rosenv.DISCOVERY_OPTION, args.dds_discovery]
    t_start = time.perf_counter()
    echo = subprocess.Popen(echo_cmd, env=rosenv.ros_environment(discovery_range=args.dds_discovery))
    try:
        frame_no, t_first = 0, None
        deadline = t_start + args.timeout
        while t_first is None and time.perf_counter() < deadline:
            pub.publish(_frame(args.markers, frame_no))
            frame_no += 1
            t_poll = time.perf_counter() + 0.02
            while time.perf_counter() < t_poll and not received:
                rclpy.spin_once(node, timeout_sec=0.005)
            if received:
                t_first = min(received.values())
        if t_first is None:
            print(f"dds-check: no echo within {args.timeout:.0f} s; see README 'Troubleshooting'",
                  file=sys.stderr)
            return 1
        rtts = []
        for i in range(args.count):
            n = 1_000_000 + i
            t0 = time.perf_counter()
            pub.publish(_frame(args.markers, n))
            while n not in received and time.perf_counter() - t0 < 2.0:
                rclpy.spin_once(node, timeout_sec=0.002)
            if n in received:
                rtts.append(received[n] - t0)
        lost = args.count - len(rtts)
        ms = np.array(rtts) * 1e3
        print(f"discovery: first echo {t_first - t_start:.3f} s after starting the echo process")
        print(f"round trip ({args.markers}-marker MarkerFrame, {len(rtts)} of {args.count}): "
              f"p50 {np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
              f"max {ms.max():.2f} ms; lost {lost}")
        return 0 if lost == 0 else 1
    finally:
        echo.terminate()
        echo.wait(timeout=10)
        node.destroy_node()
        rclpy.shutdown()
