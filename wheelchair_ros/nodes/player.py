"""player: replays a bag (MCAP file or rosbag2 directory), republishing the recorded bytes.

The CDR bytes are published unchanged, so header stamps (capture time) stay exactly as recorded.
Messages go out at their recorded log-time spacing divided by ``rate``, with each topic's
recorded QoS (``qos_override`` = a profile name replaces it for every topic). ``clock`` publishes
``rosgraph_msgs/Clock`` on ``/clock`` with the recorded log time of each message (and every
``clock_period`` s in between), for nodes run with ``use_sim_time``. Without ``loop`` the process
ends after the last message, once every reliable subscriber has acknowledged every message: exit
code 0, or 3 naming the topics a subscriber has not acknowledged within ``ack_timeout`` (10 s),
whose last messages may not have reached it.

Parameters: bag, rate, loop, topics (exact names; empty = all), start_offset (s into the bag),
clock, clock_period, wait_for_subscribers / wait_timeout (hold playback until every topic has
that many subscribers), qos_override, ack_timeout.
"""

from __future__ import annotations

import sys
import threading
import time

NODE_NAME = "player"


def make_node(stop, parameter_overrides=None):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from wheelchair_ros.bags.reading import channel_qos, iter_messages, outdated_topics
    from wheelchair_ros.nodes import flow
    from wheelchair_ros.nodes.convert import ns_to_stamp
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import qos_list_from_yaml, qos_profile
    from wheelchair_ros.nodes.recorder import message_class

    class Player(Node):
        def __init__(self):
            super().__init__(NODE_NAME, parameter_overrides=list(parameter_overrides or []))
            p = self.declare_parameter
            self.bag = p("bag", "").value
            if not self.bag:
                raise ValueError("player: set the 'bag' parameter (an MCAP file or a rosbag2 directory)")
            self.rate = float(p("rate", 1.0).value)
            if self.rate <= 0:
                raise ValueError(f"player: rate must be > 0, got {self.rate}")
            self.loop = bool(p("loop", False).value)
            wanted = declare_string_list(self, "topics")
            self.offset_ns = int(float(p("start_offset", 0.0).value) * 1e9)
            self.clock = bool(p("clock", False).value)
            self.clock_period = float(p("clock_period", 0.01).value)
            self.wait_for = int(p("wait_for_subscribers", 0).value)
            self.wait_timeout = float(p("wait_timeout", 10.0).value)
            self.ack_timeout = float(p("ack_timeout", flow.ACK_TIMEOUT).value)
            override = p("qos_override", "").value
            channels = channel_qos(self.bag)
            unknown = sorted(set(wanted) - set(channels))
            if unknown:
                raise ValueError(f"player: {self.bag} has no topic {', '.join(unknown)}; it has {sorted(channels)}")
            outdated = outdated_topics(self.bag)
            for topic in sorted(outdated):
                why = (f"{topic} ({outdated[topic]}) was recorded under another definition of its type than the "
                       f"installed one, so subscribers would misread its bytes; replay it with the version that "
                       f"recorded it (`wheelchair-ros report` reads it by the bag's own definition)")
                if topic in wanted:
                    raise ValueError(f"player: {why}")
                self.get_logger().warning(f"not replayed: {why}")
            self.topics = set(wanted or channels) - set(outdated)
            self.pubs = {}
            for topic in sorted(self.topics):
                type_name, qos_yaml = channels[topic]
                offered = qos_list_from_yaml(qos_yaml)
                qos = qos_profile(override) if override else (offered[0] if offered else qos_profile("reliable"))
                self.pubs[topic] = self.create_publisher(message_class(type_name), topic, qos)
            self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.clock else None
            self.stop = stop
            self.published = 0
            self._thread = threading.Thread(target=self._play, name="player", daemon=True)
            self._thread.start()
            self.get_logger().info(f"playing {len(self.pubs)} topics of {self.bag} at {self.rate:g}x"
                                   + (f" from {self.offset_ns / 1e9:g} s" if self.offset_ns else "")
                                   + (" in a loop" if self.loop else "") + (" with /clock" if self.clock else ""))

        def _publish_clock(self, t_ns: int) -> None:
            if self.clock_pub is not None:
                self.clock_pub.publish(Clock(clock=ns_to_stamp(t_ns)))

        def _wait(self) -> None:
            deadline = time.monotonic() + self.wait_timeout
            while time.monotonic() < deadline and not self.stop.is_set():
                if all(pub.get_subscription_count() >= self.wait_for for pub in self.pubs.values()):
                    return
                time.sleep(0.02)
            self.get_logger().warning(f"not every topic has {self.wait_for} subscribers; playing anyway")

        def _one_pass(self) -> bool:
            t_wall0 = t_bag0 = None
            first_ns = None
            for m in iter_messages(self.bag, self.topics):
                first_ns = m.log_time_ns if first_ns is None else first_ns
                if m.log_time_ns - first_ns < self.offset_ns:
                    continue
                if t_wall0 is None:
                    t_wall0, t_bag0 = time.monotonic(), m.log_time_ns
                due = t_wall0 + (m.log_time_ns - t_bag0) / 1e9 / self.rate
                while True:
                    left = due - time.monotonic()
                    if self.stop.is_set():
                        return False
                    if left <= 0:
                        break
                    step = min(left, self.clock_period) if self.clock_pub else left
                    if self.stop.wait(step):
                        return False
                    if self.clock_pub:
                        now = t_bag0 + int((time.monotonic() - t_wall0) * self.rate * 1e9)
                        self._publish_clock(min(now, m.log_time_ns))
                self._publish_clock(m.log_time_ns)
                self.pubs[m.topic].publish(m.data)
                self.published += 1
            return True

        def _play(self) -> None:
            try:
                if self.wait_for:
                    self._wait()
                while self._one_pass() and self.loop:
                    pass
                if self.stop.is_set():
                    return
                missing = flow.unacknowledged(self.pubs, self.ack_timeout, self.stop)
                self.get_logger().info(f"bag ended after {self.published} messages")
                if missing:
                    self.get_logger().warning(
                        f"data missing: not every subscriber acknowledged every message of {', '.join(missing)} "
                        f"within {self.ack_timeout:g} s (ack_timeout); the last messages may not have reached them")
                self.stop.finish(3 if missing else 0, "data missing" if missing else "")
            except Exception as exc:  # end the process with the reason instead of a silent thread death
                self.get_logger().error(f"playback failed: {type(exc).__name__}: {exc}")
                self.stop.finish(1, str(exc))

        def destroy_node(self):
            self.stop.set()
            self._thread.join(timeout=2.0)
            return super().destroy_node()

    return Player()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.bags.reading import BagReadError
    from wheelchair_ros.nodes.runtime import run_nodes

    try:
        return run_nodes([make_node], argv)
    except (BagReadError, ValueError) as exc:
        print(f"player: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
