"""The environment every project process gets: localhost discovery, profile, imports, colcon, CLI."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import pytest
from hostile_cases import Case
from ros_helpers import ROOT, spawn, stop

from wheelchair_ros import rosenv

SPDP_MULTICAST_HEX = "0100FFEF"  # 239.255.0.1, the Fast DDS discovery group, as /proc/net/igmp prints it


def test_inherited_discovery_range_never_widens_discovery():
    env = rosenv.ros_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "PATH": "/bin"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == rosenv.fastdds_profile()
    assert os.path.exists(env["FASTDDS_DEFAULT_PROFILES_FILE"])
    assert sys.prefix in env["AMENT_PREFIX_PATH"].split(os.pathsep)


def test_only_the_project_option_widens_discovery():
    assert rosenv.ros_environment({}, discovery_range="subnet")["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert rosenv.split_discovery_option(["--dds-discovery", "subnet", "--ros-args"]) == ("subnet", ["--ros-args"])
    assert rosenv.split_discovery_option(["-x"]) == ("localhost", ["-x"])
    with pytest.raises(ValueError, match="choose one of"):
        rosenv.split_discovery_option(["--dds-discovery=everywhere"])
    with pytest.raises(ValueError, match="outside 0-232"):
        rosenv.ros_environment({}, domain_id=300)


def test_test_session_environment_is_private_and_local():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101
    assert os.environ["ROS_LOG_DIR"].startswith(tempfile.gettempdir())


def _multicast_memberships() -> list[str]:
    """Interfaces other than loopback that have joined the Fast DDS discovery multicast group."""
    joined, device = [], None
    with open("/proc/net/igmp") as fh:
        for line in fh.readlines()[1:]:
            if not line.startswith(("\t", " ")):
                device = line.split()[1]
            elif line.split()[0] == SPDP_MULTICAST_HEX and device != "lo":
                joined.append(device)
    return joined


@pytest.mark.timeout(60)
def test_project_node_sends_no_discovery_beyond_loopback_even_if_the_shell_says_subnet():
    """A node started through the project's entry point, from a shell that exported SUBNET, joins no
    multicast group on a real interface (with SUBNET, Fast DDS joins 239.255.0.1 on eth0)."""
    assert _multicast_memberships() == [], "another process already joined the discovery group"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    node = spawn(["-m", "wheelchair_ros.nodes.echo"], env=env)
    try:
        time.sleep(2.0)
        assert node.poll() is None, node.stdout.read()
        assert _multicast_memberships() == []
    finally:
        rc, out = stop(node)
    assert rc == 0, out


def _rtps_ports(domain: int) -> range:
    """The well-known RTPS ports of a domain (spec 9.6.1.1: PB 7400, DG 250): discovery and user traffic."""
    return range(7400 + 250 * domain, 7400 + 250 * (domain + 1))


def _udp_sockets(pid: int, deadline_s: float = 30.0) -> list:
    import psutil

    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        socks = [c for c in psutil.Process(pid).net_connections(kind="udp4")
                 if c.laddr.port in _rtps_ports(int(os.environ["ROS_DOMAIN_ID"]))]
        if socks:
            return socks
        time.sleep(0.2)
    raise AssertionError("the node opened no RTPS socket")


@pytest.mark.timeout(60)
def test_project_node_receives_dds_traffic_on_loopback_only():
    """Every receiving socket of a node (the domain's RTPS ports) binds 127.0.0.1, not 0.0.0.0, even
    from a shell that exported SUBNET: the shipped profile restricts UDPv4 to the loopback interface."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    node = spawn(["-m", "wheelchair_ros.nodes.echo"], env=env)
    try:
        _udp_sockets(node.pid)              # wait for the participant
        time.sleep(1.0)                     # by now every transport has bound its ports
        socks = _udp_sockets(node.pid)
        assert node.poll() is None
    finally:
        rc, out = stop(node)
    assert rc == 0, out
    assert sorted({c.laddr.ip for c in socks}) == ["127.0.0.1"], socks


def test_subnet_option_selects_the_unrestricted_profile_and_keeps_a_users_own():
    loopback, subnet = rosenv.fastdds_profile("localhost"), rosenv.fastdds_profile("subnet")
    assert "<address>127.0.0.1</address>" in open(loopback).read()
    assert "interfaceWhiteList" not in open(subnet).read() and "allowlist" not in open(subnet).read()
    assert rosenv.ros_environment({}, discovery_range="subnet")["FASTDDS_DEFAULT_PROFILES_FILE"] == subnet
    # a profile inherited from one of our own processes follows the range; a user's own is kept
    assert rosenv.ros_environment({"FASTDDS_DEFAULT_PROFILES_FILE": loopback},
                                  discovery_range="subnet")["FASTDDS_DEFAULT_PROFILES_FILE"] == subnet
    assert rosenv.ros_environment({"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/lab.xml"},
                                  discovery_range="subnet")["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/lab.xml"
    assert rosenv.ros_environment({}, discovery_range="off")["FASTDDS_DEFAULT_PROFILES_FILE"] == loopback


def test_science_core_imports_without_rclpy():
    code = ("import sys, pkgutil, importlib, wheelchair_ros.model as m, wheelchair_ros.analysis as a\n"
            "for pkg in (m, a):\n"
            "    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
            "        importlib.import_module(info.name)\n"
            "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('rclpy', 'rosidl_parser', 'wheelchair_msgs'))\n"
            "print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


def test_colcon_lists_both_packages_in_dependency_order():
    res = subprocess.run([os.path.join(sys.prefix, "bin", "colcon"), "--log-base", os.devnull, "list",
                          "--topological-order", "--paths", ".", "msg_schemas"],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    rows = [line.split("\t") for line in res.stdout.splitlines()]
    assert [(r[0], r[2]) for r in rows] == [("wheelchair_msgs", "(ros.ament_cmake)"),
                                            ("wheelchair_ros", "(ros.ament_python)")]


def test_cli_help_lists_every_command():
    res = subprocess.run([os.path.join(sys.prefix, "bin", "wheelchair-ros"), "--help"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "dds-check" in res.stdout and "--dds-discovery" in res.stdout


@pytest.mark.timeout(120)
def test_dds_check_demo_measures_discovery_and_round_trips():
    res = subprocess.run([os.path.join(sys.prefix, "bin", "wheelchair-ros"), "dds-check", "--count", "50"],
                         capture_output=True, text=True, timeout=100)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "discovery: first echo" in res.stdout and "50 of 50" in res.stdout and "lost 0" in res.stdout


@pytest.mark.timeout(60)
def test_node_process_exits_cleanly_on_sigterm_and_sigint():
    import signal

    for sig in (signal.SIGTERM, signal.SIGINT):
        node = spawn(["-m", "wheelchair_ros.nodes.echo"])
        time.sleep(1.0)
        rc, out = stop(node, sig)
        assert rc == 0, (sig, out)


@pytest.mark.timeout(60)
def test_shared_memory_left_by_a_killed_node_is_cleaned():
    import signal

    from ros_helpers import clean_fastdds_shm

    before = set(os.listdir("/dev/shm"))
    node = spawn(["-m", "wheelchair_ros.nodes.echo"])
    time.sleep(1.5)
    stop(node, signal.SIGKILL)
    left = {f for f in set(os.listdir("/dev/shm")) - before if "fastdds" in f}
    assert left, "a killed Fast DDS participant normally leaves its segments behind"
    clean_fastdds_shm()
    remaining = left & set(os.listdir("/dev/shm"))
    in_use = _mapped_by_live_processes()
    zombies = {f for f in remaining if f.removesuffix("_el") not in in_use and f not in in_use}
    assert not zombies, "zombie shared memory was not removed"


def _mapped_by_live_processes() -> set[str]:
    """Names of /dev/shm files that some running process has mapped (other test runs' participants)."""
    names = set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/maps") as fh:
                names.update(line.split("/dev/shm/", 1)[1].strip() for line in fh if "/dev/shm/" in line)
        except OSError:
            continue
    return names


BUSY_NODE = """
import threading, time
from wheelchair_ros.nodes.runtime import run_nodes

def make(stop):
    from rclpy.node import Node
    threading.Thread(target=time.sleep, args=(120,), name="busy_compile").start()
    print("ready", flush=True)
    return Node("busy_worker_node")

raise SystemExit(run_nodes([make], ["busy"]))
"""


@pytest.mark.timeout(60)
def test_node_process_stops_promptly_while_a_worker_thread_is_busy():
    """A node whose worker is stuck in uninterruptible work (a numba compile) still ends on SIGINT."""
    import signal

    node = spawn(["-c", BUSY_NODE])
    assert node.stdout.readline().strip() == "ready"
    time.sleep(0.5)
    t0 = time.monotonic()
    rc, out = stop(node, signal.SIGINT, timeout=20.0)
    assert rc == 0, out
    assert time.monotonic() - t0 < 10.0
    assert "busy worker thread(s): busy_compile" in out


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux scheduling policies")
def test_cpu_policy_is_set_before_rclpy_so_every_thread_has_it():
    """The recorder runs SCHED_BATCH by default (all threads, DDS ones included); --cpu-policy overrides."""
    import signal

    for extra, policy in (([], os.SCHED_BATCH), (["--cpu-policy", "normal"], os.SCHED_OTHER),
                          (["--cpu-policy=idle"], os.SCHED_IDLE)):
        out_dir = tempfile.mkdtemp(prefix="policy_")
        node = spawn(["-m", "wheelchair_ros.nodes.recorder", *extra, "--ros-args", "-p", f"output:={out_dir}/bag"])
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not any(
                    open(f"/proc/{node.pid}/task/{t}/comm").read().startswith("dds.")
                    for t in os.listdir(f"/proc/{node.pid}/task")):
                time.sleep(0.1)
            threads = os.listdir(f"/proc/{node.pid}/task")
            assert len(threads) > 3
            assert {os.sched_getscheduler(int(t)) for t in threads} == {policy}
        finally:
            rc, out = stop(node, signal.SIGINT)
        assert rc == 0, out
    rc = subprocess.run([sys.executable, "-m", "wheelchair_ros.nodes.recorder", "--cpu-policy", "fast"],
                        capture_output=True, text=True, timeout=60)
    assert rc.returncode != 0 and "--cpu-policy 'fast': choose one of normal, batch, idle" in rc.stderr


HOSTILE_CASES = [
    Case("DDS exposure", "a node started from a shell that exported SUBNET",
         "no multicast group joined beyond loopback", "test_project_node_sends_no_discovery_beyond_loopback_even_if_the_shell_says_subnet"),
    Case("DDS exposure", "a node's receiving sockets (the domain's RTPS ports)", "all bound to 127.0.0.1, none to 0.0.0.0",
         "test_project_node_receives_dds_traffic_on_loopback_only"),
]
