"""Signs and the free-wheel deceleration (issue 13, items 5 and 6; thesis Eq. 5.2, Eq. 3.1).

The convention: horizon_reference points backwards, so a forward-rolling wheel turns
counterclockwise in the planar frame (positive speed). The synthetic generator is the truth it is
checked against; a trial analysed with horizon_reference along the athlete's facing direction is
the reproduction of the issue's "wrong signs, exit 0" (a negative distance and cost from
``inverse``). The deceleration of parameter 1's Eq. 3.1 form comes from an option, the trial or the
athlete/chair file, never from the thesis's roller by default.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import deceleration, io, markerset, pipeline, signs, streaming, synth
from wheelchair_ros.analysis.clinical import clinical_parameters
from wheelchair_ros.analysis.cycles import inverse_trajectory
from wheelchair_ros.analysis.energies import BodyParameters
from wheelchair_ros.analysis.sagittal import planar, sagittal_plane
from wheelchair_ros.cli import main

OPTIONS = pipeline.AnalysisOptions(cutoff=10.0, params=BodyParameters.from_config("athlete_piston"))
PISTON_DECELERATION = 72.19          # deg/s^2, config/athlete_piston.yaml (thesis 3.1.2)


@pytest.fixture(scope="module")
def clean():
    """The clean synthetic trial (4 cycles), its truth and its offline analysis."""
    trial, truth = synth.generate(synth.SynthConfig(duration=2.5, seed=3))
    return trial, truth, pipeline.analyze(trial, markerset.load_marker_set(), OPTIONS)


def facing(ms: markerset.MarkerSet) -> markerset.MarkerSet:
    """The marker set with horizon_reference along the athlete's facing direction (lab +x)."""
    return replace(ms, horizon_reference=tuple(0.0 - x for x in ms.horizon_reference), source="markers_facing.yaml")


def test_the_generator_keeps_the_convention(clean):
    """Truth: with horizon_reference [-1, 0, 0] (backwards: the generator's athlete faces lab +x, its
    e_x is lab -x) the wheel speed is positive in every frame and the wheel segment's horizon angle
    grows from contact to release in every push, as in the thesis's Piston Cycle 1 (9.1: 37.711 ->
    47.265 deg)."""
    trial, truth, res = clean
    ms = markerset.load_marker_set()
    assert np.dot(truth.plane_e_x, ms.horizon_reference) > 0.99 and truth.plane_e_x[0] < 0   # the plane yaws 3 deg
    assert truth.wheel_omega.min() > 0
    for c, r in zip(truth.contacts, truth.releases):
        grow = a2.horizon_angle(truth.wrist[r], truth.hub[r]) - a2.horizon_angle(truth.wrist[c], truth.hub[c])
        assert 0 < grow < np.pi
    assert signs.wheel_sense(res.angles["wheel_omega"]) == 1 and len(res.cycles) >= 3


def test_a_reversed_reference_mirrors_the_planar_frame(clean):
    """Closed form: reversing horizon_reference negates every planar x (e_x flips, e_y stays), so every
    horizon angle theta becomes pi - theta and every turn changes sign."""
    trial = clean[0]
    ms = markerset.load_marker_set()
    p = lambda label: trial.marker(label)    # noqa: E731
    args = (p("LTUB"), p("RTUB"), p("C7"), p("L5"))
    a, b = sagittal_plane(*args, ms.horizon_reference), sagittal_plane(*args, facing(ms).horizon_reference)
    xy, mirrored = planar(p("LLEP"), a), planar(p("LLEP"), b)
    ok = np.isfinite(xy).all(axis=1)
    assert ok.sum() > 0.9 * trial.n_frames
    np.testing.assert_allclose(mirrored[ok], xy[ok] * [-1.0, 1.0], atol=1e-12)


