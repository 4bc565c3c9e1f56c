"""stroke_solver node: the stroke solver of :mod:`wheelchair_ros.model.stroke` behind a service and an action.

* ``solve_stroke`` (SolveStroke): the ten clinical parameters (SI, thesis 9.1) plus model options
  and the athlete/chair configuration (``config_name``: a file in config/; ``config_yaml``: inline)
  -> phases, sampled trajectory and energy ledger. Bad input answers ``success=false`` with the
  reason (the offending parameter and value).
* ``search_motion_space`` (SearchMotionSpace action): the Cartesian grid of the requested axes
  (a range ``start``/``stop``/``count`` or an explicit ``values`` list, since Table 9.2's angle rows
  are unevenly spaced), solved by the search engine (:func:`wheelchair_ros.model.search.run_search`,
  serial here: one chunk per value of the axes that rebuild the systems, serpentine continuation
  inside it, docs/search.md). Feedback after every point is the engine's progress (done, total,
  failures, best so far, elapsed; `wheelchair-ros search` shows the same); cancel is checked
  between points (one solve, tens of ms). The result adds the engine's table (written into a new
  folder under ``search_dir``), every point's kind and the best points as stroke parameters. A grid
  above ``max_grid_points`` or a search estimated (or found) to take longer than
  ``max_search_seconds`` is refused (or stopped) with the limit named.
* ``cycle_solutions`` (CycleSolution), with ``solve_each_cycle``: every completed cycle solved in
  the background, live (a queue of one, skips counted) or in a replay (``replay``: every cycle,
  the source waits for the solutions); see :mod:`wheelchair_ros.nodes.cycle_costs`.
* ``solve_last_cycle`` (SolveLastCycle): solves the parameters of the last ``cycles`` message.
  Every request goes message -> :class:`~wheelchair_ros.analysis.clinical.ClinicalParameters` ->
  the solver's degree form, the path ``analyze`` takes for stroke_parameters.yaml.

Solves run on worker threads (one for service calls, one for a search), so the executor keeps
serving callbacks (a cancel, another service call, the ``cycles`` subscription) during long work;
the in-process MultiThreadedExecutor is avoided (ROS2_PIP.md section 3). The first solve compiles
the numba kernels; the node does one warm-up solve at start, on a daemon thread so that Ctrl-C
during a long first compile ends the process at once. The process runs with the CPU policy
``batch`` (``--cpu-policy``, :mod:`wheelchair_ros.nodes.runtime`), so a search on the same cores
as a live capture does not delay it.

Every request is bounded before use (:func:`grid_size`, :data:`MAX_NAME_CHARS`,
:data:`MAX_CONFIG_YAML_BYTES`, :mod:`wheelchair_ros.yamlsafe`): no single request can kill or
starve the node. A refused request answers ``success=false`` with the field and the limit; an
unexpected exception in one request answers ``success=false`` with its type and message, its
traceback is logged (the first of each type) and every refusal or failure is counted on
``/diagnostics``. A search whose client went away (no subscriber left on the action's feedback and
status topics for :data:`ABANDON_SECONDS`) is stopped and aborted, so the next goal is accepted;
DDS notices a killed client after that client's participant lease (Fast DDS: 20 s by default).
A successful answer names the configuration file it used.

Parameters (``config/pipeline.yaml``): ``default_config`` (athlete/chair file, default
athlete_piston.yaml), ``trajectory_samples``, ``max_grid_points``, ``max_search_seconds``,
``search_dir``, ``warm_up``, ``solve_each_cycle``, ``replay`` and ``qos.cycles``/``qos.cycle_solutions``
(``.profile``/``.depth``).
"""

from __future__ import annotations

import math
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wheelchair_ros.analysis.clinical import FIELDS as CLINICAL_FIELDS, ClinicalParameters

DEFAULT_NAMESPACE = "/wheelchair"
NODE_NAME = "stroke_solver"
PHASE_NAMES = {"push": "push", "release1": "release_1", "release2": "release_2"}
OBJECTIVES = ("cost_per_metre", "muscle_energy", "impact_loss")
MAX_NAME_CHARS = 128
"""Longest request string that names something (config_name, lock_rule, limit_policy, objective, an axis)."""
REQUEST_QUEUE_DEPTH = 1000
"""Requests the node's services and search action hold before the executor takes them (parameter
``qos.requests.depth``): a client may send a burst of calls at once and expects every answer."""
MAX_CONFIG_YAML_BYTES = 64 * 1024
"""Largest inline ``config_yaml`` (a configuration file is about 3 kB)."""
ABANDON_SECONDS = 2.0
"""A search is stopped when no client has subscribed to its feedback and status topics for this long."""


