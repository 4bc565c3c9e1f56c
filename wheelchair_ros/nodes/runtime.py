"""Process runtime of the project's nodes: environment, rclpy init, signals, executor, teardown.

rclpy's own signal handlers turn SIGTERM into an ExternalShutdownException that sometimes escapes
as an RCLError, so the runtime installs its own handlers that only set an event, spins in short
``spin_once`` steps and tears down in a fixed order (ROS2_PIP.md, section 6). SIGINT and SIGTERM
both end the process with exit code 0.

Exit codes of a node process: 0 done (or stopped), 3 a replay that completed with data missing,
1 a failure that a restart may cure (a lost capture system), :data:`EXIT_CONFIG` (2) a
configuration or input error that no restart can cure: an unreadable file or bag, a bad source
spec, a parameter that contradicts the data. A node signals it by raising :class:`ConfigError`
(while it is built or in a callback: the process prints one line ``NODE: reason``, no traceback)
or, from a thread, by logging the reason once and calling ``stop.finish(EXIT_CONFIG, reason)``. A
launcher never restarts it. ROS arguments rcl cannot parse (a missing or malformed
``--params-file``) are such an error too: one line naming the file and what is wrong.

CPU policy (``--cpu-policy normal|batch|idle``, Linux): nodes whose work is throughput, not latency
(the recorder, the stroke solver) run ``batch`` by default. They keep their full share of the CPU
but, as SCHED_BATCH, do not preempt the live chain (source -> filter_projection -> kinematics)
when they wake; on 2 cores at 1 kHz that took the pipeline's p99 latency from 30-45 ms to about
9 ms (bench/bench_pipeline.py). The policy is set before rclpy starts, so the DDS threads inherit it.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from wheelchair_ros import rosenv

EXIT_CONFIG = 2     # a configuration or input error: retrying cannot help, a launcher never restarts it
EXECUTORS = ("single", "events")
CPU_POLICY_OPTION = "--cpu-policy"
CPU_POLICIES = {"normal": "SCHED_OTHER", "batch": "SCHED_BATCH", "idle": "SCHED_IDLE"}


class ConfigError(RuntimeError):
    """A node that cannot run with its configuration or its input (retrying cannot help): the
    process ends with :data:`EXIT_CONFIG` and this message as its one error line."""


class StopEvent(threading.Event):
    """The event that ends a node process; ``finish(code)`` also sets the process's exit code.

    A node that is done (a bag source at its end) calls ``finish()``; one that cannot go on (a
    lost capture-system connection) calls ``finish(1, reason)`` so a launcher can restart it.

    SIGINT/SIGTERM call :meth:`interrupt`. It stops the process, unless a node has taken the
    interrupt (``takes_interrupt``: a replaying source, which ends its stream, waits until the
    pipeline has taken in what it sent, then finishes); a second signal stops at once.
    """

    def __init__(self) -> None:
        super().__init__()
        self.exit_code = 0
        self.reason = ""
        self.cpu_policy = "normal"
        self.takes_interrupt = False
        self.interrupted = threading.Event()

    def finish(self, code: int = 0, reason: str = "") -> None:
        if not self.is_set():
            self.exit_code, self.reason = code, reason
        self.set()

    def interrupt(self) -> None:
        if self.takes_interrupt and not self.interrupted.is_set():
            self.interrupted.set()
        else:
            self.set()


def split_cpu_policy_option(argv: list[str], default: str = "normal") -> tuple[str, list[str]]:
    """Take ``--cpu-policy POLICY`` (or ``--cpu-policy=POLICY``) out of ``argv``."""
    try:
        return rosenv.split_option(argv, CPU_POLICY_OPTION, CPU_POLICIES, default)
    except ValueError as exc:          # a CLI error: the message, not a traceback
        raise SystemExit(str(exc)) from None


def apply_cpu_policy(policy: str) -> str:
    """Give the calling thread (and every thread it starts later) a Linux scheduling policy.

    Returns what was applied, or why nothing was: ``batch``/``idle`` need no privileges, but other
    systems have no ``sched_setscheduler``.
    """
    if policy == "normal":
        return policy
    if not hasattr(os, "sched_setscheduler"):
        return f"normal ({policy} is Linux only)"
    try:
        os.sched_setscheduler(0, getattr(os, CPU_POLICIES[policy]), os.sched_param(0))
    except OSError as exc:
        return f"normal (could not set {policy}: {exc.strerror})"
    return policy


def ros_arguments_problem(args: Sequence[str]) -> str:
    """What rcl finds wrong in ``args`` (``--ros-args ...``), '' when it parses them: rcl's own
    parser on a throwaway context, its log line kept quiet."""
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    context = rclpy.Context()
    try:
        with _quiet_rcl():
            rclpy.init(args=["check", *args], context=context)
    except _rclpy.RCLError as exc:
        return rcl_error_text(exc)
    rclpy.shutdown(context=context)
    return ""


@contextlib.contextmanager
def _quiet_rcl():
    """rcl's own log line for arguments it cannot parse is kept quiet: the error says it once."""
    import rclpy.logging

    level = rclpy.logging.get_logger_level("rcl")
    rclpy.logging.set_logger_level("rcl", rclpy.logging.LoggingSeverity.FATAL)
    try:
        yield
    finally:
        rclpy.logging.set_logger_level("rcl", level)


