"""What a lab user gets from `synth` and `analyze` on bad input that needs a real trial: one line
naming the problem, a non-zero exit, no traceback; and the three file formats `synth` writes
analyse alike. (Bad input that needs no trial is a row of test_cli_errors.py's table.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from wheelchair_ros import cli
from wheelchair_ros.analysis import io, markerset, synth
from wheelchair_ros.analysis.errors import AnalysisError, FrameRateMismatchError, TrialFormatError
from wheelchair_ros.model.config import load_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def trial_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    assert cli.main(["synth", "--out", str(out), "--duration", "2"]) == 0
    return out


def _fails(capsys, argv: list[str], fragment: str, code: int = 2) -> str:
    """Run the CLI, expect exit ``code`` and a last stderr line with ``fragment``, no traceback."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:          # argparse usage errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == code, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "error:" in last and fragment in last, err
    return last


@pytest.mark.timeout(120)
def test_synth_writes_c3d_trc_and_csv_that_analyse_alike(trial_dir, tmp_path):
    cycles = {}
    for ext in ("c3d", "trc", "csv"):
        assert (trial_dir / f"synthetic.{ext}").stat().st_size > 0
        out = tmp_path / ext
        assert cli.main(["analyze", str(trial_dir / f"synthetic.{ext}"), "--out", str(out), "--no-plots"]) == 0
        cycles[ext] = yaml.safe_load((out / "cycles.yaml").read_text())["cycles"]
    assert len(cycles["c3d"]) == len(cycles["trc"]) == len(cycles["csv"]) >= 2
    for a, b in ((cycles["c3d"], cycles["trc"]), (cycles["c3d"], cycles["csv"])):
        for ca, cb in zip(a, b):
            assert ca["contact_frame"] == cb["contact_frame"]
            # float32 C3D, 0.1 mm TRC, 1 um CSV: the same numbers to well below a clinical reading
            assert ca["wheel_contact_angle_deg"] == pytest.approx(cb["wheel_contact_angle_deg"], abs=0.05)
            assert ca["hub_distance"] == pytest.approx(cb["hub_distance"], abs=1e-4)


