"""Bad input raises specific ModelError subclasses carrying the offending values."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from model_fixtures import CONFIG, config
from wheelchair_ros.model import (ConfigError, ConstraintViolationError, FixedHub,
                                  IncompatibleSystemsError, InvalidParameterError, JointLimit,
                                  ModelError, SingularConstraintError, StateShapeError,
                                  UnknownSegmentError, build_system, constrained_acceleration,
                                  impact, load_config, unconstrained_acceleration)

CONTACT = np.radians([-43.575, -85.825, 37.711])


@pytest.fixture(scope="module")
def raw():
    with open(CONFIG / "athlete_piston.yaml", encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def _with(raw, path, value):
    data = copy.deepcopy(raw)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, name", [
    (("segments", 0, "mass"), 0.0, "segments.upper_arm.mass"),
    (("segments", 1, "mass"), -1.692, "segments.forearm.mass"),
    (("segments", 0, "length"), 0.0, "segments.upper_arm.length"),
    (("segments", 1, "length"), -0.2, "segments.forearm.length"),
    (("wheel", "mass"), 0.0, "wheel.mass"),
    (("wheel", "pushrim_radius"), -0.186, "wheel.pushrim_radius"),
    (("body_mass",), 0, "config.body_mass"),
    (("segments", 0, "com"), 0.5, "segments.upper_arm.com"),
])
def test_non_positive_parameters(raw, path, value, name):
    with pytest.raises(InvalidParameterError) as info:
        load_config(_with(raw, path, value))
    assert info.value.name == name and info.value.value == value


def test_unknown_segment_names(raw):
    with pytest.raises(UnknownSegmentError) as info:
        load_config(_with(raw, ("segments", 1, "parent"), "humerus"))
    assert info.value.name == "humerus" and "upper_arm" in info.value.known
    with pytest.raises(UnknownSegmentError):
        load_config(_with(raw, ("wheel", "attached_to"), "hand"))
    system = build_system(config("athlete_piston"), "attached")
    with pytest.raises(UnknownSegmentError) as info:
        JointLimit(system, "upper_arm", "hand", 1.0)
    assert info.value.name == "hand"
    with pytest.raises(UnknownSegmentError):
        system.index("trunk")


def test_malformed_tree(raw):
    data = copy.deepcopy(raw)
    data["segments"][0]["parent"] = "forearm"
    with pytest.raises(ConfigError):
        load_config(data)
    with pytest.raises(ConfigError):
        load_config({"body_mass": 70.0, "segments": []})
    with pytest.raises(ConfigError):
        load_config("no_such_config")


def test_violated_fixed_hub():
    push = build_system(config("athlete_piston"), "attached")
    hub = FixedHub(push)                     # configured D = 0.490 m: 0.65 mm away, accepted
    constrained_acceleration(push, [hub], CONTACT, np.zeros(3))
    off = CONTACT + np.radians([0.0, 1.0, 0.0])
    with pytest.raises(ConstraintViolationError) as info:
        constrained_acceleration(push, [hub], off, np.zeros(3))
    assert info.value.constraint == "fixed_hub" and info.value.tolerance == (1e-3, 1e-3)
    assert max(abs(r) for r in info.value.residual) > 1e-3
    with pytest.raises(ConstraintViolationError):
        impact(push, [hub], off, np.zeros(3))


def test_violated_joint_limit():
    arm = build_system(config("athlete_piston"), "none")
    lock = JointLimit(arm, "upper_arm", "forearm", math.radians(160), "max")
    ok = np.radians([-31.0, -51.05])          # 0.05 deg off: inside the 0.1 deg tolerance
    constrained_acceleration(arm, [lock], ok, np.zeros(2))
    with pytest.raises(ConstraintViolationError) as info:
        constrained_acceleration(arm, [lock], np.radians([-31.0, -51.2]), np.zeros(2))
    assert info.value.residual[0] == pytest.approx(math.radians(-0.2))


def test_singular_constraint_sets():
    arm = build_system(config("athlete_piston"), "none")
    lock = JointLimit(arm, "upper_arm", "forearm", math.radians(160), "max")
    theta = np.radians([-31.0, -51.0])
    with pytest.raises(SingularConstraintError) as info:
        constrained_acceleration(arm, [lock, lock], theta, np.zeros(2))
    assert info.value.rank == 1 and info.value.rows == 2
    push = build_system(config("athlete_piston"), "attached")
    straight = np.full(3, -0.5)               # fully stretched chain: hub Jacobian has rank 1
    hub = FixedHub.at_configuration(push, straight)
    for call in (lambda: constrained_acceleration(push, [hub], straight, np.zeros(3)),
                 lambda: impact(push, [hub], straight, np.ones(3))):
        with pytest.raises(SingularConstraintError) as info:
            call()
        assert info.value.rank == 1
    lock3 = JointLimit(push, "upper_arm", "forearm", math.pi - (CONTACT[0] - CONTACT[1]))
    with pytest.raises(SingularConstraintError):   # 4 rows on 3 coordinates
        constrained_acceleration(push, [FixedHub.at_configuration(push, CONTACT), lock3,
                                        JointLimit(push, "forearm", "wheel",
                                                   math.pi - (CONTACT[1] - CONTACT[2]))],
                                 CONTACT, np.zeros(3))


def test_state_and_system_mismatch():
    arm = build_system(config("athlete_piston"), "none")
    with pytest.raises(StateShapeError) as info:
        unconstrained_acceleration(arm, np.zeros(3), np.zeros(3))
    assert info.value.shape == (3,) and info.value.expected == 2
    push = build_system(config("athlete_piston"), "attached")
    with pytest.raises(IncompatibleSystemsError):
        impact(push, [], np.zeros(3), np.zeros(3), before=arm)


def test_all_are_model_errors():
    for cls in (ConfigError, ConstraintViolationError, InvalidParameterError,
                SingularConstraintError, UnknownSegmentError, StateShapeError):
        assert issubclass(cls, ModelError) and issubclass(cls, ValueError)


@pytest.mark.parametrize("path, value, fragment", [
    (("wheel",), 5, "wheel: expected a mapping"),
    (("wheel", "hub"), [0.49, -41.971], "wheel.hub: expected a mapping"),
    (("joint_ranges", 0), "elbow", "joint_ranges entry: expected a mapping"),
    (("segments",), {"name": "upper_arm"}, "non-empty 'segments' list"),
])
def test_wrongly_shaped_sections(raw, path, value, fragment):
    with pytest.raises(ConfigError, match=fragment):
        load_config(_with(raw, path, value))


def test_unreadable_yaml_is_a_config_error(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("segments: [\n")
    with pytest.raises(ConfigError, match="broken.yaml:2:1: not valid YAML") as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_non_finite_impact_state_names_the_values():
    push = build_system(config("athlete_piston"), "attached")
    with pytest.raises(InvalidParameterError) as info:
        impact(push, [FixedHub.at_configuration(push, CONTACT)], CONTACT, np.array([1.0, np.nan, 0.0]))
    assert info.value.name == "omega_minus" and math.isnan(info.value.value[1])
    with pytest.raises(InvalidParameterError, match="theta"):
        impact(push, [], np.array([0.0, np.inf, 0.0]), np.zeros(3))