class RequestError(ValueError):
    """A request the node refuses; the message names the field, its value and the limit or rule."""


@dataclass(frozen=True)
class Request:
    """The parameters of one stroke as the solver takes them (clinical units) and the config."""

    parameters: object                 # wheelchair_ros.model.clinical.StrokeParameters
    config: object                     # BodyConfig or a config file name


def bounded(field: str, value: str, limit: int = MAX_NAME_CHARS) -> str:
    """``value`` if it has at most ``limit`` characters, else RequestError naming the field and the limit."""
    if len(value) > limit:
        raise RequestError(f"{field}: {len(value)} characters, longer than the limit of {limit}")
    return value


def config_from_request(config_name: str, config_yaml: str, default: str):
    """A BodyConfig (inline YAML, through :func:`wheelchair_ros.yamlsafe.load_yaml`) or a config
    file name from config/ (no paths)."""
    from wheelchair_ros.model import ModelError
    from wheelchair_ros.model.config import parse_config
    from wheelchair_ros.share import config_dir
    from wheelchair_ros.yamlsafe import YamlError, load_yaml

    if config_yaml.strip():
        try:
            data = load_yaml(config_yaml, source="config_yaml", max_bytes=MAX_CONFIG_YAML_BYTES)
        except YamlError as exc:
            raise RequestError(str(exc)) from None
        if not isinstance(data, Mapping):
            raise RequestError(f"config_yaml: expected a mapping, got {type(data).__name__}")
        try:
            return parse_config(data, default_name="config_yaml", source="config_yaml")
        except ModelError as exc:
            raise RequestError(f"config_yaml: {exc}") from None
    name = bounded("config_name", config_name or default)
    if Path(name).name != name:
        raise RequestError(f"config_name = {name!r}: give a file name in config/, not a path")
    if not name.endswith((".yaml", ".yml")):
        name += ".yaml"
    try:
        found = (config_dir() / name).is_file()
    except (OSError, ValueError) as exc:           # e.g. a NUL byte, or a name the file system refuses
        raise RequestError(f"config_name = {name!r}: not usable as a file name ({getattr(exc, 'strerror', None) or exc})") from None
    if not found:
        raise RequestError(f"config_name = {name!r}: no such file in {config_dir()}")
    return name


def to_request(clinical: ClinicalParameters, lock_rule: str, lock_time: float, limit_policy: str, config_name: str,
               config_yaml: str, default_config: str, *, lock_margin_deg: float) -> Request:
    """The ten clinical parameters (SI) and a request's model options -> the model's parameters (clinical units).
    ``lock_margin_deg`` NaN is the parameter files' ``lock_margin_deg: null`` (no margin); the model
    checks its range."""
    from wheelchair_ros.model.clinical import LIMIT_POLICIES

    for name in CLINICAL_FIELDS:
        v = getattr(clinical, name)
        if not math.isfinite(v):
            raise RequestError(f"{name} = {v}: must be finite")
    rule = bounded("lock_rule", lock_rule) or "min_cost"
    if rule not in ("min_cost", "lock_time"):
        raise RequestError(f"lock_rule = {lock_rule!r}: choose min_cost or lock_time")
    policy = bounded("limit_policy", limit_policy) or LIMIT_POLICIES[0]
    if policy not in LIMIT_POLICIES:
        raise RequestError(f"limit_policy = {limit_policy!r}: choose one of {', '.join(LIMIT_POLICIES)}")
    margin = float(lock_margin_deg)
    if math.isinf(margin):
        raise RequestError(f"lock_margin_deg = {margin}: give the margin in degrees, or NaN for the rule without one")
    config = config_from_request(config_name, config_yaml, default_config)
    params = clinical.to_stroke_parameters(lock_time_s=float(lock_time) if rule == "lock_time" else None,
                                           limit_policy=policy, lock_margin_deg=None if math.isnan(margin) else margin,
                                           system=config if isinstance(config, str) else default_config)
    return Request(params, config)


