"""The subject's athlete (issue 14, item 2): segment lengths measured from the landmarks, masses from
--body-mass through a named table, athlete.yaml beside stroke_parameters.yaml, and where each value came from.

Truth: the synthetic generator's segment lengths (its markers sit symmetrically across the joints, so
the chain's joint centres are the true ones up to noise and skin artefact), the thesis's Tables 4.1-4.2
(typed from the thesis text), the ktk marker set (which roles it serves) and the stroke solver's own
push-chain reach test.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from wheelchair_ros import cli
from wheelchair_ros.analysis import athlete, io, markerset, pipeline, synth
from wheelchair_ros.analysis.energies import BodyParameters
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.model.clinical import ArmGeometry, StrokeParameterError, boundary_configurations
from wheelchair_ros.model.config import load_config
from wheelchair_ros.model.stroke import load_stroke_parameters

ROOT = Path(__file__).resolve().parents[1]
KTK = ROOT / "test" / "data" / "ktk"
THESIS = markerset.load_marker_set(None)
# The subject: a longer arm (0.341 / 0.266 m) and a hub the thesis's 0.528 m arm cannot reach.
SUBJECT = synth.SynthConfig(upper_arm_length=0.341, forearm_length=0.266, hub_distance=0.55, duration=4.0)
LENGTH_TOL = 1.0e-3   # m: seen <= 0.6 mm over seeds 1-4; the generator's skin artefact is 1 mm a coordinate


@pytest.fixture(scope="module")
def subject_run(tmp_path_factory):
    """`analyze --body-mass 76.9` on the synthetic subject: the output directory and the truth."""
    out = tmp_path_factory.mktemp("subject")
    trial, truth = synth.generate(SUBJECT)
    io.write_csv(trial, out / "subject.csv")
    assert cli.main(["analyze", str(out / "subject.csv"), "--out", str(out / "a"), "--no-plots",
                     "--body-mass", "76.9"]) == 0
    return out / "a", truth


@pytest.mark.parametrize("cfg", [synth.SynthConfig(duration=4.0), SUBJECT], ids=["thesis_arm", "subject_arm"])
def test_measured_lengths_are_the_generators(cfg):
    trial, _ = synth.generate(cfg)
    lengths = athlete.measure_lengths(pipeline.analyze(trial, THESIS), THESIS)
    for seg, true in (("upper_arm", cfg.upper_arm_length), ("forearm", cfg.forearm_length)):
        m = lengths[seg]
        assert m.measured and m.frames == trial.n_frames
        assert m.median == pytest.approx(true, abs=LENGTH_TOL)
        p5, p25, p75, p95 = m.percentiles
        assert p5 < p25 < m.median < p75 < p95 and p95 - p5 < 0.01       # noise-sized spread, no warning
        assert m.warning == ""
    assert "LTUB (greater tubercle of the humerus), served by LTUB" in lengths["upper_arm"].points
    assert "mean of LRAD (radius at the wrist) and LULN" in lengths["forearm"].points


def test_thesis_table_gives_table_4_2_masses():
    """Table 4.1 (2.7 %, 2.2 %; centres 43.6 %, 43.0 %) at 76.9 kg gives Table 4.2's 2.077 / 1.692 kg and
    0.120 / 0.109 m: the thesis rounded (2.7 % of 76.9 kg is 2.0763 kg), so to 1 g and 1 mm."""
    thesis = load_config("athlete_piston")
    bm = athlete.BodyMass(76.9)
    for seg in ("upper_arm", "forearm"):
        f, spec = bm.fractions[seg], thesis.segment(seg)
        assert f.mass * 76.9 == pytest.approx(spec.mass, abs=1e-3)
        assert f.com * spec.length == pytest.approx(spec.com, abs=1e-3)
    assert bm.fractions["hand"].mass == 0.006            # kept apart: not in the forearm
    assert thesis.segment("forearm").mass == pytest.approx(0.022 * 76.9, abs=1e-3)   # Table 4.2 carries no hand


def test_de_leva_needs_the_sex_and_other_tables_refuse_it():
    with pytest.raises(AnalysisError, match="needs the sex"):
        athlete.BodyMass(70.0, "de_leva_1996")
    with pytest.raises(AnalysisError, match="leave out --sex"):
        athlete.BodyMass(70.0, "thesis", "male")
    male, female = (athlete.BodyMass(70.0, "de_leva_1996", s).fractions for s in ("male", "female"))
    assert male["upper_arm"].mass > female["upper_arm"].mass and male["forearm"].mass > female["forearm"].mass
    for bad in (0.0, -70.0, math.nan, math.inf):
        with pytest.raises(AnalysisError, match="--body-mass"):
            athlete.BodyMass(bad)


def test_analyze_writes_the_subjects_athlete_and_points_the_solver_at_it(subject_run):
    out, truth = subject_run
    path = out / "athlete.yaml"
    stroke = yaml.safe_load((out / "stroke_parameters.yaml").read_text())
    assert stroke["system"] == str(path.resolve())
    cfg = load_config(path)                                 # both loaders read it
    params = BodyParameters.from_config(str(path))
    assert cfg.segment("upper_arm").length == pytest.approx(0.341, abs=LENGTH_TOL)
    assert cfg.segment("forearm").length == pytest.approx(0.266, abs=LENGTH_TOL)
    assert params.upper_arm.mass == pytest.approx(0.027 * 76.9) and params.forearm.mass == pytest.approx(0.022 * 76.9)
    assert params.upper_arm.com_fraction == pytest.approx(0.436) and params.forearm.com_fraction == pytest.approx(0.430)
    assert cfg.wheel.pushrim_radius == pytest.approx(stroke["pushrim_radius_m"])
    assert cfg.wheel.hub_distance == pytest.approx(SUBJECT.hub_distance, abs=0.003)
    section = yaml.safe_load((out / "report.yaml").read_text())["athlete"]
    assert set(section["origins"]["measured"]) == {"upper_arm.length", "forearm.length", "wheel.pushrim_radius",
                                                   "wheel.hub.distance", "wheel.hub.angle_deg"}
    assert set(section["origins"]["table"]) == {"upper_arm.mass", "upper_arm.com", "forearm.mass", "forearm.com"}
    assert "wheel.radius" in section["origins"]["assumed"] and section["athlete_file_is_default"]
    assert section["hand_kept_apart_kg"] == pytest.approx(0.006 * 76.9, abs=1e-4)
    assert section["lengths"]["upper_arm"]["iqr_m"][0] < section["lengths"]["upper_arm"]["median_m"]


def test_the_energies_use_the_measured_segments(subject_run):
    """The 2D forearm potential energy (Table 5.1) against the truth's with the true segments: the
    thesis's 0.275 m upper arm would put the forearm's centre up to 6.6 cm off."""
    out, truth = subject_run
    header, *rows = (out / "energies.csv").read_text().splitlines()
    got = np.array([float(r.split(",")[header.split(",").index("2d_forearm_potential")]) for r in rows])
    true = BodyParameters.from_config(str(out / "athlete.yaml"))
    thesis = BodyParameters(upper_arm=true.upper_arm.__class__(true.upper_arm.mass, 0.275, 0.275 * 0.436, 0.054, 0.042),
                            forearm=true.forearm)
    err = {name: np.sqrt(np.mean((got - synth.true_arm_energies(truth, p)["forearm_potential"])[5:-5] ** 2))
           for name, p in (("measured", true), ("thesis", thesis))}
    assert err["measured"] < 0.03       # J: seen 0.015 J, 0.9 mm of centre height (noise, skin artefact); 2x margin
    assert err["thesis"] > 10 * err["measured"]                         # seen 0.59 J


def test_the_subjects_athlete_reaches_the_pushrim_where_the_thesiss_does_not(subject_run):
    """The solver's first check on the written files (boundary_configurations, thesis 9.1); the full
    solve converges too (45.6 J, 14.6 J/m: see the branch report), too slow for a test."""
    out, _ = subject_run
    params = load_stroke_parameters(out / "stroke_parameters.yaml")
    for system in (out / "athlete.yaml", "athlete_piston"):
        cfg = load_config(system)
        geometry = ArmGeometry(cfg.segment("upper_arm").length, cfg.segment("forearm").length, params.pushrim_radius_m)
        if system == "athlete_piston":
            with pytest.raises(StrokeParameterError, match="cannot reach the pushrim"):
                boundary_configurations(params, geometry, cfg.wheel.free_deceleration)
        else:
            bc = boundary_configurations(params, geometry, cfg.wheel.free_deceleration)
            assert np.all(np.isfinite(bc.release)) and np.all(np.isfinite(bc.contact))


def test_athlete_file_given_wins_and_is_reported(subject_run, tmp_path, capsys):
    out, _ = subject_run
    assert cli.main(["analyze", str(out.parent / "subject.csv"), "--out", str(tmp_path), "--no-plots",
                     "--athlete", "athlete_piston"]) == 0
    err = capsys.readouterr().err
    assert "--athlete athlete_piston: its segment lengths are used, not the measured upper_arm 0.34" in err
    cfg = load_config(tmp_path / "athlete.yaml")
    assert (cfg.segment("upper_arm").length, cfg.segment("forearm").length) == (0.275, 0.253)
    section = yaml.safe_load((tmp_path / "report.yaml").read_text())["athlete"]
    assert section["values"]["upper_arm.length"]["origin"] == "file" and not section["athlete_file_is_default"]
    assert section["values"]["upper_arm.mass"]["origin"] == "file"       # no --body-mass: the file's masses
    assert "segment masses from the athlete file" in err and "give --body-mass KG" in err


def test_ktk_lengths_are_not_measured_and_say_why():
    """The ktk marker set serves no shoulder (RTUB) and no medial epicondyle, and one glove centre for
    both styloids: neither length is measured and the athlete file's lengths are used, as assumed."""
    ms = markerset.load_marker_set(KTK / "markers_ktk_chair.yaml")
    trial = io.read_trial(KTK / "kinematics_racing_propulsion.c3d", up_axis=ms.up_axis, isolate=True)
    result = pipeline.analyze(trial, ms, pipeline.AnalysisOptions(tolerance=0.025))
    lengths = athlete.measure_lengths(result, ms)
    assert not lengths["upper_arm"].measured and "RTUB not served" in lengths["upper_arm"].reason
    assert "RMEP not served" in lengths["forearm"].reason
    assert "both served by one point, GloveR (the mean of GloveR1, GloveR2, GloveR3)" in lengths["forearm"].reason
    subject = athlete.subject_athlete(result, ms, athlete.AthleteSpec(body_mass=athlete.BodyMass(70.0)))
    for seg, length in (("upper_arm", 0.275), ("forearm", 0.253)):
        v = subject.values[f"{seg}.length"]
        assert (v.value, v.origin) == (length, "assumed")
        assert subject.values[f"{seg}.mass"].origin == "table"
    assert subject.values["wheel.pushrim_radius"].origin == "measured"
    # the wrist (here the glove stand-in) rides the rim: R_p is its push distance (pipeline._pushrim_radius)
    assert subject.config.wheel.pushrim_radius == pytest.approx(result.pushes.push_distance)
    assert subject.values["wheel.hub.distance"].origin == "assumed"       # no shoulder: no parameter 2
    assert any("upper_arm length not measured" in n and "assumed" in n for n in subject.notes)
    assert any("wheel speed (parameter 1) not measured" in n for n in subject.notes)


