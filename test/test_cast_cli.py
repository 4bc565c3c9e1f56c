"""`wheelchair-ros calibrate` end to end: the ktk session (test/data/ktk) and the synthetic
cluster-and-probe session written as C3D files, and its bad input (one line naming it, exit 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wheelchair_ros import cli
from wheelchair_ros.analysis import cast, io, synth_cast

KTK = Path(__file__).parent / "data" / "ktk"
KTK_PROBING = {"acromion": "acromion_R", "medial_epicondyle": "medial_epicondyle_R", "olecranon": "olecrane_R",
               "radial_styloid": "radial_styloid_R", "ulnar_styloid": "ulnar_styloid_R"}


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def _ktk_argv(out: Path) -> list:
    argv = ["calibrate", "--static", KTK / "kinematics_racing_static.c3d", "--probe", KTK / "probe_ktk.yaml",
            "--clusters", KTK / "clusters_ktk.yaml", "--out", out]
    for name, stem in KTK_PROBING.items():
        argv += ["--probing", f"{name}={KTK / f'kinematics_racing_probing_{stem}.c3d'}"]
    return argv


def test_calibrate_the_ktk_session(tmp_path, capsys):
    out = tmp_path / "calibration.yaml"
    rc, stdout, stderr = run_cli(_ktk_argv(out), capsys)
    assert rc == 0, stderr
    assert len([x for x in stderr.splitlines() if x.startswith(("static ", "probing "))]) == 6   # a line per trial
    lines = stdout.splitlines()
    assert lines[-1].startswith("2 clusters, 5 landmarks (acromion_R, medial_epicondyle_R, olecranon_R, "
                                "radial_styloid_R, ulnar_styloid_R); wrote")
    assert len([x for x in lines if x.startswith("landmark ") and "tip spread" in x]) == 5
    assert (tmp_path / "calibration.png").stat().st_size > 10_000             # the plot beside it
    cal = cast.read_calibration(out)
    assert cal.labels == ("ArmR1", "ArmR2", "ArmR3", "LateralEpicondyleR", "ForearmR1", "ForearmR2", "ForearmR3")
    assert [lm.cluster for lm in cal.landmarks] == ["ArmR", "ArmR", "ForearmR", "ForearmR", "ForearmR"]
    assert cal.provenance["probing"]["olecranon"].endswith("kinematics_racing_probing_olecrane_R.c3d")
    assert cal.provenance["software"].startswith("wheelchair_ros ")
    # the command reads the trials as stored (z up); the analysis reads them y up (the marker set's):
    # the calibration lives in the clusters' frames, so both give the same file to round-off
    static = io.read_trial(KTK / "kinematics_racing_static.c3d", up_axis="y")
    probing = {k: io.read_trial(KTK / f"kinematics_racing_probing_{v}.c3d", up_axis="y") for k, v in KTK_PROBING.items()}
    same = cast.calibrate(static, probing, cast.read_probe(KTK / "probe_ktk.yaml"),
                          cast.read_clusters(KTK / "clusters_ktk.yaml")).calibration
    for a, b in zip(cal.landmarks, same.landmarks):
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    for a, b in zip(cal.clusters, same.clusters):
        np.testing.assert_allclose(a.reference, b.reference, atol=1e-12)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    s = synth_cast.session()
    return s, synth_cast.save(s, tmp_path_factory.mktemp("cast_session"))


def _synthetic_argv(paths: dict, out: Path, **probing) -> list:
    argv = ["calibrate", "--static", paths["static"], "--probe", paths["probe"], "--clusters", paths["clusters"],
            "--out", out, "--no-plot"]
    for name in synth_cast.LANDMARKS:
        argv += ["--probing", f"{name}={probing.get(name, paths[f'probing_{name}'])}"]
    return argv


def test_calibrate_the_synthetic_session_from_its_files(synthetic, tmp_path, capsys):
    """Through C3D files (mm, 32-bit floats: 1e-4 mm round-off) the command's calibration tracks
    the propulsion file within the issue's bar, 2 x the marker noise (1.67-1.84 x, as in memory)."""
    s, paths = synthetic
    out = tmp_path / "calibration.yaml"
    rc, stdout, stderr = run_cli(_synthetic_argv(paths, out), capsys)
    assert rc == 0, stderr
    assert not (tmp_path / "calibration.png").exists()
    tr = cast.track(cast.read_calibration(out), io.read_trial(paths["propulsion"]))
    truth = np.load(paths["truth"])
    assert tr.labels == ("acromion_L", "medial_epicondyle_L", "radial_styloid_L", "ulnar_styloid_L")
    for j, label in enumerate(tr.labels):
        err = np.linalg.norm(tr.positions[:, j] - truth[label], axis=-1)
        assert np.sqrt(np.mean(err ** 2)) <= 2.0 * s.config.noise, label


