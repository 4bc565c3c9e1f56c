"""Where the ~2 % gap between our Release 2 end velocities and Table 9.1 comes from.

Findings (Piston Cycle 1, R_p = 0.186 m, Table 4.2 point masses, g = 9.81 m/s^2):

* the gap is a gap in *speed*, not in direction: our end velocity and Table 9.1's pre-impact
  velocity point the same way to 0.06 deg in the arm's mass metric; scaled to Table 9.1's arm
  kinetic energy (3.702 J against our 3.856 J) ours lands within 0.2 % of every entry;
* Table 9.1 contradicts the thesis's own energy statements: in a ballistic Release 2 the arm's
  energy is conserved (thesis 9.2 says so), so its kinetic energy at contact is its kinetic energy
  after the Release 1 -> Release 2 jump (+2.297 J in the thesis) plus the potential energy the arm
  loses between the two configurations (1.608 J).  That is at least 3.905 J; Table 9.1 has 3.702 J.
  No Release 2 solution of this model with these boundary configurations can meet both numbers;
* it is not another member of a multi-solution BVP: the phase has one solution with initial speeds
  below 40 rad/s (found from every converging first guess of a grid, by multiple shooting and by
  relaxation), and that solution has the shape the thesis describes (upper arm highest, about
  -9 deg, 0.117 s into the phase);
* none of the candidate inputs closes the gap on its own: the contact angles of docs/modelling-choices.md#pushrim-radius, the 0.17 s
  Release 1 variant (Release 2 = 0.28 s), standard gravity, Dempster's centre-of-mass fractions
  all leave >= 1.5 % on an arm entry.
"""

import math
import pathlib
from dataclasses import replace

import numpy as np
import pytest

from wheelchair_ros.model import kinetic_energy, load_config, mass_matrix, potential_energy
from wheelchair_ros.model.bvp import relax_free, shoot_free
from wheelchair_ros.model.clinical import ArmGeometry, boundary_configurations
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_release2

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"
TABLE_9_1_PRE_ARM = np.radians([-509.160, 686.557])
THESIS_R1_R2_JUMP = 2.297  # J, section 9.2


def _release2(params, cfg=None, contact=None, duration=None):
    S = build_systems(params, cfg)
    w = S.config.wheel
    segs = S.arm.config.segments
    bc = boundary_configurations(params, ArmGeometry(segs[0].length, segs[1].length, w.pushrim_radius),
                                 w.free_deceleration)
    if contact is not None or duration is not None:
        bc = replace(bc, contact=bc.contact if contact is None else np.radians(contact),
                     release2_time=bc.release2_time if duration is None else duration)
    sol = solve_release2(S, bc)
    assert sol.success, sol.message
    return S, bc, sol


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def r2(params):
    return _release2(params)


def _rel_dev(v):
    return (v - TABLE_9_1_PRE_ARM) / np.abs(TABLE_9_1_PRE_ARM)


@pytest.mark.timeout(300)
def test_gap_is_in_speed_not_in_direction(r2):
    S, bc, sol = r2
    v = sol.y_end[2:]
    M = mass_matrix(S.arm, bc.contact[:2])
    ke_ours, ke_table = 0.5 * v @ M @ v, 0.5 * TABLE_9_1_PRE_ARM @ M @ TABLE_9_1_PRE_ARM
    cos = (v @ M @ TABLE_9_1_PRE_ARM) / math.sqrt(4.0 * ke_ours * ke_table)
    angle_deg = math.degrees(math.acos(min(1.0, cos)))
    scaled = v * math.sqrt(ke_table / ke_ours)
    print(f"\narm KE at contact: ours {ke_ours:.4f} J, Table 9.1 {ke_table:.4f} J; direction differs by "
          f"{angle_deg:.3f} deg; deviations {np.round(100 * _rel_dev(v), 2)} %, rescaled "
          f"{np.round(100 * _rel_dev(scaled), 3)} %")
    assert np.all(np.abs(_rel_dev(v)) > 0.015)            # the gap itself
    assert angle_deg < 0.1
    assert np.all(np.abs(_rel_dev(scaled)) < 2.5e-3)
    # regression baseline: 0.9601 from solve_release2 on piston_cycle_1.yaml, 2026-12-17
    assert ke_table / ke_ours == pytest.approx(0.960, abs=0.003)


