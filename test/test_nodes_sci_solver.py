"""stroke_solver node in its own process: solve_stroke good and bad, solve_last_cycle, the search
action's feedback, cancel and limits; and filter_projection/kinematics surviving bad input."""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
from nodes_sci_fixtures import node_args
from ros_helpers import spawn, stop

pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def ros():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("nodes_sci_solver_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


@pytest.fixture(scope="module")
def search_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("searches")


@pytest.fixture(scope="module")
def solver(ros, search_dir):
    proc = spawn(node_args("stroke_solver", "max_grid_points:=50", f"search_dir:={search_dir}"))
    yield proc
    rc, out = stop(proc, signal.SIGINT, 20.0)
    assert rc == 0, out


def thesis_parameters():
    """Piston Cycle 1 (thesis 9.1) in SI, as a client sends it."""
    from wheelchair_msgs.msg import StrokeParameters

    d = math.radians
    return StrokeParameters(wheel_speed=d(1244.1), hub_distance=0.490, hub_angle=d(-41.971), cycle_time=0.483,
                            recovery_time=0.450, wheel_contact_angle=d(37.711), wheel_release_angle=d(47.265),
                            elbow_limit=d(160.0), upper_arm_end_angle=d(-31.0), release1_time=0.175)


def call(ros, client, request, timeout=120.0):
    from wheelchair_ros.nodes.session import spin_until

    node, ex = ros
    assert spin_until(ex, client.service_is_ready, 30.0), "service not available"
    fut = client.call_async(request)
    assert spin_until(ex, fut.done, timeout), "no reply"
    return fut.result()


def test_solve_stroke_good_request(ros, solver):
    from wheelchair_msgs.srv import SolveStroke

    client = ros[0].create_client(SolveStroke, "/wheelchair/solve_stroke")
    reply = call(ros, client, SolveStroke.Request(parameters=thesis_parameters()))
    assert reply.success, reply.message
    sol = reply.solution
    assert sol.converged and [p.name for p in sol.phases] == ["push", "release_1", "release_2"]
    assert abs(sol.distance - 3.218) < 0.005                        # thesis 9.2: 3.218 m
    assert sol.muscle_energy == pytest.approx(sum(abs(e.energy_change) for e in sol.ledger if e.kind <= 1))
    n = len(sol.time)
    assert n > 10 and len(sol.angles) == 3 * n and len(sol.velocities) == 3 * n and len(sol.kinetic_energy) == n
    assert math.degrees(sol.pushrim_pre_impact_velocities[2]) == pytest.approx(1211.6, rel=5e-3)   # Table 9.1


def test_solve_stroke_honours_the_lock_margin(ros, solver):
    """lock_margin_deg over the service is the parameter files' option: NaN the rule without a margin
    (the family's edge), 1.0 deg a later lock; each answer equals the in-process solve of the same
    request (live and offline run the same code), and the message's default is the model's."""
    from wheelchair_msgs.srv import SolveStroke

    from wheelchair_ros.model.clinical import LOCK_MARGIN_DEG
    from wheelchair_ros.nodes.convert import clinical_from_msg
    from wheelchair_ros.nodes.stroke_solver import solve, to_request

    assert thesis_parameters().lock_margin_deg == LOCK_MARGIN_DEG
    client = ros[0].create_client(SolveStroke, "/wheelchair/solve_stroke")
    energies = {}
    for margin in (float("nan"), 1.0):
        p = thesis_parameters()
        p.lock_margin_deg = margin
        reply = call(ros, client, SolveStroke.Request(parameters=p))
        assert reply.success, reply.message
        ref = solve(to_request(clinical_from_msg(p), "", 0.0, "", "", "", "athlete_piston.yaml", lock_margin_deg=margin))
        assert ref.success and reply.solution.muscle_energy == ref.ledger.muscle_energy
        assert reply.solution.impact_loss == ref.ledger.impact_loss
        rule = ref.phases["release1"].rule
        assert ("(admissible, margin" not in rule) if math.isnan(margin) else ("(admissible, margin 1 deg)" in rule)
        energies[margin] = ref.ledger.muscle_energy
    assert energies[1.0] > min(energies.values())             # the wider margin locks later, at a higher cost


@pytest.mark.parametrize("change, named", [
    ({"lock_margin_deg": -1.0}, "lock_margin_deg"),
    ({"lock_margin_deg": float("inf")}, "lock_margin_deg"),
    ({"recovery_time": 0.5}, "recovery_time"),                 # not shorter than the cycle
    ({"hub_distance": 2.0}, "reach"),                          # the wrist cannot reach the pushrim
    ({"release1_time": float("nan")}, "release1_time"),
    ({"config_name": "../secret.yaml"}, "config_name"),
    ({"lock_rule": "sometimes"}, "lock_rule"),
])
def test_solve_stroke_bad_request(ros, solver, change, named):
    from wheelchair_msgs.srv import SolveStroke

    p = thesis_parameters()
    for k, v in change.items():
        setattr(p, k, v)
    client = ros[0].create_client(SolveStroke, "/wheelchair/solve_stroke")
    reply = call(ros, client, SolveStroke.Request(parameters=p))
    assert not reply.success
    assert named in reply.message, reply.message


def test_a_burst_of_calls_is_answered_in_full(ros, solver):
    """50 calls sent at once are all answered: the services hold qos.requests.depth (1000) requests
    until the executor takes them (rclpy's default of 10 answered 11 of 30 such calls).  The client
    holds as many: with rclpy's default client queue (depth 10, for its requests and its answers)
    44 of 50 came back once, on a busy machine (docs/nodes_science.md)."""
    from rclpy.qos import QoSProfile

    from wheelchair_ros.nodes.session import spin_until
    from wheelchair_msgs.srv import SolveStroke

    node, ex = ros
    p = thesis_parameters()
    p.release1_time = float("nan")                           # refused at once: the burst tests the queue
    client = node.create_client(SolveStroke, "/wheelchair/solve_stroke", qos_profile=QoSProfile(depth=1000))
    assert not call(ros, client, SolveStroke.Request(parameters=p)).success   # the reply path is matched
    futures = [client.call_async(SolveStroke.Request(parameters=p)) for _ in range(50)]
    spin_until(ex, lambda: all(f.done() for f in futures), 60.0)
    assert sum(f.done() for f in futures) == 50
    assert all(not f.result().success and "release1_time" in f.result().message for f in futures)


def test_solve_last_cycle_without_and_with_a_cycle(ros, solver):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import CycleSummary
    from wheelchair_msgs.srv import SolveLastCycle
    from wheelchair_ros.nodes.session import spin_until

    node, ex = ros
    client = node.create_client(SolveLastCycle, "/wheelchair/solve_last_cycle")
    first = call(ros, client, SolveLastCycle.Request())
    assert not first.success and "no cycle" in first.message
    pub = node.create_publisher(CycleSummary, "/wheelchair/cycles", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert spin_until(ex, lambda: pub.get_subscription_count() >= 1, 10.0)
    pub.publish(CycleSummary(cycle_index=7, parameters=thesis_parameters()))
    deadline = time.monotonic() + 10.0
    while True:
        reply = call(ros, client, SolveLastCycle.Request())
        if reply.success or time.monotonic() > deadline:
            break
    assert reply.success, reply.message
    assert reply.cycle.cycle_index == 7 and reply.solution.converged


def _axis(name, values=(), start=0.0, stop=0.0, count=0):
    from wheelchair_msgs.msg import SearchAxis

    return SearchAxis(name=name, values=list(values), start=start, stop=stop, count=count)


def _send(ros, client, goal):
    from wheelchair_ros.nodes.session import spin_until

    node, ex = ros
    assert spin_until(ex, client.server_is_ready, 30.0)
    feedback = []
    fut = client.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb.feedback))
    assert spin_until(ex, fut.done, 30.0)
    handle = fut.result()
    assert handle.accepted
    return handle, feedback


