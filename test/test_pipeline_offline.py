"""The offline chain a researcher runs: synth -> analyze -> solve and inverse on the extracted cycle."""

from __future__ import annotations

import json

import pytest

from wheelchair_ros.cli import main


@pytest.mark.timeout(300)
def test_analyzed_trial_feeds_the_solver_and_the_inverse_solution(tmp_path, capsys):
    trial, out = tmp_path / "trial", tmp_path / "analysis"
    assert main(["synth", "--out", str(trial), "--duration", "3", "--seed", "3"]) == 0
    assert main(["analyze", str(trial / "synthetic.csv"), "--out", str(out), "--no-plots"]) == 0
    capsys.readouterr()

    assert main(["solve", "--params", str(out / "stroke_parameters.yaml"), "--json"]) == 0
    stroke = json.loads(capsys.readouterr().out)
    assert stroke["success"] and stroke["cost_J_per_m"] > 0

    cycle = sorted((out / "inverse").glob("cycle_*.csv"))[0]
    assert main(["inverse", str(cycle), "--phases", "20", "--params", "config/piston_cycle_1.yaml", "--json"]) == 0
    inverse = json.loads(capsys.readouterr().out)
    assert inverse["success"] and len(inverse["boundaries_s"]) == 21
    assert inverse["muscle_energy_J"] > 0 and inverse["distance_m"] > 0