def test_analyze_refuses_a_reversed_reference_naming_the_setting(clean):
    """Reproduction of item 5: the same trial with horizon_reference along the facing direction.
    Offline and in the causal twin the error names horizon_reference, the marker-set file and the
    value to set; on the clean trial both are silent."""
    trial, _, res = clean
    ms = markerset.load_marker_set()
    for run in (lambda m: pipeline.analyze(trial, m, OPTIONS), lambda m: streaming.analyze_causal(trial, m)):
        with pytest.raises(signs.RollingSenseError) as err:
            run(facing(ms))
        text = str(err.value)
        assert "the wheel turns clockwise" in text and "markers_facing.yaml" in text
        assert "horizon_reference [1.0, 0.0, 0.0]" in text and "set it to [-1.0, 0.0, 0.0]" in text
    assert len(streaming.analyze_causal(trial, ms).cycles) == len(res.cycles)


def test_the_stream_reports_it_once_after_its_first_second(clean):
    """Live form (the kinematics stage): the problem comes once, at the end of the first
    signs.DECISION_TIME of stream (120 frames at 120 Hz), and the stream goes on giving frames; the
    clean trial gives none and its cycles. Reversed, the push detector (the hand's turn tested in the
    rolling sense +1) finds no push at all: a check tied to cycles would never judge."""
    trial = clean[0]
    ms = markerset.load_marker_set()
    for markers, expect in ((ms, []), (facing(ms), [119])):
        sa = streaming.StreamingAnalyzer(trial.labels, markers, rate=trial.rate)
        out = [sa.step(trial.positions[f], trial.valid[f]).kinematics for f in range(trial.n_frames)]
        assert [k.step for k in out if k.problem] == expect and len(out) == trial.n_frames
        cycles = sum(k.cycle is not None for k in out)
        assert (cycles >= 3) if not expect else (cycles == 0 and "horizon_reference [1.0, 0.0, 0.0]" in out[119].problem)
    with pytest.raises(signs.RollingSenseError) as err:       # the causal twin: the same judgement
        streaming.analyze_causal(trial, facing(ms))
    assert str(err.value) == out[119].problem


def test_overground_travel_decides_without_a_wheel():
    """Overground (the generator's knob: athlete and chair roll forward, lab +x, at the wheel's 7.02
    m/s), no rim marker: the hub travels along -e_x with the convention (silent) and along e_x with
    the reference reversed (refused, offline and causal)."""
    full, truth = synth.generate(synth.SynthConfig(duration=2.5, seed=3, overground=True))
    trial = full.select([x for x in full.labels if x != "LRIM"])
    ms = markerset.load_marker_set()
    res = pipeline.analyze(trial, ms, OPTIONS)
    assert np.isnan(res.cycles[0].wheel_speed)
    travel = signs.travel_along_e_x(res.filtered[:, res.roles.index["LHUB"]], res.plane.e_x)
    # truth: 17.50 m in 2.49 s; measured within 7e-5 (noise, plane tilt), checked to 1e-3
    assert travel == pytest.approx(-truth.config.wheel_speed * synth.WHEEL_RADIUS * trial.times[-1], rel=1e-3)
    streaming.analyze_causal(trial, ms)
    for run in (lambda m: pipeline.analyze(trial, m, OPTIONS), lambda m: streaming.analyze_causal(trial, m)):
        with pytest.raises(signs.RollingSenseError, match=r"the hub travelled \+\d+\.\d\d m along e_x: e_x, so "
                                                          r"horizon_reference, points the way the athlete faces"):
            run(facing(ms))


