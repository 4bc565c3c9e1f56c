"""N-phase inverse solution (thesis 9.3), closed loop on a solved three-phase stroke."""

import pathlib

import numpy as np
import pytest

from wheelchair_ros.model.clinical import StrokeParameterError
from wheelchair_ros.model.inverse import SampledTrajectory, phase_boundaries, solve_inverse
from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def loop():
    params = load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")
    stroke = solve_stroke(params)
    bc = stroke.boundaries
    three = np.array([0.0, bc.push_time, bc.push_time + bc.release1_time, bc.push_time + bc.release1_time
                      + bc.release2_time])
    t = np.unique(np.concatenate([np.linspace(0.0, three[-1], 484), three]))
    theta, _, _ = stroke.sample_cycle(t)
    return params, stroke, SampledTrajectory(t, theta, bc.push_time), three


@pytest.mark.timeout(300)
def test_three_boundaries_recover_the_ledger(loop):
    params, stroke, traj, three = loop
    inv = solve_inverse(traj, three, params)
    assert inv.success, inv.message
    assert inv.kinds == ("push", "lock", "free")
    ours = sorted(inv.ledger.entries, key=lambda e: (e.time, e.kind))
    ref = sorted(stroke.ledger.entries, key=lambda e: (e.time, e.kind))
    assert [e.kind for e in ours] == [e.kind for e in ref]
    for a, b in zip(ours, ref):
        assert abs(a.delta - b.delta) < 1e-6, (a.boundary, b.boundary)
    assert abs(inv.ledger.muscle_energy - stroke.ledger.muscle_energy) < 1e-6
    assert abs(inv.ledger.impact_loss - stroke.ledger.impact_loss) < 1e-6
    assert inv.ledger.distance == pytest.approx(stroke.ledger.distance, abs=1e-9)


@pytest.mark.timeout(300)
def test_twenty_phases_of_a_ballistic_stroke(loop):
    """Cut into 20 phases (2 Push, 18 recovery as in 9.3) the model's own stroke costs what the
    three-phase solution costs: its sub-phases are ballistic, so the interior jumps vanish."""
    params, stroke, traj, _ = loop
    b = phase_boundaries(traj, 20)
    assert len(b) == 21 and np.sum(b < traj.release_time) == 2
    inv = solve_inverse(traj, b, params)
    assert inv.success, inv.message
    assert inv.kinds.count("push") == 2 and "locked" in inv.kinds and "lock" in inv.kinds
    interior = [e for e in inv.ledger.entries if e.boundary.startswith("boundary")]
    assert len(interior) == 18
    assert max(abs(e.delta) for e in interior if "lock -> free" not in e.boundary
               and "locked -> free" not in e.boundary) < 1e-6
    assert inv.ledger.muscle_energy == pytest.approx(stroke.ledger.muscle_energy, abs=1e-5)
    assert abs(inv.ledger.balance_residual) < 1e-6
    print(f"20-phase inverse of the three-phase stroke: {inv.ledger.muscle_energy:.4f} J, "
          f"{inv.ledger.cost_per_metre:.4f} J/m")


def test_csv_round_trip_and_bad_input(loop, tmp_path):
    _, _, traj, three = loop
    path = tmp_path / "cycle.csv"
    traj.to_csv(path)
    back = SampledTrajectory.from_csv(path)
    assert back.release_time == traj.release_time
    assert np.allclose(back.theta, traj.theta, atol=1e-12)
    with pytest.raises(StrokeParameterError, match="release time"):
        solve_inverse(traj, [0.0, 0.2, three[-1]], load_stroke_parameters(CONFIG / "piston_cycle_1.yaml"))
    with pytest.raises(StrokeParameterError, match="increase"):
        SampledTrajectory(np.array([0.0, 0.0, 1.0]), np.zeros((3, 3)), 0.5)


@pytest.mark.timeout(300)
def test_a_failed_free_phase_does_not_steer_the_lock_phase(loop, monkeypatch):
    """The lock phase's objective is its jumps in and out; the free phase after it is injected as a
    failure stopped at two different states. Its jump is left out, and said: the lock member is
    the same either way (before, its garbage end state entered the choice)."""
    from dataclasses import replace

    from wheelchair_ros.model import inverse
    from wheelchair_ros.results import Status

    params, _, traj, three = loop
    real, members = inverse._free, []
    for scale in (1e40, -7.0):
        def failed(*args, scale=scale, **kw):
            sol = real(*args, **kw)
            return replace(sol, success=False, status=Status.NOT_CONVERGED, message="stopped (injected)",
                           v0=sol.v0 * scale, arcs=tuple(replace(a, flow=replace(a.flow, y=a.flow.y * scale))
                                                          for a in sol.arcs))
        monkeypatch.setattr(inverse, "_free", failed)
        inv = solve_inverse(traj, three, params)
        assert not inv.success and inv.kinds == ("push", "lock", "free")
        lock = inv.phases[1]
        members.append((lock.success, lock.events[0].time, lock.v0.tolist()))
        assert any(n.startswith("lock time chosen without the jump(s) to phase 3 (free)") for n in lock.notes), \
            lock.notes
    assert members[0][0] and members[0] == members[1], members
