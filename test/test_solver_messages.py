"""Issue 14, item 3: solver input that can be solved, or says why not.

* ``analyze`` leaves a parameter it cannot measure out of stroke_parameters.yaml, with the reason as
  a comment (never NaN), and ``solve`` on that file lists every parameter to give and how;
* "cannot reach the pushrim" names the arm lengths, the hub and the pushrim radius, and the
  subject's athlete file when the thesis's athlete is in use;
* a SciPy failure inside the solver (the issue's "The function value at x=... is NaN; solver
  cannot continue.") becomes a message naming the phase and its parameters;
* a stroke the three-phase model cannot represent (a push that turns the wheel backwards, a
  recorded Push the arm cannot hold on the rim) says so and why;
* ``--json`` prints exactly one JSON object on every failure path of ``solve`` and ``inverse``;
* ``inverse`` on an analysis without a wheel angle (the ktk session) says it needs one.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from wheelchair_ros.cli import main

ROOT = Path(__file__).resolve().parents[1]
PISTON = ROOT / "config" / "piston_cycle_1.yaml"
ATHLETE = ROOT / "config" / "athlete_piston.yaml"
KTK = ROOT / "test" / "data" / "ktk"
SCIPY_NAN = "is NaN; solver cannot continue"          # SciPy's brentq text (issue 14)

# Found by a random search over the ten parameters (2 of 3792 draws reached SciPy's NaN error): the
# Release 1 family's edge lies between two scanned lock times and the member between them that the
# root finder asks for does not converge.
NAN_EDGE = {"upper_arm_end_deg": 37.35, "elbow_limit_deg": 168.69, "release1_time_s": 0.1492,
            "hub_angle_deg": -74.345, "hub_distance_m": 0.41732, "contact_angle_deg": 30.2,
            "release_angle_deg": 33.63}


def _sets(values: dict) -> list[str]:
    return [a for k, v in values.items() for a in ("--set", f"{k}={v}")]


def one_json_object(out: str) -> dict:
    """stdout is exactly one JSON object (json.loads refuses trailing text or a second object)."""
    data = json.loads(out)
    assert isinstance(data, dict)
    return data


def failed_json(capsys, argv: list[str], code: int) -> tuple[dict, str]:
    assert main(argv) == code
    cap = capsys.readouterr()
    data = one_json_object(cap.out)
    assert data["success"] is False and isinstance(data["message"], str) and data["message"]
    assert "Traceback" not in cap.err
    return data, cap.err


# ------------------------------------------------------------------ the ktk session: no wheel, no arm


@pytest.fixture(scope="module")
def ktk_analysis(tmp_path_factory):
    """analyze on the ktk propulsion trial (no rim marker, no wheel cluster; without the calibration
    no upper-arm landmark either), with the notes it printed."""
    out = tmp_path_factory.mktemp("ktk")
    capture = pytest.MonkeyPatch()
    import io
    import sys

    err = io.StringIO()
    capture.setattr(sys, "stderr", err)
    capture.setattr(sys, "stdout", io.StringIO())
    try:
        assert main(["analyze", str(KTK / "kinematics_racing_propulsion.c3d"), "--markers",
                     str(KTK / "markers_ktk_chair.yaml"), "--push-tolerance", "0.025", "--out", str(out),
                     "--no-plots"]) == 0
    finally:
        capture.undo()
    return out, err.getvalue()


UNMEASURED_IN_KTK = {     # what the ktk marker set lacks (its header comment) -> the parameters it costs
    "wheel_speed_deg_s": "no wheel angle in this trial: needs RRIM",
    "hub_distance_m": "no shoulder-hub vector in this trial: needs RTUB",
    "hub_angle_deg": "no shoulder-hub vector in this trial: needs RTUB",
    "elbow_limit_deg": "no planar arm angles in this trial: needs RTUB",
    "upper_arm_end_deg": "no planar arm angles in this trial: needs RTUB",
    "release1_time_s": "no planar arm angles in this trial: needs RTUB",
}


def test_an_unmeasured_parameter_is_a_comment_with_its_reason_never_nan(ktk_analysis):
    out, _ = ktk_analysis
    text = (out / "stroke_parameters.yaml").read_text()
    assert ".nan" not in text.lower() and "nan" not in text.split("parameters:")[1].lower()
    doc = yaml.safe_load(text)                                  # still YAML
    measured = set(doc["parameters"])
    assert measured == {"cycle_time_s", "recovery_time_s", "contact_angle_deg", "release_angle_deg"}
    assert all(math.isfinite(v) for v in doc["parameters"].values())
    for name, reason in UNMEASURED_IN_KTK.items():
        line = next(ln for ln in text.splitlines() if ln.lstrip().startswith(f"# {name}:"))
        assert line.startswith("  # ")                          # inside the parameters block
        assert f"not measured ({reason}" in line and line.endswith(f"give it with --set {name}=VALUE")
    assert "# no inverse/ trajectories: the inverse solution (wheelchair-ros inverse) needs the wheel angle" in text


def test_a_push_past_180_deg_gets_its_forward_release_angle(ktk_analysis):
    """The ktk pushes run from about 7 deg over the top of the rim to about 194 deg: cycles.csv gives
    the release angle in (-180, 180], the solver's input the contact angle plus the forward turn."""
    out, _ = ktk_analysis
    rows = list(csv.DictReader((out / "cycles.csv").open()))
    contact = np.array([float(r["wheel_contact_angle_deg"]) for r in rows])
    release = np.array([float(r["wheel_release_angle_deg"]) for r in rows])
    assert np.all(release < contact)                            # every push wrapped at 180 deg
    stroke = yaml.safe_load((out / "stroke_parameters.yaml").read_text())["parameters"]
    assert stroke["release_angle_deg"] == pytest.approx(float(np.median(release + 360.0)), abs=1e-9)
    assert stroke["contact_angle_deg"] == pytest.approx(float(np.median(contact)), abs=1e-9)
    assert "# release_angle_deg: the contact angle plus the hand's forward turn about the hub" in (
        out / "stroke_parameters.yaml").read_text()


