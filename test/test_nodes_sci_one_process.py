"""filter_projection, kinematics and stroke_solver together in one process (the launcher's
--one-process form, single-threaded executor) give the same stream as the analysis library."""

from __future__ import annotations

import signal

import numpy as np
import pytest
from nodes_sci_fixtures import PARAMS, bag_trial, replay_through_chain, stream_reference, wait_for_late_outputs
from ros_helpers import spawn, stop
from wheelchair_ros.analysis.angles import ANGLE_KEYS

CODE = ("import sys; from wheelchair_ros.launch import NodeSpec, run_one_process; "
        "sys.exit(run_one_process([NodeSpec('filter_projection'), NodeSpec('kinematics'), NodeSpec('stroke_solver')], "
        f"{str(PARAMS)!r}, 'single'))")
FRAMES = 360


@pytest.mark.timeout(120)
def test_one_process_pipeline_matches_the_library(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelchair_msgs.srv import SolveStroke
    from wheelchair_ros.nodes import session

    trial, _ = bag_trial()
    ref = stream_reference(trial)[:FRAMES]
    proc = spawn(["-c", CODE])
    node = Node("one_process_test", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        cap = replay_through_chain(node, ex, ("angles", "events"), FRAMES, "angles", FRAMES - 2)
        assert cap.count("angles") >= FRAMES - 2, cap.count("angles")
        wait_for_late_outputs(ex, cap, ref, ("events",))
        client = node.create_client(SolveStroke, session.topic("solve_stroke"))
        assert session.spin_until(ex, client.service_is_ready, 30.0)
        fut = client.call_async(SolveStroke.Request())          # all zeros: refused, with the reason
        assert session.spin_until(ex, fut.done, 60.0)
        assert not fut.result().success and fut.result().message
    finally:
        rc, out = stop(proc, signal.SIGINT, 20.0)
        ex.shutdown()
        node.destroy_node()
    assert rc == 0, out
    got = np.array([m.position[0] for m in cap.messages["angles"]])
    want = np.array([r.kinematics.angles[ANGLE_KEYS.index("theta_up")] for r in ref[1:FRAMES - 1]])
    assert np.max(np.abs(got - want)) < 1e-9
    ref_events = [(kind, f) for r in ref for kind, _, f in r.kinematics.events]
    assert [({0: "contact", 1: "release", 2: "cycle"}[e.kind], int(e.frame_number) - 1)
            for e in cap.messages["events"]] == ref_events
