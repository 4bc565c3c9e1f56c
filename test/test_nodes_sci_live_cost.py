"""Each stroke's cost, live (stroke_solver ``solve_each_cycle``, wheelchair_ros.nodes.cycle_costs).

* Replay: the sample bag through the launched pipeline with ``--solve-each-cycle`` gives one
  ``cycle_solutions`` message per ``cycles`` message, and each equals ``solve_stroke`` of that
  cycle's parameters solved here, in the test process; the replay ends only once every solution
  is out (the source waits for the stroke solver).
* Live: cycles that arrive while the solver is busy are skipped, never queued up, and counted on
  /diagnostics: every cycle is either solved or counted as skipped.
* The queue itself (no ROS) against a hand count, and the flow ledger's rule that an idle
  consumer of a sparse topic is not stuck.
"""

from __future__ import annotations

import math
import threading

import pytest
from ros_helpers import ROOT, spin_until

from wheelchair_ros.nodes.cycle_costs import CycleQueue
from wheelchair_ros.nodes.flow import FlowLedger, Report, Tally

pytestmark = pytest.mark.timeout(180)
CYCLES, SOLUTIONS = "/wheelchair/cycles", "/wheelchair/cycle_solutions"


def test_live_queue_keeps_only_the_latest_cycle_and_counts_the_skipped():
    q = CycleQueue(replay=False)
    assert [q.put(k) for k in range(4)] == [False, True, True, True]    # 1 waits, 3 arrive behind it
    assert q.get(0.0) == (3, 3) and q.skipped == 3                     # the newest, 3 skipped before it
    assert q.get(0.0) is None
    assert not q.put(4) and q.get(0.0) == (4, 0)


def test_replay_queue_keeps_every_cycle_in_order():
    q = CycleQueue(replay=True)
    assert not any(q.put(k) for k in range(5))
    assert [q.get(0.0) for _ in range(5)] == [(k, 0) for k in range(5)] and q.skipped == 0
    q.close()
    assert q.get(0.0) is None


def test_an_idle_consumer_of_a_sparse_topic_gets_the_stall_timeout_from_each_message():
    """The stroke solver took its last cycle 10 s ago (nothing else was published since): a cycle
    reported now holds the source for the next 3 s (its solve), not at once "stuck"."""
    raw, cycles = "/w/markers/raw", "/w/cycles"
    led = FlowLedger(["solver"], raw, window=1, stall_timeout=3.0)
    for k in range(3):
        led.sent((k + 1) * 10)
    t = lambda c, last: Tally(c, 10, last)                              # noqa: E731
    led.update(Report("kin", "k", {raw: t(3, 30)}, {cycles: t(1, 10)}, at=0.0))
    led.update(Report("solver", "s", {cycles: t(1, 10)}, {}, at=0.0))
    led.update(Report("kin", "k", {raw: t(3, 30)}, {cycles: t(2, 20)}, at=10.0))
    assert led.holding(10.5) == ["solver /w/cycles"] and led.holding(12.9) == ["solver /w/cycles"]
    assert led.may_send(13.0)                                           # 3 s after the cycle: a loss
    assert not led.complete(12.0) and led.complete(13.0)


def _solve_here(parameters):
    """``solve_stroke`` of a cycle's parameters, in this process, on the path ``analyze`` takes."""
    from wheelchair_ros.model.stroke import solve_stroke
    from wheelchair_ros.nodes.convert import clinical_from_msg

    config = "athlete_piston.yaml"              # the stroke solver's default_config (config/pipeline.yaml)
    return solve_stroke(clinical_from_msg(parameters).to_stroke_parameters(system=config), system_config=config)


def test_replay_of_the_sample_bag_solves_every_cycle_as_solve_stroke_does():
    """The launcher's replay pipeline (its node specs, config/pipeline.yaml) built in this process
    as ``launch pipeline --one-process --solve-each-cycle`` builds it, without the recorder: the
    test takes both topics itself."""
    import importlib
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import CycleSolution, CycleSummary
    from wheelchair_ros.launch import pipeline_specs
    from wheelchair_ros.nodes.runtime import StopEvent

    specs = pipeline_specs(f"bag:{ROOT}/bags/sample_trial.mcap", source_params={"rate": 8.0}, solve_each_cycle=True)
    assert [s.name for s in specs] == ["filter_projection", "kinematics", "stroke_solver", "marker_source"]
    rclpy.init(args=["--ros-args", "--params-file", str(ROOT / "config" / "pipeline.yaml")])
    stop = StopEvent()
    ex = SingleThreadedExecutor()
    nodes = []
    try:
        node = Node("live_cost_replay_test", namespace="/wheelchair")
        cycles, solutions = [], []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(CycleSummary, CYCLES, cycles.append, qos)
        node.create_subscription(CycleSolution, SOLUTIONS, solutions.append, qos)
        ex.add_node(node)
        for spec in specs:         # the capture subscribes first: the source streams once the graph is in place
            nodes.append(importlib.import_module(spec.module).make_node(
                stop, [Parameter(k, value=v) for k, v in spec.params.items()]))
            ex.add_node(nodes[-1])
        deadline = time.monotonic() + 150.0
        while not stop.is_set() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert stop.is_set(), "the replay did not end within 150 s"
        spin_until(ex, lambda: len(solutions) >= len(cycles) >= 20, 5.0)   # what DDS still carries
        source = nodes[-1]
        # the source waited for the stroke solver: it ended only once every cycle's solution was out
        assert source.gate.ledger.consumers == ("filter_projection", "kinematics", "stroke_solver")
        assert stop.exit_code == 0 and not source.missing and not source.idle, (stop.reason, source.missing)
    finally:
        stop.set()
        for n in nodes:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.shutdown()
    assert len(cycles) == 20                                            # the golden count of the sample trial
    assert [s.cycle_index for s in solutions] == [c.cycle_index for c in cycles]
    assert [s.header.stamp for s in solutions] == [c.header.stamp for c in cycles]
    assert sum(s.skipped_before for s in solutions) == 0               # a replay never skips
    solved, worst = 0, 0.0
    for c, s in zip(cycles, solutions):
        assert s.parameters == c.parameters
        ref = _solve_here(c.parameters)
        assert s.converged == ref.success, (c.cycle_index, s.message, ref.message)
        if not ref.success:
            assert math.isnan(s.muscle_energy) and s.message, s.message
            continue
        solved += 1
        led = ref.ledger
        muscle = [e.delta for e in led.entries if e.kind == "muscle"]
        # 1e-9 J: the same solver on the same parameters; measured differences are 0 (deterministic)
        assert abs(s.muscle_energy - led.muscle_energy) <= 1e-9
        assert abs(s.impact_loss - led.impact_loss) <= 1e-9
        assert abs(s.propulsive_energy - sum(d for d in muscle if d >= 0)) <= 1e-9
        assert abs(s.braking_energy + sum(d for d in muscle if d < 0)) <= 1e-9
        assert abs(s.cost_per_metre - led.cost_per_metre) <= 1e-9 and abs(s.distance - led.distance) <= 1e-12
        assert s.configuration.endswith("athlete_piston.yaml"), s.configuration
        worst = max(worst, abs(s.muscle_energy - led.muscle_energy), abs(s.impact_loss - led.impact_loss))
    assert solved >= 1, "no cycle of the sample trial was solved"
    print(f"{solved} of {len(cycles)} cycles solved, largest difference to solve_stroke here {worst:.1e} J; "
          f"e.g. cycle {solutions[0].cycle_index}: {solutions[0].muscle_energy:.4f} J, "
          f"{solutions[0].cost_per_metre:.4f} J/m")


