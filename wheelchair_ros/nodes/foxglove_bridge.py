"""foxglove_bridge: the pipeline's topics, live, in Foxglove, over the Foxglove WebSocket protocol.

A pip installation has no RViz and no ``foxglove_bridge`` package (both need a full ROS install);
this node is that bridge, built on ``foxglove-sdk`` from PyPI. Open it in Foxglove (desktop or
web): *Open connection*, *Foxglove WebSocket*, ``ws://localhost:8765``, then import
``config/foxglove_layout.json`` (README, "Live view in Foxglove").

* **Channels.** Every topic matching ``topics`` (fnmatch patterns; default: everything under the
  node's namespace and ``/diagnostics``, hidden topics such as ``_flow/progress`` left out) minus
  ``exclude`` becomes a channel once it has a publisher (looked for every ``discovery_period`` s),
  with encoding ``cdr`` and its ``ros2msg`` schema: the complete message definition the recorder
  stores in a bag (:func:`wheelchair_ros.bags.definitions.complete_definition`), so Foxglove
  decodes the messages as it decodes ``foxglove_bridge``'s. ``cycle_solutions`` (the stroke
  solver's live cost, ``solve_each_cycle``) is advertised once it is on the graph, like any other.
* **Forwarding.** The CDR bytes are forwarded as they arrive (a ``raw=True`` subscription): no
  re-encoding. Each message's log time is its receipt time (``time.time_ns()``). A client that
  reads too slowly loses its oldest messages (the SDK's per-client backlog); nothing waits for it.
* **Subscriptions on demand.** The node subscribes to a ROS topic only while at least one client
  subscribes to its channel (the SDK's ``on_subscribe`` / ``on_unsubscribe``; a disconnect
  unsubscribes), and with the QoS its publishers offer (reliable only if every publisher is,
  :func:`wheelchair_ros.nodes.qos.subscription_qos_for`). The SDK calls the listener from its own
  threads; a timer (every :data:`FOLLOW_PERIOD` s) hands the change to the executor, which alone
  touches the ROS node (rclpy 9.1.2's EventsExecutor has no guard conditions).
* **Not a consumer a replay waits for.** The node reports nothing on ``_flow/progress`` and is not
  in :data:`wheelchair_ros.nodes.flow.FLOW_NODES` nor in the launcher's graph requirements: a
  replay never waits for it, and a slow or absent viewer never holds the pipeline back.
* **Bind address.** 127.0.0.1 by default. The server has no authentication, so another address
  (one that is not loopback) is refused with ConfigError unless asked for explicitly:
  ``allow_remote: true``, or ``--host HOST`` on the command line (``--foxglove-host HOST`` of
  ``launch pipeline`` and ``demo``).

The SDK (0.30) speaks the protocol under its current WebSocket subprotocol name,
``foxglove.sdk.v1``: the messages are those of ``foxglove.websocket.v1`` (advertise, subscribe,
binary messageData), renamed when ``foxglove_bridge`` 3.x moved onto the SDK. Current Foxglove
releases offer both names; a client that offers only ``foxglove.websocket.v1`` (an old Foxglove
Studio or Lichtblick) is refused at the handshake (HTTP 400).

Parameters: host, port (default 8765; 0: any free port, logged), allow_remote, topics, exclude,
discovery_period, queue_depth (per subscription, default 1000), diagnostics_period. The process runs rclpy's
EventsExecutor (a client may subscribe to every 1 kHz topic at once) with the CPU policy
``batch``: it never preempts the live chain (:mod:`wheelchair_ros.nodes.runtime`). Diagnostics
(clients, channels, subscribed topics, forwarded messages, topics skipped) go to ``/diagnostics``
every ``diagnostics_period`` s.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
import threading
import time

NODE_NAME = "foxglove_bridge"
DEFAULT_NAMESPACE = "/wheelchair"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
SERVER_NAME = "wheelchair_ros"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
MODULE = "wheelchair_ros.nodes.foxglove_bridge"
FOLLOW_PERIOD = 0.05   # [s] how soon a client's (un)subscription reaches the ROS graph


def is_loopback(host: str) -> bool:
    """``host`` (an address or a name) reaches this machine only: every address it resolves to is loopback."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0].split("%")[0]).is_loopback for i in infos)