def solve(request: Request, guess=None, systems=None):
    """Solve one stroke; bad parameters raise StrokeParameterError (a ValueError)."""
    from wheelchair_ros.model.stroke import solve_stroke

    return solve_stroke(request.parameters, system_config=request.config, guess=guess, systems=systems)


@dataclass
class Axis:
    name: str
    values: np.ndarray


AxisSpec = tuple[str, Sequence[float], float, float, int]
"""(name, values, start, stop, count) of one requested axis (a SearchAxis message's fields)."""


def grid_size(axes: Sequence[AxisSpec]) -> int:
    """The number of grid points, exactly (a Python int), from each axis's ``len(values)`` or
    ``count``: nothing is built, so a grid of 128**9 or a count of 2**32-1 costs nothing to size."""
    return math.prod(len(values) if len(values) else max(int(count), 0) for _, values, _, _, count in axes)


def grid_axes(axes: Sequence[AxisSpec], *, max_points: int) -> list[Axis]:
    """Axes from (name, values, start, stop, count): explicit values win over the range.

    Names, counts and the grid's size (:func:`grid_size`, at most ``max_points``) are checked
    before any axis's values are built."""
    from wheelchair_ros.model.search import AXIS_NAMES

    if not axes:
        raise RequestError("axes: at least one axis is needed")
    names: list[str] = []
    for name, values, start, stop, count in axes:
        bounded("axis name", name)
        if name not in AXIS_NAMES:
            raise RequestError(f"axis name {name!r}: not a clinical parameter or model option; choose from "
                               f"{', '.join(AXIS_NAMES)}")
        if name in names:
            raise RequestError(f"axis {name!r} given twice")
        if not len(values) and count < 1:
            raise RequestError(f"axis {name!r}: count = {count} (needs >= 1 or explicit values)")
        names.append(name)
    total = grid_size(axes)
    if total > max_points:
        raise RequestError(f"grid of {total} points exceeds the limit max_grid_points = {max_points}")
    out = []
    for name, values, start, stop, count in axes:
        if len(values):
            v = np.asarray(values, float)
        else:
            v = np.linspace(start, stop, int(count)) if count > 1 else np.array([float(start)])
        if not np.isfinite(v).all():
            raise RequestError(f"axis {name!r}: values must be finite, got {v.tolist()}")
        out.append(Axis(name, v))
    return out


def objective_of(text: str):
    """The request's objective (:data:`OBJECTIVES`, or ``weighted:WM,WI`` = WM * muscle energy + WI
    * impact loss) -> the engine's Objective; anything else raises RequestError naming it."""
    from wheelchair_ros.model.search import Objective

    text = bounded("objective", text) or OBJECTIVES[0]
    kind, sep, weights = text.partition(":")
    if kind == "weighted" and sep:
        try:
            wm, wi = (float(w) for w in weights.split(","))
        except ValueError:
            wm = wi = math.nan
        if math.isfinite(wm) and math.isfinite(wi) and wm >= 0 and wi >= 0 and wm + wi > 0:
            return Objective("weighted", (wm, wi))
    elif kind in OBJECTIVES and not sep:
        return Objective(kind)
    raise RequestError(f"objective = {text!r}: choose one of {', '.join(OBJECTIVES)} or weighted:WM,WI "
                       f"(two weights, finite, not negative, not both zero)")


@dataclass
class SearchResult:
    axis_names: list[str]
    points: np.ndarray
    objective: np.ndarray
    impact_loss: np.ndarray
    solved: np.ndarray
    reasons: list[str]
    cancelled: bool = False
    timed_out: bool = False
    done: int = 0
    engine: object = None              # the engine's SearchResult (wheelchair_ros.model.search)
    table_path: str = ""               # where write_search_table put its table ("" if not written)
    table_note: str = ""               # why the table was not written

    @property
    def best_index(self) -> int:
        ok = np.isfinite(self.objective)
        return int(np.nanargmin(np.where(ok, self.objective, np.nan))) if ok.any() else -1