def test_search_reports_feedback_and_finds_the_best(ros, solver, search_dir):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_ros.nodes.session import spin_until

    client = ActionClient(ros[0], SearchMotionSpace, "/wheelchair/search_motion_space")
    goal = SearchMotionSpace.Goal(base=thesis_parameters(), objective="cost_per_metre",
                                  axes=[_axis("release1_time", values=[0.10, 0.175]),
                                        _axis("upper_arm_end_angle", start=math.radians(-36), stop=math.radians(-26), count=2)])
    handle, feedback = _send(ros, client, goal)
    res_fut = handle.get_result_async()
    assert spin_until(ros[1], res_fut.done, 120.0)
    res = res_fut.result()
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.message
    r = res.result
    assert r.axis_names == ["release1_time", "upper_arm_end_angle"] and len(r.points) == 8
    assert [f.done for f in feedback] == [1, 2, 3, 4] and all(f.total == 4 for f in feedback)
    vals = np.array(r.objective_values)
    assert r.best_index == int(np.nanargmin(vals)) and feedback[-1].best_value == pytest.approx(np.nanmin(vals))
    assert len(r.failure_reasons) == 4 and all((reason == "") == ok for reason, ok in zip(r.failure_reasons, r.converged))
    # the engine's progress as feedback, its table and best strokes in the result (issue 15)
    assert [f.failures for f in feedback] == [0, 0, 0, 0] and feedback[-1].best_index == r.best_index
    assert all(b.elapsed >= a.elapsed > 0 for a, b in zip(feedback, feedback[1:]))
    import pyarrow.parquet as pq

    table = pq.read_table(r.table_path).to_pydict()
    assert r.table_path.startswith(str(search_dir)) and table["index"] == [0, 1, 2, 3]
    assert r.kinds == table["kind"] == ["solved"] * 4 and list(r.muscle_energies) == table["muscle_energy_J"]
    assert r.best_indices[0] == r.best_index and sorted(r.best_indices) == [0, 1, 2, 3]
    best = r.best_strokes[0]
    assert [best.release1_time, best.upper_arm_end_angle] == list(r.points[2 * r.best_index:2 * r.best_index + 2])
    assert best.hub_distance == goal.base.hub_distance and best.cycle_time == goal.base.cycle_time