def test_table_9_1_contradicts_energy_conservation_in_release2(r2):
    S, bc, sol = r2
    q_start, q_end = bc.release1_end, bc.contact[:2]
    drop = potential_energy(S.arm, q_start) - potential_energy(S.arm, q_end)
    ke_table = kinetic_energy(S.arm, q_end, TABLE_9_1_PRE_ARM)
    # our Release 2 conserves the arm's energy: KE gained = potential energy lost
    gained = kinetic_energy(S.arm, q_end, sol.y_end[2:]) - kinetic_energy(S.arm, q_start, sol.v0)
    assert gained == pytest.approx(drop, rel=1e-8)
    # regression baseline: 1.6078 J from athlete_piston.yaml at the IK configurations, 2026-12-17
    assert drop == pytest.approx(1.608, abs=1e-3)
    # the thesis's jump alone (Release 1 ending at rest) already needs more than Table 9.1 holds
    needed = THESIS_R1_R2_JUMP + drop
    assert needed - ke_table > 0.2
    # the same holds at the contact angles of docs/modelling-choices.md#pushrim-radius (the configuration Table 9.1's post-impact row implies)
    q_fact2 = np.radians([-43.575, -85.825])
    drop2 = potential_energy(S.arm, q_start) - potential_energy(S.arm, q_fact2)
    assert THESIS_R1_R2_JUMP + drop2 - kinetic_energy(S.arm, q_fact2, TABLE_9_1_PRE_ARM) > 0.2
    # regression baseline: 2.2478 J from solve_release2 on piston_cycle_1.yaml, 2026-12-17
    assert kinetic_energy(S.arm, q_start, sol.v0) == pytest.approx(2.248, abs=2e-3)


@pytest.mark.timeout(300)
def test_release2_has_one_solution_below_40_rad_s(r2):
    S, bc, sol = r2
    q0, qf, T = bc.release1_end, bc.contact[:2], bc.release2_time
    found = []
    for a in np.linspace(-40.0, 40.0, 7):
        for b in np.linspace(-40.0, 40.0, 7):
            s = shoot_free(S.arm_c, q0, qf, T, np.array([a, b]), max_iter=60)
            if s.success and np.max(np.abs(s.v0)) <= 40.0:
                found.append(s.v0)
    for nodes in (10, 60):
        relaxed, _ = relax_free(S.arm_c, q0, qf, T, nodes=nodes)
        assert relaxed.success
        found.append(relaxed.v0)
    for segments in (8, 16, 32):
        ms = shoot_free(S.arm_c, q0, qf, T, segments=segments)
        assert ms.success, segments
        found.append(ms.v0)
    assert len(found) >= 10
    assert np.max(np.abs(np.array(found) - sol.v0)) < 1e-5
    # the shape section 9.2 describes: upper arm highest (about -9 deg) 0.117 s into Release 2
    t = np.linspace(0.0, T, 2751)
    up = np.degrees(sol.sample(t)[:, 0])
    assert up.max() == pytest.approx(-9.0, abs=0.5)
    assert t[np.argmax(up)] == pytest.approx(0.117, abs=0.005)


def test_no_single_candidate_input_closes_the_gap(params):
    cfg = load_config(params.system)
    up, fore = cfg.segments
    candidates = {
        "contact angles of docs/modelling-choices.md#pushrim-radius": dict(contact=[-43.575, -85.825, 37.711]),
        "Release 1 = 0.17 s (Release 2 = 0.28 s)": dict(duration=0.280),
        "g = 9.80665": dict(cfg=replace(cfg, gravity=9.80665)),
        "Dempster COM 43.6 / 43.0 %": dict(cfg=replace(cfg, segments=(replace(up, com=0.436 * up.length),
                                                                      replace(fore, com=0.430 * fore.length)))),
        "masses 2.7 / 2.2 % of 76.9 kg": dict(cfg=replace(cfg, segments=(replace(up, mass=0.027 * 76.9),
                                                                         replace(fore, mass=0.022 * 76.9)))),
    }
    print()
    for name, kw in candidates.items():
        _, _, sol = _release2(params, **kw)
        dev = _rel_dev(sol.y_end[2:])
        print(f"  {name:<42} {np.round(100 * dev, 2)} %")
        assert np.max(np.abs(dev)) > 0.015, name


def test_a_shorter_release2_trades_one_thesis_number_for_another(params):
    """A 0.270 s Release 2 (Release 1 = 0.180 s) brings the end velocities within 0.6 % of Table 9.1,
    but then the arm starts Release 2 with about 2.15 J, so the Release 1 -> Release 2 jump falls
    short of the thesis's 2.297 J: by energy conservation no duration meets both."""
    S, bc, sol = _release2(params, duration=0.270)
    dev = _rel_dev(sol.y_end[2:])
    ke_start = kinetic_energy(S.arm, bc.release1_end, sol.v0)
    print(f"\n0.270 s: deviations {np.round(100 * dev, 2)} %, arm KE at the start {ke_start:.4f} J")
    assert np.max(np.abs(dev)) < 6e-3
    assert THESIS_R1_R2_JUMP - ke_start > 0.12  # the jump is at most ke_start