def _thesis_parameters():
    """Piston Cycle 1 (thesis 9.1) in SI, as a client sends it."""
    from wheelchair_msgs.msg import StrokeParameters

    d = math.radians
    return StrokeParameters(wheel_speed=d(1244.1), hub_distance=0.490, hub_angle=d(-41.971), cycle_time=0.483,
                            recovery_time=0.450, wheel_contact_angle=d(37.711), wheel_release_angle=d(47.265),
                            elbow_limit=d(160.0), upper_arm_end_angle=d(-31.0), release1_time=0.175)


def test_live_solver_skips_cycles_it_cannot_keep_up_with_and_counts_them():
    """Five cycles at once at a live solver: it never queues more than one. Every cycle is either
    solved (one cycle_solutions message) or counted as skipped, on /diagnostics and in the next
    solution's skipped_before."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from diagnostic_msgs.msg import DiagnosticArray
    from wheelchair_msgs.msg import CycleSolution, CycleSummary
    from wheelchair_ros.nodes import stroke_solver

    # make_node builds in the default context (as run_nodes does); shut down here only if started here
    own = not rclpy.ok()
    if own:
        rclpy.init()
    stop = threading.Event()
    solver = stroke_solver.make_node(stop, [Parameter("solve_each_cycle", value=True),
                                            Parameter("warm_up", value=False)])
    node = Node("live_cost_test", namespace="/wheelchair")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(solver)
    try:
        got, diags = [], []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(CycleSolution, "cycle_solutions", got.append, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: diags.extend(s for s in m.status if s.name.endswith("cycle_solutions")), 10)
        pub = node.create_publisher(CycleSummary, "cycles", qos)
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1, 10.0)
        for k in range(5):
            pub.publish(CycleSummary(cycle_index=k, parameters=_thesis_parameters()))

        def counts() -> dict[str, int]:
            last = {kv.key: kv.value for kv in diags[-1].values} if diags else {}
            return {k: int(last.get(k, 0)) for k in ("solved", "failed", "skipped")}

        assert spin_until(ex, lambda: sum(counts().values()) == 5 and len(got) + counts()["skipped"] == 5,
                          120.0), (len(got), diags[-1:])
        skipped = counts()["skipped"]
        assert skipped >= 1, "five cycles at once: a live solver must have skipped some"
        assert sum(s.skipped_before for s in got) == skipped
        assert got[-1].cycle_index == 4                               # the latest cycle is always solved
        assert all(s.converged for s in got), [s.message for s in got]
    finally:
        stop.set()
        ex.remove_node(solver)
        solver.destroy_node()
        ex.shutdown()
        node.destroy_node()
        if own:
            rclpy.shutdown()


def test_launcher_makes_the_solver_a_replay_consumer_only_for_a_replay(tmp_path):
    from wheelchair_ros.launch import pipeline_specs

    replay = {s.name: s.params for s in pipeline_specs(f"bag:{ROOT}/bags/sample_trial.mcap", str(tmp_path),
                                                       solve_each_cycle=True)}
    assert replay["stroke_solver"] == {"solve_each_cycle": True, "replay": True}
    assert replay["marker_source"]["flow_consumers"] == ["recorder", "filter_projection", "kinematics",
                                                         "stroke_solver"]
    assert "cycle_solutions recorder" in replay["marker_source"]["wait_for_graph"]
    live = {s.name: s.params for s in pipeline_specs("qtm:127.0.0.1", solve_each_cycle=True)}
    assert live["stroke_solver"] == {"solve_each_cycle": True, "replay": False}
    assert "flow_consumers" not in live["marker_source"]                # a live source waits for no one
    plain = {s.name: s.params for s in pipeline_specs(f"bag:{ROOT}/bags/sample_trial.mcap")}
    assert plain["stroke_solver"] == {} and "stroke_solver" not in plain["marker_source"]["flow_consumers"]