def test_chair_file_and_set_give_the_chair(tmp_path):
    chair = tmp_path / "chair.yaml"
    chair.write_text("wheel:\n  radius: 0.31\n  chair_mass: 9.0\n  free_wheel_deceleration_deg_s2: 40.0\n")
    subject = athlete.build(athlete.AthleteSpec(chair=str(chair), wheel={"wheel.mass": 2.0}))
    v = subject.values
    assert (v["wheel.radius"].origin, v["wheel.radius"].source) == ("file", str(chair))
    assert (v["wheel.mass"].origin, v["wheel.mass"].value) == ("option", 2.0)
    assert v["wheel.free_wheel_deceleration_deg_s2"].origin == "file"
    p = subject.params
    assert (p.wheel_radius, p.wheel_mass) == (0.31, 2.0) and p.chair_mass == pytest.approx(9.0)
    assert p.free_wheel_deceleration.value == pytest.approx(math.radians(40.0))
    chair.write_text("wheel:\n  radious: 0.31\n")
    with pytest.raises(Exception, match="unknown wheel key.*'radious'"):
        athlete.build(athlete.AthleteSpec(chair=str(chair)))


@pytest.mark.parametrize("argv, message", [
    (["--body-mass", "0"], "argument --body-mass: '0': the subject's body mass must be a positive number of kilograms"),
    (["--body-mass", "nan"], "argument --body-mass: 'nan'"),
    (["--body-mass", "-70"], "argument --body-mass: '-70'"),
    (["--mass-table", "de_leva_1996", "--body-mass", "70"], "--mass-table: 'de_leva_1996': needs the sex"),
    (["--sex", "male"], "argument --sex: 'male': goes with --body-mass KG"),
    (["--set", "wheel.mass=heavy"], "'wheel.mass=heavy': must be a positive number (kg)"),
    (["--set", "wheel.spokes=3"], "'wheel.spokes': not a value analyze takes"),
])
def test_bad_athlete_options_name_the_option(tmp_path, capsys, argv, message):
    try:                                     # a usage error (argparse) exits, a rule between options returns
        code = cli.main(["analyze", str(tmp_path / "never_read.csv"), "--out", str(tmp_path), "--no-plots", *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err



def test_energies_for_the_subjects_segments_equal_a_full_second_analysis():
    """`analyze` recomputes only the segment energies for the measured segments
    (pipeline.with_body_parameters); a whole second analysis with those segments gives the same
    energies to the last bit, and the cycles do not depend on the body's segments."""
    trial, _ = synth.generate(synth.SynthConfig(duration=2.0))
    ms = markerset.load_marker_set()
    first = pipeline.analyze(trial, ms)
    arm = BodyParameters().upper_arm
    heavier = BodyParameters(upper_arm=replace(arm, mass=arm.mass * 1.3, length=arm.length + 0.02))
    again = pipeline.analyze(trial, ms, pipeline.AnalysisOptions(params=heavier))
    redone = pipeline.with_body_parameters(first, ms, pipeline.AnalysisOptions(params=heavier))
    for model, energies in again.energies.items():
        assert energies.segments.keys() == redone.energies[model].segments.keys() and energies.segments
        for segment, e in energies.segments.items():
            r = redone.energies[model].segments[segment]
            for part in ("potential", "kinetic", "rotational"):
                np.testing.assert_array_equal(getattr(e, part), getattr(r, part))
    assert not np.allclose(again.energies["2d"].segments["upper_arm"].kinetic,
                           first.energies["2d"].segments["upper_arm"].kinetic)
    assert [c.cycle_time for c in redone.cycles] == [c.cycle_time for c in again.cycles] and redone.cycles
