"""Clinical parameters of thesis 9.1 -> boundary configurations; bad input gives named errors."""

import math

import numpy as np
import pytest

from wheelchair_ros.model.clinical import (ArmGeometry, StrokeParameterError, StrokeParameters,
                                           boundary_configurations, elbow_angle, push_chain_ik)

ARM = ArmGeometry(upper_arm=0.275, forearm=0.253, pushrim_radius=0.186)
DECEL = math.radians(72.19)


def _chain_end(q, geo=ARM):
    lengths = (geo.upper_arm, geo.forearm, geo.pushrim_radius)
    return sum(L * np.array([math.cos(a), math.sin(a)]) for L, a in zip(lengths, q))


def test_ik_closes_the_push_chain_on_the_flexed_branch():
    p = StrokeParameters()
    hub = p.hub_distance_m * np.array([math.cos(math.radians(p.hub_angle_deg)),
                                       math.sin(math.radians(p.hub_angle_deg))])
    bc = boundary_configurations(p, ARM, DECEL)
    for q in (bc.contact, bc.release):
        assert np.linalg.norm(_chain_end(q) - hub) < 1e-12
        assert q[1] < q[0]  # flexed elbow (docs/modelling-choices.md#joint-angle-form)
    # the rounded contact angles (-43.575, -85.825) of docs/modelling-choices.md#pushrim-radius leave the hub 0.65 mm off; IK is close
    assert np.allclose(np.degrees(bc.contact[:2]), [-43.575, -85.825], atol=0.25)
    assert math.degrees(bc.contact[2]) == pytest.approx(37.711)


def test_release_elbow_past_limit_and_the_exact_radius():
    bc = boundary_configurations(StrokeParameters(), ARM, DECEL)
    # regression baselines from this IK, 2026-12-17: release elbow 162.393 deg at R_p = 0.186 m; 0.1807 m
    # is the radius that puts it at 160 deg (159.999 deg)
    assert math.degrees(elbow_angle(*bc.release[:2])) == pytest.approx(162.4, abs=0.05)  # docs/modelling-choices.md#release-elbow-past-the-limit
    geo = ArmGeometry(0.275, 0.253, 0.1807)
    bc = boundary_configurations(StrokeParameters(), geo, DECEL)
    assert math.degrees(elbow_angle(*bc.release[:2])) == pytest.approx(160.0, abs=0.01)  # docs/modelling-choices.md#release-elbow-past-the-limit


def test_release1_end_on_the_lock_manifold_and_durations():
    p = StrokeParameters(elbow_limit_deg=165.0, upper_arm_end_deg=-27.0, release1_time_s=0.1)
    bc = boundary_configurations(p, ARM, DECEL)
    assert math.degrees(elbow_angle(*bc.release1_end)) == pytest.approx(165.0)
    assert math.degrees(bc.release1_end[0]) == pytest.approx(-27.0)
    assert bc.release2_time == pytest.approx(0.35) and bc.push_time == pytest.approx(0.033)


def test_unreachable_pushrim_says_by_how_much():
    with pytest.raises(StrokeParameterError) as err:
        boundary_configurations(StrokeParameters(), ArmGeometry(0.275, 0.253, 0.328), DECEL)
    assert err.value.parameter == "release_angle_deg"
    assert "mm" in str(err.value) and "exceeds the arm's reach" in str(err.value)
    hub = 0.490 * np.array([math.cos(math.radians(-41.971)), math.sin(math.radians(-41.971))])
    rim = hub - 0.328 * np.array([math.cos(math.radians(47.265)), math.sin(math.radians(47.265))])
    excess_mm = 1000 * (np.linalg.norm(rim) - 0.528)
    assert f"{excess_mm:.1f} mm" in str(err.value)


@pytest.mark.parametrize("changes, parameter", [
    ({"recovery_time_s": 0.5}, "recovery_time_s"),
    ({"release1_time_s": -0.1}, "release1_time_s"),
    ({"cycle_time_s": -0.483}, "cycle_time_s"),
    ({"release1_time_s": 0.45}, "release1_time_s"),
    ({"recovery_time_s": 0.483}, "recovery_time_s"),  # zero-length Push, contact != release
    ({"elbow_limit_deg": 200.0}, "elbow_limit_deg"),
    ({"wheel_speed_deg_s": 20.0}, "wheel_speed_deg_s"),  # the coasting wheel would stop
    ({"lock_time_s": 0.3}, "lock_time_s"),
    ({"limit_policy": "ignore"}, "limit_policy"),
])
def test_bad_parameters_name_the_parameter(changes, parameter):
    with pytest.raises(StrokeParameterError) as err:
        boundary_configurations(StrokeParameters().with_values(**changes), ARM, DECEL)
    assert err.value.parameter == parameter
    assert parameter in str(err.value)


def test_zero_length_push_with_equal_angles_is_valid():
    p = StrokeParameters(recovery_time_s=0.483, contact_angle_deg=40.0, release_angle_deg=40.0)
    bc = boundary_configurations(p, ARM, DECEL)
    assert bc.push_time == 0.0 and np.allclose(bc.contact, bc.release)


def test_unknown_and_non_numeric_parameters():
    with pytest.raises(StrokeParameterError, match="unknown parameter"):
        StrokeParameters().with_values(elbow_deg=150)
    with pytest.raises(StrokeParameterError, match="must be a number"):
        StrokeParameters.from_mapping({"cycle_time_s": "fast"})


def test_folded_arm_too_close():
    with pytest.raises(StrokeParameterError, match="closer than the folded arm"):
        push_chain_ik(ArmGeometry(0.4, 0.1, 0.05), 0.05, 0.0, 0.0, name="contact_angle_deg")
