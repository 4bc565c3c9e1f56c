"""`wheelchair-ros solve` and `wheelchair-ros inverse`: output, JSON keys, plots, exit codes."""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from wheelchair_ros.cli import main
from wheelchair_ros.model.inverse import SampledTrajectory
from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "piston_cycle_1.yaml")


def test_solve_prints_the_ledger(capsys):
    assert main(["solve", "--params", PARAMS]) == 0
    out = capsys.readouterr().out
    for word in ("muscle energy", "impact loss", "pushrim contact", "braking", "J/m", "min_cost"):
        assert word in out


def test_solve_json_keys_and_override(capsys):
    assert main(["solve", "--params", PARAMS, "--set", "release1_time_s=0.17", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("success", "status", "message", "phases", "boundaries", "muscle_energy_J", "impact_loss_J", "distance_m",
                "cost_J_per_m", "power_W_per_m", "pushrim_impact"):
        assert key in data
    assert data["success"] and data["boundaries"]["durations_s"]["release1"] == pytest.approx(0.17)
    assert set(data["phases"]) == {"push", "release1", "release2"}


def test_solve_plot(tmp_path, capsys):
    png = tmp_path / "stroke.png"
    assert main(["solve", "--params", PARAMS, "--plot", str(png)]) == 0
    assert png.stat().st_size > 10000


@pytest.mark.parametrize("setting, words", [
    ("recovery_time_s=0.5", ["recovery_time_s", "cycle_time_s"]),
    ("pushrim_radius_m=0.328", ["cannot reach the pushrim", "mm"]),
    ("release1_time_s=-0.1", ["release1_time_s", "positive"]),
    ("limit_policy=strict", ["limit_policy", "past the Release 1 limit"]),
    ("elbows=3", ["unknown parameter"]),
])
def test_solve_bad_input_exits_nonzero(setting, words, capsys):
    assert main(["solve", "--params", PARAMS, "--set", setting]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_solve_nonconverging_phase_exits_one(capsys):
    assert main(["solve", "--params", PARAMS, "--set", "elbow_limit_deg=60"]) == 1
    err = capsys.readouterr().err
    assert "release1" in err and "elbow_limit_deg" in err and "no admissible lock time" in err


def test_inverse_command(tmp_path, capsys):
    params = load_stroke_parameters(PARAMS)
    stroke = solve_stroke(params)
    bc = stroke.boundaries
    cuts = [0.0, bc.push_time, bc.push_time + bc.release1_time, 0.483]
    t = np.unique(np.concatenate([np.linspace(0, 0.483, 484), cuts]))
    SampledTrajectory(t, stroke.sample_cycle(t)[0], bc.push_time).to_csv(tmp_path / "cycle.csv")
    assert main(["inverse", str(tmp_path / "cycle.csv"), "--boundaries", ",".join(map(repr, cuts)),
                 "--params", PARAMS, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["muscle_energy_J"] == pytest.approx(stroke.ledger.muscle_energy, abs=1e-6)
    assert main(["inverse", str(tmp_path / "cycle.csv"), "--phases", "20", "--params", PARAMS]) == 0
    assert "muscle energy" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:          # --phases or --boundaries is required
        main(["inverse", str(tmp_path / "cycle.csv"), "--params", PARAMS])
    assert exc.value.code == 2


@pytest.mark.timeout(120)
def test_help_via_subprocess():
    for cmd in ("solve", "inverse"):
        out = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", cmd, "--help"], cwd=ROOT,
                             capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
        assert out.returncode == 0 and "--params" in out.stdout


OFF_THE_SOLVE_PATH = ("scipy.interpolate", "scipy.integrate", "matplotlib", "rclpy", "wheelchair_ros.analysis",
                      "wheelchair_ros.report.stroke", "wheelchair_ros.nodes", "coverage")
"""What `solve --json` leaves unimported (issue 15): SciPy's interpolation and BVP solver (the
relaxation fallback imports solve_bvp when it runs), plotting, ROS, the report's page kinds, and the
``coverage`` package that numba would import for nothing (wheelchair_ros.cli.run)."""


@pytest.mark.timeout(120)
def test_solve_json_imports_only_what_it_uses():
    code = ("import runpy, sys\n"
            f"sys.argv = ['wheelchair-ros', 'solve', '--params', {PARAMS!r}, '--json']\n"
            "try:\n    runpy.run_module('wheelchair_ros.cli', run_name='__main__')\n"
            "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
            "import gc\n"
            "print('frozen for the exit:', gc.get_freeze_count() > 0, file=sys.stderr)\n"
            f"print(sorted(m for m in sys.modules if m.startswith({OFF_THE_SOLVE_PATH!r}) and sys.modules[m] is not None), "
            "file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["success"]
    assert out.stderr.strip().splitlines()[-1] == "[]"
    assert out.stderr.strip().splitlines()[-2] == "frozen for the exit: True"      # the exit skips the full collection