def test_the_votes_and_what_each_combination_means():
    """The decision table of signs.rolling_sense, one case each (module docstring)."""
    ms = markerset.load_marker_set()
    ok = signs.rolling_sense(ms, wheel=1, forward_cos=-0.98)
    assert (ok.success, ok.sense, ok.wheel, ok.frame) == (True, 1, 1, 1)
    assert signs.rolling_sense(ms).sense == 0 and signs.rolling_sense(ms, forward_cos=0.3).sense == 0
    against = signs.rolling_sense(ms, wheel=-1, forward_cos=-0.98)
    assert against.sense == -1 and "turns against the chair's forward direction" in against.message
    reversed_axis = signs.rolling_sense(ms, wheel=1, forward_cos=0.9)
    assert reversed_axis.sense == -1 and "set it to [1.0, 0.0, 0.0]" in reversed_axis.message
    assert signs.rolling_sense(ms, forward_cos=-0.9, travel=3.0).sense == 1          # the chair axis outranks travel
    assert signs.rolling_sense(ms, travel=0.2).sense == 0                            # a roller's sway: no vote
    e_x = np.tile([-1.0, 0.0, 0.0], (4, 1))
    assert signs.forward_along_e_x(np.array([2.0, 0.0, 0.0]), e_x) == pytest.approx(-1.0)
    assert signs.wheel_sense(np.array([np.nan, 0.4, 0.5])) == 0 and signs.wheel_sense(np.array([-2.0, np.nan])) == -1


