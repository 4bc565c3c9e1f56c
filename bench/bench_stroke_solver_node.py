"""The stroke_solver node over DDS: service round trip and search cancel latency.

Prints the median time of a ``solve_stroke`` call (Piston Cycle 1) next to the same solve in this
process (the baseline: the difference is what the node and DDS add), and the cancel latency of a
``search_motion_space`` goal (cancel request sent -> CANCELED result received), several times.

    .venv/bin/python bench/bench_stroke_solver_node.py [--calls 20] [--cancels 5]
"""

from __future__ import annotations

import argparse
import math
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def thesis_parameters():
    from wheelchair_msgs.msg import StrokeParameters

    d = math.radians
    return StrokeParameters(wheel_speed=d(1244.1), hub_distance=0.490, hub_angle=d(-41.971), cycle_time=0.483,
                            recovery_time=0.450, wheel_contact_angle=d(37.711), wheel_release_angle=d(47.265),
                            elbow_limit=d(160.0), upper_arm_end_angle=d(-31.0), release1_time=0.175)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=20, help="service calls timed (default 20)")
    ap.add_argument("--cancels", type=int, default=5, help="searches started and cancelled (default 5)")
    args = ap.parse_args(argv)

    from wheelchair_ros import rosenv
    from wheelchair_ros.nodes import runtime, session
    from wheelchair_ros.nodes.convert import clinical_from_msg
    from wheelchair_ros.nodes.stroke_solver import solve, to_request

    runtime.init([sys.argv[0]])
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.msg import SearchAxis
    from wheelchair_msgs.srv import SolveStroke

    proc = subprocess.Popen([sys.executable, "-m", "wheelchair_ros.nodes.stroke_solver", "--ros-args", "--params-file",
                             str(ROOT / "config" / "pipeline.yaml")], env=rosenv.ros_environment(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    node = Node("bench_stroke_solver_node")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        p = thesis_parameters()
        req = to_request(clinical_from_msg(p), "", 0.0, "", "", "", "athlete_piston.yaml", lock_margin_deg=p.lock_margin_deg)
        solve(req)
        local = []
        for _ in range(args.calls):
            t0 = time.perf_counter()
            solve(req)
            local.append(time.perf_counter() - t0)
        client = node.create_client(SolveStroke, "/wheelchair/solve_stroke")
        session.spin_until(ex, client.service_is_ready, 60.0)
        remote = []
        for i in range(args.calls + 2):
            t0 = time.perf_counter()
            fut = client.call_async(SolveStroke.Request(parameters=p))
            session.spin_until(ex, fut.done, 120.0, 0.001)
            if i >= 2:                                   # the first calls include the node's warm-up
                remote.append(time.perf_counter() - t0)
            assert fut.result().success, fut.result().message
        lm, rm = statistics.median(local), statistics.median(remote)
        print(f"solve_stroke: in process median {1e3 * lm:.1f} ms (baseline); through the node over DDS "
              f"{1e3 * rm:.1f} ms; ratio {rm / lm:.2f}x")

        action = ActionClient(node, SearchMotionSpace, "/wheelchair/search_motion_space")
        session.spin_until(ex, action.server_is_ready, 30.0)
        latencies = []
        for _ in range(args.cancels):
            feedback = []
            goal = SearchMotionSpace.Goal(base=p, axes=[SearchAxis(name="release1_time", start=0.08, stop=0.2, count=40)])
            fut = action.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb))
            session.spin_until(ex, fut.done, 30.0, 0.001)
            handle = fut.result()
            session.spin_until(ex, lambda: len(feedback) >= 3, 60.0, 0.001)
            t0 = time.perf_counter()
            handle.cancel_goal_async()
            res = handle.get_result_async()
            session.spin_until(ex, res.done, 60.0, 0.001)
            latencies.append(time.perf_counter() - t0)
        print(f"search cancel latency (cancel sent -> CANCELED result): median {1e3 * statistics.median(latencies):.1f} ms, "
              f"max {1e3 * max(latencies):.1f} ms over {len(latencies)} searches; one solve takes {1e3 * lm:.1f} ms")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(20)
        ex.shutdown()
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