def test_solve_lists_every_parameter_to_give_and_how(ktk_analysis, capsys):
    out, _ = ktk_analysis
    params = str(out / "stroke_parameters.yaml")
    assert main(["solve", "--params", params]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1                                        # refused before the solve: one line
    line = err[0]
    assert line.startswith(f"wheelchair-ros solve: error: {params}: missing 6 of the ten stroke parameters: "
                           + ", ".join(UNMEASURED_IN_KTK))
    for name, reason in UNMEASURED_IN_KTK.items():
        assert f"--set {name}=VALUE" in line and f"{name}: {reason}" in line
    data, _ = failed_json(capsys, ["solve", "--params", params, "--json"], 2)
    assert data["missing"] == list(UNMEASURED_IN_KTK)
    assert list(data["not_measured"]) == list(UNMEASURED_IN_KTK)
    assert all(data["not_measured"][k].startswith(v) for k, v in UNMEASURED_IN_KTK.items())
    # what --set gives is no longer missing: the next problem is the thesis's arm on this rim
    data, _ = failed_json(capsys, ["solve", "--params", params, "--json", *_sets(
        {"wheel_speed_deg_s": 1244.1, "hub_distance_m": 0.49, "hub_angle_deg": -41.971, "elbow_limit_deg": 160,
         "upper_arm_end_deg": -31, "release1_time_s": 0.175})], 2)
    assert "missing" not in data and data["message"].startswith("release_angle_deg = 194.089171: the wrist cannot "
                                                                "reach the pushrim")


def test_analyze_and_inverse_say_the_session_has_no_wheel_angle(ktk_analysis, capsys):
    out, notes = ktk_analysis
    assert not (out / "inverse").exists()
    note = [ln for ln in notes.splitlines() if "inverse" in ln]
    assert len(note) == 1 and note[0].startswith("note: no inverse/ trajectories written: the inverse solution "
                                                 "(wheelchair-ros inverse) needs the wheel angle through the recovery")
    assert "rim marker or a wheel cluster (the marker set's wheel: definition)" in note[0]
    report = yaml.safe_load((out / "report.yaml").read_text())
    assert note[0][len("note: "):] in report["messages"]
    for target in (out / "inverse" / "cycle_000.csv", out / "inverse", out):
        assert main(["inverse", str(target), "--phases", "20", "--params", str(PISTON)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "needs the wheel angle through the recovery" in err
        assert "which this session lacks" in err and "RRIM" in err and str(out / "report.yaml") in err
    data, _ = failed_json(capsys, ["inverse", str(out / "inverse" / "cycle_000.csv"), "--phases", "20", "--json"], 2)
    assert "needs the wheel angle through the recovery" in data["message"]


# ------------------------------------------------------------------ cannot reach the pushrim


def _shoulder_to_rim(D: float, hub_deg: float, rp: float, wheel_deg: float) -> float:
    """|wrist - shoulder| with the wrist on the rim: D u(th_hub) - R_p u(th_wheel) (push chain)."""
    h, w = math.radians(hub_deg), math.radians(wheel_deg)
    return math.hypot(D * math.cos(h) - rp * math.cos(w), D * math.sin(h) - rp * math.sin(w))


def test_cannot_reach_names_the_arm_and_suggests_the_subjects_athlete(capsys):
    data, err = failed_json(capsys, ["solve", "--params", str(PISTON), "--set", "pushrim_radius_m=0.328", "--json"], 2)
    msg = data["message"]
    r = _shoulder_to_rim(0.490, -41.971, 0.328, 47.265)          # the release angle is checked first
    assert msg.startswith("release_angle_deg = 47.265: the wrist cannot reach the pushrim: shoulder-to-rim-point "
                          f"distance {r:.4f} m exceeds the arm's reach 0.5280 m by {1000 * (r - 0.528):.1f} mm")
    for part in ("upper arm 0.275 m + forearm 0.253 m", "hub at 0.49 m (hub_distance_m), -41.971 deg (hub_angle_deg)",
                 "pushrim radius 0.328 m (pushrim_radius_m)", f"the arm lengths are from {ATHLETE}",
                 "(the thesis's athlete, not this subject's arm): use the athlete file measured for this subject "
                 "(analyze writes athlete.yaml; pass it with --athlete"):
        assert part in msg
    assert msg in err


def test_with_the_subjects_athlete_the_message_names_it_and_suggests_nothing(tmp_path, capsys):
    subject = tmp_path / "subject.yaml"                          # a shorter arm: 0.20 + 0.20 m
    subject.write_text(ATHLETE.read_text().replace("length: 0.275", "length: 0.20").replace("length: 0.253",
                                                                                              "length: 0.20"))
    data, _ = failed_json(capsys, ["solve", "--params", str(PISTON), "--athlete", str(subject), "--json"], 2)
    r = _shoulder_to_rim(0.490, -41.971, 0.186, 47.265)
    assert f"distance {r:.4f} m exceeds the arm's reach 0.4000 m" in data["message"]
    assert "upper arm 0.2 m + forearm 0.2 m" in data["message"] and f"from {subject}" in data["message"]
    assert "athlete.yaml" not in data["message"]


# ------------------------------------------------------------------ SciPy failures and strokes the model cannot represent


def test_scipys_nan_in_release_1_becomes_our_message_with_a_lock_time_that_solves(capsys):
    data, err = failed_json(capsys, ["solve", "--params", str(PISTON), "--json", *_sets(NAN_EDGE)], 1)
    msg = data["message"]
    assert SCIPY_NAN not in msg + err
    assert msg.startswith("phase(s) did not converge: release1 (set by release_angle_deg, elbow_limit_deg, "
                          "upper_arm_end_deg, release1_time_s, lock_time_s): the lock rule min_cost cannot locate "
                          "the Release 1 family's edge")
    assert "does not converge (no convergence at lock time" in msg
    assert data["phases"]["release1"]["success"] is False and data["phases"]["release2"]["success"] is True
    lock = msg.split("--set lock_time_s=")[1].split(",")[0]
    assert main(["solve", "--params", str(PISTON), "--json", *_sets({**NAN_EDGE, "lock_time_s": lock})]) == 0
    fixed = one_json_object(capsys.readouterr().out)
    assert fixed["success"] and fixed["cost_J_per_m"] > 0


def test_the_same_nan_in_an_inverse_lock_phase_is_named_too(tmp_path, capsys):
    """The stroke solved with the suggested lock time, recorded and given back to ``inverse`` under
    the min_cost rule: its lock phase meets the same family and the same NaN."""
    from wheelchair_ros.model.inverse import SampledTrajectory
    from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

    params = load_stroke_parameters(PISTON, NAN_EDGE)
    stroke = solve_stroke(params.with_values(lock_time_s=0.03103))
    bc = stroke.boundaries
    cuts = [0.0, bc.push_time, bc.push_time + bc.release1_time, 0.483]
    t = np.unique(np.concatenate([np.linspace(0, 0.483, 100), cuts]))
    SampledTrajectory(t, stroke.sample_cycle(t)[0], bc.push_time).to_csv(tmp_path / "cycle.csv")
    data, err = failed_json(capsys, ["inverse", str(tmp_path / "cycle.csv"), "--boundaries", ",".join(map(repr, cuts)),
                                     "--params", str(PISTON), *_sets(NAN_EDGE), "--json"], 1)
    assert SCIPY_NAN not in data["message"] + err
    assert data["message"].startswith("phase(s) did not converge: phase 2 (lock): the lock rule min_cost cannot "
                                      "locate the phase 2 (lock) family's edge")
    assert "--set lock_time_s=0.03103" in data["message"]        # the lock time the recording was made with


def test_a_numerical_failure_inside_a_phase_is_named_and_our_errors_pass_through():
    from scipy.optimize import brentq

    from wheelchair_ros.model.bvp import guarded
    from wheelchair_ros.model.clinical import StrokeParameterError

    q0, qf = np.array([0.1, -0.2]), np.array([0.3, 0.0])
    sol = guarded(lambda: brentq(lambda t: math.nan, 0.0, 1.0), "release2", q0, qf, 0.25, "Release 2 (test)")
    assert not sol.success and sol.method.startswith("none")
    assert sol.message.startswith("Release 2 (test) stopped on a numerical failure inside the solver")
    assert "ValueError" in sol.message
    assert np.allclose(sol.v0, (qf - q0) / 0.25) and np.allclose(sol.y_end, np.concatenate([q0, sol.v0]))
    with pytest.raises(StrokeParameterError):
        guarded(lambda: (_ for _ in ()).throw(StrokeParameterError("x", 1, "bad")), "push", q0, qf, 0.1, "Push")


def test_a_push_that_turns_the_wheel_backwards_is_refused_with_the_unwrapped_angle(capsys):
    """The ktk medians: contact 6.8 deg, release -165.9 deg (a push past 180 deg, wrapped)."""
    data, _ = failed_json(capsys, ["solve", "--params", str(PISTON), "--json", "--set", "contact_angle_deg=6.8",
                                   "--set", "release_angle_deg=-165.9"], 2)
    assert data["message"] == (
        "release_angle_deg = -165.9: below contact_angle_deg = 6.8, so the wheel would turn backwards during Push: "
        "the model's forward push turns the wheel (and the hand about the hub) from the contact angle up to the "
        f"release angle; if the recorded angles wrapped at +-180 deg, the release angle is {-165.9 + 360:.6g} deg "
        f"(--set release_angle_deg={-165.9 + 360:.6g})")


def test_a_recorded_push_the_arm_cannot_hold_on_the_rim_is_not_a_numerical_failure(tmp_path, capsys):
    csv = tmp_path / "cycle.csv"
    t = np.linspace(0.0, 0.4, 41)
    wheel = np.where(t <= 0.1, 200.0 + 300.0 * t, 230.0 + 1000.0 * (t - 0.1))   # the rim's far side in Push
    np.savetxt(csv, np.column_stack([t, -40 + 0 * t, -80 + 0 * t, wheel]), delimiter=",", comments="",
               header="# release_time_s: 0.1\nt_s,upper_arm_deg,forearm_deg,wheel_deg", fmt="%.10g")
    data, _ = failed_json(capsys, ["inverse", str(csv), "--phases", "4", "--params", str(PISTON), "--json"], 2)
    msg = data["message"]
    r = _shoulder_to_rim(0.490, -41.971, 0.186, 200.0)
    assert msg.startswith("trajectory wheel angle = 200.0: the recorded Push at t = 0 s cannot be represented by "
                          f"the model's arm on the pushrim (fixed hub): the wrist cannot reach the pushrim: "
                          f"shoulder-to-rim-point distance {r:.4f} m")
    assert "analyze writes athlete.yaml" in msg


# ------------------------------------------------------------------ --json: one object on every failure path


@pytest.mark.parametrize("argv, code, words", [
    pytest.param(["--set", "elbows=3"], 2, "unknown parameter", id="unknown-parameter"),
    pytest.param(["--set", "release1_time_s=nan"], 2, "release1_time_s = 'nan': must be finite", id="nan-value"),
    pytest.param(["--set", "oops"], 2, "argument --set: 'oops': expects NAME=VALUE", id="malformed-set"),
    pytest.param(["--athlete", "no_such_athlete.yaml"], 2, "no_such_athlete.yaml", id="missing-athlete"),
    pytest.param(["--set", "elbow_limit_deg=60"], 1, "no admissible lock time", id="not-converged"),
])
def test_solve_json_failure_paths(argv, code, words, capsys):
    data, err = failed_json(capsys, ["solve", "--params", str(PISTON), "--json", *argv], code)
    assert words in data["message"] and words in err


def test_solve_json_on_a_missing_parameter_file(tmp_path, capsys):
    data, _ = failed_json(capsys, ["solve", "--params", str(tmp_path / "none.yaml"), "--json"], 2)
    assert str(tmp_path / "none.yaml") in data["message"]
    data, _ = failed_json(capsys, ["solve", "--params", str(PISTON), "--json", "--lock-family",
                                   "--set", "recovery_time_s=0.5"], 2)
    assert "recovery_time_s" in data["message"]


@pytest.mark.parametrize("argv, words", [
    pytest.param([str(ROOT / "test" / "data" / "missing.csv"), "--phases", "3"], "No such file", id="no-file"),
    pytest.param([str(ROOT / "test" / "data" / "missing.csv"), "--phases", "3", "--set", "x=1"],
                 "unknown parameter", id="bad-params"),
])
def test_inverse_json_failure_paths(argv, words, capsys):
    data, err = failed_json(capsys, ["inverse", *argv, "--params", str(PISTON), "--json"], 2)
    assert words in data["message"] and words in err


def test_inverse_json_when_a_phase_cannot_be_represented(tmp_path, capsys):
    """A recovery phase of 27 ms that ends on a 60 deg elbow limit from a release elbow of 162 deg:
    no lock time is admissible, and the message says why (not a numerical failure)."""
    from wheelchair_ros.model.inverse import SampledTrajectory

    t = np.array([0.0, 0.033, 0.06])
    theta = np.array([[0, 0, 37.711], [0, 0, 47.265], [-31, -151, 97.265]])      # elbow 180 - 120 = 60 deg at the end
    SampledTrajectory(t, np.radians(theta), 0.033).to_csv(tmp_path / "cycle.csv")
    data, _ = failed_json(capsys, ["inverse", str(tmp_path / "cycle.csv"), "--boundaries", "0,0.033,0.06",
                                   "--params", str(PISTON), "--set", "elbow_limit_deg=60", "--json"], 1)
    msg = data["message"]
    assert msg.startswith("phase(s) did not converge: phase 2 (lock): no admissible lock time: the model's phase 2 "
                          "(lock) (free arm, then locked at the 60 deg elbow limit, elbow_limit_deg) does not "
                          "represent this phase")
    assert "the elbow enters its range instead of reaching the limit from inside" in msg
    assert "release elbow 162.393 deg is past the 60 deg limit" in msg      # 162.4 deg: config/piston_cycle_1.yaml
    assert data["phases"][1]["success"] is False


@pytest.mark.parametrize("argv", [["solve", "--json", "--family-samples", "1"], ["inverse", "x.csv", "--json"]])
def test_json_is_one_object_even_for_a_usage_error(argv, capsys):
    """argparse's own refusals (a bad option value, a missing option) print one JSON object too."""
    import json

    from wheelchair_ros import cli

    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    out = capsys.readouterr()
    assert exit_.value.code == 2
    doc = json.loads(out.out)
    assert doc["success"] is False and doc["status"] == "bad_input" and "error:" in doc["message"]
    assert out.err.strip().splitlines()[-1] == doc["message"]      # the same one line on stderr