def test_inverse_refuses_a_cycle_that_turns_the_wheel_backwards(clean, tmp_path, capsys):
    """Reproduction of the issue's negative distance: a cycle of the clean analysis, mirrored as the
    reversed reference mirrors it (theta -> 180 - theta, see above), is refused with exit 2 and one
    line naming the file, the turn and horizon_reference (main: exit 0, distance -3.06 m)."""
    trial, _, res = clean
    cp = res.cycles[1]
    cyc = inverse_trajectory(cp, trial.rate, res.angles["theta_up"], res.angles["theta_fore"],
                             res.angles["wheel_contact_angle"], res.angles["wheel_angle"])
    from wheelchair_ros.model.inverse import SampledTrajectory

    theta = np.column_stack([cyc["upper_arm"], cyc["forearm"], cyc["wheel"]])
    turn = math.degrees(theta[-1, 2] - theta[0, 2])
    assert 450 < turn < 650                   # the clean cycle: about 3 m on a 0.328 m wheel
    path = tmp_path / "mirrored.csv"
    SampledTrajectory(cyc["t_s"], np.pi - theta, cyc["release_time_s"]).to_csv(path)
    assert main(["inverse", str(path), "--phases", "20", "--params", "piston_cycle_1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and f"the wheel turns {-turn:.1f} deg" in err[0]
    assert "horizon_reference" in err[0]
    from wheelchair_ros.model.errors import ModelError
    from wheelchair_ros.model.ledger import Ledger

    with pytest.raises(ModelError, match="distance -1.0 m"):
        Ledger((), -1.0, 0.5, 0.1)


def test_the_athlete_file_states_the_deceleration_for_analysis_and_model_alike():
    """config/athlete_piston.yaml (the thesis's roller) states 72.19 deg/s^2 under the one key both
    sides read; a file without it gives the analysis no deceleration (the model: none, 0), and the
    old key is refused naming the new one."""
    from wheelchair_ros.model.config import FREE_DECELERATION_KEY, ConfigError, load_config, parse_config
    from wheelchair_ros.yamlsafe import read_yaml

    params = BodyParameters.from_config("athlete_piston")
    wheel = load_config("athlete_piston").wheel
    assert FREE_DECELERATION_KEY == deceleration.KEY
    assert math.degrees(params.free_wheel_deceleration.value) == pytest.approx(PISTON_DECELERATION, abs=1e-12)
    assert params.free_wheel_deceleration.value == wheel.free_deceleration and wheel.free_deceleration_stated
    assert "athlete_piston.yaml (wheel.free_wheel_deceleration_deg_s2)" in params.free_wheel_deceleration.note
    doc = read_yaml(load_config("athlete_piston").source)
    del doc["wheel"][FREE_DECELERATION_KEY]
    bare = parse_config(doc)
    assert (bare.wheel.free_deceleration, bare.wheel.free_deceleration_stated) == (0.0, False)
    assert BodyParameters.from_config(bare).free_wheel_deceleration is None
    doc["wheel"]["free_deceleration_deg"] = 72.19
    with pytest.raises(ConfigError, match="free_deceleration_deg: renamed free_wheel_deceleration_deg_s2"):
        parse_config(doc)


def test_eq31_takes_the_stated_deceleration_and_is_unavailable_without_one(clean):
    """Eq. 3.1 (closed form): mean + a * cycle_time / 2 with a = 72.19 deg/s^2 from the athlete file;
    with Tables 4.2-4.3 alone (no file) parameter 1's eq31 form is NaN and the note says where to give it."""
    trial, _, res = clean
    for cp in res.cycles:
        want = cp.wheel_speed + math.radians(PISTON_DECELERATION) * cp.cycle_time / 2
        assert cp.wheel_speed_release_eq31 == pytest.approx(want, rel=1e-12)
        assert any("72.19 deg/s^2 from" in n for n in cp.notes)
    bare = streaming.analyze_causal(trial, markerset.load_marker_set(), streaming.StreamOptions())
    c = clinical_parameters(bare.cycles[0])
    assert math.isnan(c.wheel_speed) and deceleration.UNAVAILABLE in c.notes
    assert clinical_parameters(bare.cycles[0], wheel_speed="at_release").wheel_speed > 0


def test_the_option_beats_the_trial_and_the_trial_beats_the_athlete_file(clean, tmp_path, capsys):
    """Order (deceleration.py): --set, then the trial's '# free_wheel_deceleration_deg_s2:' line, then
    the athlete file. The CSV keeps the line through a write and a read."""
    trial = replace(clean[0], meta={deceleration.KEY: "30.0"})
    path = tmp_path / "trial.csv"
    io.write_csv(trial, path)
    assert io.read_csv(path).meta == {deceleration.KEY: "30.0"}
    athlete = BodyParameters.from_config("athlete_piston").free_wheel_deceleration
    assert deceleration.resolve(io.read_csv(path), athlete).origin == "trial"
    assert deceleration.resolve(clean[0], athlete) is athlete
    out = tmp_path / "out"
    assert main(["analyze", str(path), "--out", str(out), "--no-plots", "--cutoff", "10"]) == 0
    assert f"30.00 deg/s^2 from {path} ({deceleration.KEY})" in capsys.readouterr().err
    assert main(["analyze", str(path), "--out", str(out), "--no-plots", "--cutoff", "10", "--causal",
                 "--set", f"{deceleration.KEY}=0"]) == 0
    assert f"0.00 deg/s^2 from --set {deceleration.KEY}" in capsys.readouterr().err
    assert main(["analyze", str(path), "--out", str(out), "--set", "deceleration=1"]) == 2
    assert "known: free_wheel_deceleration_deg_s2" in capsys.readouterr().err


def test_the_chair_forward_axis_of_the_ktk_trial_agrees_with_the_convention():
    """Real data (test/data/ktk: a chair on a roller, lab X forward, no wheel measurement) through
    analyze with its chair-plane marker set: the chair frame's forward axis points along -e_x with
    horizon_reference [-1, 0, 0] (silent, the 18 pushes found); reversed, the forward axis alone
    refuses it (measured cos -0.98 / +0.98: the chair axis pitched 12.8 deg, e_x level)."""
    from pathlib import Path

    data = Path(__file__).parent / "data" / "ktk"
    ms = markerset.load_marker_set(data / "markers_ktk_chair.yaml")
    trial = io.read_trial(data / "kinematics_racing_propulsion.c3d", up_axis=ms.up_axis)
    options = pipeline.AnalysisOptions(cutoff=6.0, tolerance=0.025)     # the glove's band (test_ktk_propulsion)
    assert len(pipeline.analyze(trial, ms, options).pushes.contacts) == 18
    with pytest.raises(signs.RollingSenseError, match=r"the chair's forward axis points along e_x \(cos \+0\.98\): "
                                                      r"e_x, so horizon_reference, points the way the athlete faces"):
        pipeline.analyze(trial, facing(ms), options)