def test_unwritable_output_directory(trial_dir, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    _fails(capsys, ["analyze", str(trial_dir / "synthetic.csv"), "--out", str(blocker / "x"), "--no-plots"],
           f"{blocker / 'x'}: Not a directory")


def test_synth_config_names_the_bad_setting():
    with pytest.raises(AnalysisError, match="long_gap"):
        synth.SynthConfig(duration=1.0, long_gap=100)


def test_marker_set_missing_label_names_role_and_labels_found(trial_dir, tmp_path, capsys):
    path = tmp_path / "m.yaml"
    path.write_text((ROOT / "config" / "markers_thesis.yaml").read_text()
                    .replace("C7:    {labels: [C7]}", "C7:    {labels: [XC7]}"))
    last = _fails(capsys, ["analyze", str(trial_dir / "synthetic.csv"), "--markers", str(path), "--no-plots",
                           "--out", str(tmp_path / "o")], "role 'C7' (labels tried: XC7)")
    assert "labels found: C7, L5" in last and "choose another 'plane' definition" in last


def test_a_role_outside_the_plane_missing_disables_only_what_needs_it(trial_dir, tmp_path, capsys):
    path = tmp_path / "m.yaml"
    path.write_text((ROOT / "config" / "markers_thesis.yaml").read_text()
                    .replace("LRAD:  {labels: [LRAD]}", "LRAD:  {labels: [XRAD]}"))
    assert cli.main(["analyze", str(trial_dir / "synthetic.csv"), "--markers", str(path), "--no-plots",
                     "--out", str(tmp_path / "o")]) == 0
    notes = [x for x in capsys.readouterr().err.splitlines() if x.startswith("note:")]
    (line,) = [x for x in notes if "LRAD" in x and not x.startswith("note: athlete:")]   # one line for the missing
    # role, naming all it disables (the athlete's notes say which of its values were not measured, and why)
    assert "XRAD" in line and "pushes and cycles" in line and "3D elbow angles" in line
    report = yaml.safe_load((tmp_path / "o" / "report.yaml").read_text())
    assert "pushes and cycles (3.1.1)" in report["not_computed"]
    assert report["definitions"]["plane"].startswith("trunk")


def test_error_types_carry_the_values(tmp_path):
    err = FrameRateMismatchError("t.csv", 100.0, 120.0, wording=("expected", "in the trial"))
    assert (err.declared, err.found) == (100.0, 120.0)
    assert str(FrameRateMismatchError("t.csv", 100.0, 120.0)) == "t.csv: frame rate 100 Hz declared but 120 Hz found"
    path = tmp_path / "a.csv"
    path.write_text("# rate: 100\nframe,time,C7_x,C7_y,L5_x,L5_y,L5_z\n1,0,1,2,3,4,5\n")
    with pytest.raises(TrialFormatError, match="C7 has x/y") as exc:
        io.read_csv(path)
    assert exc.value.path == str(path)


def test_synth_skips_the_c3d_of_a_trial_too_long_for_it(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "C3D_MAX_FRAMES", 100)
    trial, truth = synth.generate(synth.SynthConfig(duration=1.0, n_gaps=0))
    paths = synth.save(trial, truth, tmp_path)
    assert "c3d" not in paths and not (tmp_path / "synthetic.c3d").exists()
    assert io.read_trial(paths["trc"]).n_frames == io.read_trial(paths["csv"]).n_frames == 120


@pytest.mark.timeout(120)
def test_energy_plot_has_arm_kinetic_potential_and_wheel_panels(tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from wheelchair_ros.analysis import pipeline
    from wheelchair_ros.analysis.report import plots

    trial, _ = synth.generate(synth.SynthConfig(duration=2.0, n_gaps=0, seed=7))
    keep = [x for x in trial.labels if not x.endswith("RIM")]
    res = pipeline.analyze(trial.select(keep), markerset.load_marker_set(), pipeline.AnalysisOptions(cutoff=10.0))
    saved = {}
    real_savefig = plt.Figure.savefig

    def spy(fig, path, **kw):
        saved[Path(path).name] = [(a.get_ylabel(), [t.get_text() for t in a.texts], a.get_title(),
                                   max((len(line.get_xdata()) for line in a.lines), default=0)) for a in fig.axes]
        return real_savefig(fig, path, **kw)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    monkeypatch.setattr(plots, "PLOT_SECONDS", 1.0)       # a "long" trial: only its start is drawn
    plots.write_plots(res, tmp_path)
    panels = saved["energies.png"]
    assert [p[0].split("\n")[0] for p in panels] == ["arm kinetic (J)", "arm potential (J)", "wheel kinetic (J)"]
    assert "LRIM" in panels[2][1][0]                               # says why the wheel panel is empty
    assert all("(deg)" in p[0] for p in saved["angles.png"])
    for name in ("angles.png", "energies.png"):
        assert "(first 1 s of 2 s)" in saved[name][0][2]
        assert saved[name][0][3] == 120                             # 1 s at 120 Hz drawn


@pytest.mark.timeout(120)
def test_analyze_prints_the_ten_clinical_parameters(trial_dir, tmp_path, capsys):
    assert cli.main(["analyze", str(trial_dir / "synthetic.csv"), "--out", str(tmp_path), "--no-plots"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line.split() for line in out if line.startswith("  ")}
    assert sorted(rows, key=int) == [str(i) for i in range(1, 11)]
    stroke = yaml.safe_load((tmp_path / "stroke_parameters.yaml").read_text())["parameters"]
    assert float(rows["2"][-2]) == pytest.approx(stroke["hub_distance_m"], abs=5e-4)
    assert float(rows["2"][-2]) == pytest.approx(0.490, abs=0.003) and rows["2"][-1] == "m"
    assert float(rows["1"][-2]) == pytest.approx(1244.1, rel=0.01) and rows["1"][-1] == "deg/s"
    assert "wheel speed eq31" in out[1]                         # the summary names the definition


@pytest.mark.timeout(120)
def test_analyze_wheel_speed_definition_is_named_and_used_everywhere(trial_dir, tmp_path, capsys):
    assert cli.main(["analyze", str(trial_dir / "synthetic.csv"), "--out", str(tmp_path), "--no-plots",
                     "--wheel-speed", "at_release"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("clinical parameters") and "wheel speed at_release" in out[1]
    cycles = yaml.safe_load((tmp_path / "cycles.yaml").read_text())["cycles"]
    stroke = yaml.safe_load((tmp_path / "stroke_parameters.yaml").read_text())
    assert {c["wheel_speed_definition"] for c in cycles} == {"at_release"} == {stroke["wheel_speed_definition"]}
    median = float(np.median([c["wheel_speed_deg_s"] for c in cycles]))
    assert stroke["parameters"]["wheel_speed_deg_s"] == pytest.approx(median)
    assert float(out[2].split()[-2]) == pytest.approx(median, abs=5e-4)


@pytest.mark.timeout(120)
def test_analyze_takes_the_athlete_from_a_config(trial_dir, tmp_path, capsys):
    text = (ROOT / "config" / "athlete_piston.yaml").read_text()
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(text.replace("mass: 1.692", "mass: 3.384"))          # forearm mass doubled
    energies = {}
    for name, athlete in (("thesis", "athlete_piston"), ("heavy", str(heavy))):
        out = tmp_path / name
        assert cli.main(["analyze", str(trial_dir / "synthetic.csv"), "--out", str(out), "--no-plots",
                         "--athlete", athlete]) == 0
        header, *rows = (out / "energies.csv").read_text().splitlines()
        col = header.split(",").index("2d_forearm_kinetic")
        energies[name] = [float(r.split(",")[col]) for r in rows[5:50]]
    assert energies["heavy"] == pytest.approx([2 * e for e in energies["thesis"]], rel=1e-4)
    negative = tmp_path / "negative.yaml"
    negative.write_text(text.replace("mass: 2.077", "mass: -2.077"))
    _fails(capsys, ["analyze", str(trial_dir / "synthetic.csv"), "--athlete", str(negative), "--no-plots",
                    "--out", str(tmp_path / "n")], "'segments.upper_arm.mass' = -2.077: must be positive")
    for name, forearm_mass in (("heavy", 3.384), ("thesis", 1.692)):    # the solver gets the athlete the energies used
        stroke = yaml.safe_load((tmp_path / name / "stroke_parameters.yaml").read_text())
        assert stroke["system"] == str((tmp_path / name / "athlete.yaml").resolve())
        assert load_config(stroke["system"]).segment("forearm").mass == forearm_mass
