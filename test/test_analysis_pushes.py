"""Pushes that are pushes (issue 13): a contact needs the hand in the rim band for at least
``min_push_frames``, turning about the hub in the wheel's rolling sense; failed candidates are kept
with the reason, offline, in the causal twin and in the live stream alike, and reported in capture
frame numbers (report.yaml, pushes.png).

Independent references: hand-counted distance/angle sequences, and the synthetic generator's truth
(its recovery pass knob: the recovering wrist dips into the band, once moving back against the
rolling sense, once briefly while moving with it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from wheelchair_ros import cli
from wheelchair_ros.analysis import io, markerset, pipeline, synth
from wheelchair_ros.analysis.cycles import OnlineCycleDetector, RejectedPush, detect_pushes
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.streaming import StreamingAnalyzer, StreamOptions, analyze_causal

RIM, OUT = 0.186, 0.25
# the recovering wrist reaches the pushrim radius (depth = rim band) for 0.1 cycle at phase 0.3, moving back
BACKWARD_PASS = dict(recovery_pass_depth=0.006, recovery_pass_phase=0.3, recovery_pass_length=0.1)
# ... or only grazes the band's bottom at phase 0.7, moving forward (no flat bottom): a 1-2 frame touch
BRIEF_TOUCH = dict(recovery_pass_depth=0.005, recovery_pass_phase=0.6, recovery_pass_length=0.0)
CAUSAL_LAG = (0, 4)      # frames the causal chain's contacts trail the truth (filter lag; the node tests' bound)


def hand_counted():
    """d and phi frame by frame (see the comments), with the pushes and rejections counted by hand."""
    d, phi = np.full(36, OUT), np.zeros(36)
    d[3] = RIM                                                   # a one-frame touch: contact == release
    d[7:11], phi[7:11] = RIM, 1.0 - np.deg2rad(3.0) * np.arange(4)   # 4 frames, turning back 3 deg a frame
    d[14:19], phi[14:19] = RIM, 2.0 + np.deg2rad(2.0) * np.arange(5)  # a push: 5 frames, forward 2 deg a frame
    d[22:26], phi[22:26] = RIM, 0.5                              # 4 frames, not turning
    d[28:32], phi[28:32] = RIM, 3.1 + np.deg2rad(2.0) * np.arange(4)  # a push across the +-pi seam
    d[34:], phi[34:] = RIM, 0.0                                  # still open after 2 frames: undecided
    return d, phi


def test_hand_counted_candidates_offline_and_online():
    d, phi = hand_counted()
    found = detect_pushes(d, phi=phi, push_distance=RIM)
    assert found.contacts.tolist() == [14, 28] and found.releases.tolist() == [18, 31]
    assert found.open_contact is None and found.min_push_frames == 3
    assert found.rejected == (RejectedPush(3, 3, "too short: 1 frame (min 3)"),
                              RejectedPush(7, 10, "moves against the rolling sense (-6.0 deg over 3 frames)"),
                              RejectedPush(22, 25, "does not turn about the hub (+0.0 deg over 3 frames)"))
    assert found.message.endswith("; 3 candidate(s) rejected (1 too short, 2 not in the rolling sense)")
    assert found.rejected_message(first_frame=101) == (
        "3 push candidate(s) rejected (min_push_frames 3): frames 104-104: too short: 1 frame (min 3); "
        "frames 108-111: moves against the rolling sense (-6.0 deg over 3 frames); "
        "frames 123-126: does not turn about the hub (+0.0 deg over 3 frames)")

    det = OnlineCycleDetector(RIM)
    online = [(step, e) for step in range(len(d)) for e in det.update(step / 120.0, d[step], phi[step])]
    # confirmed at the push's 3rd frame, carrying the contact frame and its time
    assert [(step, k, f) for step, (k, _, f) in online] == [(16, "contact", 14), (19, "release", 18),
                                                            (30, "cycle", 28), (30, "contact", 28),
                                                            (32, "release", 31)]
    assert online[0][1][1] == 14 / 120.0 and online[1][1][1] == 18 / 120.0
    assert [(k, f) for _, (k, _, f) in online] == found.events()
    assert tuple(det.rejected) == found.rejected

    back = detect_pushes(d, phi=phi, push_distance=RIM, rolling_sense=-1)   # a wheel rolling the other way
    assert back.contacts.tolist() == [7]
    assert [r.reason for r in back.rejected if r.first in (14, 28)] == [
        "moves against the rolling sense (+4.0 deg over 3 frames)"] * 2
    # a longer minimum: the 4-frame visits become too short; the 5-frame push stays
    five = detect_pushes(d, phi=phi, push_distance=RIM, min_push_frames=5)
    assert five.contacts.tolist() == [14] and [r.reason for r in five.rejected][1:] == \
        ["too short: 4 frames (min 5)"] * 3


def test_min_push_frames_and_rolling_sense_are_checked_everywhere(tmp_path, capsys):
    for bad in (1, 0, 2.5, True):
        with pytest.raises(AnalysisError, match=r"min_push_frames must be a whole number >= 2 \(a push spans"):
            detect_pushes(np.full(5, RIM), min_push_frames=bad)
        with pytest.raises(AnalysisError, match="min_push_frames must be a whole number >= 2"):
            StreamOptions(min_push_frames=bad)
    with pytest.raises(AnalysisError, match="min_push_frames must be a whole number >= 2"):
        OnlineCycleDetector(RIM, min_push_frames=1)
    with pytest.raises(AnalysisError, match=r"rolling_sense must be \+1 or -1"):
        detect_pushes(np.full(5, RIM), rolling_sense=0)
    params = tmp_path / "p.yaml"
    params.write_text("/**/kinematics:\n  ros__parameters:\n    min_push_frames: 5\n")
    assert StreamOptions.from_params_file(params).min_push_frames == 5
    with pytest.raises(SystemExit) as stop:
        cli.main(["analyze", "x.csv", "--min-push-frames", "1"])
    assert stop.value.code == 2
    assert "argument --min-push-frames: '1' must be at least 2" in capsys.readouterr().err


def within(frames, spans, slack):
    """Every frame lies in one of the (first, last) spans widened by ``slack`` = (before, after)."""
    return all(any(a - slack[0] <= f <= b + slack[1] for a, b in spans) for f in frames)


@pytest.fixture(scope="module")
def backward_pass():
    return synth.generate(synth.SynthConfig(duration=4.0, **BACKWARD_PASS))


def test_a_recovery_pass_against_the_rolling_sense_is_rejected(backward_pass):
    """Measured on seed 1: the truth's passes last 8-9 frames in the band, the filtered ones 7-8;
    the hand turns back 8-10 deg over their first 3 frames. Without the sense test each was a push
    (twice the pushes, half the cycle time)."""
    trial, truth = backward_pass
    ms = markerset.load_marker_set()
    assert len(truth.recovery_passes) == len(truth.contacts) == 8
    offline = pipeline.analyze(trial, ms, pipeline.AnalysisOptions(push_distance=RIM))
    causal = analyze_causal(trial, ms)
    for res, lag in ((offline, (-1, 1)), (causal, CAUSAL_LAG)):     # offline: within a frame, as the clean trial
        p = res.pushes
        off = p.contacts - truth.contacts
        assert len(p.contacts) == len(truth.contacts) and lag[0] <= off.min() and off.max() <= lag[1]
        assert len(res.cycles) == len(truth.contacts) - 1
        assert len(p.rejected) == len(truth.recovery_passes)
        assert all(r.reason.startswith("moves against the rolling sense (-") for r in p.rejected)
        assert within([r.first for r in p.rejected], truth.recovery_passes, (-lag[0], lag[1]))
        assert res.messages[-1].startswith(f"{len(p.rejected)} push candidate(s) rejected (min_push_frames 3): "
                                           f"frames {p.rejected[0].first + 1}-")

    sa = StreamingAnalyzer(trial.labels, ms, rate=trial.rate)          # the live stages frame by frame
    events = [(k, f) for i in range(trial.n_frames) for k, _, f in
              sa.step(trial.positions[i], trial.valid[i]).kinematics.events]
    assert events == list(causal.events)
    assert tuple(sa.kinematics.detector.rejected) == causal.pushes.rejected


def test_a_brief_touch_is_too_short():
    """The wrist grazes the band while moving forward. Measured on seed 1 (4 s): 2 frames in the band
    on the truth's exact path, 1-2 after the zero-lag filter (all 8 rejected; 20 of 20 in 10 s);
    the causal filter keeps these touches out of the band (no candidate; it rounds the 0.13 m dip).
    Without the duration test each touch was a push."""
    trial, truth = synth.generate(synth.SynthConfig(duration=4.0, **BRIEF_TOUCH))
    ms = markerset.load_marker_set()
    assert len(truth.recovery_passes) == len(truth.contacts) == 8
    d = np.linalg.norm(truth.wrist - truth.hub, axis=1)           # the exact path: no noise, no filter
    exact = detect_pushes(d, phi=np.arctan2(*(truth.wrist - truth.hub).T[::-1]), push_distance=RIM,
                          tolerance=truth.config.rim_band)
    assert np.array_equal(exact.contacts, truth.contacts)
    assert [[r.first, r.last] for r in exact.rejected] == truth.recovery_passes.tolist()
    assert {r.reason for r in exact.rejected} == {"too short: 2 frames (min 3)"}
    offline = pipeline.analyze(trial, ms, pipeline.AnalysisOptions(push_distance=RIM)).pushes
    assert np.abs(offline.contacts - truth.contacts).max() <= 1
    assert len(offline.rejected) == 8 and within([r.first for r in offline.rejected], truth.recovery_passes, (1, 1))
    assert {r.reason for r in offline.rejected} <= {"too short: 1 frame (min 3)", "too short: 2 frames (min 3)"}
    causal = analyze_causal(trial, ms).pushes
    off = causal.contacts - truth.contacts
    assert len(causal.contacts) == len(truth.contacts) and CAUSAL_LAG[0] <= off.min() and off.max() <= CAUSAL_LAG[1]
    assert all(r.reason.startswith("too short") for r in causal.rejected)


def test_the_clean_trial_rejects_nothing():
    trial, truth = synth.generate()
    ms = markerset.load_marker_set()
    for res in (pipeline.analyze(trial, ms), analyze_causal(trial, ms)):
        assert res.pushes.rejected == () and len(res.cycles) == 20 == len(truth.contacts) - 1
        assert not any("rejected" in m for m in res.messages)
    assert truth.recovery_passes.shape == (0, 2)


def test_a_longer_minimum_keeps_live_and_offline_equal(backward_pass):
    """min_push_frames 5: contacts come 4 frames late live; the cycles (rows kept from the contact
    frame) still equal the causal twin's. Pushes last 6-7 frames at 120 Hz, so none is lost."""
    trial, truth = backward_pass
    ms = markerset.load_marker_set()
    opt = StreamOptions(min_push_frames=5)
    twin = analyze_causal(trial, ms, opt)
    sa = StreamingAnalyzer(trial.labels, ms, rate=trial.rate, options=opt)
    events, cycles = [], []
    for i in range(trial.n_frames):
        k = sa.step(trial.positions[i], trial.valid[i]).kinematics
        events += [(kind, f, k.step - f) for kind, _, f in k.events]
        cycles += [k.cycle] if k.cycle else []
    assert [(kind, f) for kind, f, _ in events] == list(twin.events)
    assert {late for kind, _, late in events if kind != "release"} == {4}
    assert len(twin.pushes.contacts) == len(truth.contacts) and len(cycles) == len(twin.cycles) == 7
    for a, b in zip(cycles, twin.cycles):
        da, db = a.as_dict(), b.as_dict()
        assert da.pop("notes") == db.pop("notes")
        assert da == pytest.approx(db, abs=1e-9, nan_ok=True)


