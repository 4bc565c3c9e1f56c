"""The `wheelchair-ros impact` command."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

from wheelchair_ros import cli

ROOT = pathlib.Path(__file__).resolve().parents[1]
TABLE_9_1 = ["--angles-deg", "-43.575", "-85.825", "37.711",
             "--velocities-deg", "-509.160", "686.557", "1211.613"]


def _run(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "impact", *args],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.timeout(120)
def test_json_reproduces_table_9_1():
    proc = _run(*TABLE_9_1, "--hub", "chain", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["coordinates"] == ["upper_arm", "forearm", "wheel"]
    assert out["velocity_after_deg_s"] == pytest.approx([-788.842, 1016.789, 940.960], rel=1e-3)
    assert 1.8 < out["energy_loss_J"] < 2.3
    assert out["impulses"][0]["constraint"] == "fixed_hub"
    assert out["impulses"][0]["units"] == ["N s", "N s"]


def test_table_output_and_lock(capsys):
    assert cli.main(["impact", "--system", "arm", "--lock", "upper_arm:forearm",
                     "--angles-deg", "-31", "-51", "--velocities-deg", "200", "400"]) == 0
    text = capsys.readouterr().out
    assert "lock_torque" in text and "lost" in text


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["impact", "--help"])
    text = capsys.readouterr().out
    for option in ("--config", "--system", "--before", "--hub", "--lock", "--angles-deg",
                   "--velocities-deg", "--json"):
        assert option in text
    assert "Table 9.1" in text


@pytest.mark.parametrize("args, fragment", [
    (["--angles-deg", "-43.575", "-85.825", "--velocities-deg", "1", "2", "3"], "--angles-deg"),
    (TABLE_9_1[:4] + ["--velocities-deg", "1", "2", "3", "--hub", "0.5,0.5"], "fixed_hub"),
    (["--angles-deg", "-43.575", "-80", "37.711"] + TABLE_9_1[4:], "'fixed_hub': residual |-0.0260018| > 0.001 m"),
    (["--angles-deg", "-43.575", "-80", "37.711"] + TABLE_9_1[4:], "--hub chain puts the hub where"),
    (TABLE_9_1 + ["--config", "no_such"], "no configuration"),
    (TABLE_9_1 + ["--lock", "upper_arm:hand"], "unknown segment 'hand'"),
    (TABLE_9_1 + ["--config", str(ROOT)], "no configuration"),
])
def test_bad_input_exits_2_with_message(capsys, args, fragment):
    assert cli.main(["impact", *args]) == 2
    assert fragment in capsys.readouterr().err
