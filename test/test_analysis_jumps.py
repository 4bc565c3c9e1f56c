"""Marker jumps and label swaps (issue 13, item 3): the rule at its bound on hand-built tracks, its
silence on clean trials, the synthetic hub swap and spike found and cut, nothing filled across the
swap (offline spline/rigid, causal twin, streaming), the spurious push gone, live equal to the twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from wheelchair_ros.analysis import gaps, io, jumps, markerset, pipeline, synth
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.streaming import StreamingAnalyzer, StreamOptions, analyze_causal
from wheelchair_ros.analysis.trial import Trial

ROOT = Path(__file__).resolve().parents[1]
RULE_OFF = jumps.JumpOptions(max_marker_speed=1e9)     # the rule cannot fire: what today's main does


def _track(xs: list[float], valid: np.ndarray | None = None, rate: float = 100.0) -> Trial:
    pos = np.zeros((len(xs), 1, 3))
    pos[:, 0, 0] = xs
    return Trial(labels=("A",), rate=rate, positions=pos,
                 valid=np.ones((len(xs), 1), bool) if valid is None else valid, first_frame=1)


def test_the_jump_rule_at_its_bound_after_gaps_and_for_a_new_track():
    """At 100 Hz the bound is 15 m/s * 10 ms + 10 mm = 160 mm a frame (plus 150 mm per extra frame
    elapsed). Steps are built 1 mm either side of it."""
    x = [0.0] * 10 + [0.159] * 10                       # frame 10: 159 mm, accepted
    x += [0.159 + 0.161, 0.159] + [0.159] * 8           # frame 20: 161 mm for one frame, then back
    x += [0.159] * 3 + [0.159 + 0.611, 0.159 + 0.60, 0.159] + [0.159] * 4   # 30-32 missing; 33: 611 > 610 mm
    x += [0.159] * 3 + [0.159 + 0.609] * 17             # 40-42 missing; 43: 609 < 610 mm, accepted
    x += [0.768 + 1.0] * 20                             # 60 on: moved for good
    valid = np.ones((len(x), 1), bool)
    valid[[30, 31, 32, 40, 41, 42], 0] = False
    rep = jumps.find_jumps(_track(x, valid), options=jumps.JumpOptions(new_track_frames=10))
    assert rep.swaps == ()
    got = [(c.first, c.last, c.ended, c.resumed) for c in rep.jumps]
    # 34 stays cut: 600 mm from the last accepted sample is within the bound, but it is 11 mm from
    # the cut one (still on the track it jumped onto); 35 comes back. 60-69 never come back.
    assert got == [(20, 20, "returned", 21), (33, 34, "returned", 35), (60, 69, "new track", 70)]
    assert [c.step for c in rep.jumps] == pytest.approx([0.161, 0.611, 1.0], abs=1e-12)
    assert np.flatnonzero(rep.cut[:, 0]).tolist() == [20, 33, 34] + list(range(60, 70))
    assert not rep.no_fill.any()
    assert rep.messages[2] == ("A frames 61-70: jumped 1000 mm; cut out and treated as a gap; did not come back "
                               "within the limit: a new track starts at frame 71")       # capture frames


def test_a_cut_sample_on_another_markers_track_is_a_swap():
    pos = np.zeros((40, 3, 3))
    pos[:, 1, 0] = 0.5                                  # B half a metre from A
    pos[:, 2, 1] = 2.0                                  # C far away
    pos[10:15, 0] = pos[10:15, 1] + 0.004               # A reports B's track (4 mm off) for 5 frames
    pos[25, 0, 2] = 0.8                                 # and jumps into empty space once
    rep = jumps.find_jumps(Trial(labels=("A", "B", "C"), rate=120.0, positions=pos, valid=np.ones((40, 3), bool)))
    (swap,), (jump,) = rep.swaps, rep.jumps
    assert (swap.marker, swap.other, swap.first, swap.last, swap.resumed) == ("A", "B", 10, 14, 15)
    assert (jump.marker, jump.other, jump.first, jump.last) == ("A", None, 25, 25)
    assert np.flatnonzero(rep.no_fill[:, 0]).tolist() == list(range(10, 15)) and not rep.no_fill[:, 1:].any()


def test_the_compiled_common_frame_check_is_the_numpy_rule():
    """accept_common against the rule written in numpy, on steps spread across the bound."""
    rng = np.random.default_rng(3)
    per_frame, floor = 0.125, 0.01
    for _ in range(300):
        last = rng.normal(size=(6, 3))
        last_frame = rng.integers(-1, 5, size=6)
        frame = 5
        bound = per_frame * (frame - last_frame) + floor
        step = rng.normal(size=(6, 3))
        x = last + step / np.linalg.norm(step, axis=1)[:, None] * (bound * rng.uniform(0.9, 1.02, 6))[:, None]
        x[rng.random(6) < 0.1, 1] = np.nan
        valid = rng.random(6) > 0.1
        ok_np = valid & np.isfinite(x).all(axis=1)
        common = not (ok_np & (last_frame >= 0) & (np.linalg.norm(x - last, axis=1) > bound)).any()
        new_last, new_frame, ok = last.copy(), last_frame.copy(), np.empty(6, bool)
        assert jumps.accept_common(x, valid, new_last, new_frame, frame, per_frame, floor, ok) == common
        if common:
            assert np.array_equal(ok, ok_np)
            assert np.array_equal(new_last, np.where(ok_np[:, None], x, last))
            assert np.array_equal(new_frame, np.where(ok_np, frame, last_frame))
        else:
            assert np.array_equal(new_last, last) and np.array_equal(new_frame, last_frame)


def test_options_are_checked():
    with pytest.raises(AnalysisError, match="max_marker_speed must be positive"):
        jumps.JumpOptions(max_marker_speed=0.0)


def test_the_rule_is_silent_on_clean_trials():
    """The default synthetic trial (noise, skin artefact, occlusion gaps; its rim marker moves at
    5.4 m/s), the same at 70 Hz, and the Kinetics Toolkit racing trial (fastest marker 7.2 m/s)."""
    for trial in (synth.generate()[0], synth.generate(synth.SynthConfig(rate=70.0, duration=4.0, seed=8))[0],
                  io.read_trial(ROOT / "test" / "data" / "ktk" / "kinematics_racing_propulsion.c3d", up_axis="y")):
        rep = jumps.find_jumps(trial)
        assert (rep.jumps, rep.swaps, rep.cut.any()) == ((), (), False), rep.messages


@pytest.fixture(scope="module")
def swapped():
    return synth.label_swap()


def test_the_synthetic_swap_and_spike_are_found(swapped):
    clean, bad, _, where = swapped
    assert jumps.find_jumps(clean).cut.sum() == 0
    rep = jumps.find_jumps(bad)
    k = bad.labels.index(where.spike_marker)
    assert [(c.marker, c.other, c.first, c.last, c.ended) for c in rep.swaps] == [
        ("LHUB", "RHUB", where.swap_start, where.swap_stop - 1, "returned"),
        ("RHUB", "LHUB", where.swap_start, where.swap_stop - 1, "returned")]
    assert rep.swaps[0].resumed == where.gap_stop            # LHUB comes back after its gap
    (jump,) = rep.jumps
    step = np.linalg.norm(bad.positions[where.spike_frame, k] - bad.positions[where.spike_frame - 1, k])
    assert (jump.marker, jump.first, jump.last) == (where.spike_marker, where.spike_frame, where.spike_frame)
    assert jump.step == pytest.approx(step, abs=1e-12) and step > 0.6      # 630 mm up, less the wrist's own motion
    hub = bad.labels.index("LHUB")
    hub_step = np.linalg.norm(bad.positions[where.swap_start, hub] - bad.positions[where.swap_start - 1, hub])
    assert rep.swaps[0].step == pytest.approx(hub_step, abs=1e-12) and 0.45 < hub_step < 0.51   # 480 mm apart
    f = bad.first_frame
    assert rep.messages[0].startswith(f"LHUB frames {where.swap_start + f}-{where.swap_stop - 1 + f}: carried "
                                      f"RHUB's track (label swap), step {1000 * hub_step:.0f} mm")
    d = rep.as_dict()
    assert d["swaps"][0] == {"marker": "LHUB", "first_frame": where.swap_start + f,
                             "last_frame": where.swap_stop - 1 + f, "step_mm": round(1000 * hub_step, 1),
                             "carried": "RHUB", "ended": "returned", "resumed_frame": where.gap_stop + f}
    assert d["jumps"][0]["first_frame"] == where.spike_frame + f and "carried" not in d["jumps"][0]
    assert rep.no_fill[:, hub].sum() == where.gap_stop - where.swap_start   # the swap and the gap it runs into


def test_nothing_is_filled_across_the_swap_offline(swapped):
    _, bad, _, where = swapped
    segs = {"forearm": ("LLEP", "LMEP", "LRAD", "LULN")}
    rep = jumps.find_jumps(bad)
    filled, report = gaps.fill_gaps(rep.cut_out(bad), segments=segs, no_fill=rep.no_fill)
    open_ = {g.marker: (g.start, g.stop, why) for g, why in report.unfilled}
    assert open_["LHUB"][:2] == (where.swap_start, where.gap_stop) and "label swap" in open_["LHUB"][2]
    assert open_["RHUB"][:2] == (where.swap_start, where.swap_stop)
    hub = bad.labels.index("LHUB")
    assert not filled.valid[where.swap_start:where.gap_stop, hub].any()
    assert gaps.Fill(where.spike_marker, where.spike_frame, where.spike_frame + 1, "rigid-body") in report.fills
    # without the rule (today's main) the spline joins RHUB's track to LHUB's across the gap: a
    # sweep that passes more than 100 mm from where the hub is
    fabricated, old = gaps.fill_gaps(bad, segments=segs)
    assert gaps.Fill("LHUB", where.swap_stop, where.gap_stop, "cubic-spline") in old.fills
    sweep = fabricated.positions[where.swap_stop:where.gap_stop, hub] - bad.positions[where.gap_stop, hub]
    assert np.linalg.norm(sweep, axis=1).max() > 0.1


@pytest.mark.parametrize("mode", ["hold", "bridge"])
def test_the_causal_fillers_leave_a_swap_missing(swapped, mode):
    _, bad, _, where = swapped
    rep = jumps.find_jumps(bad)
    segs = [[bad.labels.index(x) for x in ("LLEP", "LMEP", "LRAD", "LULN", "LTUB")]]
    valid = bad.valid & ~rep.cut
    twin = gaps.fill_gaps_causal(bad.positions, valid, mode=mode, max_gap=12, segments=segs, no_fill=rep.no_fill)
    stream = gaps.StreamingGapFiller(bad.n_markers, 12, mode, segs)
    steps = [stream.step(bad.positions[f], valid[f], rep.no_fill[f]) for f in range(bad.n_frames)]
    for k, name in enumerate(("positions", "valid", "status")):
        assert np.array_equal(twin[k], np.stack([s[k] for s in steps]), equal_nan=True), name
    status, (left, right) = twin[2], (bad.labels.index("LHUB"), bad.labels.index("RHUB"))
    assert (status[where.swap_start:where.gap_stop, left] == gaps.MISSING).all()
    assert (status[where.swap_start:where.swap_stop, right] == gaps.MISSING).all()
    assert status[where.spike_frame, bad.labels.index(where.spike_marker)] == \
        (gaps.HELD if mode == "hold" else gaps.BRIDGED)            # a jump is an ordinary gap


def test_the_spurious_push_is_gone_offline_and_causal(swapped, tmp_path):
    """Offline at a fixed cutoff (the automatic one of a marker with an unfilled gap is item 4's),
    and the causal twin: the corrupted trial gives the clean trial's pushes and cycles; with the rule
    off, the swap adds one push (22 instead of 21)."""
    from wheelchair_ros.analysis.report.tables import write_tables

    clean, bad, _, where = swapped
    ms = markerset.load_marker_set()
    opt = pipeline.AnalysisOptions(cutoff=10.0)
    a, b = pipeline.analyze(clean, ms, opt), pipeline.analyze(bad, ms, opt)
    off = pipeline.analyze(bad, ms, pipeline.AnalysisOptions(cutoff=10.0, jumps=RULE_OFF))
    assert len(a.pushes.contacts) == 21 and len(off.pushes.contacts) == 22
    assert np.array_equal(a.pushes.contacts, b.pushes.contacts) and np.array_equal(a.pushes.releases, b.pushes.releases)
    frames = lambda r: [(c.contact_frame, c.release_frame, c.next_contact_frame) for c in r.cycles]  # noqa: E731
    assert frames(a) == frames(b) and len(a.cycles) == 20
    for ca, cb in zip(a.cycles, b.cycles):
        # measured worst 2.1e-6 m and 6.1e-3 deg (the hub near its 14 open frames, the spike's rigid fill)
        assert abs(ca.hub_distance - cb.hub_distance) < 1e-5
        assert np.rad2deg(abs(ca.wheel_contact_angle - cb.wheel_contact_angle)) < 0.02
    assert b.jumps.messages[0] in b.messages
    ca, cb, coff = analyze_causal(clean, ms), analyze_causal(bad, ms), analyze_causal(bad, ms, StreamOptions(jumps=RULE_OFF))
    assert ca.events == cb.events and len(coff.pushes.contacts) == len(ca.pushes.contacts) + 1
    assert cb.jumps.swaps == b.jumps.swaps and set(cb.jumps.messages) <= set(cb.messages)
    report = yaml.safe_load(write_tables(b, tmp_path)["report"].read_text())
    section = report["jumps_and_swaps"]
    assert [s["marker"] for s in section["swaps"]] == ["LHUB", "RHUB"] and len(section["jumps"]) == 1
    assert section["swaps"][0]["first_frame"] == where.swap_start + bad.first_frame


def test_the_stream_cuts_what_the_causal_twin_cuts():
    """StreamingAnalyzer frame by frame (fast path on) against analyze_causal on a swapped 70 Hz trial."""
    _, bad, _, where = synth.label_swap(synth.SynthConfig(rate=70.0, duration=6.0, seed=8), swap_start=200,
                                        spike_frame=300)
    ms = markerset.load_marker_set()
    twin = analyze_causal(bad, ms)
    assert len(twin.jumps.swaps) == 2 and len(twin.jumps.jumps) == 1
    sa = StreamingAnalyzer(bad.labels, ms, rate=bad.rate)
    worst, events = 0.0, []
    for f in range(bad.n_frames):
        out = sa.step(bad.positions[f], bad.valid[f])
        assert np.array_equal(out.projected.valid, twin.valid[f])
        worst = max(worst, float(np.nanmax(np.abs(out.projected.filtered - twin.filtered[f]))))
        events += [(kind, fr) for kind, _, fr in out.kinematics.events]
    assert worst < 1e-9, worst
    assert events == list(twin.events) and len(twin.cycles) > 5
    order = lambda cuts: sorted(cuts, key=lambda c: (c.first, c.marker))     # noqa: E731
    assert order(sa.projection.jumps.cuts) == order(twin.jumps.jumps + twin.jumps.swaps)