def test_report_and_plot_list_the_rejected_in_capture_frames(tmp_path, backward_pass):
    """``analyze --min-push-frames`` reaches the chain; report.yaml lists the rejected candidates in
    capture frame numbers; pushes.png draws them (write_plots adds it: test_analysis_cli)."""
    from wheelchair_ros.analysis.report.plots import plot_pushes

    trial, truth = backward_pass
    paths = synth.save(trial, truth, tmp_path / "s")
    out = tmp_path / "a"
    assert cli.main(["analyze", str(paths["csv"]), "--out", str(out), "--push-distance", str(RIM),
                     "--min-push-frames", "4", "--no-plots"]) == 0
    push = yaml.safe_load((out / "report.yaml").read_text())["push_detection"]
    ms = markerset.load_marker_set()
    read = io.read_trial(paths["csv"], up_axis=ms.up_axis)
    result = pipeline.analyze(read, ms, pipeline.AnalysisOptions(push_distance=RIM, min_push_frames=4))
    want = result.pushes
    assert push["min_push_frames"] == 4 and len(push["rejected"]) == len(want.rejected) == 8
    assert read.first_frame == 1 and [(r["first_frame"], r["last_frame"], r["reason"]) for r in push["rejected"]] == \
        [(r.first + 1, r.last + 1, r.reason) for r in want.rejected]
    assert all(r.reason.endswith("over 4 frames)") for r in want.rejected)
    assert math.isclose(push["threshold_m"], RIM + 0.006)
    assert plot_pushes(result, tmp_path / "pushes.png").stat().st_size > 10_000