def rcl_error_text(exc: Exception) -> str:
    """rcl's argument error in one line: ``--params-file F: why`` without rcl's source locations."""
    text = " ".join(str(exc).split())
    text = re.sub(r",? at /\S+:\d+", "", text).removeprefix("failed to initialize rcl: ")
    m = re.match(r"Couldn't parse params file: '(--params-file [^']*)'\. Error: (.*)", text)
    return f"{m.group(1)}: cannot be read as ROS parameters ({m.group(2).rstrip('. ')})" if m else text


def init(argv: Sequence[str], cpu_policy: str = "normal") -> tuple[list[str], StopEvent]:
    """Apply the CPU policy, the project's ROS environment, ``rclpy.init`` and signal handling.

    Takes ``--cpu-policy`` and ``--dds-discovery`` out of ``argv``; returns the non-ROS arguments
    (for argparse) and an event that is set on SIGINT/SIGTERM (or by a node that is done).
    """
    policy, argv = split_cpu_policy_option(list(argv), cpu_policy)
    applied = apply_cpu_policy(policy)
    discovery, argv = rosenv.split_discovery_option(argv)
    rosenv.apply(discovery)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    try:
        with _quiet_rcl():
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.RCLError as exc:      # ROS arguments rcl cannot parse: no retry helps
        raise ConfigError(rcl_error_text(exc)) from None
    stop = StopEvent()
    stop.cpu_policy = applied

    def handler(signum, frame):
        stop.interrupt()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return remove_ros_args(args=argv), stop


def make_executor(kind: str = "single"):
    """A single-threaded executor, or rclpy's EventsExecutor (a many times higher message rate:
    ``bench/bench_executors.py`` measured 14.6x on 2 cores, where the single-threaded one fell behind)."""
    from rclpy.executors import SingleThreadedExecutor

    if kind == "single":
        return SingleThreadedExecutor()
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    raise ValueError(f"executor {kind!r}: choose one of {', '.join(EXECUTORS)}")


def spin_until(nodes: Sequence, stop: threading.Event, executor_kind: str = "single",
               drain_idle_s: float = 0.2, drain_max_s: float = 3.0) -> int:
    """Spin ``nodes`` until ``stop`` is set, then destroy them and shut rclpy down.

    After the stop the executor goes on until nothing has been ready for ``drain_idle_s`` (at
    most ``drain_max_s``), so messages already delivered (the last frames of a finished source,
    or what a recorder still has queued on SIGINT) are processed before the nodes go, even when
    another thread (a first numba compile) slows this one down. Returns the exit code:
    ``stop.exit_code`` for a :class:`StopEvent`, else 0.
    """
    import rclpy

    executor = make_executor(executor_kind)
    for node in nodes:
        executor.add_node(node)
        # also warms rclpy's logging: its first call inspects every loaded module (~0.1 s), which
        # must not happen while the first frames of a 1 kHz stream wait
        node.get_logger().info(f"running ({executor_kind} executor, CPU policy {getattr(stop, 'cpu_policy', 'normal')}, "
                               f"ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')})")
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        _drain(executor, drain_idle_s, drain_max_s)
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        if rclpy.ok():
            rclpy.shutdown()
    return getattr(stop, "exit_code", 0)