def bind_problem(host: str, allow_remote: bool) -> str:
    """Why the bridge must not bind ``host`` ('' when it may): another than a loopback address only when asked."""
    if not host:
        return "host is empty: give an address to bind (default 127.0.0.1)"
    if is_loopback(host) or allow_remote:
        return ""
    return (f"host {host!r} is not a loopback address: the bridge would serve the pipeline's topics, with no "
            f"authentication, to every machine that reaches it. Keep the default {DEFAULT_HOST}, or ask for it "
            f"explicitly: allow_remote:=true (wheelchair-foxglove-bridge --host {host}; launch pipeline / demo: "
            f"--foxglove-host {host})")


def port_number(text: str) -> int:
    """argparse type: a TCP port, 0-65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number (0-65535; 0: any free port)")
    return value


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    import foxglove
    from foxglove import Context, Schema
    from foxglove.channel import Channel
    from rclpy.node import Node

    from diagnostic_msgs.msg import DiagnosticArray
    from wheelchair_ros.bags.definitions import DefinitionNotFound, complete_definition
    from wheelchair_ros.nodes.guard import diagnostic_array
    from wheelchair_ros.nodes.params import declare_string_list
    from wheelchair_ros.nodes.qos import subscription_qos_for
    from wheelchair_ros.nodes.recorder import message_class, topic_selected
    from wheelchair_ros.nodes.runtime import ConfigError

    class Listener:
        """The SDK's server listener (called from the SDK's threads): who subscribes to what."""

        def __init__(self, bridge) -> None:
            self.bridge = bridge

        def on_subscribe(self, client, channel) -> None:
            self.bridge.client_changed(client.id, channel.id, True)

        def on_unsubscribe(self, client, channel) -> None:
            self.bridge.client_changed(client.id, channel.id, False)

    class Bridge(Node):
        def __init__(self):
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE, parameter_overrides=list(parameter_overrides or []))
            p = self.declare_parameter
            ns = self.get_namespace().rstrip("/")
            self.host = str(p("host", DEFAULT_HOST).value)
            port = int(p("port", DEFAULT_PORT).value)
            allow_remote = bool(p("allow_remote", False).value)
            self.patterns = declare_string_list(self, "topics") or [f"{ns}/*", "/diagnostics"]
            self.exclude = declare_string_list(self, "exclude")
            self.depth = int(p("queue_depth", 1000).value)   # 1 s at 1 kHz: a busy moment loses nothing
            discovery_period = float(p("discovery_period", 0.5).value)
            diagnostics_period = float(p("diagnostics_period", 1.0).value)
            problem = bind_problem(self.host, allow_remote)
            if problem:
                raise ConfigError(problem)
            if not 0 <= port <= 65535:
                raise ConfigError(f"port {port} is not a port number (0-65535; 0: any free port)")
            self.fox = Context()
            self.channels: dict[str, object] = {}      # topic -> foxglove Channel
            self.types: dict[str, str] = {}            # topic -> ROS type
            self.topic_of: dict[int, str] = {}         # channel id -> topic
            self.watchers: dict[int, set[int]] = {}     # channel id -> subscribed client ids (SDK threads write)
            self.subs: dict[str, object] = {}          # topic -> ROS subscription, while a client wants it
            self.skipped: set[str] = set()
            self.forwarded = 0
            self._lock = threading.Lock()
            self.changed = False                       # set by the SDK's threads, taken by the executor
            try:
                self.server = foxglove.start_server(name=SERVER_NAME, host=self.host, port=port,
                                                    server_listener=Listener(self),
                                                    supported_encodings=[MESSAGE_ENCODING], context=self.fox)
            except RuntimeError as exc:
                reason = str(exc).removeprefix("FoxgloveError: ")
                raise ConfigError(f"cannot serve on {self.host}:{port}: {reason} (another bridge or program "
                                  f"on this port? choose another: port:=PORT, or --foxglove PORT)") from None
            self.url = f"ws://{self.host}:{self.server.port}"
            self.get_logger().info(f"serving {self.url} (Foxglove: Open connection, Foxglove WebSocket, this URL; "
                                   f"layout config/foxglove_layout.json); topics {', '.join(self.patterns)}")
            self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.discover()
            self.create_timer(discovery_period, self.discover)
            self.create_timer(FOLLOW_PERIOD, self.follow_clients)
            if diagnostics_period > 0:
                self.create_timer(diagnostics_period, self.report)

        def discover(self) -> None:
            """A channel for every selected topic that has a publisher and a definition."""
            for topic, types in self.get_topic_names_and_types():
                if topic in self.channels or topic in self.skipped or not topic_selected(topic, self.patterns,
                                                                                          self.exclude):
                    continue
                if not self.count_publishers(topic):
                    continue
                type_name = types[0]
                try:
                    message_class(type_name)
                    definition = complete_definition(type_name)
                except (ImportError, AttributeError, DefinitionNotFound, ValueError) as exc:
                    self.get_logger().warning(f"not serving {topic} ({type_name}): {exc}")
                    self.skipped.add(topic)
                    continue
                schema = Schema(name=type_name, encoding=SCHEMA_ENCODING, data=definition.encode())
                channel = Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING, context=self.fox)
                self.types[topic] = type_name
                self.channels[topic] = channel
                self.topic_of[channel.id()] = topic
                self.get_logger().info(f"advertised {topic} ({type_name})")
            self.follow_clients(always=True)     # a client may have subscribed before its channel's id was known here

        def client_changed(self, client_id: int, channel_id: int, subscribed: bool) -> None:
            """From the SDK's threads: note the change, let the executor act on it."""
            with self._lock:
                clients = self.watchers.setdefault(channel_id, set())
                (clients.add if subscribed else clients.discard)(client_id)
                self.changed = True

        def follow_clients(self, always: bool = False) -> None:
            """In the executor: subscribe to each topic a client wants, drop each no client wants."""
            with self._lock:
                if not (self.changed or always):
                    return
                self.changed = False
                wanted = {self.topic_of[c] for c, ids in self.watchers.items() if ids and c in self.topic_of}
            for topic in sorted(wanted - set(self.subs)):
                offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
                channel = self.channels[topic]
                self.subs[topic] = self.create_subscription(
                    message_class(self.types[topic]), topic, lambda data, ch=channel: self.forward(ch, data),
                    subscription_qos_for(offered, self.depth), raw=True)
                self.get_logger().info(f"a client subscribed to {topic}: subscribed to it")
            for topic in sorted(set(self.subs) - wanted):
                self.destroy_subscription(self.subs.pop(topic))
                self.get_logger().info(f"no client subscribes to {topic} any more: unsubscribed from it")

        def forward(self, channel, data: bytes) -> None:
            channel.log(data, log_time=time.time_ns())
            self.forwarded += 1

        def report(self) -> None:
            with self._lock:
                clients = set().union(*self.watchers.values()) if self.watchers else set()
            self.diagnostics.publish(diagnostic_array(
                time.time_ns(), NODE_NAME, f"serving {self.url}",
                {"url": self.url, "clients_subscribed": len(clients), "channels": len(self.channels),
                 "subscribed_topics": len(self.subs), "forwarded": self.forwarded,
                 "skipped_topics": ", ".join(sorted(self.skipped))},
                level="warn" if self.skipped else "ok"))

        def destroy_node(self):
            server = getattr(self, "server", None)
            if server is not None:
                server.stop()
            for sub in getattr(self, "subs", {}).values():
                self.destroy_subscription(sub)
            return super().destroy_node()

    return Bridge()