def test_search_cancel_is_honoured(ros, solver):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_ros.nodes.session import spin_until

    client = ActionClient(ros[0], SearchMotionSpace, "/wheelchair/search_motion_space")
    goal = SearchMotionSpace.Goal(base=thesis_parameters(), axes=[_axis("release1_time", start=0.08, stop=0.2, count=40)])
    handle, feedback = _send(ros, client, goal)
    assert spin_until(ros[1], lambda: len(feedback) >= 2, 60.0)
    t0 = time.monotonic()
    cancel = handle.cancel_goal_async()
    res_fut = handle.get_result_async()
    assert spin_until(ros[1], lambda: cancel.done() and res_fut.done(), 60.0)
    latency = time.monotonic() - t0
    res = res_fut.result()
    assert res.status == GoalStatus.STATUS_CANCELED
    assert "cancelled after" in res.result.message and res.result.best_index >= -1
    assert feedback[-1].done < 40, f"search ran to the end; cancel latency {latency:.2f} s"


def test_search_above_the_grid_limit_is_refused(ros, solver):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_ros.nodes.session import spin_until

    client = ActionClient(ros[0], SearchMotionSpace, "/wheelchair/search_motion_space")
    goal = SearchMotionSpace.Goal(base=thesis_parameters(), axes=[_axis("release1_time", start=0.05, stop=0.2, count=10),
                                                                  _axis("upper_arm_end_angle", start=-0.9, stop=-0.3, count=10)])
    handle, _ = _send(ros, client, goal)
    res_fut = handle.get_result_async()
    assert spin_until(ros[1], res_fut.done, 30.0)
    res = res_fut.result()
    assert res.status == GoalStatus.STATUS_ABORTED
    assert "max_grid_points = 50" in res.result.message and "100" in res.result.message