def _drain(executor, idle_s: float, max_s: float, step_s: float = 0.02) -> None:
    """Spin until no callback has run for ``idle_s`` (a ``spin_once`` that waits its whole
    timeout found nothing ready), or for ``max_s`` at most."""
    import time

    import rclpy

    start = idle_since = time.monotonic()
    while rclpy.ok() and time.monotonic() - start < max_s:
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=step_s)
        now = time.monotonic()
        if now - t0 < 0.9 * step_s:
            idle_since = now
        elif now - idle_since >= idle_s:
            return


def run_nodes(factories: Sequence[Callable[[threading.Event], object]],
              argv: Sequence[str] | None = None, executor_kind: str = "single", cpu_policy: str = "normal") -> int:
    """Entry point body of a node process: init, build the nodes, spin, tear down.

    Each factory gets the stop event, so a node that is done (a finished bag source) can end
    the process by setting it. ``cpu_policy`` is the default of ``--cpu-policy``.
    """
    nodes: list = []
    try:
        _, stop = init(sys.argv if argv is None else argv, cpu_policy)
        for factory in factories:
            nodes.append(factory(stop))
        code = spin_until(nodes, stop, executor_kind)
    except ConfigError as exc:       # while a node was built, or raised by one of its callbacks
        code = _config_error(factories, nodes, exc)
    _exit_without_busy_workers(code)
    return code


def _name(factories) -> str:
    """The node names of ``factories`` (their module's ``NODE_NAME``, else the module's last part)."""
    names = []
    for f in factories:
        glob = getattr(f, "__globals__", {})
        spec = glob.get("__spec__")
        module = spec.name if spec is not None else getattr(f, "__module__", "") or "node"
        names.append(glob.get("NODE_NAME") or module.rsplit(".", 1)[-1])
    return ", ".join(names)


def _config_error(factories, nodes, exc: ConfigError) -> int:
    """One line naming the error (no traceback), the nodes built so far destroyed, rclpy shut down."""
    import rclpy

    print(f"{_name(factories)}: {exc}", file=sys.stderr, flush=True)
    destroy_quietly(nodes, exc)
    if rclpy.ok():
        rclpy.shutdown()
    return EXIT_CONFIG


def destroy_quietly(nodes: Sequence, exc: BaseException) -> None:
    """Destroy ``nodes`` and the node whose ``__init__`` raised ``exc`` (before rclpy's shutdown,
    which would call its ``destroy_node`` on parts it never built) after a :class:`ConfigError`.
    Some may be destroyed already (by spin_until's teardown); a node's own teardown that fails on
    a half-built node is replaced by rclpy's, so its handles go all the same."""
    import traceback

    from rclpy.node import Node

    half_built = [f.f_locals.get("self") for f, _ in traceback.walk_tb(exc.__traceback__)]
    for node in [*nodes, *(n for n in half_built if isinstance(n, Node) and n not in nodes)]:
        try:
            node.destroy_node()
        except Exception:        # already destroyed, or half built
            try:
                Node.destroy_node(node)
            except Exception:    # already destroyed
                pass


def _exit_without_busy_workers(code: int) -> None:
    """End the process now if another thread is still alive after the nodes were torn down.

    Python joins worker threads at exit, and one inside compiled code (the solver's first numba
    compile takes 15-30 s) cannot be interrupted, so a stopped node would linger and be killed
    by the launcher; a daemon thread caught in LLVM while the interpreter finalizes aborts the
    process. The nodes are already destroyed here, so nothing is lost by not waiting.
    """
    others = [t for t in threading.enumerate() if t is not threading.main_thread() and t.is_alive()]
    if not others:
        return
    busy = [t.name for t in others if not t.daemon]
    if busy:
        print(f"exiting without waiting for {len(busy)} busy worker thread(s): {', '.join(busy)}",
              file=sys.stderr, flush=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
