"""Start the pipeline's nodes: as separate processes (supervised) or together in one process.

A pipeline is a list of :class:`NodeSpec`. Nodes are known by name in :data:`NODES` (module with
``main(argv)`` and ``make_node(stop, parameter_overrides)``); :func:`pipeline_specs` builds the
pipeline from the nodes whose modules exist, so nodes added later join by name.

Separate processes (:class:`Launcher`): every child gets :func:`wheelchair_ros.rosenv.ros_environment`
(localhost discovery unless the launcher was given another range), runs in its own process group,
and its output is shown line by line with a ``[name]`` prefix. A child that dies (exit code 1 or a
signal) is restarted up to ``max_restarts`` times while the others keep running, and reported. A
child that exits with :data:`EXIT_CONFIG` (2: a configuration or input error, e.g. a file that
cannot be read; its one error line is shown once) is never restarted, since retrying cannot help,
and the launch ends with :data:`EXIT_FAILED`. The child with ``ends_launch`` (the source) ends the
launch when it ends for good: exiting cleanly (a bag at its end: 0, or 3 with data missing), or
failing with no restart left (:data:`EXIT_FAILED`, the reason in one line). Another child that
ends with 3 (a player whose subscribers did not acknowledge everything) is not restarted, since a
second replay would duplicate what did arrive; the launch's end names the data missing. Shutdown (Ctrl-C,
SIGTERM, or that end) stops children in :data:`SHUTDOWN_ORDER` with SIGINT (SIGTERM after a
failure), so the source stops first and the recorder, started first, closes its bag last.

A node with ``standby`` (the recorder) also has a warm standby process (``--standby``, see
:mod:`wheelchair_ros.nodes.recorder`): subscribed, not writing. When the recorder dies the standby
continues the same bag within tens of milliseconds (the kernel frees the bag's lock) and becomes
the recorder, and the launcher starts a new standby (each death counts as a restart). Without a
standby alive, the restarted recorder continues the same bag too: a launch writes one bag directory.

Before anything starts, :func:`check_params_file` and :func:`check_record_dir` refuse a params file
that rcl cannot parse and a ``--record`` place where no directory can be made, in one line each.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from wheelchair_ros import rosenv
from wheelchair_ros.nodes.flow import ACK_TIMEOUT, EACH_CYCLE_NODE, END_TIMEOUT, FLOW_NODES
from wheelchair_ros.nodes.runtime import EXIT_CONFIG

NODES = {
    "recorder": "wheelchair_ros.nodes.recorder",
    "filter_projection": "wheelchair_ros.nodes.filter_projection",
    "kinematics": "wheelchair_ros.nodes.kinematics",
    "stroke_solver": "wheelchair_ros.nodes.stroke_solver",
    "marker_source": "wheelchair_ros.nodes.marker_source",
    "player": "wheelchair_ros.nodes.player",
}
PIPELINE_ORDER = ("recorder", "filter_projection", "kinematics", "stroke_solver", "marker_source")
# stopped upstream first, so each stage takes in what the one before sent; the recorder closes last
SHUTDOWN_ORDER = ("marker_source", "player", "filter_projection", "kinematics", "stroke_solver", "recorder")
EXIT_COMPLETE, EXIT_FAILED, EXIT_GAPS = 0, 1, 3   # 3: the run completed, but data is missing (named)
EXIT_USAGE = 2    # the launch cannot start (a params file rcl cannot parse): nothing was started
# EXIT_CONFIG (2, from runtime): a child's configuration or input error; never restarted, the launch fails
RAW_MARKER_SUBSCRIBERS = ("recorder", "filter_projection")
# topics each node publishes and subscribes (relative to the namespace); the source waits for them
PUBLISHES = {"marker_source": ("markers/raw", "/diagnostics"),
             "filter_projection": ("markers/filtered", "sagittal"),
             "kinematics": ("angles", "energies", "events", "cycles", "stick_figure")}
SUBSCRIBES = {"filter_projection": ("markers/raw",), "kinematics": ("sagittal",), "stroke_solver": ("cycles",)}
SOURCE_WAIT_TIMEOUT = 120.0   # [s] a loaded machine may take tens of seconds to start five Python nodes
COLD_RESTART_STANDBY_DELAY = 3.0  # [s] after a restart without a standby, before a new standby is started


class LaunchError(RuntimeError):
    """A pipeline that cannot be started (unknown node, bad source)."""


@dataclass
class NodeSpec:
    """One node of a launch: ``name`` (a key of :data:`NODES`, or any label with ``module`` set)."""

    name: str
    params: dict = field(default_factory=dict)
    module: str = ""
    restart: bool = True
    max_restarts: int = 3
    ends_launch: bool = False      # its end for good (clean, or failed with no restart left) ends the launch
    stop_timeout: float = 10.0     # [s] after SIGINT before SIGKILL
    standby: bool = False          # keep a warm standby process (``--standby``) that continues its work
    continues: bool = False        # a restart continues its predecessor's work (started with ``--standby``)

    def __post_init__(self) -> None:
        if not self.module:
            if self.name not in NODES:
                raise LaunchError(f"unknown node {self.name!r}; known: {', '.join(NODES)}")
            self.module = NODES[self.name]


def node_available(name: str) -> bool:
    return importlib.util.find_spec(NODES[name]) is not None


def default_params_file() -> Path | None:
    """The installed ``config/pipeline.yaml`` (:func:`wheelchair_ros.share.config_dir`), when there is one."""
    from wheelchair_ros.share import DataNotFoundError, config_dir

    try:
        f = config_dir() / "pipeline.yaml"
    except DataNotFoundError:
        return None
    return f if f.exists() else None


MARKER_SET_NODES = ("filter_projection", "kinematics")   # the nodes that read a marker set


def pipeline_specs(source: str, record: str | None = None, nodes: Sequence[str] | None = None,
                   source_params: dict | None = None, markers: str | None = None,
                   calibration: str | None = None, solve_each_cycle: bool = False) -> list[NodeSpec]:
    """The pipeline for ``source`` (``bag:FILE``, ``file:TRIAL``, ``qtm:HOST``, ``mocap4r2:TOPIC``).

    ``nodes``: names to run (default: every node of :data:`PIPELINE_ORDER` whose module exists,
    the recorder only with ``record``). ``record``: a directory; the bag goes into
    ``record/<source name>_<UTC time>``. ``markers``: a marker-set file for every node that reads
    one (as ``analyze --markers``); it is loaded here, so a bad file fails before anything starts.
    ``calibration``: a CAST calibration file for filter_projection (as ``analyze --calibration``),
    read here for the same reason. ``solve_each_cycle``: the stroke solver publishes each cycle's
    cost on ``cycle_solutions``; in a bag/file replay it solves every cycle and the source waits for it.
    """
    from wheelchair_ros.analysis.errors import AnalysisError
    from wheelchair_ros.analysis.markerset import load_marker_set
    from wheelchair_ros.nodes.sources import SourceError, SourceSpec
    from wheelchair_ros.share import is_bare_name

    if markers:
        try:
            load_marker_set(markers)
        except AnalysisError as exc:
            raise LaunchError(str(exc)) from exc
        markers = markers if is_bare_name(markers) else str(Path(markers).resolve())   # nodes run elsewhere
    if calibration:
        from wheelchair_ros.analysis.cast import read_calibration

        try:
            read_calibration(calibration)
        except AnalysisError as exc:
            raise LaunchError(str(exc)) from exc
        calibration = str(Path(calibration).resolve())

    try:
        spec = SourceSpec.parse(source)
    except SourceError as exc:
        raise LaunchError(str(exc)) from exc
    names = list(nodes) if nodes else [n for n in PIPELINE_ORDER if n != "recorder" or record]
    unknown = [n for n in names if n not in NODES]
    if unknown:
        raise LaunchError(f"unknown node(s) {', '.join(unknown)}; known: {', '.join(NODES)}")
    if nodes is None:
        names = [n for n in names if node_available(n)]
    missing = [n for n in names if not node_available(n)]
    if missing:
        raise LaunchError(f"node(s) {', '.join(missing)} are not installed in this version")
    if "recorder" in names and not record:
        raise LaunchError("the recorder needs --record DIR")
    if "recorder" in names:
        check_record_dir(record)
    names.sort(key=lambda n: PIPELINE_ORDER.index(n) if n in PIPELINE_ORDER else len(PIPELINE_ORDER))
    specs = []
    for name in names:
        params: dict = {}
        if name == "recorder":
            from wheelchair_ros.bags.recording import fresh_name

            stem = Path(spec.target).stem if spec.kind in ("bag", "file") else spec.kind
            params["output"] = str(fresh_name(Path(record) / f"{stem}_{time.strftime('%Y%m%d_%H%M%S', time.gmtime())}"))
        if markers and name in MARKER_SET_NODES:
            params["marker_set"] = markers
        if calibration and name == "filter_projection":
            params["calibration"] = calibration
        if solve_each_cycle and name == EACH_CYCLE_NODE:
            params.update(solve_each_cycle=True, replay=not spec.live)
        if name == "marker_source":
            params.update({"source": source, **(source_params or {})})
            if not spec.live:
                consumers = flow_consumers(names, solve_each_cycle)
                if consumers:
                    params.setdefault("flow_consumers", consumers)
                params.setdefault("wait_for_subscribers", sum(n in RAW_MARKER_SUBSCRIBERS for n in names))
                if graph_requirements(names, solve_each_cycle):
                    params.setdefault("wait_for_graph", graph_requirements(names, solve_each_cycle))
                params.setdefault("wait_timeout", SOURCE_WAIT_TIMEOUT)
        is_source = name == "marker_source"
        recorder = name == "recorder"
        specs.append(NodeSpec(name, params, ends_launch=is_source, standby=recorder, continues=recorder,
                              stop_timeout=10.0 + (END_TIMEOUT + ACK_TIMEOUT if is_source else 0.0)))
    return specs


def check_record_dir(record: str | Path) -> None:
    """Raise :class:`LaunchError` (one line) unless a bag directory can be made under ``record``:
    its nearest existing ancestor must be a directory where a directory can be created (tried)."""
    import tempfile

    target = Path(record).absolute()
    existing = next(p for p in (target, *target.parents) if p.exists())
    if not existing.is_dir():
        raise LaunchError(f"--record {record}: {existing} is not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".record_check_", dir=existing))
    except OSError as exc:
        raise LaunchError(f"--record {record}: cannot create a directory in {existing} "
                          f"({exc.strerror or exc})") from None


def check_params_file(path: str | Path | None) -> None:
    """Raise :class:`LaunchError` (one line: the file and what is wrong) unless rcl parses ``path``
    as a ROS parameter file, as each node would at its start."""
    if not path:
        return
    f = Path(path)
    if not f.is_file():
        raise LaunchError(f"--params-file {path}: {'not a file' if f.exists() else 'no such file'}")
    from wheelchair_ros.nodes.runtime import ros_arguments_problem

    problem = ros_arguments_problem(["--ros-args", "--params-file", str(path)])
    if problem:
        raise LaunchError(problem)


def flow_consumers(names: Sequence[str], solve_each_cycle: bool = False) -> list[str]:
    """The nodes of ``names`` a bag/file replay waits for: :data:`FLOW_NODES`, and the stroke solver
    when it solves each cycle."""
    return [n for n in names if n in FLOW_NODES or (solve_each_cycle and n == EACH_CYCLE_NODE)]


def graph_requirements(names: Sequence[str], solve_each_cycle: bool = False) -> list[str]:
    """``"TOPIC NODE"`` for every subscription that must exist before a bag/file source streams.

    Each downstream node in ``names`` must have subscribed to its inputs, and the recorder (when
    in ``names``) to every topic the launched nodes publish, so neither a node nor the recording
    misses the first frames. Topics are relative to the namespace (``/diagnostics`` is absolute).
    """
    req = [f"{t} {n}" for n in names for t in SUBSCRIBES.get(n, ())]
    if "recorder" in names:
        req += [f"{t} recorder" for n in names for t in PUBLISHES.get(n, ())]
        if solve_each_cycle and EACH_CYCLE_NODE in names:
            req.append("cycle_solutions recorder")
    return req


def ros_args(params: dict, params_file: str | Path | None) -> list[str]:
    """``--ros-args [--params-file F] -p k:=v ...`` (values written as YAML scalars)."""
    import yaml

    args = ["--ros-args"]
    if params_file:
        args += ["--params-file", str(params_file)]
    for key, value in params.items():
        text = value if isinstance(value, str) else yaml.safe_dump(value, default_flow_style=True).strip()
        if text.endswith("\n...") or text.endswith(" ..."):
            text = text.rsplit("...", 1)[0].strip()
        args += ["-p", f"{key}:={text}"]
    return args


@dataclass
class _Child:
    spec: NodeSpec
    proc: subprocess.Popen
    restarts: int = 0
    reader: threading.Thread | None = None
    last_error: str = ""           # the message of its last ERROR/FATAL log line
    standby: subprocess.Popen | None = None     # its warm standby process (``spec.standby``)
    standby_reader: threading.Thread | None = None
    standby_due: float = float("inf")           # [monotonic s] when to start a standby (none is running)


def _end_process(proc: subprocess.Popen, sig: int, timeout: float) -> None:
    """Send ``sig`` to a running child's process group and wait; SIGKILL after ``timeout`` s."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(timeout)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _end_with_parent() -> None:
    """In a child, before exec (Linux): SIGTERM when the launcher dies, so a killed launcher leaves
    no node behind (each child has its own session, out of reach of the launcher's process group)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)    # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Launcher:
    """Runs ``specs`` as supervised child processes; :meth:`run` returns the launch's exit code."""

    def __init__(self, specs: Sequence[NodeSpec], params_file: str | Path | None = None,
                 discovery_range: str = rosenv.DEFAULT_DISCOVERY_RANGE, out: TextIO = sys.stdout,
                 restart_delay: float = 0.5):
        self.specs = list(specs)
        self.params_file = params_file
        self.discovery_range = discovery_range
        self.out = out
        self.restart_delay = restart_delay
        self.children: list[_Child] = []
        self.failed: list[str] = []
        self.why: dict[str, str] = {}      # failed node -> why, for the last line
        self.aborted = False               # shut down because a node failed for good
        self.restarted: dict[str, int] = {}
        self.data_missing = False
        self.interrupted = ""
        self.stop = threading.Event()
        self._lock = threading.Lock()

    def say(self, name: str, line: str) -> None:
        with self._lock:
            self.out.write(f"[{name}] {line}\n")
            self.out.flush()

    def command(self, spec: NodeSpec, standby: bool = False) -> list[str]:
        return [sys.executable, "-m", spec.module, rosenv.DISCOVERY_OPTION, self.discovery_range,
                *(["--standby"] if standby else []), *ros_args(spec.params, self.params_file)]

    def _spawn(self, spec: NodeSpec, standby: bool = False) -> subprocess.Popen:
        env = rosenv.ros_environment(discovery_range=self.discovery_range)
        env["PYTHONUNBUFFERED"] = "1"
        proc = subprocess.Popen(self.command(spec, standby), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True,
                                preexec_fn=_end_with_parent)
        self.say("launch", f"started {spec.name}{' standby' if standby else ''} (pid {proc.pid})")
        return proc

    def _pipe(self, child: _Child, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            line = line.rstrip("\n")
            if line.startswith(("[ERROR]", "[FATAL]")):
                child.last_error = line.split("]: ", 1)[-1]
            self.say(child.spec.name, line)

    def _watch(self, child: _Child, proc: subprocess.Popen | None = None) -> threading.Thread:
        reader = threading.Thread(target=self._pipe, args=(child, proc or child.proc), daemon=True)
        reader.start()
        if proc is None:
            child.reader = reader
        return reader

    def start(self) -> None:
        for spec in self.specs:
            child = _Child(spec, self._spawn(spec))
            if spec.standby and spec.max_restarts > 0:
                child.standby_due = 0.0       # started by supervise, after every node
            self.children.append(child)
            self._watch(child)

    def _tend_standby(self, child: _Child) -> None:
        """Start a standby when one is due; notice one that ended."""
        if child.standby is None:
            if time.monotonic() >= child.standby_due and not self.stop.is_set():
                child.standby = self._spawn(child.spec, standby=True)
                child.standby_reader = self._watch(child, child.standby)
                child.standby_due = float("inf")
            return
        rc = child.standby.poll()
        if rc is None:
            return
        how = f"signal {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}"
        child.standby = None
        name = child.spec.name
        if rc == EXIT_CONFIG:
            self._config_error(child, f"{name} standby", "")
        elif rc == 0:
            self.say("launch", f"{name} standby ended (exit code 0): the bag is closed")
        elif child.restarts < child.spec.max_restarts:
            child.restarts += 1
            child.standby_due = time.monotonic() + self.restart_delay
            self.say("launch", f"{name} standby died ({how}); starting a new one "
                               f"({child.restarts} of {child.spec.max_restarts})")
        else:
            self.say("launch", f"{name} standby died ({how}) and is not replaced (restarts used up)")

    def _config_error(self, child: _Child, who: str, why_not_restarted: str) -> None:
        """``who`` (a node or its standby) stopped with EXIT_CONFIG: the launch fails and ends."""
        self.say("launch", f"{who} stopped with a configuration or input error (exit code {EXIT_CONFIG}, its "
                           f"error line is above); {why_not_restarted}shutting the pipeline down")
        self._fail(child, f"configuration or input error (exit code {EXIT_CONFIG}), not restarted")
        self.aborted = True
        self.stop.set()

    def _promote(self, child: _Child, how: str) -> None:
        """The node died with its standby alive: the standby has continued its work."""
        name = child.spec.name
        pid = child.standby.pid
        child.proc, child.reader, child.standby = child.standby, child.standby_reader, None
        self.restarted[name] = self.restarted.get(name, 0) + 1
        if child.restarts < child.spec.max_restarts:
            child.restarts += 1
            child.standby_due = time.monotonic() + self.restart_delay
            more = f"a new standby follows ({child.restarts} of {child.spec.max_restarts})"
        else:
            more = "no restart left for a new standby"
        self.say("launch", f"{name} died ({how}); its warm standby (pid {pid}) continues its work; {more}; "
                           f"the other nodes keep running")

    def _exited(self, child: _Child, rc: int) -> None:
        how = f"signal {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}"
        if child.reader is not None:
            child.reader.join(timeout=1.0)
        if rc in (EXIT_COMPLETE, EXIT_GAPS) and child.spec.ends_launch:
            self.data_missing = rc == EXIT_GAPS
            self.say("launch", f"{child.spec.name} finished" + (" with data missing" if self.data_missing else "")
                     + "; shutting the pipeline down")
            self.stop.set()
            return
        if rc in (EXIT_COMPLETE, EXIT_GAPS):    # done; a replay with data missing (3) is not replayed again
            self.data_missing = self.data_missing or rc == EXIT_GAPS
            self.say("launch", f"{child.spec.name} exited ({how}" + (", data missing" if rc == EXIT_GAPS else "") + ")")
            self.children.remove(child)
            if child.standby is not None and child.standby.poll() is None:
                os.killpg(child.standby.pid, signal.SIGTERM)     # nothing left to stand by for
            return
        name = child.spec.name
        if rc == EXIT_CONFIG:
            self._config_error(child, name, "not restarted: retrying cannot help; ")
            return
        if child.spec.standby and child.standby is not None and child.standby.poll() is None:
            self._promote(child, how)
            return
        if child.spec.restart and child.restarts < child.spec.max_restarts:
            child.restarts += 1
            self.restarted[name] = self.restarted.get(name, 0) + 1
            self.say("launch", f"{name} died ({how}); restarting "
                               f"({child.restarts} of {child.spec.max_restarts}); the other nodes keep running")
            time.sleep(self.restart_delay)
            child.proc = self._spawn(child.spec, standby=child.spec.standby or child.spec.continues)
            self._watch(child)
            if child.spec.standby:
                child.standby_due = time.monotonic() + COLD_RESTART_STANDBY_DELAY
            return
        used = f"{child.restarts} restart{'s' if child.restarts != 1 else ''} used"
        self._fail(child, f"died ({how}) and was not restarted ({used})"
                          + (f"; its last error: {child.last_error}" if child.last_error else ""))
        if child.spec.ends_launch:
            self.say("launch", f"{name} died ({how}) and is not restarted ({used}); the pipeline cannot go on "
                               f"without it: shutting the pipeline down")
            self.aborted = True
            self.stop.set()
            return
        self.say("launch", f"{name} died ({how}) and is not restarted ({used}); the other nodes keep running")

    def _fail(self, child: _Child, why: str) -> None:
        self.failed.append(child.spec.name)
        self.why.setdefault(child.spec.name, why)
        self.children.remove(child)
        for proc in (child.standby, child.proc):        # one of them may still run
            if proc is not None:
                _end_process(proc, signal.SIGTERM, child.spec.stop_timeout)

    def supervise(self) -> None:
        """Watch the children until :attr:`stop` is set or none is left."""
        while not self.stop.is_set() and self.children:
            for child in list(self.children):
                self._tend_standby(child)
                if child not in self.children:
                    continue
                rc = child.proc.poll()
                if rc is not None:
                    self._exited(child, rc)
                    if self.stop.is_set():
                        break
            self.stop.wait(0.1)

    def shutdown(self) -> None:
        """SIGINT every child in :data:`SHUTDOWN_ORDER` (the source first, the recorder last) and wait
        for each; SIGKILL one still running after its ``stop_timeout``. A source on SIGINT ends its
        stream and waits until the others have taken in what it sent (exit 3 if they have not).

        After a failure that ended the launch there is no stream to finish: every child gets SIGTERM
        at once (in the same order), which a running node takes like SIGINT and which ends one still
        importing at once and without a traceback, so a pipeline that is starting up ends within
        seconds."""
        def rank(child: _Child) -> float:
            name = child.spec.name
            return SHUTDOWN_ORDER.index(name) if name in SHUTDOWN_ORDER else SHUTDOWN_ORDER.index("recorder") - 0.5

        def signal_child(child: _Child, sig: int) -> None:
            if child.proc.poll() is None:
                try:
                    os.killpg(child.proc.pid, sig)
                except ProcessLookupError:
                    pass

        def stop_standby(child: _Child, sig: int) -> None:
            """A standby stops first, so it never takes over from the node stopping after it."""
            standby = child.standby
            if standby is None:
                return
            _end_process(standby, sig, child.spec.stop_timeout)
            if child.standby_reader is not None:
                child.standby_reader.join(timeout=2.0)
            child.standby = None

        ordered = sorted(self.children, key=rank)
        if self.aborted:
            for child in ordered:
                stop_standby(child, signal.SIGTERM)
                signal_child(child, signal.SIGTERM)
        for child in ordered:
            stop_standby(child, signal.SIGINT)
            timeout = child.spec.stop_timeout
            if child.proc.poll() is None:
                if not self.aborted:
                    signal_child(child, signal.SIGINT)
                try:
                    child.proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    self.say("launch", f"{child.spec.name} did not stop within {timeout:g} s; killing it")
                    os.killpg(child.proc.pid, signal.SIGKILL)
                    child.proc.wait()
                    self.failed.append(child.spec.name)
            rc = child.proc.returncode
            if child.reader is not None:
                child.reader.join(timeout=2.0)
            if rc == EXIT_GAPS and child.spec.ends_launch:
                self.data_missing = True
            elif rc not in (0, None) and not (rc < 0 and -rc == signal.SIGINT) and not self.aborted:
                self.failed.append(child.spec.name)      # (after a failure, one stopped mid-start is not one)
            self.say("launch", f"{child.spec.name} stopped (exit code {rc})")

    def run(self) -> int:
        """Start, supervise until Ctrl-C/SIGTERM, a finished source or a failure that ends the launch,
        shut down. Returns 0 when every stage took in every frame, 3 when the run completed with data
        missing (a restarted node, a gap the source named, the hang guard), 1 when a node failed for
        good (restarts used up, or a configuration or input error: exit code 2 of a node); the last
        line names each failed node and why. A params file rcl cannot parse: one line, nothing started,
        :data:`EXIT_USAGE`."""
        def interrupt(signum, frame) -> None:
            self.interrupted = signal.Signals(signum).name
            self.stop.set()

        try:
            check_params_file(self.params_file)
        except LaunchError as exc:
            print(f"launch: {exc}", file=sys.stderr, flush=True)
            return EXIT_USAGE
        previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            self.supervise()
            if self.interrupted:
                self.say("launch", f"{self.interrupted}: stopping the pipeline (source first, recorder last)")
        finally:
            self.shutdown()
            for s, h in previous.items():
                signal.signal(s, h)
        if self.restarted:
            self.say("launch", "restarted during the run: " + ", ".join(
                f"{n} ({k}x)" for n, k in self.restarted.items()) + "; their outputs have a gap while they were down")
        if self.failed:
            self.say("launch", "failed (exit code 1): " + "; ".join(
                f"{n} {self.why[n]}" if n in self.why else n for n in dict.fromkeys(self.failed)))
            return EXIT_FAILED
        if self.restarted or self.data_missing:
            self.say("launch", f"completed with data missing (exit code {EXIT_GAPS}): "
                               + "; ".join(filter(None, ["the gaps are named above" if self.data_missing else "",
                                                          "restarted nodes lack what arrived while they were down"
                                                          if self.restarted else ""])))
            return EXIT_GAPS
        return EXIT_COMPLETE


def run_one_process(specs: Sequence[NodeSpec], params_file: str | Path | None = None,
                    executor: str = "single") -> int:
    """Every node of ``specs`` in this process, in one executor (single-threaded or events).

    The in-process MultiThreadedExecutor is not offered: it was measured losing reliable messages
    (ROS2_PIP.md section 3). A source that ends (bag/file) ends the process.
    """
    from rclpy.parameter import Parameter

    from wheelchair_ros.nodes import runtime

    check_params_file(params_file)
    argv = [sys.argv[0], "--ros-args"] + (["--params-file", str(params_file)] if params_file else [])
    _, stop = runtime.init(argv)
    nodes = []
    name = ""
    try:
        for spec in specs:
            name = spec.name
            module = importlib.import_module(spec.module)
            overrides = [Parameter(k, value=v) for k, v in spec.params.items()]
            nodes.append(module.make_node(stop, overrides))
        name = ""
        code = runtime.spin_until(nodes, stop, executor)
    except runtime.ConfigError as exc:
        import rclpy

        runtime.destroy_quietly(nodes, exc)
        if rclpy.ok():
            rclpy.shutdown()
        print(f"[{name or 'launch'}] {exc}", file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    if code == EXIT_CONFIG:
        print(f"[launch] failed (exit code 1): {name + ' ' if name else ''}configuration or input error "
              f"(exit code {EXIT_CONFIG})", flush=True)
        return EXIT_FAILED
    return code