def test_bad_input_is_counted_logged_once_and_skipped(ros):
    """filter_projection and kinematics keep running through NaN positions, unknown names,
    wrong array lengths and time going backwards; each kind is logged once, with counts at the end."""
    from geometry_msgs.msg import Point
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame, SagittalFrame
    from wheelchair_ros.analysis import synth
    from wheelchair_ros.nodes.session import spin_until

    node, ex = ros
    procs = {"filter_projection": spawn(node_args("filter_projection", "labels:=" + str(list(synth.LABELS)).replace("'", '"'))),
             "kinematics": spawn(node_args("kinematics"))}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    node.create_subscription(SagittalFrame, "/wheelchair/sagittal", got.append, qos)
    angles = []
    from sensor_msgs.msg import JointState

    node.create_subscription(JointState, "/wheelchair/angles", angles.append, qos)
    pub = node.create_publisher(MarkerFrame, "/wheelchair/markers/raw", qos)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1 and node.count_publishers("/wheelchair/angles") >= 1, 30.0)
        spin_until(ex, lambda: False, 0.5)
        trial, _ = synth.generate(synth.SynthConfig(duration=0.5, n_gaps=0))

        def frame(k, stamp_ns=None, names=None, nan=False, short=False):
            pos = trial.positions[k].copy()
            if nan:
                pos[3] = np.nan
            stamp = 10**9 + k * 8_333_333 if stamp_ns is None else stamp_ns
            m = MarkerFrame(frame_number=k + 1, names=list(names or trial.labels),
                            positions=[Point(x=float(a), y=float(b), z=float(c)) for a, b, c in pos],
                            valid=[True] * len(trial.labels))
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10**9)
            if short:
                m.valid = m.valid[:-1]
            return m

        sent_good = 0
        for k in range(40):
            if k in (10, 11):
                pub.publish(frame(k, nan=True))                  # used, the bad marker treated as occluded
            elif k in (15, 16):
                pub.publish(frame(k, short=True))                # skipped
                continue
            elif k == 20:
                names = list(trial.labels)
                names[0] = "XYZ"
                pub.publish(frame(k, names=names))               # unknown label ignored, C7 occluded
            else:
                pub.publish(frame(k))
            sent_good += 1
            if k in (25, 26):
                pub.publish(frame(k, stamp_ns=10**9))            # time going backwards: skipped
            spin_until(ex, lambda: False, 0.005)
        assert spin_until(ex, lambda: len(got) >= sent_good, 20.0), (len(got), sent_good)
        assert len(got) == sent_good
        assert spin_until(ex, lambda: len(angles) >= sent_good - 2, 20.0)
        bad = SagittalFrame(names=["a", "b"], x=[0.0], y=[0.0, 1.0], out_of_plane=[0.0, 0.0], valid=[True, True])
        bad.header.stamp.sec = 5
        sag_pub = node.create_publisher(SagittalFrame, "/wheelchair/sagittal", qos)
        assert spin_until(ex, lambda: sag_pub.get_subscription_count() >= 2, 10.0)
        sag_pub.publish(bad)
        sag_pub.publish(bad)
        spin_until(ex, lambda: False, 0.5)
        assert procs["filter_projection"].poll() is None and procs["kinematics"].poll() is None
    finally:
        outs = {name: stop(p, signal.SIGINT, 20.0) for name, p in procs.items()}
    fp_rc, fp_out = outs["filter_projection"]
    assert fp_rc == 0, fp_out
    for kind, n in (("nan_position", 2), ("wrong_array_length", 2), ("unknown_marker_name", 1), ("time_backwards", 2)):
        assert fp_out.count(f"({kind})") == 1, (kind, fp_out)
        assert f"{kind}: {n}" in fp_out, (kind, fp_out)
    km_rc, km_out = outs["kinematics"]
    assert km_rc == 0, km_out
    assert km_out.count("(wrong_array_length)") == 1 and "wrong_array_length: 2" in km_out, km_out


