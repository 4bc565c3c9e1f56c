"""One ClinicalParameters type, one converter from a cycle (thesis 9.1, Eq. 3.1)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wheelchair_ros.analysis.clinical import (DEFAULT_WHEEL_SPEED, FIELDS, WHEEL_SPEED_DEFINITIONS, ClinicalParameters,
                                              clinical_parameters)
from wheelchair_ros.analysis.cycles import ROLLER_DECELERATION, cycle_parameters
from wheelchair_ros.analysis.deceleration import FreeWheelDeceleration

d = math.radians
RATE = 1000.0                                  # Hz: frame counts read as milliseconds
CONTACT, RELEASE, R1_END, NEXT = 0, 33, 208, 483
D, HUB, CONTACT_ANGLE, RELEASE_ANGLE = 0.490, d(-41.971), d(37.711), d(47.265)
MEAN, AT_RELEASE = d(1226.7), d(1230.0)
ROLLER = FreeWheelDeceleration(ROLLER_DECELERATION, "thesis 3.1.2", "athlete")   # the CompuTrainer's 72.19 deg/s^2


def piston_cycle_1():
    """A hand-made cycle with Piston Cycle 1's numbers (thesis 9.1), hub at the origin, 1 kHz."""
    n = NEXT + 1
    unit = lambda a: np.array([math.cos(a), math.sin(a)])     # noqa: E731
    hub = np.zeros((n, 2))
    shoulder = np.tile(-D * unit(HUB), (n, 1))                # shoulder -> hub: D at the hub angle
    wrist = np.tile(-0.3 * unit(RELEASE_ANGLE), (n, 1))       # wrist -> hub at the release angle ...
    wrist[CONTACT] = -0.3 * unit(CONTACT_ANGLE)               # ... and at the contact angle
    elbow = np.full(n, d(120.0))
    elbow[RELEASE:R1_END] = d(160.0)                          # Release 1: the stiff-arm plateau
    theta_up = np.full(n, d(-10.0))
    theta_up[R1_END] = d(-31.0)
    omega = np.full(n, MEAN)
    omega[RELEASE], omega[RELEASE + 1] = AT_RELEASE, 2 * MEAN - AT_RELEASE   # the mean is unchanged
    return cycle_parameters(CONTACT, RELEASE, NEXT, rate=RATE, shoulder=shoulder, wrist=wrist, hub=hub,
                            theta_up=theta_up, elbow=elbow, wheel_omega=omega, free_wheel_deceleration=ROLLER)


@pytest.mark.parametrize("definition, speed", [
    ("eq31", d(1226.7 + 72.19 * 0.483 / 2)),     # Eq. 3.1 over half a cycle
    ("at_release", AT_RELEASE)])
def test_the_converter_gives_the_ten_parameters_of_a_hand_made_cycle(definition, speed):
    c = clinical_parameters(piston_cycle_1(), wheel_speed=definition)
    expected = {"wheel_speed": speed, "hub_distance": D, "hub_angle": HUB, "cycle_time": 0.483,
                "recovery_time": 0.450, "wheel_contact_angle": CONTACT_ANGLE, "wheel_release_angle": RELEASE_ANGLE,
                "elbow_limit": d(160.0), "upper_arm_end_angle": d(-31.0), "release1_time": 0.175}
    assert {k: getattr(c, k) for k in FIELDS} == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert c.wheel_speed_definition == definition and definition in c.notes[-1]


def test_eq31_is_the_default_and_gives_the_thesis_speed():
    c = clinical_parameters(piston_cycle_1())
    assert DEFAULT_WHEEL_SPEED == "eq31" == c.wheel_speed_definition
    assert math.degrees(c.wheel_speed) == pytest.approx(1244.1, abs=0.05)     # thesis 9.1


def test_solver_form_in_degrees_round_trip():
    c = clinical_parameters(piston_cycle_1())
    p = c.to_stroke_parameters(system="athlete_piston.yaml", lock_time_s=0.1)
    assert (p.system, p.lock_time_s) == ("athlete_piston.yaml", 0.1)
    assert [getattr(p, k) for k in p.CLINICAL] == pytest.approx([
        1244.1, 0.490, -41.971, 0.483, 0.450, 37.711, 47.265, 160.0, -31.0, 0.175], abs=0.05)
    back = [math.radians(getattr(p, k)) if k.endswith(("_deg", "_deg_s")) else getattr(p, k) for k in p.CLINICAL]
    assert back == pytest.approx([getattr(c, k) for k in FIELDS], rel=1e-12)


def test_as_dict_has_si_and_degree_copies():
    row = clinical_parameters(piston_cycle_1(), wheel_speed="at_release").as_dict()
    assert row["hub_angle"] == pytest.approx(HUB) and row["hub_angle_deg"] == pytest.approx(-41.971)
    assert row["wheel_speed_deg_s"] == pytest.approx(1230.0) and row["cycle_time"] == pytest.approx(0.483)
    assert row["wheel_speed_definition"] == "at_release" and isinstance(row["notes"], list)
    assert all(type(v) is float for k, v in row.items() if k not in ("wheel_speed_definition", "notes"))


def test_an_unknown_definition_is_refused_with_the_choices_named():
    with pytest.raises(ValueError, match="'measured'.*eq31, at_release"):
        clinical_parameters(piston_cycle_1(), wheel_speed="measured")
    with pytest.raises(ValueError, match="eq31, at_release"):
        ClinicalParameters.from_si(dict.fromkeys(FIELDS, 1.0), wheel_speed_definition="mean")
    assert WHEEL_SPEED_DEFINITIONS == ("eq31", "at_release")


def test_message_round_trip():
    from wheelchair_msgs.msg import StrokeParameters

    from wheelchair_ros.nodes.convert import clinical_from_msg, stroke_parameters_msg

    c = clinical_parameters(piston_cycle_1())
    msg = stroke_parameters_msg(c, StrokeParameters)
    assert isinstance(msg, StrokeParameters) and msg.wheel_speed == c.wheel_speed
    assert clinical_from_msg(msg) == replace(c, notes=())       # the message carries the ten values only
