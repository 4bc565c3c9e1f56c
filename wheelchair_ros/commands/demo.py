"""`wheelchair-ros demo`: the sample trial through the whole pipeline, recorded, solved, summarised.

Starts recorder, filter_projection, kinematics and stroke_solver as separate processes, waits
until every subscription is in place (so the recording and the nodes miss nothing), replays
bags/sample_trial.mcap through marker_source at the capture rate, calls ``solve_stroke`` with the
clinical parameters of the last cycle, stops everything cleanly and prints the cycles, their
clinical parameters, the solved stroke's energy ledger and where the recorded bag is.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from wheelchair_ros.commands import _foxglove
from wheelchair_ros.commands._options import finite_positive

NAME = "demo"
HELP = "replay the sample trial through the node pipeline, record it, solve the last stroke, summarise"
DESCRIPTION = __doc__
SERVICE_WAIT = 30.0
"""Seconds the demo waits for the stroke solver's solve_stroke service to come up."""
SOLVE_WAIT = 120.0
"""Seconds the demo waits for solve_stroke's answer (a stroke takes well under a second on an idle
machine; a very busy one can take far longer)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", type=Path, default=None,
                        help="MarkerFrame bag to replay (default: the installed bags/sample_trial.mcap)")
    parser.add_argument("--out", type=Path, default=Path("out") / "demo",
                        help="directory for the recorded bag (a new sub-directory per run; default out/demo)")
    parser.add_argument("--rate", type=finite_positive, default=1.0, help="replay speed factor (default 1: capture rate)")
    parser.add_argument("--quiet", action="store_true", help="do not show the nodes' own log lines")
    _foxglove.add_arguments(parser)
    parser.add_argument("--no-report", action="store_true",
                        help="do not write the HTML report of the recorded bag (default: BAG/report/index.html)")
    parser.add_argument("--solve-each-cycle", action="store_true",
                        help="the stroke solver also solves every cycle as it completes (cycle_solutions, recorded); "
                             "the summary lists each cycle's model cost")


def _deg(x: float) -> float:
    return math.degrees(x)


def _cycle_table(cycles) -> str:
    cols = [("cycle", lambda c: f"{c.cycle_index:5d}"),
            ("wheel speed deg/s", lambda c: f"{_deg(c.parameters.wheel_speed):17.1f}"),
            ("D m", lambda c: f"{c.parameters.hub_distance:6.3f}"),
            ("hub deg", lambda c: f"{_deg(c.parameters.hub_angle):7.2f}"),
            ("cycle s", lambda c: f"{c.parameters.cycle_time:7.3f}"),
            ("recov s", lambda c: f"{c.parameters.recovery_time:7.3f}"),
            ("contact deg", lambda c: f"{_deg(c.parameters.wheel_contact_angle):11.2f}"),
            ("release deg", lambda c: f"{_deg(c.parameters.wheel_release_angle):11.2f}"),
            ("elbow lim deg", lambda c: f"{_deg(c.parameters.elbow_limit):13.2f}"),
            ("R1 up-arm deg", lambda c: f"{_deg(c.parameters.upper_arm_end_angle):13.2f}"),
            ("R1 time s", lambda c: f"{c.parameters.release1_time:9.3f}")]
    widths = [max(len(name), len(f(cycles[0]))) for name, f in cols]
    lines = ["  ".join(name.rjust(w) for (name, _), w in zip(cols, widths))]
    lines += ["  ".join(f(c).rjust(w) for (_, f), w in zip(cols, widths)) for c in cycles]
    return "\n".join(lines)


def _ledger_table(sol) -> str:
    kinds = {0: "muscle (propulsive)", 1: "muscle (braking)", 2: "impact (joint lock)", 3: "impact (pushrim)"}
    lines = [f"{'boundary':<30}{'kind':<22}{'t (s)':>8}{'dE (J)':>10}"]
    lines += [f"{e.label:<30}{kinds.get(e.kind, e.kind):<22}{e.time:8.4f}{e.energy_change:10.4f}" for e in sol.ledger]
    lines += [f"{'muscle energy':<60}{sol.muscle_energy:10.4f} J", f"{'impact loss':<60}{sol.impact_loss:10.4f} J",
              f"{'distance':<60}{sol.distance:10.4f} m", f"{'cost':<60}{sol.cost_per_metre:10.4f} J/m",
              f"{'mean muscle power':<60}{sol.power_per_metre:10.4f} W/m"]
    return "\n".join(lines)


def _costs_table(bag_dir: Path) -> str:
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import CycleSolution
    from wheelchair_ros.bags.reading import iter_messages

    lines = [f"{'cycle':>5}  {'muscle J':>9}  {'impact J':>9}  {'J/m':>8}  converged"]
    for m in iter_messages(bag_dir, {"/wheelchair/cycle_solutions"}):
        s = deserialize_message(m.data, CycleSolution)
        lines.append(f"{s.cycle_index:5d}  {s.muscle_energy:9.4f}  {s.impact_loss:9.4f}  {s.cost_per_metre:8.4f}  "
                     + ("yes" if s.converged else f"no: {s.message}"))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import io
    import threading

    from wheelchair_ros.launch import (EXIT_GAPS, Launcher, NodeSpec, default_params_file, flow_consumers,
                                       graph_requirements)
    from wheelchair_ros.nodes.flow import END_TIMEOUT
    from wheelchair_ros.nodes import runtime, session

    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.nodes.sources import bag_marker_frames
    from wheelchair_ros.share import bag_file

    if args.bag is None:
        args.bag = bag_file("sample_trial.mcap")
    if not args.bag.is_file():
        raise OptionError("--bag", str(args.bag), "no such file (make one with tools/make_sample_bag.py)")
    bag_marker_frames(str(args.bag))        # a bag the source cannot replay fails here, saying why, not later
    bag_dir = args.out.resolve() / time.strftime("sample_trial_%Y%m%d_%H%M%S", time.gmtime())
    params = default_params_file()
    logs = io.StringIO() if args.quiet else sys.stdout
    bridge = [s for s in [_foxglove.bridge_spec(args)] if s]
    nodes = Launcher([NodeSpec("recorder", {"output": str(bag_dir)}), NodeSpec("filter_projection"),
                      NodeSpec("kinematics"), NodeSpec("stroke_solver", {"solve_each_cycle": True, "replay": True}
                                                       if args.solve_each_cycle else {}), *bridge],
                     params, args.dds_discovery, out=logs)
    _, stop = runtime.init([sys.argv[0], "--dds-discovery", args.dds_discovery])
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.srv import SolveStroke

    node = Node("demo", namespace=session.NAMESPACE)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    capture = session.Capture()
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    capture.subscribe(node, {k: session.OUTPUT_TOPICS[k] for k in ("energies", "events", "cycles")}, qos)
    t_start = time.monotonic()
    source = None
    data_missing = False
    supervisor = threading.Thread(target=nodes.supervise, daemon=True)
    try:
        print("[demo] starting recorder, filter_projection, kinematics, stroke_solver", file=sys.stderr)
        nodes.start()
        supervisor.start()
        extra = {session.topic(t): ("demo",) for t in ("energies", "events", "cycles")}
        session.wait_for_subscribers(node, ex, session.pipeline_requirements(recorder=True, extra=extra), 60.0)
        session.spin_until(ex, lambda: False, session.MATCH_GRACE)
        print(f"[demo] pipeline ready after {time.monotonic() - t_start:.1f} s; replaying {args.bag}", file=sys.stderr)
        names = ["recorder", "filter_projection", "kinematics", "stroke_solver", "marker_source"]
        graph = graph_requirements(names, args.solve_each_cycle)
        source = Launcher([NodeSpec("marker_source", {"source": f"bag:{args.bag}", "rate": args.rate,
                                                      "wait_for_subscribers": 2, "wait_for_graph": graph,
                                                      "flow_consumers": flow_consumers(names, args.solve_each_cycle)},
                                    ends_launch=True, stop_timeout=10.0 + END_TIMEOUT)],
                          params, args.dds_discovery, out=logs)
        source.start()
        proc = source.children[0].proc
        while proc.poll() is None and not stop.is_set():
            ex.spin_once(timeout_sec=0.1)
        data_missing = proc.returncode == EXIT_GAPS
        last = -1
        while capture.count("energies") != last and not stop.is_set():     # let the tail of the stream arrive
            last = capture.count("energies")
            session.spin_until(ex, lambda: False, 0.5)
        cycles = capture.messages["cycles"]
        print(f"[demo] stream done: {capture.count('energies')} energy frames, {capture.count('events')} events, "
              f"{len(cycles)} cycles", file=sys.stderr)
        solution, unsolved = None, "no cycle completed: nothing to solve"
        if cycles and stop.is_set():
            unsolved = "interrupted before solve_stroke: the last cycle is not solved"
        elif cycles:
            client = node.create_client(SolveStroke, "solve_stroke")
            if not session.spin_until(ex, client.service_is_ready, SERVICE_WAIT):
                unsolved = (f"solve_stroke: the stroke solver's service did not come up within {SERVICE_WAIT:g} s: "
                            f"the last cycle is not solved")
            else:
                fut = client.call_async(SolveStroke.Request(parameters=cycles[-1].parameters))
                if session.spin_until(ex, fut.done, SOLVE_WAIT):
                    solution = fut.result()
                else:
                    unsolved = (f"solve_stroke did not answer within {SOLVE_WAIT:g} s (a busy machine?): the last "
                                f"cycle is not solved; its parameters are in the table above")
    except TimeoutError as exc:
        print(f"demo: the pipeline did not come up: {exc}", file=sys.stderr)
        return 1
    finally:
        if source is not None:
            source.shutdown()
        nodes.stop.set()
        supervisor.join(timeout=2.0)
        nodes.shutdown()
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown()
        if rclpy.ok():
            rclpy.shutdown()
    code = _summary(capture, solution, unsolved, bag_dir, time.monotonic() - t_start, nodes.failed, data_missing)
    return code if args.no_report or _report(bag_dir) else max(code, 1)


def _summary(capture, solution, unsolved: str, bag_dir: Path, elapsed: float, failed: list[str],
             data_missing: bool) -> int:
    """Print the run's summary; ``unsolved`` says why ``solution`` is None."""
    from wheelchair_ros.bags.reading import BagReadError, iter_messages
    from wheelchair_ros.launch import EXIT_GAPS

    cycles = capture.messages["cycles"]
    print(f"\n== wheelchair_ros demo: sample trial through the node pipeline ({elapsed:.1f} s)\n")
    kinds = [e.kind for e in capture.messages["events"]]
    print(f"pushes detected: {kinds.count(0)} contacts, {kinds.count(1)} releases; complete cycles: {len(cycles)}\n")
    if cycles:
        print("clinical parameters per cycle (thesis 9.1):")
        print(_cycle_table(cycles))
    if solution is None:
        print(f"\n{unsolved}")
    else:
        print(f"\nsolve_stroke with the last cycle's parameters: success={solution.success} ({solution.message})")
        if solution.solution.ledger:
            print(_ledger_table(solution.solution))
    counts: dict[str, int] = {}
    try:
        for m in iter_messages(bag_dir):
            counts[m.topic] = counts.get(m.topic, 0) + 1
    except BagReadError as exc:
        print(f"\nrecorded bag {bag_dir}: could not be read back ({exc})")
        return 1
    if "/wheelchair/cycle_solutions" in counts:
        print("\nmodel cost of each cycle, solved as it completed (cycle_solutions):")
        print(_costs_table(bag_dir))
    print(f"\nrecorded bag: {bag_dir}")
    for t in sorted(counts):
        print(f"  {t:<40}{counts[t]:7d} messages")
    if failed:
        print(f"\nnodes that failed: {', '.join(failed)}")
    if data_missing:
        print("\ndata missing: a stage did not take in every frame (the source's log names the gaps)")
    if solution is None or not solution.success or failed:
        return 1
    return EXIT_GAPS if data_missing else 0


def _report(bag_dir: Path) -> bool:
    """The demo's last step: the HTML report of the recorded bag (``wheelchair-ros report``) and
    the path to open; False (said why) when it could not be written."""
    from wheelchair_ros.cli import describe, input_errors
    from wheelchair_ros.report import write_report

    print("\n[demo] writing the report of the recorded bag ...", file=sys.stderr)
    try:
        _, page = write_report(bag_dir, bag_dir / "report")
    except input_errors() as exc:
        print(f"\nreport: not written: {describe(exc)}")
        return False
    print(f"\nreport: open {page.resolve().as_uri()}")
    return True
