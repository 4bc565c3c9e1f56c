"""Bridge test: the pipeline's topics over the Foxglove WebSocket protocol, read by a real client.

filter_projection, kinematics and the bridge run as separate processes on this run's private
ROS domain (localhost discovery, conftest). A WebSocket client (the ``websockets`` package) speaks
the protocol as Foxglove does: it reads ``advertise``, sends ``subscribe``, receives binary
``messageData`` frames and decodes their CDR with rclpy's ``deserialize_message``; a plain rclpy
subscriber in this process records what DDS carried. The SDK's subprotocol is ``foxglove.sdk.v1``
(the ``foxglove.websocket.v1`` messages under their current name; nodes/foxglove_bridge.py).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import signal
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest
from nodes_sci_fixtures import BAG
from ros_helpers import spawn

from wheelchair_ros.nodes.foxglove_bridge import NODE_NAME, bind_problem, command_line_overrides

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "config" / "foxglove_layout.json"
SUBPROTOCOL = "foxglove.sdk.v1"
FRAMES = 480            # 4 s of the sample: its first complete cycles
SPEED = 4.0
COMPARED = ("stick_figure", "angles", "cycles")       # compared message by message with DDS
OUTPUTS = ("markers/filtered", "sagittal", "angles", "energies", "events", "cycles", "stick_figure")
URL = re.compile(r"serving ws://([^:\s]+):(\d+)")

pytestmark = pytest.mark.timeout(180)


# ---------------------------------------------------------------- the bind rule (no ROS)
@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "::1", "localhost"])
def test_loopback_hosts_are_bound_without_asking(host):
    assert bind_problem(host, allow_remote=False) == ""


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "::"])
def test_other_hosts_are_refused_unless_asked(host):
    problem = bind_problem(host, allow_remote=False)
    assert "not a loopback address" in problem and "allow_remote:=true" in problem and host in problem
    assert bind_problem(host, allow_remote=True) == ""


def test_host_on_the_command_line_is_asking():
    overrides, rest = command_line_overrides(["bridge", "--host", "0.0.0.0", "--port", "9000", "--ros-args",
                                              "-p", "host:=x"])
    assert overrides == [("host", "0.0.0.0"), ("allow_remote", True), ("port", 9000)]
    assert rest == ["bridge", "--ros-args", "-p", "host:=x"]


def _options(*argv: str):
    from wheelchair_ros.commands import _foxglove

    parser = argparse.ArgumentParser()
    _foxglove.add_arguments(parser)
    args = parser.parse_args(list(argv))
    return args, _foxglove.bridge_spec


def test_launch_and_demo_option_default_port_and_spec():
    from wheelchair_ros.nodes.foxglove_bridge import MODULE

    args, spec_of = _options("--foxglove")
    assert args.foxglove == 8765 and args.foxglove_host is None
    args, spec_of = _options("--foxglove", "0")
    spec = spec_of(args)
    assert (spec.name, spec.module, spec.params) == (NODE_NAME, MODULE, {"host": "127.0.0.1", "port": 0,
                                                                         "allow_remote": False})
    assert spec_of(_options()[0]) is None
    remote = spec_of(_options("--foxglove", "0", "--foxglove-host", "0.0.0.0")[0])
    assert remote.params == {"host": "0.0.0.0", "port": 0, "allow_remote": True}


def test_launch_option_errors_name_the_option():
    from wheelchair_ros.errors import OptionError

    args, spec_of = _options("--foxglove-host", "0.0.0.0")
    with pytest.raises(OptionError, match=r"--foxglove-host: '0.0.0.0': needs --foxglove \[PORT\]"):
        spec_of(args)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        args, spec_of = _options("--foxglove", str(busy.getsockname()[1]))
        with pytest.raises(OptionError, match=r"--foxglove: \d+: cannot serve on 127.0.0.1:\d+: .*choose another port"):
            spec_of(args)
    with pytest.raises(SystemExit):
        _options("--foxglove", "70000")


# ---------------------------------------------------------------- processes
class Process:
    """A node process whose output lines are read as they come (the bridge's URL is one of them)."""

    def __init__(self, args: list[str]) -> None:
        self.proc = spawn(args)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def output(self) -> str:
        return "\n".join(self.lines)

    def url_port(self, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = URL.search(self.output())
            if m:
                return int(m.group(2))
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no 'serving ws://...' line (exit code {self.proc.poll()}):\n{self.output()}")

    def interrupt(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)

    def stop(self, timeout: float = 10.0) -> int:
        self.interrupt()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=2.0)
        return self.proc.returncode


def bridge_args(*args: str) -> list[str]:
    return ["-m", "wheelchair_ros.nodes.foxglove_bridge", *args]


# ---------------------------------------------------------------- the WebSocket client
class Client:
    """A Foxglove WebSocket client: channels from ``advertise``, messages by subscription id."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.channels: dict[str, dict] = {}        # topic -> advertised channel
        self.messages: dict[int, list[tuple[int, bytes]]] = {}     # subscription id -> (timestamp, CDR)
        self.ops: list[str] = []
        self.task = asyncio.create_task(self._read())

    async def _read(self) -> None:
        import websockets

        try:
            await self._frames()
        except websockets.ConnectionClosed:
            pass

    async def _frames(self) -> None:
        async for frame in self.ws:
            if isinstance(frame, str):
                msg = json.loads(frame)
                self.ops.append(msg["op"])
                if msg["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in msg["channels"]})
            elif frame[0] == 0x01:                  # messageData: opcode, uint32 subscription, uint64 time, payload
                sub, stamp = struct.unpack_from("<IQ", frame, 1)
                self.messages.setdefault(sub, []).append((stamp, bytes(frame[13:])))

    async def subscribe(self, topics) -> dict[str, int]:
        ids = {t: k + 1 for k, t in enumerate(topics)}
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": self.channels[t]["id"]} for t, i in ids.items()]}))
        return ids

    async def unsubscribe(self, ids) -> None:
        await self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": list(ids)}))


async def until(predicate, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        await asyncio.sleep(step)
    return predicate()


def cycle_solution_class():
    """``wheelchair_msgs/msg/CycleSolution`` (the stroke solver's live cost), None where it is not built yet."""
    try:
        from wheelchair_msgs.msg import CycleSolution
    except ImportError:
        return None
    return CycleSolution


# ---------------------------------------------------------------- the run
@pytest.fixture(scope="module")
def run():
    """Pipeline + bridge + client: what the client and DDS received, and the graph at each step."""
    import rclpy
    import websockets
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes import session

    procs = {"bridge": Process(bridge_args("--port", "0")),
             "refused": Process(bridge_args("--port", "0", "--ros-args", "-p", "host:=0.0.0.0",
                                            "-r", "__node:=foxglove_bridge_refused")),
             "asked": Process(bridge_args("--host", "0.0.0.0", "--port", "0", "--ros-args",
                                          "-r", "__node:=foxglove_bridge_asked", "-p", "topics:=[/nothing]")),
             # the chain in one process (one start-up's imports): its nodes still talk to the bridge over DDS
             "chain": Process(["-m", "wheelchair_ros.cli", "launch", "pipeline", "--source", f"bag:{BAG}",
                               "--one-process", "--executor", "events", "--nodes", "filter_projection,kinematics"])}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("foxglove_bridge_test", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    dds: dict[str, list[bytes]] = {}
    for name in COMPARED:
        dds[name] = []
        node.create_subscription(session.message_class(session.OUTPUT_TOPICS[name]), session.topic(name),
                                 dds[name].append, qos, raw=True)
    solution_cls = cycle_solution_class()
    solution_pub = None
    if solution_cls is not None:        # a stand-in for the stroke solver's solve_each_cycle publisher
        from ros_peer import fill

        dds["cycle_solutions"] = []
        node.create_subscription(solution_cls, session.topic("cycle_solutions"), dds["cycle_solutions"].append,
                                 qos, raw=True)
        solution_pub = node.create_publisher(solution_cls, session.topic("cycle_solutions"), qos)
    raw_pub = node.create_publisher(MarkerFrame, session.topic("markers/raw"), qos)
    stop_spin = threading.Event()

    def spin() -> None:
        while not stop_spin.is_set():
            executor.spin_once(timeout_sec=0.02)

    spinner = threading.Thread(target=spin)
    spinner.start()
    out: dict = {"dds": dds}

    def bridge_subscriptions(topic: str) -> int:
        return sum(i.node_name == NODE_NAME for i in node.get_subscriptions_info_by_topic(topic))

    async def scenario() -> None:
        port = procs["bridge"].url_port(60.0)
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], close_timeout=2) as ws:
            client = Client(ws)
            wanted = [session.topic(t) for t in (*OUTPUTS, "markers/raw")] + ["/diagnostics"]
            if solution_pub is not None:
                wanted.append(session.topic("cycle_solutions"))
            assert await until(lambda: set(wanted) <= set(client.channels), 60.0), \
                f"not advertised: {sorted(set(wanted) - set(client.channels))}\n{procs['bridge'].output()}"
            out["channels"] = dict(client.channels)
            out["graph_types"] = dict(node.get_topic_names_and_types())
            # connected, nothing subscribed: the bridge holds no ROS subscription
            out["before"] = {t: (bridge_subscriptions(t), node.count_subscribers(t)) for t in client.channels}
            compared = [session.topic(t) for t in COMPARED] + (
                [session.topic("cycle_solutions")] if solution_pub is not None else [])
            ids = await client.subscribe(compared)
            assert await until(lambda: all(bridge_subscriptions(t) == 1 for t in compared), 20.0), \
                procs["bridge"].output()
            out["during"] = {t: (bridge_subscriptions(t), node.count_subscribers(t)) for t in compared}
            out["flow_publishers"] = [i.node_name for i in node.get_publishers_info_by_topic(
                session.topic("_flow/progress"))]
            await asyncio.sleep(session.MATCH_GRACE)        # kinematics' publishers match the new subscriptions
            frames = session.bag_frames(BAG)[:FRAMES]
            t0, bag0 = time.monotonic(), frames[0][0]
            for log_ns, data in frames:
                await asyncio.sleep(max(0.0, t0 + (log_ns - bag0) * 1e-9 / SPEED - time.monotonic()))
                raw_pub.publish(data)
            if solution_pub is not None:
                solution_pub.publish(fill(solution_cls()))

            def all_arrived() -> bool:
                return (len(dds["angles"]) >= FRAMES - 2 and len(dds["cycles"]) >= 1
                        and all(len(client.messages.get(ids[session.topic(t)], ())) >= len(dds[t]) for t in dds))

            await until(all_arrived, 30.0)
            await asyncio.sleep(0.5)        # nothing more is on its way
            out["ws"] = {t: list(client.messages.get(ids[session.topic(t)], ())) for t in dds}
            await client.unsubscribe(ids.values())
            await until(lambda: not any(bridge_subscriptions(t) for t in compared), 20.0)
            out["after"] = {t: (bridge_subscriptions(t), node.count_subscribers(t)) for t in compared}
        asked_port = procs["asked"].url_port(60.0)        # bound on every address, so on loopback too
        async with websockets.connect(f"ws://127.0.0.1:{asked_port}", subprotocols=[SUBPROTOCOL], close_timeout=2) as ws:
            out["asked_server_info"] = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
        out["asked_output"] = procs["asked"].output()

    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and session.missing_subscribers(node, {
                session.topic("markers/raw"): ("filter_projection",), session.topic("sagittal"): ("kinematics",)}):
            time.sleep(0.05)
        asyncio.run(scenario())
        procs["refused"].proc.wait(60.0)
        out["refused"] = (procs["refused"].proc.returncode, procs["refused"].output())
        yield out
    finally:
        for p in procs.values():        # all at once: each takes a moment to tear down
            p.interrupt()
        for p in procs.values():
            p.stop()
        stop_spin.set()
        spinner.join()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


# ---------------------------------------------------------------- what must be shown
def test_every_advertised_channel_is_cdr_with_the_recorders_definition_and_it_parses(run):
    from rosbags.typesys import get_types_from_msg

    from wheelchair_ros.bags.definitions import complete_definition

    for topic, ch in run["channels"].items():
        type_name = run["graph_types"][topic][0]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", type_name), topic
        assert ch["schema"] == complete_definition(type_name), topic        # what the recorder stores in MCAP
        types = get_types_from_msg(ch["schema"], type_name)
        assert type_name in types and all(types.values()), topic


def test_stick_figure_angles_and_cycles_arrive_as_dds_carried_them(run):
    from rclpy.serialization import deserialize_message

    from wheelchair_ros.nodes import session

    for name, carried in run["dds"].items():
        received = run["ws"][name]
        assert carried, f"DDS carried no {name}"
        assert [data for _, data in received] == carried, \
            f"{name}: {len(received)} over WebSocket, {len(carried)} on DDS"
        cls = session.message_class(run["channels"][session.topic(name)]["schemaName"])
        assert all(stamp > 0 for stamp, _ in received)         # the receipt time [ns] the bridge logged
        for k in sorted({0, len(carried) - 1, *range(0, len(carried), 40)}):    # equal bytes: a sample decoded
            assert deserialize_message(received[k][1], cls) == deserialize_message(carried[k], cls)
    assert len(run["dds"]["angles"]) >= FRAMES - 2 and len(run["dds"]["cycles"]) >= 1    # rates: a frame late


def test_no_ros_subscription_while_no_client_subscribes(run):
    assert all(mine == 0 for mine, _ in run["before"].values()), run["before"]
    for topic, (mine, total) in run["during"].items():
        assert mine == 1 and total == run["before"][topic][1] + 1, topic
        assert run["after"][topic] == run["before"][topic], topic       # unsubscribed: gone again


def test_a_replay_never_waits_for_the_bridge(run):
    from wheelchair_ros.launch import graph_requirements
    from wheelchair_ros.nodes.flow import FLOW_NODES

    assert NODE_NAME not in run["flow_publishers"] and run["flow_publishers"]      # filter_projection, kinematics
    assert NODE_NAME not in FLOW_NODES
    assert not any(r.endswith(f" {NODE_NAME}") for r in graph_requirements([*FLOW_NODES, "marker_source", NODE_NAME]))


def test_a_non_loopback_bind_is_refused_unless_asked(run):
    from wheelchair_ros.nodes.runtime import EXIT_CONFIG

    code, output = run["refused"]
    assert code == EXIT_CONFIG, output
    assert "'0.0.0.0' is not a loopback address" in output and "allow_remote:=true" in output, output
    assert "Traceback" not in output
    assert run["asked_server_info"]["op"] == "serverInfo"
    assert "serving ws://0.0.0.0:" in run["asked_output"]


def layout_references(doc) -> list[tuple[str, str]]:
    """(topic, field path) of every message path and topic a Foxglove layout names."""
    refs = []
    for panel in doc["configById"].values():
        paths = [panel["topicPath"]] if "topicPath" in panel else []
        paths += [p["value"] for p in panel.get("paths", [])]
        refs += [(p.split(".", 1) + [""])[:2] for p in paths]
        refs += [(t, "") for t in panel.get("topics", {})]
    return [tuple(r) for r in refs]


def field_exists(types: dict, type_name: str, path: str) -> bool:
    """``path`` (``a.b[2].c``) names fields of ``type_name`` (rosbags' parsed definitions); an index only on
    an array or a sequence."""
    from rosbags.interfaces import Nodetype

    for part in filter(None, path.split(".")):
        name, indexed = re.fullmatch(r"(\w+)((?:\[\d+\])?)", part).groups()
        fields = dict(types[type_name][1])
        if name not in fields:
            return False
        kind, detail = fields[name]
        if indexed:
            if kind not in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                return False
            kind, detail = detail[0]
        if kind == Nodetype.NAME:
            type_name = detail
    return True


def test_the_layout_names_only_topics_and_fields_the_bridge_advertises(run):
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import get_types_from_msg
    from visualization_msgs.msg import MarkerArray

    from wheelchair_ros.nodes import session

    doc = json.loads(LAYOUT.read_text())
    refs = layout_references(doc)
    topics = {t for t, _ in refs}
    solutions = session.topic("cycle_solutions")
    assert solutions in topics                           # the live cost table
    if cycle_solution_class() is None:                   # not built in this checkout: nothing publishes it
        assert solutions not in run["channels"]
        refs = [r for r in refs if r[0] != solutions]
    assert {t for t, _ in refs} <= set(run["channels"]), sorted({t for t, _ in refs} - set(run["channels"]))
    for topic, path in refs:
        ch = run["channels"][topic]
        assert field_exists(get_types_from_msg(ch["schema"], ch["schemaName"]), ch["schemaName"], path), \
            f"{topic}.{path}: no such field in {ch['schemaName']}"
    stick = [p for p in doc["configById"].values() if session.topic("stick_figure") in p.get("topics", {})]
    frames = {m.header.frame_id for m in deserialize_message(run["dds"]["stick_figure"][0], MarkerArray).markers}
    assert len(stick) == 1 and frames == {stick[0]["followTf"]}     # the stick figure's own frame: no /tf
    for key in ("Plot!horizon_angles", "Plot!joint_angles", "Plot!segment_energies", "StateTransitions!stroke_events",
                "Table!cycle_parameters", "Table!cycle_cost"):
        assert key in doc["configById"], key


def test_a_path_check_finds_a_wrong_field():
    from rosbags.typesys import get_types_from_msg

    from wheelchair_ros.bags.definitions import complete_definition

    t = "wheelchair_msgs/msg/CycleSummary"
    types = get_types_from_msg(complete_definition(t), t)
    assert field_exists(types, t, "parameters.wheel_speed") and field_exists(types, t, "notes[0]")
    assert not field_exists(types, t, "parameters.no_such") and not field_exists(types, t, "cycle_index[0]")
