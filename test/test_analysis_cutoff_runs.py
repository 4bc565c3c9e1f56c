"""Issue 13, item 4: the automatic cutoff from what is there (each marker's valid runs, weighted by
length), the overground trial that enters and leaves the capture volume, and capture frame numbers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

from wheelchair_ros.analysis import filters, io, markerset, pipeline, synth
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.cli import main

FS = 120.0
GAPS = ((300, 420), (900, 1000), (1500, 1560), (2000, 2100))     # runs of 2.5, 4, 4.2, 3.7, 2.5 s


def _tones(seed: int) -> np.ndarray:
    """20 s of a band-limited signal with known content (1.5 Hz and 6 Hz, nothing above) plus 1 mm
    white noise, on three axes (one scaled): (2400, 1, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(2400) / FS
    x = 0.05 * np.sin(2 * np.pi * 1.5 * t) + 0.01 * np.sin(2 * np.pi * 6 * t + 1)
    return (np.stack([x, 0.5 * x, x], -1) + rng.normal(scale=0.001, size=(2400, 3)))[:, None, :]


@pytest.mark.parametrize("seed", [0, 5])
def test_run_weighted_cutoff_agrees_with_the_gap_free_cutoff_of_the_same_signal(seed):
    """The same signal, once whole and once with four gaps cut out (five runs): the run-weighted
    residual and spectrum cutoffs agree with the gap-free ones, and both see the content (the
    spectrum's cutoff sits at the highest tone, 6 Hz). Measured over seeds 0-5: residual within
    0.32 Hz, spectrum within 0.20 Hz (its bins are 0.05 Hz); tolerances 0.45 and 0.25 Hz."""
    pos = _tones(seed)
    valid = np.ones((len(pos), 1), bool)
    for a, b in GAPS:
        valid[a:b] = False
    gappy = np.where(valid[..., None], pos, np.nan)
    whole_r, runs_r = filters.residual_cutoff(pos, FS), filters.residual_cutoff(gappy, FS, valid=valid)
    whole_s, runs_s = filters.spectrum_cutoff(pos, FS), filters.spectrum_cutoff(gappy, FS, valid=valid)
    assert runs_r.runs == runs_s.runs == (((0, 300), (420, 900), (1000, 1500), (1560, 2000), (2100, 2400)),)
    assert np.all(np.abs(runs_r.cutoff - whole_r.cutoff) <= 0.45), (runs_r.cutoff, whole_r.cutoff)
    assert np.all(np.abs(runs_s.cutoff - whole_s.cutoff) <= 0.25), (runs_s.cutoff, whole_s.cutoff)
    assert np.all((runs_s.cutoff >= 6.0) & (runs_s.cutoff <= 6.5))        # the 6 Hz tone holds the last 1 %
    assert np.all((runs_r.cutoff > 6.0) & (runs_r.cutoff < 12.0))         # as the gap-free test requires


def test_too_little_is_a_run_shorter_than_one_second():
    """M = max(ceil(f_s / 1 Hz), padding + 1): 120 frames at 120 Hz, 70 at 69.992615 Hz (the ktk
    rate), 10 at 5 Hz (the padding of 9). Runs of M-1 frames give no cutoff; one of M does."""
    assert filters.min_run_frames(120.0) == 120
    assert filters.min_run_frames(69.992615) == 70
    assert filters.min_run_frames(5.0) == 10
    pos = _tones(1)[:400]
    valid = np.zeros((400, 1), bool)
    valid[10:129] = valid[140:259] = True                      # two runs of 119 frames
    assert np.isnan(filters.residual_cutoff(pos, FS, valid=valid).cutoff).all()
    assert np.isnan(filters.spectrum_cutoff(pos, FS, valid=valid).cutoff).all()
    valid[259] = True                                          # the second run now holds 120
    assert filters.residual_cutoff(pos, FS, valid=valid).runs == (((140, 260),),)
    assert np.isfinite(filters.spectrum_cutoff(pos, FS, valid=valid).cutoff).all()


def _with_markers(trial: Trial, extra: dict[str, np.ndarray]) -> Trial:
    """``trial`` plus markers given as (positions, valid) pairs."""
    pos = np.concatenate([trial.positions] + [p[:, None] for p, _ in extra.values()], axis=1)
    valid = np.concatenate([trial.valid] + [v[:, None] for _, v in extra.values()], axis=1)
    return Trial(labels=trial.labels + tuple(extra), rate=trial.rate, positions=pos, valid=valid)


def test_markers_without_a_sample_get_no_cutoff_and_short_ones_the_median():
    """Six markers without a valid sample (the ktk Probe1-6) keep a NaN cutoff, are skipped by the
    filter (NaN out) and are counted in no message; a marker whose runs are all shorter than 1 s
    gets the median of the others, and the one message names it and the run rule."""
    trial, _ = synth.generate(synth.SynthConfig(duration=3.0, seed=2))
    n = trial.n_frames
    choppy = np.tile([True] * 50 + [False] * 20, n // 70 + 1)[:n]
    extra = {f"Probe{i}": (np.full((n, 3), np.nan), np.zeros(n, bool)) for i in range(1, 7)}
    extra["Choppy"] = (trial.marker("C7") + 0.1, choppy)
    res = pipeline.analyze(_with_markers(trial, extra), markerset.load_marker_set(),
                           pipeline.AnalysisOptions(max_gap=12))
    probes = [res.trial.index(f"Probe{i}") for i in range(1, 7)]
    assert np.isnan(res.cutoff[probes]).all() and np.isnan(res.filtered[:, probes]).all()
    short = [m for m in res.messages if "cutoff unavailable" in m]
    fallback = float(np.nanmedian(res.cutoff_evidence.cutoff))
    assert short == [f"residual cutoff unavailable for 1 marker(s) without a valid run of at least 120 frames "
                     f"(1 s at 120 Hz) (Choppy); the median {fallback:.2f} Hz of the others is used for them"]
    assert np.all(res.cutoff[res.trial.index("Choppy")] == np.clip(fallback, *pipeline.CUTOFF_LIMITS))
    assert not any("Probe" in m for m in res.messages)
    clean = pipeline.analyze(trial, markerset.load_marker_set())      # the others' cutoffs are unchanged
    assert np.array_equal(res.cutoff[:trial.n_markers], clean.cutoff)
    fixed = pipeline.analyze(_with_markers(trial, extra), markerset.load_marker_set(),
                             pipeline.AnalysisOptions(cutoff=6.0))
    assert np.isnan(fixed.cutoff[probes]).all() and np.all(fixed.cutoff[:trial.n_markers] == 6.0)


# ------------------------------------------------------------------------------------ overground

FIRST = 501          # a capture numbering that is neither 0- nor 1-based


def _overground(tmp_path, volume: float, rate: float = 120.0) -> tuple[dict, synth.SynthTruth, Trial]:
    """Issue 13's overground trial: 3 s rolling forward at the wheel's speed (7.02 m/s), seen inside
    a capture volume of ``volume`` metres, written as C3D and TRC with capture frames from 501."""
    trial, truth = synth.generate(synth.SynthConfig(duration=3.0, rate=rate, overground=True, volume_length=volume,
                                                    seed=2))
    trial = replace(trial, first_frame=FIRST)
    paths = {"c3d": tmp_path / "og.c3d", "trc": tmp_path / "og.trc"}
    io.write_c3d(trial, paths["c3d"])
    io.write_trc(trial, paths["trc"])
    return paths, truth, trial


def test_overground_trial_entering_and_leaving_the_volume(tmp_path, capsys):
    """No marker is gap-free and each enters and leaves at its own frames; `analyze` with the
    automatic cutoff (residual and spectrum) still runs, on C3D and TRC alike, finds the truth's
    pushes of the visible part (to a frame or two, see below),
    and says what it accepted: every open gap in capture frame numbers, in the messages and in
    report.yaml's gap entries."""
    paths, truth, trial = _overground(tmp_path, volume=12.0)
    starts = {int(np.flatnonzero(trial.valid[:, k])[0]) for k in range(trial.n_markers)}
    assert not trial.valid.all(axis=0).any() and len(starts) > 5     # no marker gap-free; entries differ
    needed = [trial.index(x) for x in ("C7", "L5", "LTUB", "RTUB", "LLEP", "LMEP", "LRAD", "LULN", "LHUB")]
    seen = np.flatnonzero(trial.valid[:, needed].all(axis=1))
    inside = (truth.contacts > seen[0]) & (truth.releases < seen[-1])
    assert 2 <= inside.sum() < len(truth.contacts)
    # (file, cutoff, contact and release offsets from the truth): residual as on the roller trial; the
    # spectrum's lower cutoffs (4-6 Hz) smooth the dip, contacts -2..0, releases -1..0 (seeds 1-4)
    for kind, cutoff, early, late in (("c3d", "residual", (-1, 0), (0, 1)), ("trc", "spectrum", (-2, -1, 0), (-1, 0))):
        out = tmp_path / f"out_{kind}"
        assert main(["analyze", str(paths[kind]), "--out", str(out), "--no-plots", "--cutoff", cutoff]) == 0
        err = capsys.readouterr().err
        report = yaml.safe_load((out / "report.yaml").read_text())
        push = report["push_detection"]
        assert len(push["contacts"]) == inside.sum(), push
        assert np.all(np.isin(np.array(push["contacts"]) - FIRST - truth.contacts[inside], early)), push
        assert np.all(np.isin(np.array(push["releases"]) - FIRST - truth.releases[inside], late)), push
        assert report["rate_hz"] == 120.0 and report["first_frame"] == FIRST
        assert all(np.isfinite(c).all() for c in report["filter"]["cutoff_hz"].values())
        assert not any("cutoff unavailable" in m for m in report["messages"])
        lrad = trial.index("LRAD")
        first_seen, last_seen = (int(x) for x in np.flatnonzero(trial.valid[:, lrad])[[0, -1]])
        line = f"gap in LRAD frames {FIRST}-{FIRST + first_seen - 1} not filled: longer than the fill limit of 12 frames"
        assert f"note: {line}" in err and line in report["messages"], err
        entry = {"marker": "LRAD", "start": FIRST + last_seen + 1, "stop": FIRST + trial.n_frames,
                 "reason": "longer than the fill limit of 12 frames"}
        assert entry in report["gaps"]["unfilled"], report["gaps"]["unfilled"]


def test_too_short_a_visible_part_names_the_cutoff_option(tmp_path, capsys):
    """A 5 m volume at 7 m/s: each marker is seen for about 0.7 s, less than the 1 s a run needs
    (70 frames at the ktk rate 69.992615 Hz). One line, naming --cutoff HZ, exit code 2; with
    --cutoff 6 the trial runs, and its rate reaches report.yaml exactly."""
    paths, _, trial = _overground(tmp_path, volume=5.0, rate=69.992615)
    longest = max(int(trial.valid[:, k].sum()) for k in range(trial.n_markers))
    assert longest < 70
    assert main(["analyze", str(paths["c3d"]), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"wheelchair-ros analyze: error: too little data for the automatic residual cutoff: no marker "
                       f"has a valid run of at least 70 frames (1 s at 69.9926 Hz) after gap filling (a run must "
                       f"resolve 1 Hz); the longest is {longest} frames. Give the cutoff with --cutoff HZ"), err
    assert main(["analyze", str(paths["c3d"]), "--out", str(tmp_path / "o"), "--no-plots", "--cutoff", "6"]) == 0
    assert yaml.safe_load((tmp_path / "o" / "report.yaml").read_text())["rate_hz"] == 69.992615


def test_a_capture_volume_needs_the_overground_trial():
    with pytest.raises(AnalysisError, match="volume_length must be positive and needs overground=True"):
        synth.SynthConfig(volume_length=10.0)
