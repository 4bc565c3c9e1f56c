"""Test session set-up shared by every test module.

Every test run gets a private ROS domain (1-101, held by a lock file so parallel runs on one
machine never share one), localhost-only discovery, the project's Fast DDS profile, a temporary
ROS_LOG_DIR and Python's fault handler (a child that crashes prints its stack), all through
``os.environ`` so child processes inherit them. At the end the Fast DDS shared-memory files left
by killed processes are removed.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from wheelchair_ros import rosenv

ROOT = Path(__file__).resolve().parents[1]
_domain_lock = None     # held for the whole run


def _reserve_domain_id() -> int:
    global _domain_lock
    domain, _domain_lock = rosenv.reserve_private_domain_id()
    return domain


def pytest_configure(config):
    log_dir = tempfile.mkdtemp(prefix="wheelchair_ros_logs_")
    os.environ.update(rosenv.ros_environment(domain_id=_reserve_domain_id(), log_dir=log_dir))
    os.environ["PYTHONUNBUFFERED"] = "1"
    # a child that dies of SIGSEGV/SIGABRT prints every thread's Python stack: a crash in a node's
    # teardown (seen once under load: test_node_process_stops_promptly_while_a_worker_thread_is_busy,
    # rc -11) then says where it was
    os.environ["PYTHONFAULTHANDLER"] = "1"


def pytest_unconfigure(config):
    from ros_helpers import clean_fastdds_shm

    clean_fastdds_shm()


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.fixture
def ros_context():
    """An rclpy context of its own for one test, shut down afterwards."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    if ctx.ok():
        rclpy.shutdown(context=ctx)


@pytest.fixture
def executor(ros_context):
    """A single-threaded executor on the test's own context."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    ex.shutdown()


@pytest.fixture
def node(ros_context, executor):
    """A node of the test process, added to ``executor``."""
    from rclpy.node import Node

    n = Node("test_client", context=ros_context)
    executor.add_node(n)
    yield n
    n.destroy_node()
