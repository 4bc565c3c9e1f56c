"""kinematics with ``rate_estimate: backward``: rates and energies of frame k published at frame k
(no one-frame wait), equal to a backward difference of the analysis library's angles."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest
from nodes_sci_fixtures import bag_trial, node_args, replay_through_chain, stream_reference, wait_for_late_outputs
from ros_helpers import spawn, stop
from wheelchair_ros.analysis.angles import ANGLE_KEYS
from wheelchair_ros.analysis.clinical import clinical_parameters

FRAMES = 720      # 6 s of the sample: several cycles


def _rates(ref, key: str, dt: float) -> np.ndarray:
    theta = np.array([r.kinematics.angles[ANGLE_KEYS.index(key)] for r in ref])
    return np.diff(theta) / dt                      # frame k's backward difference, k >= 1


@pytest.mark.timeout(180)
def test_backward_rates_are_published_at_their_own_frame(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelchair_ros.analysis import energies as en

    trial, raw = bag_trial()
    ref = stream_reference(trial)[:FRAMES]
    procs = {"filter_projection": spawn(node_args("filter_projection")),
             "kinematics": spawn(node_args("kinematics", "rate_estimate:=backward"))}
    node = Node("backward_test", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        cap = replay_through_chain(node, ex, ("angles", "energies", "events", "cycles"), FRAMES, "energies", FRAMES - 1)
        assert cap.count("energies") >= FRAMES - 1, cap.count("energies")
        wait_for_late_outputs(ex, cap, ref)
    finally:
        outs = {name: stop(p, signal.SIGINT, 20.0) for name, p in procs.items()}
        ex.shutdown()
        node.destroy_node()
    assert all(rc == 0 for rc, _ in outs.values()), outs

    dt = 1.0 / trial.rate
    numbers = [f.frame_number for f in raw[:FRAMES]]
    energies = cap.messages["energies"]
    assert [int(m.frame_number) for m in energies] == numbers[1:]        # frame k's energies, sent at frame k

    w_up, w_fo, w_wh = (_rates(ref, k, dt) for k in ("theta_up", "theta_fore", "wheel_angle"))
    vel = np.array([m.velocity for m in cap.messages["angles"]])
    np.testing.assert_allclose(vel[:, [0, 1, 2]], np.column_stack([w_up, w_fo, w_wh]), rtol=0, atol=1e-9)

    p = en.BodyParameters()
    th_up, th_fo = (np.array([r.kinematics.angles[ANGLE_KEYS.index(k)] for r in ref[1:]]) for k in ("theta_up", "theta_fore"))
    _, t_up, _, t_fo = en.table51(th_up, th_fo, w_up, w_fo, p)
    t_wh = 0.25 * p.wheel_mass * p.wheel_radius ** 2 * w_wh ** 2
    got = np.array([[m.kinetic_translational[0], m.kinetic_translational[1], m.kinetic_rotational[2]] for m in energies])
    np.testing.assert_allclose(got, np.column_stack([t_up, t_fo, t_wh]), rtol=1e-9, atol=1e-9)

    ref_events = [(kind, f) for r in ref for kind, _, f in r.kinematics.events]
    got_events = [({0: "contact", 1: "release", 2: "cycle"}[e.kind], int(e.frame_number) - 1)
                  for e in cap.messages["events"]]
    assert got_events == ref_events                                   # events do not depend on rates
    ref_cycles = [r.kinematics.cycle for r in ref if r.kinematics.cycle is not None]
    cycles = cap.messages["cycles"]
    assert len(cycles) == len(ref_cycles) > 0
    for msg, cp in zip(cycles, ref_cycles):
        assert msg.parameters.hub_distance == pytest.approx(cp.hub_distance, abs=1e-9)
        assert msg.parameters.cycle_time == pytest.approx(cp.cycle_time, abs=1e-9)
        assert msg.parameters.wheel_speed == pytest.approx(clinical_parameters(cp).wheel_speed, rel=0.02)


def test_an_unknown_rate_estimate_is_refused_by_name():
    from wheelchair_ros import rosenv

    proc = subprocess.run([sys.executable, *node_args("kinematics", "rate_estimate:=forward")],
                          env=rosenv.ros_environment(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "parameter rate_estimate 'forward': choose one of central, backward" in proc.stderr
