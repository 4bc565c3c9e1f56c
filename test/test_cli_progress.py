"""Progress bars of analyze, inverse and bag recover: drawn on a terminal, never when stderr is piped
or with --json (the commands run in this process; a terminal is a stderr whose isatty() is true)."""

from __future__ import annotations

import io
import json
import pathlib
import sys

import numpy as np
import pytest

from wheelchair_ros.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "piston_cycle_1.yaml")
BAR_SIGNS = ("\r", "%|", "/s]")      # tqdm's carriage returns, the bar's left edge, its rate


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def run(argv, monkeypatch, *, terminal: bool) -> tuple[int, str, str]:
    """``wheelchair-ros ARGV`` with stderr a terminal or a pipe: (exit code, stdout, stderr)."""
    err, out = (Terminal() if terminal else io.StringIO()), io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.setattr(sys, "stdout", out)
    code = main(argv)
    monkeypatch.undo()
    return code, out.getvalue(), err.getvalue()


def no_bar(err: str) -> bool:
    return not any(sign in err for sign in BAR_SIGNS)


@pytest.fixture(scope="module")
def cycle_csv(tmp_path_factory):
    """A model stroke sampled as a recorded cycle, with its three phase boundaries (push, R1, R2)."""
    from wheelchair_ros.model.inverse import SampledTrajectory
    from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

    stroke = solve_stroke(load_stroke_parameters(PARAMS))
    bc = stroke.boundaries
    cuts = [0.0, bc.push_time, bc.push_time + bc.release1_time, 0.483]
    t = np.unique(np.concatenate([np.linspace(0, 0.483, 484), cuts]))
    path = tmp_path_factory.mktemp("inverse") / "cycle.csv"
    SampledTrajectory(t, stroke.sample_cycle(t)[0], bc.push_time).to_csv(path)
    return path, ",".join(map(repr, cuts))


def test_inverse_shows_its_phases_on_a_terminal_only(cycle_csv, monkeypatch):
    path, cuts = cycle_csv
    argv = ["inverse", str(path), "--boundaries", cuts, "--params", PARAMS]
    code, out, err = run(argv, monkeypatch, terminal=True)
    assert code == 0 and "muscle energy" in out
    assert "inverse:" in err and "3/3" in err and "phase" in err, err       # the three phases counted
    code, out, err = run(argv, monkeypatch, terminal=False)
    assert code == 0 and "muscle energy" in out
    assert no_bar(err) and "3/3" not in err, err
    code, out, err = run([*argv, "--json"], monkeypatch, terminal=True)
    assert code == 0 and json.loads(out)["success"]
    assert no_bar(err) and "3/3" not in err, err                           # --json: quiet even on a terminal


def test_bag_recover_shows_both_passes_on_a_terminal_only(tmp_path, monkeypatch):
    from wheelchair_ros.bags.writer import BagWriter

    def truncated(name: str) -> pathlib.Path:
        path = tmp_path / name
        with BagWriter(path, flush_interval=None, chunk_size=4096) as w:
            w.add_topic("/t", "std_msgs/msg/String", "")
            for k in range(400):
                w.write("/t", b"\x00\x01\x00\x00" + bytes(60), 1_000_000_000 + k)
        data = path.read_bytes()
        path.write_bytes(data[:len(data) * 2 // 3])                     # a killed recorder's file
        return path

    code, out, err = run(["bag", "recover", str(truncated("a.mcap"))], monkeypatch, terminal=True)
    assert code == 0 and "recovered" in out, out + err
    assert "checking a.mcap" in err and "recovering a.mcap" in err, err
    code, out, err = run(["bag", "recover", str(truncated("b.mcap"))], monkeypatch, terminal=False)
    assert code == 0 and "recovered" in out, out + err
    assert no_bar(err) and "checking" not in err, err


@pytest.mark.timeout(120)
def test_analyze_shows_its_stages_on_a_terminal_only(tmp_path, monkeypatch):
    assert run(["synth", "--out", str(tmp_path / "s"), "--duration", "2"], monkeypatch, terminal=False)[0] == 0
    trial = str(tmp_path / "s" / "synthetic.c3d")
    code, out, err = run(["analyze", trial, "--out", str(tmp_path / "a"), "--no-plots", "--cutoff", "6"], monkeypatch, terminal=True)
    assert code == 0 and "cycles" in out, err
    assert "analyze:" in err and "stage" in err and "reading" in err, err
    code, out, err = run(["analyze", trial, "--out", str(tmp_path / "b"), "--no-plots", "--cutoff", "6"], monkeypatch, terminal=False)
    assert code == 0 and "cycles" in out, err
    assert no_bar(err) and "reading" in err, err                           # the stage lines stay, the bar does not
