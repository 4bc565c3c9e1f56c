"""The other process of the cross-process DDS tests.

    python test/ros_peer.py publish TYPE...   publish one filled message of each wheelchair_msgs TYPE, repeatedly
    python test/ros_peer.py serve             serve solve_stroke and search_motion_space

Messages are filled deterministically by ``fill`` so that the test process can build the same
message and compare. The service answers from the request; the action counts its grid and honours
cancel.
"""

from __future__ import annotations

import importlib
import sys
import time

import numpy as np

INTEGER_TYPES = {"uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "octet", "byte"}


def message_class(type_name: str):
    """``pkg/msg/Name`` or ``pkg/Name`` -> the message class."""
    parts = type_name.split("/")
    pkg, kind, name = (parts[0], "msg", parts[1]) if len(parts) == 2 else parts
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _value(type_str: str, seed: int):
    if type_str in ("double", "float"):
        return 0.25 * seed + 0.5
    if type_str in INTEGER_TYPES:
        return seed % 100
    if type_str == "boolean":
        return seed % 2 == 1
    if type_str == "string":
        return f"s{seed}"
    return fill(message_class(type_str)(), seed)


def fill(msg, seed: int = 1):
    """Give every field of ``msg`` a value derived from ``seed`` (sequences get 3 elements)."""
    for k, (field, type_str) in enumerate(msg.get_fields_and_field_types().items()):
        s = seed * 7 + k
        if type_str.startswith("sequence<"):
            inner = type_str[len("sequence<"):-1].split(",")[0]
            setattr(msg, field, [_value(inner, s + i) for i in range(3)])
        else:
            setattr(msg, field, _value(type_str, s))
    return msg


def _publish(types: list[str]) -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node("ros_peer_publisher")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [(node.create_publisher(message_class(t), f"peer/{t.split('/')[-1]}", qos), fill(message_class(t)()))
            for t in types]
    print("ready", flush=True)
    try:
        while rclpy.ok():
            for pub, msg in pubs:
                pub.publish(msg)
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):   # SIGINT: in Python, or rclpy's handler mid-wait
        pass


def _serve() -> None:
    import rclpy
    from rclpy.action import ActionServer, CancelResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.srv import SolveStroke

    rclpy.init()
    node = rclpy.create_node("ros_peer_server")
    group = ReentrantCallbackGroup()

    def solve(request, response):
        p = request.parameters
        if p.cycle_time <= p.recovery_time:
            response.success = False
            response.message = f"recovery_time {p.recovery_time} s must be shorter than cycle_time {p.cycle_time} s"
            return response
        response.success = True
        response.message = f"push time {p.cycle_time - p.recovery_time:.3f} s"
        response.solution.distance = p.wheel_speed * p.cycle_time * 0.328
        return response

    def execute(goal_handle):
        total = int(np.prod([max(1, a.count) if not len(a.values) else len(a.values) for a in goal_handle.request.axes]))
        feedback = SearchMotionSpace.Feedback(total=total)
        result = SearchMotionSpace.Result()
        for done in range(1, total + 1):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.message = f"cancelled after {done - 1} of {total}"
                return result
            time.sleep(0.05)
            feedback.done = done
            feedback.best_value = 1.0 / done
            goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        result.success = True
        result.message = f"{total} points"
        result.objective_values = [1.0 / k for k in range(1, total + 1)]
        result.best_index = total - 1
        return result

    node.create_service(SolveStroke, "solve_stroke", solve, callback_group=group)
    ActionServer(node, SearchMotionSpace, "search_motion_space", execute, callback_group=group,
                 cancel_callback=lambda handle: CancelResponse.ACCEPT)
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    print("ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):   # SIGINT: in Python, or rclpy's handler mid-wait
        pass


if __name__ == "__main__":
    if sys.argv[1] == "publish":
        _publish(sys.argv[2:])
    elif sys.argv[1] == "serve":
        _serve()
    else:
        sys.exit(f"unknown mode {sys.argv[1]!r}")