def test_calibrate_bad_input_is_one_line(synthetic, tmp_path, capsys):
    s, paths = synthetic
    out = tmp_path / "calibration.yaml"
    never = s.probing["ulnar_styloid"]
    valid = never.valid.copy()
    valid[:, [never.index(m) for m in s.probe.markers]] = False
    hidden = tmp_path / "probing_hidden.c3d"
    io.write_c3d(never.with_positions(never.positions, valid), hidden)
    cases = [
        (_synthetic_argv(paths, out)[:-2] + ["--probing", "ulnar_styloid"], "argument --probing: 'ulnar_styloid' is "
                                                                            "not LANDMARK=FILE"),
        (_synthetic_argv(paths, out) + ["--probing", "olecranon=x.c3d"], "a probing trial for olecranon, not among "
                                                                          "the landmarks"),
        (_synthetic_argv(paths, out)[:-2], "landmark(s) ulnar_styloid have no probing trial: give --probing "
                                           "ulnar_styloid=FILE"),
        (_synthetic_argv(paths, out) + ["--probing", "acromion=x.c3d"], "argument --probing: 'acromion=x.c3d': "
                                                                         "landmark acromion given twice"),
        (_synthetic_argv(paths, tmp_path / "no" / "cal.yaml"), "argument --out"),
        (_synthetic_argv(paths, out, ulnar_styloid=hidden), f"{hidden}: probing trial for ulnar_styloid: the probe "
                                                            f"(Pointer1, Pointer2, Pointer3, Pointer4) is never visible"),
    ]
    for argv, expected in cases:
        rc, _, err = run_cli(argv, capsys)
        lines = err.strip().splitlines()
        assert rc == 2 and "Traceback" not in err, err
        assert lines[-1].startswith("wheelchair-ros calibrate: error: ") and expected in lines[-1], err
    assert not out.exists()


def test_the_ktk_session_calibrated_analysed_and_solved(tmp_path, capsys):
    """Issue 14's ktk chain as a user runs it: calibrate, then analyze the propulsion trial with the
    calibration, the chair plane and a fitted hub (markers_ktk_cast.yaml), then solve the subject's
    stroke with the stated assumptions, then inverse. Run with ``-s`` for the notes."""
    import yaml

    cal = tmp_path / "calibration.yaml"
    assert run_cli(_ktk_argv(cal) + ["--no-plot"], capsys)[0] == 0
    out = tmp_path / "analysis"
    rc, stdout, stderr = run_cli(["analyze", KTK / "kinematics_racing_propulsion.c3d", "--markers",
                                  KTK / "markers_ktk_cast.yaml", "--calibration", cal, "--push-tolerance", "0.025",
                                  "--body-mass", "70", "--no-plots", "--out", out], capsys)
    assert rc == 0, stderr
    notes = [x for x in stderr.splitlines() if x.startswith("note:")]
    print("\n" + "\n".join(notes) + "\n" + stdout)
    landmarks = [x for x in notes if x.startswith("note: landmarks ")]
    assert len(landmarks) == 2 and all("fit residual median" in x and "0 of 700 frames lost" in x for x in landmarks)
    assert any(x.startswith("note: hub fitted at") and "grip radius" in x and "18 pushes" in x for x in notes)
    assert "18 pushes, 17 cycles (mean cycle time 0.5" in stdout      # the hand cycles: test_ktk_propulsion.py
    assert "3D elbow (Grood-Suntay, upper arm -> forearm), 5-95 % of the trial: flexion" in stdout
    athlete = yaml.safe_load((out / "report.yaml").read_text())["athlete"]
    assert {"upper_arm.length", "forearm.length"} <= set(athlete["origins"]["measured"])
    # the subject's arm from the probed landmarks: acromion -> elbow centre 0.256 m, elbow -> wrist
    # centre 0.261 m (the cast helper's plausibility check; adult ranges 0.25-0.40, 0.20-0.32 m)
    upper, fore = yaml.safe_load((out / "athlete.yaml").read_text())["segments"]
    assert 0.25 < upper["length"] < 0.40 and 0.20 < fore["length"] < 0.32
    # solve the subject's stroke: body mass 70 kg (given), the thesis's wheel and deceleration (the
    # athlete file, labelled assumed above), wheel speed 1244.1 deg/s (Piston Cycle 1, --set). The
    # racing push sweeps the hand 212 deg round the rim in 0.11 s and Release 1 has no stiff-arm
    # plateau: the three-phase model does not represent this stroke, and the message says which
    # phase and why (measured: Push does not converge; Release 2 does, and Release 1's lock time is
    # chosen without the release jump, which has no Push end state to start from, and says so:
    # before, that choice was made on the diverged Push's 1e50 rad/s and flipped with the CPU)
    rc, stdout, stderr = run_cli(["solve", "--params", out / "stroke_parameters.yaml", "--set",
                                  "wheel_speed_deg_s=1244.1"], capsys)
    print(stdout + stderr)
    last = stderr.strip().splitlines()[-1]
    assert rc == 1 and "Traceback" not in stderr, stderr          # a model that does not fit: not bad input
    assert "did not converge: push" in last and "release1" not in last
    assert ("note: Release 1: lock time chosen without the release jump (Push did not converge)"
            in stdout + stderr), stdout + stderr
    assert "R_p = 0.1" in stdout + stderr and str(out / "athlete.yaml") in stdout + stderr   # the subject's athlete
    assert "note: given with --set (not measured): wheel_speed_deg_s=1244.1" in stderr   # each assumption labelled
    assert any(x.endswith("option: body_mass") for x in stderr.splitlines())
    (assumed,) = [x for x in stderr.splitlines() if ": assumed: " in x]
    assert "wheel.radius" in assumed and "wheel.free_wheel_deceleration_deg_s2" in assumed
    # inverse: this session has no wheel angle through the recovery
    rc, stdout, stderr = run_cli(["inverse", out, "--phases", "20", "--params", out / "stroke_parameters.yaml"], capsys)
    assert rc == 2 and "needs the wheel angle through the recovery" in stderr, stderr