def run_search(base: ClinicalParameters, axes: list[Axis], objective: str,
               make_request: Callable[[ClinicalParameters], Request],
               progress: Callable[[object, list[float]], None], cancelled: Callable[[], bool],
               time_limit: float) -> SearchResult:
    """Solve every grid point (row-major over ``axes``, each axis in the order given) through the
    search engine (:func:`wheelchair_ros.model.search.run_search`, serial inside the node: chunks
    per value of the axes that rebuild the systems, serpentine continuation inside a chunk);
    ``axes`` come from :func:`grid_axes`, which bounds the grid's size. ``progress`` gets the
    engine's :class:`~wheelchair_ros.model.search.Progress` (the CLI's progress bar shows the same)
    and the best point's axis values."""
    from wheelchair_ros.model.search import Axis as SearchAxis, make_space, run_search as engine

    goal = objective_of(objective)
    req = make_request(base)
    space = make_space(req.parameters, [SearchAxis(a.name, tuple(float(v) for v in a.values)) for a in axes],
                       system_config=req.config, max_points=math.prod(len(a.values) for a in axes))
    points = space.points()
    n = len(points)
    res = SearchResult([a.name for a in axes], points, np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, bool),
                       [""] * n)
    t0 = time.monotonic()

    def stop_now() -> bool:
        if cancelled():
            res.cancelled = True
        elif time.monotonic() - t0 > time_limit:
            res.timed_out = True
        return res.cancelled or res.timed_out

    def report(p) -> None:
        res.done = p.done
        progress(p, points[p.best_index].tolist() if p.best_index >= 0 else [])

    out = res.engine = engine(space, objective=goal, backend="serial", progress=report, cancel=stop_now)
    for o in out.outcomes:
        if o.kind == "solved":
            res.solved[o.index] = True
            res.objective[o.index], res.impact_loss[o.index] = o.objective, o.impact_loss_J
        elif o.kind == "cancelled":
            res.reasons[o.index] = "not reached (time limit)" if res.timed_out else "cancelled before this point"
        else:
            res.reasons[o.index] = o.message or "did not converge"
    return res


def write_search_table(result, directory: str | Path) -> Path:
    """The engine's table of one search (search.parquet, search.csv, best_paths.parquet) in a new
    folder ``search_<UTC time>_<n>`` of ``directory``; the Parquet file's path."""
    from wheelchair_ros.model.search_table import write_table

    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    for n in range(1000):
        folder = root / f"search_{stamp}_{n}"
        try:
            folder.mkdir()
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"{root}: 1000 searches in one second")
    return write_table(result, folder)["table"]


def add_engine_result(out, res: SearchResult, base, config_text: str = "") -> None:
    """Into a SearchMotionSpace result: the table's path, every point's kind and muscle energy,
    and the best points (at most five, feasible, best objective first) as stroke parameters
    (:func:`best_stroke`; ``config_text`` the base's configuration, for wheel axes)."""
    engine = res.engine
    out.table_path = res.table_path
    out.kinds = [o.kind for o in engine.outcomes]
    out.muscle_energies = [float(o.muscle_energy_J) for o in engine.outcomes]
    out.best_indices = [int(i) for i in engine.best]
    out.best_strokes = [best_stroke(base, engine.outcomes[i].values, config_text) for i in engine.best]


WHEEL_AXES = ("pushrim_radius", "free_wheel_deceleration")
"""Model options that are the athlete/chair configuration's wheel values (no message field)."""


def best_stroke(base, values: Mapping[str, float], config_text: str = ""):
    """The goal's base parameters (a ``wheelchair_msgs/StrokeParameters``) with a point's SI axis
    values, such that ``solve_stroke`` on it solves that point's stroke: a clinical parameter is the
    message's field of its name; ``lock_time`` fixes the lock (lock_rule "lock_time"); a wheel axis
    (:data:`WHEEL_AXES`) goes into ``config_yaml``, the base's configuration ``config_text`` with
    ``wheel.pushrim_radius`` or ``wheel.free_wheel_deceleration_deg_s2`` replaced."""
    import copy

    import yaml

    from wheelchair_ros.model.config import FREE_DECELERATION_KEY

    msg = copy.copy(base)
    wheel = {}
    for name, v in values.items():
        if name == "lock_time":
            msg.lock_rule, msg.lock_time = "lock_time", float(v)
        elif name == "pushrim_radius":
            wheel["pushrim_radius"] = float(v)
        elif name == "free_wheel_deceleration":
            wheel[FREE_DECELERATION_KEY] = math.degrees(float(v))
        else:
            setattr(msg, name, float(v))
    if wheel:
        doc = yaml.safe_load(config_text)
        doc["wheel"] = {**doc.get("wheel", {}), **wheel}
        msg.config_yaml, msg.config_name = yaml.safe_dump(doc, sort_keys=False), ""
    return msg


