"""Publishes a scripted mocap4r2_msgs/Markers stream, like a MOCAP4ROS2 driver: occluded markers
at (0, 0, 0), header stamped with the time of sending. Run with the test interface package on the
path (see test_nodes_io_sources.mocap4r2_env).

    python test/mocap4r2_peer.py TOPIC
"""

from __future__ import annotations

import sys
import time

NAMES = ("SHO", "ELB", "WRI", "HUB")


def script():
    """(frame_number, positions by name, note) in publishing order: gaps, zeros and bad input included."""
    frames = []
    for n in range(1, 61):
        if n in (20, 21, 22):
            continue                                       # dropped by the capture system: a gap of 3
        pos = {name: (0.1 * i + 0.001 * n, 0.2, 1.0) for i, name in enumerate(NAMES)}
        if 30 <= n <= 32:
            pos["WRI"] = (0.0, 0.0, 0.0)                   # occluded, as the drivers send it
        frames.append((n, pos, "good"))
        if n == 10:
            frames.append((11, {**pos, "ELB": (float("nan"), 0.2, 1.0)}, "nan"))
        if n == 40:
            frames.append((41, {**pos, "TOE": (0.5, 0.5, 0.0)}, "unknown"))
        if n == 50:
            frames.append((45, pos, "backwards"))          # frame number going back
    return frames


def main(topic: str) -> None:
    import rclpy
    from geometry_msgs.msg import Point
    from mocap4r2_msgs.msg import Marker, Markers
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node("mocap4r2_driver")
    pub = node.create_publisher(Markers, topic, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)  # let the relay's own publisher match its subscribers too
    for number, pos, _ in script():
        msg = Markers(frame_number=number)
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id = "mocap"
        msg.markers = [Marker(id_type=0, marker_index=i, marker_name=name, translation=Point(x=x, y=y, z=z))
                       for i, (name, (x, y, z)) in enumerate(pos.items())]
        pub.publish(msg)
        time.sleep(0.01)
    from rclpy.duration import Duration

    pub.wait_for_all_acked(Duration(seconds=5.0))
    print("done", flush=True)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main(sys.argv[1])
