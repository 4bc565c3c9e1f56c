"""A node that publishes every MarkerFrame it receives back unchanged (the ``dds-check`` peer)."""

from __future__ import annotations

import sys
import threading

PING_TOPIC = "dds_check/ping"
PONG_TOPIC = "dds_check/pong"


def make_echo_node(stop: threading.Event):
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame

    node = Node("dds_check_echo")
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(MarkerFrame, PONG_TOPIC, qos)
    node.create_subscription(MarkerFrame, PING_TOPIC, pub.publish, qos, raw=True)
    return node


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_echo_node], argv)


if __name__ == "__main__":
    sys.exit(main())
