"""A CAST calibration live (issue 14): the landmarks the live chain tracks per frame are the
offline ones, and a replay with ``launch pipeline --calibration`` publishes what ``analyze --causal
--calibration`` computes.

The session is the synthetic cluster-and-probe one (:mod:`wheelchair_ros.analysis.synth_cast`),
gap-free, calibrated with the real ``calibrate`` command; its landmarks serve the thesis's arm
roles through the marker set. The launched replay (about 15 s) runs in ``make test-under-load``."""

from __future__ import annotations

import os

import numpy as np
import pytest
from chain_compare import causal_files, compare_with_causal
from nodes_io_fixtures import run_pipeline
from quirk_cases import marker_set

pytestmark = pytest.mark.timeout(300)
ROLES = {"LTUB": {"labels": ["acromion_L"]}, "LMEP": {"labels": ["medial_epicondyle_L"]},
         "LRAD": {"labels": ["radial_styloid_L"]}, "LULN": {"labels": ["ulnar_styloid_L"]}}


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from wheelchair_ros import cli
    from wheelchair_ros.analysis import synth, synth_cast

    out = tmp_path_factory.mktemp("cast")
    s = synth_cast.session(synth_cast.CastConfig(synth=synth.SynthConfig(duration=3.0, skin_artefact=0.0, n_gaps=0)))
    paths = synth_cast.save(s, out)
    argv = ["calibrate", "--static", str(paths["static"]), "--probe", str(paths["probe"]),
            "--clusters", str(paths["clusters"]), "--out", str(out / "calibration.yaml"), "--no-plot"]
    for name in s.spec.landmarks:
        argv += ["--probing", f"{name}={paths[f'probing_{name}']}"]
    assert cli.main(argv) == 0
    return s, paths, out / "calibration.yaml", marker_set(out / "markers.yaml", ROLES)


def test_the_live_normaliser_tracks_the_offline_landmarks(session):
    from wheelchair_ros.analysis import cast, io, markerset
    from wheelchair_ros.analysis.normalise import FrameNormaliser

    s, paths, cal_path, ms_path = session
    cal, ms = cast.read_calibration(cal_path), markerset.load_marker_set(ms_path)
    trial = io.read_trial(paths["propulsion"], up_axis=ms.up_axis)
    offline = cast.track(cal, trial)
    live = FrameNormaliser(trial.labels, ms, calibration=cal)
    cols = [live.labels.index(x) for x in offline.labels]
    got = np.array([live.step(trial.labels, trial.positions[k], trial.valid[k])[0][cols] for k in range(trial.n_frames)])
    assert offline.valid.all()                              # gap-free: every frame tracked
    assert np.max(np.abs(got - offline.positions)) < 1e-9   # the bar; measured 0 (the same code)
    err = np.sqrt(np.mean(np.sum((offline.positions - np.stack([s.truth[x] for x in offline.labels], 1)) ** 2, -1)))
    assert err < 2 * s.config.noise * np.sqrt(3)            # RMS 3D error within 2x the noise per coordinate


def test_a_calibrated_replay_equals_the_causal_twin(session, tmp_path):
    if not os.environ.get("WHEELCHAIR_LONG_REPLAYS"):
        pytest.skip("runs in make test-under-load (WHEELCHAIR_LONG_REPLAYS=1); the normaliser test above runs here")
    _, paths, cal, markers = session
    causal = tmp_path / "causal"
    causal_files(paths["propulsion"], markers, causal, calibration=cal)
    rc, text = run_pipeline("--source", f"file:{paths['propulsion']}", "--markers", str(markers), "--calibration",
                            str(cal), "--rate", "4", "--one-process", "--record", str(tmp_path / "rec"),
                            "--nodes", "marker_source,filter_projection,kinematics,recorder", timeout=200)
    assert rc == 0, text
    (bag,) = (tmp_path / "rec").iterdir()
    print("largest differences, topic vs analyze --causal:", compare_with_causal(bag, causal, min_events=12,
                                                                                 min_cycles=4))