def command_line_overrides(args: list[str]) -> tuple[list[tuple[str, object]], list[str]]:
    """``--host HOST`` / ``--port PORT`` (before ``--ros-args``) as parameter overrides: a host given
    this way is asked for explicitly (``allow_remote``). Returns ((name, value) overrides, the other
    arguments)."""
    cut = args.index("--ros-args") if "--ros-args" in args else len(args)
    parser = argparse.ArgumentParser(prog="wheelchair-foxglove-bridge", add_help=False)
    parser.add_argument("--host", help="address to bind (another than loopback: other machines may connect)")
    parser.add_argument("--port", type=port_number)
    known, rest = parser.parse_known_args(args[1:cut])
    overrides = []
    if known.host is not None:
        overrides += [("host", known.host), ("allow_remote", True)]
    if known.port is not None:
        overrides.append(("port", known.port))
    return overrides, [args[0], *rest, *args[cut:]]


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    overrides, argv = command_line_overrides(list(sys.argv if argv is None else argv))

    def bridge(stop):
        from rclpy.parameter import Parameter

        return make_node(stop, [Parameter(name, value=value) for name, value in overrides])

    return run_nodes([bridge], argv, executor_kind="events",   # a client may subscribe to every 1 kHz topic
                     cpu_policy="batch")   # a viewer: must not preempt the live chain


if __name__ == "__main__":
    sys.exit(main())
