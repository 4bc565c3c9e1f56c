"""The live chain's stages and their causal offline twins (wheelchair_ros.analysis.streaming).

Each streaming stage is checked against its vectorised twin: gaps (hold/flag), unwrapping without
crossing gaps, the push state machine's events, and the whole composition (StreamingAnalyzer)
against analyze_causal to 1e-9 with identical events, at a rate that is not the shipped 120 Hz.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import markerset, synth
from wheelchair_ros.analysis.cycles import OnlineCycleDetector, detect_pushes
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.gaps import StreamingGapFiller, fill_gaps_causal
from wheelchair_ros.analysis.normalise import (RATE_FRAMES, FrameNormaliser, RateMismatchError, StreamRate,
                                               check_rate, to_z_up)
from wheelchair_ros.analysis.streaming import StreamingAnalyzer, StreamOptions, analyze_causal

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_the_rate_is_the_sources_and_a_configured_one_only_checks_it():
    r = StreamRate()
    assert r.announce(69.99) == 69.99 and r.origin == "announced by the source"
    assert check_rate(70.0, 69.99, "x") == 69.99                      # 0.014 % off: accepted
    with pytest.raises(RateMismatchError) as exc:
        StreamRate(configured=120.0).announce(69.99)
    assert "configured rate 120 Hz differs from the source's 69.99 Hz" in str(exc.value)
    timed = StreamRate()
    stamps = [round(k * 1e9 / 69.99) for k in range(RATE_FRAMES)]
    for k, s in enumerate(stamps):
        assert (timed.frame(s, 10 + k) is None) == (k < RATE_FRAMES - 1)
    assert timed.rate == pytest.approx(69.99, rel=1e-9) and "stamps" in timed.origin
    dropped = StreamRate()                                # a dropped frame: frame numbers, not counts
    for k in [0, 1, 2, 4] + list(range(5, 5 + RATE_FRAMES)):
        dropped.frame(round(k * 1e9 / 70.0), k)
    assert dropped.rate == pytest.approx(70.0, rel=1e-8)        # stamps rounded to the nanosecond


def test_jittering_stamps_are_timed_with_their_uncertainty():
    """Stamps taken on receipt (a live driver without capture times) jitter by tens of microseconds:
    the rate they give is uncertain by more than 0.1 %, so a configured rate that agrees within that
    uncertainty is the better value, and one outside it is still refused."""
    rng = np.random.default_rng(3)
    stamps = [round(k * 1e6 + rng.uniform(-40e3, 40e3)) for k in range(RATE_FRAMES)]     # 1 kHz, +-40 us
    alone = StreamRate()
    for k, st in enumerate(stamps):
        alone.frame(st, k)
    assert alone.rate == pytest.approx(1000.0, rel=0.01) and "the stamps jitter" in alone.origin
    told = StreamRate(configured=1000.0)
    for k, st in enumerate(stamps):
        told.frame(st, k)
    assert told.rate == 1000.0 and told.origin.startswith("configured")
    wrong = StreamRate(configured=1200.0)
    with pytest.raises(RateMismatchError, match="1200 Hz"):
        for k, st in enumerate(stamps):
            wrong.frame(st, k)


def test_frame_normaliser_maps_labels_and_turns_y_up_into_z_up():
    ms = markerset.load_marker_set(ROOT / "config" / "markers_yup.yaml")
    trial, _ = synth.generate(synth.SynthConfig(duration=0.1, n_gaps=0))
    labels = tuple("LACR" if x == "LTUB" else x for x in trial.labels)        # an alternative label
    norm = FrameNormaliser(labels, ms)
    assert norm.roles.label["LTUB"] == "LACR"
    y_up = np.stack([trial.positions[0, :, 0], trial.positions[0, :, 2], -trial.positions[0, :, 1]], axis=-1)
    order = np.arange(len(labels))[::-1]
    names = tuple(labels[i] for i in order) + ("EXTRA",)
    pos, ok, unknown = norm.step(names, np.vstack([y_up[order], [[0, 0, 0]]]),
                                 np.append(trial.valid[0][order], True))
    assert unknown == ("EXTRA",) and ok.all()
    assert np.allclose(pos, trial.positions[0], atol=1e-15)
    assert np.allclose(to_z_up(y_up, "y"), trial.positions[0], atol=1e-15)


@pytest.mark.parametrize("mode", ["hold", "flag"])
def test_vectorised_gap_twin_equals_the_streaming_filler(mode):
    rng = np.random.default_rng(4)
    n, m = 400, 6
    pos = rng.normal(size=(n, m, 3))
    valid = rng.random((n, m)) > 0.15
    valid[:30, 2] = False                                  # never seen before frame 30
    valid[100:130, 1] = False                              # longer than max_gap
    pos[~valid] = np.nan
    twin = fill_gaps_causal(pos, valid, mode=mode, max_gap=5)
    stream = StreamingGapFiller(m, 5, mode)
    steps = [stream.step(pos[f], valid[f]) for f in range(n)]
    for k, name in enumerate(("positions", "valid", "status")):
        assert np.array_equal(twin[k], np.stack([s[k] for s in steps]), equal_nan=True), name


def test_unwrapping_without_crossing_gaps_is_the_streams_rule():
    rng = np.random.default_rng(2)
    raw = np.angle(np.exp(1j * np.cumsum(rng.normal(0.4, 0.3, 300))))
    raw[[50, 51, 200]] = np.nan
    prev, stream = math.nan, []
    for a in raw:
        if math.isfinite(prev) and math.isfinite(a):
            a = prev + (a - prev + math.pi) % (2 * math.pi) - math.pi
        stream.append(a)
        prev = a
    assert np.allclose(a2.unwrap(raw, across_gaps=False), stream, atol=1e-12, equal_nan=True)
    assert not np.allclose(a2.unwrap(raw), stream, equal_nan=True)          # the offline rule differs


def test_push_events_offline_are_the_online_detectors():
    d = np.array([0.186, 0.186, 0.22, 0.25, 0.19, 0.187, 0.186, 0.22, 0.24, np.nan, 0.188, 0.186, 0.23, 0.25,
                  0.191, 0.186, 0.186])                     # partial push at the start, one open at the end
    pushes = detect_pushes(d, push_distance=0.186, min_push_frames=2)     # the push at 10-11 spans 2 frames
    det = OnlineCycleDetector(0.186, min_push_frames=2)
    online = [(kind, f) for t, x in enumerate(d) for kind, _, f in det.update(t, x)]
    assert pushes.events() == online
    assert pushes.open_contact == 14 and [k for k, _ in online].count("contact") == 3


def test_stream_options_from_the_shipped_params_file_and_refusals():
    opt = StreamOptions.from_params_file(ROOT / "config" / "pipeline.yaml")
    assert (opt.rate, opt.cutoff, opt.gap_mode, opt.max_gap, opt.push_distance, opt.wheel_speed) == \
        (0.0, 10.0, "hold", 12, 0.186, "eq31")
    for bad in ({"gap_mode": "spline"}, {"rate_estimate": "forward"}, {"wheel_speed": "mean"}, {"cutoff": 0.0}):
        with pytest.raises(AnalysisError):
            StreamOptions(**bad)


@pytest.mark.parametrize("rate_estimate", ["central", "backward"])
def test_streaming_analyzer_equals_the_causal_twin(rate_estimate):
    """The composition frame by frame vs the vectorised twin on a 70 Hz trial with gaps."""
    trial, _ = synth.generate(synth.SynthConfig(rate=70.0, duration=6.0, n_gaps=6, seed=8))
    ms = markerset.load_marker_set()
    opt = StreamOptions(rate_estimate=rate_estimate)
    twin = analyze_causal(trial, ms, opt)
    sa = StreamingAnalyzer(trial.labels, ms, rate=trial.rate, options=opt)
    lag = sa.kinematics.lag
    worst, events, cycles = 0.0, [], []
    for f in range(trial.n_frames):
        out = sa.step(trial.positions[f], trial.valid[f])
        p, k = out.projected, out.kinematics
        assert np.array_equal(p.valid, twin.valid[f])
        worst = max(worst, float(np.nanmax(np.abs(p.filtered - twin.filtered[f]))))
        if k.rates is not None:
            g = f - lag
            for got, want in ((k.rated, twin.kinematics.angles[g]), (k.rates, twin.kinematics.rates[g]),
                              (k.energies, twin.kinematics.energies[g])):
                assert np.array_equal(np.isnan(got), np.isnan(want))
                worst = max(worst, float(np.nanmax(np.abs(got - want), initial=0.0)))
        events += [(kind, fr) for kind, _, fr in k.events]
        cycles += [k.cycle] if k.cycle else []
    assert worst < 1e-9, worst
    assert events == list(twin.events) and len(cycles) == len(twin.cycles) > 5
    for a, b in zip(cycles, twin.cycles):
        da, db = a.as_dict(), b.as_dict()
        assert da.pop("notes") == db.pop("notes")
        assert da == pytest.approx(db, abs=1e-9, nan_ok=True)


def test_a_trial_rate_that_contradicts_the_options_is_refused():
    trial, _ = synth.generate(synth.SynthConfig(rate=70.0, duration=0.5, n_gaps=0))
    with pytest.raises(RateMismatchError, match="120 Hz differs from the source's 70 Hz"):
        analyze_causal(trial, markerset.load_marker_set(), StreamOptions(rate=120.0))


def test_prefixed_labels_give_the_same_stream_live_and_offline(tmp_path):
    """Asset-prefixed labels with ``ignore_label_prefix``: the streaming chain and its causal twin
    serve the roles from the prefixed labels and give what the bare labels give."""
    from dataclasses import replace

    trial, _ = synth.generate(synth.SynthConfig(rate=70.0, duration=4.0, seed=8))
    asset = replace(trial, labels=tuple(f"Rig:{x}" for x in trial.labels))
    (tmp_path / "ms.yaml").write_text((ROOT / "config" / "markers_thesis.yaml").read_text()
                                      .replace("ignore_label_prefix: false", "ignore_label_prefix: true"))
    ms = markerset.load_marker_set(tmp_path / "ms.yaml")
    plain = analyze_causal(trial, markerset.load_marker_set(), StreamOptions())
    twin = analyze_causal(asset, ms, StreamOptions())
    assert twin.events == plain.events and len(twin.cycles) == len(plain.cycles) > 2
    sa = StreamingAnalyzer(asset.labels, ms, rate=asset.rate, options=StreamOptions())
    events = []
    for f in range(asset.n_frames):
        events += [(kind, fr) for kind, _, fr in sa.step(asset.positions[f], asset.valid[f]).kinematics.events]
    assert events == list(plain.events)