def test_search_over_any_clinical_parameter(ros, solver):
    """Axes outside Table 9.2's three are solved point by point (continuation from the previous)."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_ros.nodes.session import spin_until

    client = ActionClient(ros[0], SearchMotionSpace, "/wheelchair/search_motion_space")
    values = [0.445, 0.450, 0.600]                 # a recovery not shorter than the cycle (0.483 s) cannot solve
    goal = SearchMotionSpace.Goal(base=thesis_parameters(), objective="muscle_energy",
                                  axes=[_axis("recovery_time", values=values)])
    handle, feedback = _send(ros, client, goal)
    res_fut = handle.get_result_async()
    assert spin_until(ros[1], res_fut.done, 120.0)
    res = res_fut.result()
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.message
    r = res.result
    assert r.points == pytest.approx(values) and [f.done for f in feedback] == [1, 2, 3]
    assert list(r.converged[:2]) == [True, True] and all(np.isfinite(r.objective_values[:2]))
    assert not r.converged[2] and "recovery_time" in r.failure_reasons[2]    # reported with its reason, not dropped


def test_search_over_the_model_options_matches_the_engine(ros, solver):
    """The action takes the model options as axes, as ``wheelchair-ros search --vary`` does: a
    pushrim radius x lock time grid equals the engine's own run of the same space point for point,
    and the best stroke sent back to solve_stroke solves that point's stroke."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.srv import SolveStroke
    from wheelchair_ros.model.search import Axis, Objective, make_space, run_search
    from wheelchair_ros.nodes.convert import clinical_from_msg
    from wheelchair_ros.nodes.session import spin_until
    from wheelchair_ros.nodes.stroke_solver import to_request

    base = thesis_parameters()
    radii, locks = [0.180, 0.186], [0.03, 0.05]
    client = ActionClient(ros[0], SearchMotionSpace, "/wheelchair/search_motion_space")
    goal = SearchMotionSpace.Goal(base=base, objective="muscle_energy",
                                  axes=[_axis("pushrim_radius", values=radii), _axis("lock_time", values=locks)])
    handle, _ = _send(ros, client, goal)
    res_fut = handle.get_result_async()
    assert spin_until(ros[1], res_fut.done, 120.0)
    assert res_fut.result().status == GoalStatus.STATUS_SUCCEEDED, res_fut.result().result.message
    r = res_fut.result().result
    assert list(r.axis_names) == ["pushrim_radius", "lock_time"] and all(r.converged)
    req = to_request(clinical_from_msg(base), "", 0.0, "", "", "", "athlete_piston.yaml", lock_margin_deg=0.5)
    space = make_space(req.parameters, [Axis("pushrim_radius", tuple(radii)), Axis("lock_time", tuple(locks))],
                       system_config=req.config, max_points=4)
    ref = run_search(space, objective=Objective("muscle_energy"), backend="serial")
    assert r.points == pytest.approx([v for o in ref.outcomes for v in o.values.values()], abs=0)
    assert list(r.objective_values) == [o.objective for o in ref.outcomes]         # the same engine, bit for bit
    best = r.best_strokes[0]
    at = dict(zip(r.axis_names, r.points[2 * r.best_index:2 * r.best_index + 2]))
    assert best.lock_rule == "lock_time" and best.lock_time == at["lock_time"]
    assert best.config_name == "" and f"pushrim_radius: {at['pushrim_radius']}" in best.config_yaml
    reply = call(ros, ros[0].create_client(SolveStroke, "/wheelchair/solve_stroke"), SolveStroke.Request(parameters=best))
    assert reply.success, reply.message
    # achieved: 0 to 3.4e-15 relative over the four points (a cold solve against the search's continuation)
    assert reply.solution.muscle_energy == pytest.approx(r.muscle_energies[r.best_index], rel=1e-9)


def test_ctrl_c_during_the_warm_up_compile_ends_the_node(ros, tmp_path):
    """The warm-up solve runs on a daemon thread: SIGINT while numba still compiles (an empty cache
    forces the compile) ends the process at once instead of waiting for the compile to finish."""
    import os
    import subprocess

    from wheelchair_ros.nodes.session import spin_until

    node, ex = ros
    before = node.count_subscribers("/wheelchair/cycles")      # the module's solver may be running too
    proc = spawn(node_args("stroke_solver", "warm_up:=true"), env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    try:
        assert spin_until(ex, lambda: node.count_subscribers("/wheelchair/cycles") > before, 60.0)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=10.0)    # the compile alone takes well over 10 s here
        except subprocess.TimeoutExpired:
            pytest.fail("stroke_solver still running 10 s after SIGINT (waiting for its warm-up?)")
    finally:
        rc, rest = stop(proc, signal.SIGKILL, 5.0)
    assert rc == 0, out
    assert "solver ready" not in out        # the signal did arrive during the warm-up