def config_text(config_name: str, config_yaml: str, default: str) -> str:
    """The YAML text of a request's athlete/chair configuration: ``config_yaml`` when given, else
    the config/ file :func:`config_from_request` names (checked by it first)."""
    from wheelchair_ros.share import config_dir

    named = config_from_request(config_name, config_yaml, default)
    return config_yaml if not isinstance(named, str) else (config_dir() / named).read_text(encoding="utf-8")


def make_node(stop: threading.Event, parameter_overrides=None):
    """Build the node (a factory for :func:`wheelchair_ros.nodes.runtime.run_nodes` and the launcher)."""
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.node import Node
    from rclpy.task import Future

    from diagnostic_msgs.msg import DiagnosticArray

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.msg import CycleSummary, LedgerEntry, StrokePhase, StrokeSolution
    from wheelchair_msgs.srv import SolveLastCycle, SolveStroke
    from wheelchair_ros.nodes.convert import clinical_from_msg
    from wheelchair_ros.nodes.cycle_costs import EachCycleSolver
    from wheelchair_ros.nodes.guard import InputGuard, diagnostic_array
    from wheelchair_ros.nodes.qos import declare_qos

    def solution_msg(result, samples: int) -> StrokeSolution:
        msg = StrokeSolution(converged=bool(result.success), message=result.message)
        bc = result.boundaries
        starts = {"push": 0.0, "release1": bc.push_time, "release2": bc.push_time + bc.release1_time}
        for key, ph in result.phases.items():
            msg.phases.append(StrokePhase(name=PHASE_NAMES.get(key, key), start_time=float(starts.get(key, 0.0)),
                                          duration=float(ph.duration), converged=bool(ph.success), method=ph.method,
                                          residual=float(ph.residual), iterations=int(ph.iterations),
                                          message=ph.message))
        if not result.success or result.ledger is None:
            return msg
        traj = result.trajectory(samples)
        msg.coordinate_names = ["upper_arm", "forearm", "wheel"]
        msg.time = traj["t"].tolist()
        msg.angles = traj["theta"].ravel().tolist()
        msg.velocities = traj["omega"].ravel().tolist()
        msg.kinetic_energy = traj["kinetic_energy"].tolist()
        for e in result.ledger.entries:
            if e.kind == "muscle":
                kind = LedgerEntry.MUSCLE_PROPULSIVE if e.delta >= 0 else LedgerEntry.MUSCLE_BRAKING
            else:
                kind = LedgerEntry.IMPACT_JOINT_LOCK if "lock" in e.boundary else LedgerEntry.IMPACT_PUSHRIM
            msg.ledger.append(LedgerEntry(time=float(e.time), label=e.boundary, kind=kind, energy_change=float(e.delta),
                                          velocities_before=np.asarray(e.velocities_before, float).tolist(),
                                          velocities_after=np.asarray(e.velocities_after, float).tolist()))
        led = result.ledger
        msg.muscle_energy, msg.impact_loss, msg.distance = led.muscle_energy, led.impact_loss, led.distance
        msg.cost_per_metre, msg.power_per_metre = led.cost_per_metre, led.power_per_metre
        imp = result.pushrim_impact
        msg.pushrim_pre_impact_velocities = np.radians(imp.get("pre_deg_s", [])).tolist()
        msg.pushrim_post_impact_velocities = np.radians(imp.get("post_deg_s", [])).tolist()
        return msg

    class StrokeSolverNode(Node):
        def __init__(self) -> None:
            super().__init__(NODE_NAME, namespace=DEFAULT_NAMESPACE,
                             parameter_overrides=list(parameter_overrides or []))
            p = self.declare_parameter
            self.default_config = str(p("default_config", "athlete_piston.yaml").value)
            self.samples = int(p("trajectory_samples", 100).value)
            self.max_points = int(p("max_grid_points", 2000).value)
            self.max_seconds = float(p("max_search_seconds", 600.0).value)
            self.search_dir = str(p("search_dir", "").value) or str(Path(tempfile.gettempdir()) / "wheelchair_ros_searches")
            self.solve_seconds = float("nan")         # median-ish time of one solve, from the warm-up
            self.solver_pool = ThreadPoolExecutor(1, thread_name_prefix="stroke_solve")
            self.search_pool = ThreadPoolExecutor(1, thread_name_prefix="stroke_search")
            self.search_busy = threading.Lock()
            self.abandoned = threading.Event()       # set by watch_clients: the running search has no client
            self.no_client_since: float | None = None
            self.last_cycle: CycleSummary | None = None
            self.guard = InputGuard(self.get_logger(), "requests")   # refusals and failures, logged once per kind
            self.unexpected_logged: set[str] = set()
            self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            # requests wait in the reader's history until the executor takes them: rclpy's default
            # (KEEP_LAST 10) dropped the 11th and later of a burst (11 of 30 answered), so a deeper one
            requests = declare_qos(self, "requests", "reliable", REQUEST_QUEUE_DEPTH)
            self.create_service(SolveStroke, "solve_stroke", self.on_solve_stroke, qos_profile=requests)
            self.create_service(SolveLastCycle, "solve_last_cycle", self.on_solve_last_cycle, qos_profile=requests)
            self.create_subscription(CycleSummary, "cycles", self.on_cycle, declare_qos(self, "cycles", "reliable"))
            self.action = ActionServer(self, SearchMotionSpace, "search_motion_space", execute_callback=self.execute,
                                       goal_callback=lambda goal: GoalResponse.ACCEPT,
                                       cancel_callback=lambda handle: CancelResponse.ACCEPT,
                                       goal_service_qos_profile=requests, result_service_qos_profile=requests,
                                       cancel_service_qos_profile=requests)
            action = self.resolve_topic_name("search_motion_space")
            self.client_topics = (f"{action}/_action/feedback", f"{action}/_action/status")
            self.create_timer(0.25, self.watch_clients)
            self.warmed = threading.Event()          # set when the warm-up solve is done (or skipped)
            if bool(p("warm_up", True).value):   # a daemon thread: Ctrl-C during a long first compile ends at once
                threading.Thread(target=self.warm_up, name="stroke_warm_up", daemon=True).start()
            else:
                self.warmed.set()
            self.each_cycle = (EachCycleSolver(self, replay=bool(p("replay", False).value), solve_cycle=self.solve_cycle,
                                               unexpected=self.unexpected, ready=self.warmed, stop=stop)
                               if bool(p("solve_each_cycle", False).value) else None)

        def warm_up(self) -> None:
            from wheelchair_ros.model.clinical import StrokeParameters

            t0 = time.monotonic()
            try:
                solve(Request(StrokeParameters(), self.default_config))
                t1 = time.monotonic()
                solve(Request(StrokeParameters(), self.default_config))
                self.solve_seconds = time.monotonic() - t1
                if stop.is_set():
                    return
                self.get_logger().info(f"solver ready: warm-up {t1 - t0:.1f} s (compile), one solve "
                                       f"{1e3 * self.solve_seconds:.0f} ms")
            except Exception as exc:          # the node still answers; each request reports its own failure
                self.get_logger().warning(f"warm-up solve failed: {exc}")
            finally:
                self.warmed.set()

        def in_thread(self, pool: ThreadPoolExecutor, fn, *args) -> Future:
            """Run ``fn`` on ``pool``; the returned rclpy Future completes on the executor's side.

            A coroutine awaiting an rclpy Future is only resumed when the executor wakes up; the
            no-op done callback makes ``set_result`` schedule a task, which wakes it at once.
            """
            fut = Future(executor=self.executor)
            fut.add_done_callback(lambda _: None)

            def done(cf) -> None:
                exc = cf.exception()
                if exc is not None:
                    fut.set_exception(exc)
                else:
                    fut.set_result(cf.result())

            pool.submit(fn, *args).add_done_callback(done)
            return fut

        def request_of(self, p, config_name: str | None = None, clinical: ClinicalParameters | None = None) -> Request:
            """A ``wheelchair_msgs/StrokeParameters`` -> ClinicalParameters -> the solver's request
            (``clinical`` in place of the message's ten values: a search point on the message's options)."""
            return to_request(clinical_from_msg(p) if clinical is None else clinical, p.lock_rule, p.lock_time,
                              p.limit_policy,
                              p.config_name if config_name is None else config_name, p.config_yaml, self.default_config,
                              lock_margin_deg=p.lock_margin_deg)

        def count(self, kind: str, detail: str) -> None:
            """One refused or failed request: counted (the first of a kind logged) and on /diagnostics."""
            self.guard.report(kind, detail)
            self.diag_pub.publish(diagnostic_array(time.time_ns(), f"{self.get_fully_qualified_name()}: requests",
                                                   "requests refused or failed", dict(sorted(self.guard.counts.items())),
                                                   "warn"))

        def unexpected(self, what: str, exc: Exception) -> str:
            """An exception no request should raise: its traceback logged (the first of each type),
            counted; the one-line answer for the client. The node goes on: one request is one boundary."""
            kind = type(exc).__name__
            if kind not in self.unexpected_logged:
                self.unexpected_logged.add(kind)
                self.get_logger().error(f"{what} raised {kind} (answered success=false; the node goes on):\n"
                                        + "".join(traceback.format_exception(exc)))
            self.count("unexpected_error", f"{what}: {kind}: {exc}")
            return f"{what} failed: {kind}: {exc}"

        def solve_to(self, p, response, config_name: str | None = None):
            try:
                result = solve(self.request_of(p, config_name))
            except ValueError as exc:                  # RequestError, StrokeParameterError, ModelError
                self.count("refused_request", f"solve_stroke: {exc}")
                response.success, response.message = False, str(exc)
                return response
            except Exception as exc:                   # noqa: BLE001 - logged with its traceback and counted
                response.success, response.message = False, self.unexpected("solve_stroke", exc)
                return response
            response.solution = solution_msg(result, self.samples)
            response.success = bool(result.success)
            used = f"configuration {result.systems.config.source}"
            response.message = (f"{result.message} ({used})" if result.success
                                else f"no solution: {result.message} ({used})")
            return response

        async def on_solve_stroke(self, request, response):
            return await self.in_thread(self.solver_pool, self.solve_to, request.parameters, response)

        def on_cycle(self, msg) -> None:
            self.last_cycle = msg
            if self.each_cycle is not None:
                self.each_cycle.take(msg)

        def solve_cycle(self, cycle):
            """solve_each_cycle: (result or None, message, configuration) of one CycleSummary."""
            try:
                result = solve(self.request_of(cycle.parameters))
            except ValueError as exc:                  # RequestError, StrokeParameterError, ModelError
                self.count("refused_cycle", f"cycle {cycle.cycle_index}: {exc}")
                return None, f"cycle {cycle.cycle_index} not solved: {exc}", ""
            used = result.systems.config.source
            return result, result.message if result.success else f"no solution: {result.message}", used

        async def on_solve_last_cycle(self, request, response):
            cycle = self.last_cycle
            if cycle is None:
                response.success, response.message = False, "no cycle received on 'cycles' yet"
                return response
            response.cycle = cycle
            return await self.in_thread(self.solver_pool, self.solve_to, cycle.parameters, response,
                                        request.config_name or "")

        def refuse(self, handle, message: str):
            self.count("refused_search", message)
            handle.abort()
            return SearchMotionSpace.Result(success=False, message=message, best_index=-1)

        def watch_clients(self) -> None:
            """Stop the running search once no client has subscribed to its feedback and status
            topics for ABANDON_SECONDS (its client was killed or went away without cancelling)."""
            if not self.search_busy.locked() or self.abandoned.is_set():
                self.no_client_since = None
                return
            now = time.monotonic()
            if any(self.count_subscribers(t) for t in self.client_topics):
                self.no_client_since = None
            elif self.no_client_since is None:
                self.no_client_since = now
            elif now - self.no_client_since >= ABANDON_SECONDS:
                self.abandoned.set()

        async def execute(self, handle):
            try:
                return await self.search(handle)
            except Exception as exc:                   # noqa: BLE001 - logged with its traceback and counted
                if handle.is_active:
                    handle.abort()
                return SearchMotionSpace.Result(success=False, message=self.unexpected("search_motion_space", exc),
                                                best_index=-1)

        async def search(self, handle):
            goal = handle.request
            try:
                axes = grid_axes([(a.name, a.values, a.start, a.stop, a.count) for a in goal.axes],
                                 max_points=self.max_points)
                objective = goal.objective
                objective_of(objective)                      # refused here, before the search
                base = goal.base
                self.request_of(base)                        # the base itself must be acceptable
            except ValueError as exc:
                return self.refuse(handle, str(exc))
            total = math.prod(len(a.values) for a in axes)
            if math.isfinite(self.solve_seconds) and total * self.solve_seconds > self.max_seconds:
                return self.refuse(handle, f"grid of {total} points needs about {total * self.solve_seconds:.0f} s, "
                                           f"above the limit max_search_seconds = {self.max_seconds:g}")
            if not self.search_busy.acquire(blocking=False):
                return self.refuse(handle, "another search is running (one at a time)")
            self.abandoned.clear()

            def feedback(p, point: list[float]) -> None:
                handle.publish_feedback(SearchMotionSpace.Feedback(
                    done=p.done, total=p.total, best_value=p.best_objective, best_point=point, failures=p.failures,
                    best_index=p.best_index, elapsed=p.elapsed_s))

            def work() -> SearchResult:
                try:
                    res = run_search(clinical_from_msg(base), axes, objective,
                                     lambda c: self.request_of(base, clinical=c),
                                     feedback,
                                     lambda: handle.is_cancel_requested or self.abandoned.is_set() or stop.is_set(),
                                     self.max_seconds)
                    try:                               # on this thread: the executor keeps serving
                        res.table_path = str(write_search_table(res.engine, self.search_dir))
                    except OSError as exc:             # the numbers still go back; the reason is told
                        res.table_note = (f"table not written (parameter search_dir = {self.search_dir}: "
                                          f"{exc.strerror or exc})")
                        self.count("table_not_written", res.table_note)
                    return res
                finally:
                    self.search_busy.release()

            res = await self.in_thread(self.search_pool, work)
            out = SearchMotionSpace.Result(axis_names=res.axis_names, points=res.points.ravel().tolist(),
                                           objective_values=res.objective.tolist(), impact_losses=res.impact_loss.tolist(),
                                           converged=res.solved.tolist(), failure_reasons=res.reasons,
                                           best_index=res.best_index)
            wheel = any(a.name in WHEEL_AXES for a in axes)
            add_engine_result(out, res, base,
                              config_text(base.config_name, base.config_yaml, self.default_config) if wheel else "")
            if res.cancelled and handle.is_cancel_requested:
                handle.canceled()
                out.success, out.message = False, f"cancelled after {res.done} of {total} points"
            elif res.cancelled and self.abandoned.is_set():
                handle.abort()
                out.success, out.message = False, (f"abandoned: no client on {self.client_topics[0]} for "
                                                   f"{ABANDON_SECONDS:g} s; stopped after {res.done} of {total} points")
                self.count("abandoned_search", out.message)
            elif res.cancelled:
                handle.abort()
                out.success, out.message = False, f"stopped after {res.done} of {total} points: the node is stopping"
            elif res.timed_out:
                handle.abort()
                out.success, out.message = False, (f"stopped after {res.done} of {total} points: the limit "
                                                   f"max_search_seconds = {self.max_seconds:g} was reached")
            else:
                handle.succeed()
                n_ok = int(res.solved.sum())
                out.success, out.message = n_ok > 0, f"{n_ok} of {total} points solved"
            if res.table_note:
                out.message += f"; {res.table_note}"
            return out

        def destroy_node(self):
            if self.each_cycle is not None:
                self.each_cycle.close()
            self.action.destroy()
            self.solver_pool.shutdown(wait=False, cancel_futures=True)
            self.search_pool.shutdown(wait=False, cancel_futures=True)
            return super().destroy_node()

    return StrokeSolverNode()


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ros.nodes.runtime import run_nodes

    return run_nodes([make_node], argv, cpu_policy="batch")   # solves and searches: throughput work


if __name__ == "__main__":
    sys.exit(main())
