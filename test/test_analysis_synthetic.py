"""Acceptance on synthetic trials with known truth (issue 5, 'what must be shown').

Noise 1 mm RMS per coordinate; skin artefact of 1 mm amplitude per coordinate on every body marker
(a smooth sinusoid at the cycle frequency, random phase per marker and axis); 6 short occlusions;
plane tilted 4 deg (roll) and 3 deg (yaw); wheels cambered 10 deg.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import cycles, filters, markerset, pipeline, streaming, synth
from wheelchair_ros.analysis.energies import BodyParameters

NOISE = 0.001
SKIN = 0.001


@pytest.fixture(scope="module")
def case():
    cfg = synth.SynthConfig(noise=NOISE, skin_artefact=SKIN, seed=3)
    trial, truth = synth.generate(cfg)
    result = pipeline.analyze(trial, markerset.load_marker_set())
    return trial, truth, result


def rms_deg(a, b, edge=5):
    err = (a - b)[edge:len(a) - edge]
    return float(np.rad2deg(np.sqrt(np.mean(err ** 2))))


@pytest.mark.timeout(120)
def test_horizon_angles_within_half_a_degree(case):
    _, truth, res = case
    assert rms_deg(res.angles["theta_up"], truth.theta_up) < 0.5
    assert rms_deg(res.angles["theta_fore"], truth.theta_fore) < 0.5
    wheel = a2.wheel_contact_angle(truth.wrist, truth.hub)
    assert rms_deg(res.angles["wheel_contact_angle"], wheel) < 0.5


@pytest.mark.timeout(120)
def test_joint_angles_within_one_degree(case):
    _, truth, res = case
    elbow = a2.elbow_angle(truth.shoulder, truth.elbow, truth.wrist)
    shoulder = a2.shoulder_angle(truth.shoulder, truth.elbow, truth.l5)
    assert rms_deg(res.angles["elbow_angle"], elbow) < 1.0
    assert rms_deg(res.angles["shoulder_angle"], shoulder) < 1.0
    # 3D Grood-Suntay elbow flexion: 0 = straight, so 2D elbow = 180 deg - flexion
    assert rms_deg(np.pi - res.joint3d["elbow"].flexion, elbow) < 1.0
    # docs/modelling-choices.md#joint-angle-form: elbow = 180 - (theta_up - theta_fore) in the planar model
    assert rms_deg(elbow, np.pi - (truth.theta_up - truth.theta_fore), 0) < 1e-9
    # pushrim contact angle alpha_wh (Eq. 5.4)
    alpha = a2.pushrim_contact_angle(truth.elbow, truth.wrist, truth.hub)
    assert rms_deg(res.angles["pushrim_contact_angle"], alpha) < 1.0


def _per_cycle_rms_fraction(est, tru, contacts):
    worst = 0.0
    for a, b in zip(contacts[:-1], contacts[1:]):
        worst = max(worst, np.sqrt(np.mean((est[a:b] - tru[a:b]) ** 2)) / np.max(np.abs(tru[a:b])))
    return worst


@pytest.mark.timeout(120)
def test_segment_energies_within_two_percent_of_cycle_peak(case):
    _, truth, res = case
    true = synth.true_arm_energies(truth)
    c = truth.contacts
    for model in ("2d", "3d_point"):
        seg = res.energies[model].segments
        for name in ("upper_arm", "forearm"):
            tru = true[f"{name}_potential"] + true[f"{name}_kinetic"]
            assert _per_cycle_rms_fraction(seg[name].total, tru, c) < 0.02, (model, name)
        assert _per_cycle_rms_fraction(seg["wheel"].total - seg["wheel"].potential,
                                       true["wheel_kinetic"], c) < 0.02
    # frustum: translational part at the frustum centre of mass plus rotation about it
    from wheelchair_ros.model.frustum import frustum_inertia
    prm = pipeline.AnalysisOptions().params
    seg = res.energies["3d_frustum"].segments
    for name, sp in (("upper_arm", prm.upper_arm), ("forearm", prm.forearm)):
        f = frustum_inertia(sp.mass, sp.length, sp.proximal_radius, sp.distal_radius).com_fraction
        j = truth.joint_centres_3d
        prox, dist = (j["Lshoulder"], j["Lelbow"]) if name == "upper_arm" else (j["Lelbow"], j["Lwrist"])
        com = prox + f * (dist - prox)
        # closed-form centre-of-mass velocity of the planar chain
        e_up = np.stack([-np.sin(truth.theta_up), np.cos(truth.theta_up)], 1) * truth.omega_up[:, None]
        e_fo = np.stack([-np.sin(truth.theta_fore), np.cos(truth.theta_fore)], 1) * truth.omega_fore[:, None]
        if name == "upper_arm":
            vel = f * sp.length * e_up
        else:
            vel = prm.upper_arm.length * e_up + f * sp.length * e_fo
        tru = (sp.mass * prm.g * com[:, 2] + 0.5 * sp.mass * np.sum(vel ** 2, 1) + true[f"{name}_rotational"])
        assert _per_cycle_rms_fraction(seg[name].total, tru, c) < 0.02, name
        assert _per_cycle_rms_fraction(seg[name].rotational, true[f"{name}_rotational"], c) < 0.05, name


def test_truth_events_come_from_the_generated_motion():
    """The truth's contact and release instants are where the generated wrist path crosses the
    rim band (pushrim radius + rim_band), found from the motion itself, not by the detector; the
    frames are the first frame at or after contact and the last at or before release."""
    cfg = synth.SynthConfig(duration=3.0, n_gaps=0, noise=0.0, skin_artefact=0.0)
    trial, truth = synth.generate(cfg)
    assert len(truth.contacts) == len(truth.releases) == 6
    d = np.linalg.norm(truth.wrist - truth.hub, axis=1)
    band = cfg.pushrim_radius + cfg.rim_band
    for tc, tr, c, r in zip(truth.contact_times, truth.release_times, truth.contacts, truth.releases):
        assert c - 1 < tc * cfg.rate <= c and r <= tr * cfg.rate < r + 1
        assert np.all(d[c:r + 1] <= band) and d[c - 1] > band and d[r + 1] > band
    # the generator's cycle: one push per cycle_time, all of the same length
    assert np.allclose(np.diff(truth.contact_times), cfg.cycle_time, atol=1e-9)
    assert np.ptp(truth.release_times - truth.contact_times) < 1e-9


def test_detector_on_the_exact_distance_finds_the_generated_events():
    """Noise-free wrist-hub distance, true pushrim radius: the detector's contacts are the truth's
    frames.  Its release is the last frame before the distance leaves band + hysteresis, which the
    wrist does 0.49 frames after leaving the band: so releases are the truth's or one frame later
    (measured 13 and 8 of 21), and exactly the truth of a generator whose band includes the
    hysteresis."""
    cfg = synth.SynthConfig(noise=0.0, skin_artefact=0.0, n_gaps=0)
    _, truth = synth.generate(cfg)
    d = np.linalg.norm(truth.wrist - truth.hub, axis=1)
    found = cycles.detect_pushes(d, push_distance=cfg.pushrim_radius, tolerance=cfg.rim_band)
    assert len(found.contacts) == len(truth.contacts) == 21
    assert np.array_equal(found.contacts, truth.contacts)
    assert set((found.releases - truth.releases).tolist()) == {0, 1}
    _, wide = synth.generate(replace(cfg, rim_band=cfg.rim_band + cycles.DEFAULT_HYSTERESIS))
    assert np.array_equal(found.releases, wide.releases)


@pytest.mark.timeout(120)
def test_every_push_detected_within_one_frame(case):
    """From the noisy markers (filtered, projected, push distance estimated from the data) against the
    generator's truth: measured contacts -1..0 frames, releases 0..+1 frames (seed 3)."""
    _, truth, res = case
    assert len(res.pushes.contacts) == len(truth.contacts) >= 19
    print(f"\ncontacts off by {sorted(set((res.pushes.contacts - truth.contacts).tolist()))} frames, "
          f"releases by {sorted(set((res.pushes.releases - truth.releases).tolist()))}")
    assert np.max(np.abs(res.pushes.contacts - truth.contacts)) <= 1
    assert np.max(np.abs(res.pushes.releases - truth.releases)) <= 1
    assert len(res.cycles) == len(truth.contacts) - 1
    assert res.success and res.message.startswith(f"{len(res.cycles)} cycle(s)")
    assert res.pushes.message.startswith(f"{len(res.pushes.contacts)} push(es) detected")
    cp = res.cycles[3]
    assert cp.cycle_time == pytest.approx(synth.SynthConfig().cycle_time, abs=1.5 / 120)
    assert cp.hub_distance == pytest.approx(0.490, abs=0.003)
    assert np.rad2deg(cp.hub_angle) == pytest.approx(-41.971, abs=0.5)
    assert cp.wheel_speed == pytest.approx(synth.SynthConfig().wheel_speed, rel=0.01)


@pytest.mark.timeout(120)
def test_residual_cutoff_between_highest_frequency_and_twice(case):
    trial, truth, res = case
    moving = [trial.labels.index(x) for x in ("LLEP", "LMEP", "LRAD", "LULN", "LMET1",
                                               "RLEP", "RMEP", "RRAD", "RULN", "RMET1")]
    # axes in the plane of motion: lab x and z (the plane is tilted only a few degrees)
    cut = res.cutoff_evidence.cutoff[moving][:, [0, 2]]
    assert np.all(cut >= truth.highest_frequency), cut
    assert np.all(cut <= 2 * truth.highest_frequency), cut
    ev = res.cutoff_evidence
    assert ev.residual.shape == (len(ev.cutoffs), trial.n_markers, 3)


@pytest.mark.timeout(120)
def test_online_detector_reproduces_offline_events(case):
    _, truth, res = case
    d_w, d_h = res.points2d["wrist"], res.points2d["hub"]
    det = cycles.OnlineCycleDetector(res.pushes.push_distance)
    events = [e for f in range(len(d_w)) for e in det.step(f / 120.0, d_w[f], d_h[f])]
    contacts = [f for k, _, f in events if k == "contact"]
    releases = [f for k, _, f in events if k == "release"]
    assert contacts[:len(res.pushes.contacts)] == res.pushes.contacts.tolist()
    assert releases == res.pushes.releases.tolist()


@pytest.mark.timeout(120)
def test_streaming_analyzer_matches_causal_offline_chain():
    cfg = synth.SynthConfig(duration=3.0, n_gaps=0, seed=5)
    trial, truth = synth.generate(cfg)
    ms = markerset.load_marker_set()
    cutoff = 10.0
    sa = streaming.StreamingAnalyzer(trial.labels, ms, rate=trial.rate,
                                     options=streaming.StreamOptions(cutoff=cutoff, push_distance=cfg.pushrim_radius))
    out = [sa.step(trial.positions[f], trial.valid[f]) for f in range(trial.n_frames)]
    stream = np.stack([f.projected.filtered for f in out])
    frames = [f.kinematics for f in out]
    offline = filters.filter_causal(trial.positions, trial.rate, cutoff)
    assert np.max(np.abs(stream - offline)) < 1e-9
    # the causal chain lags the zero-lag one by about the filter's group delay
    contacts = [f for fr in frames for k, _, f in fr.events if k == "contact"]
    lag = np.array(contacts) - truth.contacts[:len(contacts)]
    assert np.all((lag >= 0) & (lag <= 4)), lag
    cyc = [fr.cycle for fr in frames if fr.cycle is not None]
    assert len(cyc) == len(contacts) - 1
    assert cyc[0].cycle_time == pytest.approx(cfg.cycle_time, abs=1.5 / 120)
    # angles of the stream equal those of the causal offline positions
    from wheelchair_ros.analysis.sagittal import planar, sagittal_plane
    p = lambda x: offline[:, trial.labels.index(x)]
    plane = sagittal_plane(p("LTUB"), p("RTUB"), p("C7"), p("L5"))
    elbow = planar(0.5 * (p("LLEP") + p("LMEP")), plane)
    th_off = a2.horizon_angle(planar(p("LTUB"), plane), elbow)
    th = np.array([fr.angles[0] for fr in frames])
    assert np.max(np.abs(np.unwrap(th) - np.unwrap(th_off))) < 1e-9
    assert frames[5].energies is not None and frames[1].energies is None


@pytest.mark.timeout(120)
def test_trial_without_rim_markers_still_gives_angles_and_cycles():
    trial, truth = synth.generate(synth.SynthConfig(duration=3.0, seed=7))
    keep = [x for x in trial.labels if not x.endswith("RIM")]
    res = pipeline.analyze(trial.select(keep), markerset.load_marker_set(), pipeline.AnalysisOptions(cutoff=10.0))
    assert "wheel" not in res.energies["2d"].segments
    assert res.energies["2d"].unavailable["wheel"] == "needs LRIM (LRIM: none of its labels (LRIM, LWHL) is in the trial)"
    assert any("LRIM not served" in m and "wheel angle" in m for m in res.messages)
    assert len(res.cycles) >= 4 and np.isnan(res.cycles[0].wheel_speed)
    assert rms_deg(res.angles["theta_up"], truth.theta_up) < 0.5


@pytest.mark.timeout(120)
def test_nan_burst_longer_than_fill_limit_is_reported_not_invented():
    trial, _ = synth.generate(synth.SynthConfig(duration=3.0, n_gaps=0, long_gap=40, seed=2))
    res = pipeline.analyze(trial, markerset.load_marker_set(), pipeline.AnalysisOptions(cutoff=10.0, max_gap=12))
    (gap, why), = res.gaps.unfilled
    assert (gap.marker, gap.length) == ("LMET1", 40) and "fill limit" in why
    k = trial.labels.index("LMET1")
    assert np.all(np.isnan(res.filtered[gap.start:gap.stop, k]))
    assert not res.filled.valid[gap.start:gap.stop, k].any()
    assert any("LMET1" in m for m in res.messages)


@pytest.mark.timeout(120)
def test_clinical_parameters_match_those_of_the_truth(case):
    trial, truth, res = case
    el = a2.elbow_angle(truth.shoulder, truth.elbow, truth.wrist)
    for cp in res.cycles[1:-1]:
        ref = cycles.cycle_parameters(cp.contact_frame, cp.release_frame, cp.next_contact_frame, rate=trial.rate,
                                      shoulder=truth.shoulder, wrist=truth.wrist, hub=truth.hub,
                                      theta_up=truth.theta_up, elbow=el, wheel_omega=truth.wheel_omega)
        for name in ("hub_angle", "wheel_contact_angle", "wheel_release_angle"):
            assert np.rad2deg(abs(getattr(cp, name) - getattr(ref, name))) < 1.0, name
        # a maximum of the low-passed elbow angle: the filter flattens the peak a little
        assert np.rad2deg(abs(cp.elbow_limit - ref.elbow_limit)) < 1.5
        assert abs(cp.hub_distance - ref.hub_distance) < 0.002
        assert abs(cp.wheel_speed - ref.wheel_speed) < 0.01 * ref.wheel_speed
        assert abs(cp.release1_time - ref.release1_time) <= 2 / trial.rate


def test_release1_speed_from_the_mean_reproduces_section_91():
    n = 59                     # Piston Cycle 1: 59 frames = 0.483 s at 120 Hz
    t = np.arange(n + 1)
    pts = np.zeros((n + 1, 2))
    cp = cycles.cycle_parameters(0, 4, n + 1 - 1, rate=120.0, shoulder=pts, wrist=pts + [0, -0.2],
                                 hub=pts + [0.3, -0.3], theta_up=np.zeros(n + 1),
                                 elbow=np.pi - 0.1 * np.sin(t / 10.0), wheel_omega=np.full(n + 1, np.deg2rad(1226.7)),
                                 free_wheel_deceleration=BodyParameters.from_config("athlete_piston").free_wheel_deceleration)
    assert np.rad2deg(cp.wheel_speed) == pytest.approx(1226.7)
    assert np.rad2deg(cp.wheel_speed_release_eq31) == pytest.approx(1244.1, abs=0.5)


@pytest.mark.timeout(120)
def test_long_gap_in_an_arm_marker_leaves_nan_there_and_good_numbers_elsewhere():
    trial, truth = synth.generate(synth.SynthConfig(duration=4.0, n_gaps=0, seed=8))
    valid = trial.valid.copy()
    k = trial.labels.index("LRAD")
    valid[200:260, k] = False                     # 0.5 s, far beyond the fill limit
    res = pipeline.analyze(trial.with_positions(trial.positions, valid), markerset.load_marker_set(),
                           pipeline.AnalysisOptions(cutoff=10.0))
    fore = res.angles["theta_fore"]
    assert np.isnan(fore[200:260]).all()
    ok = np.isfinite(fore)
    ok[:5] = ok[-5:] = False
    err = np.rad2deg(np.sqrt(np.mean((fore[ok] - truth.theta_fore[ok]) ** 2)))
    assert err < 0.5                               # no NaN leak, no 2 pi jumps after the gap
    assert np.isfinite(res.energies["3d_frustum"].segments["forearm"].rotational[300:]).all()
    inside = [c for c in truth.contacts if not 195 <= c <= 265]
    found = [c for c in res.pushes.contacts if any(abs(c - t) <= 1 for t in inside)]
    assert len(found) == len(inside)
    assert any("LRAD" in m for m in res.messages)


@pytest.mark.timeout(120)
def test_stream_recovers_after_a_gap_longer_than_it_bridges():
    trial, truth = synth.generate(synth.SynthConfig(duration=3.0, n_gaps=0, seed=6))
    valid = trial.valid.copy()
    valid[100:140, trial.labels.index("LLEP")] = False
    sa = streaming.StreamingAnalyzer(trial.labels, markerset.load_marker_set(), rate=trial.rate,
                                     options=streaming.StreamOptions(cutoff=10.0, push_distance=0.186, max_gap=12,
                                                                     gap_mode="hold"))
    frames = [sa.step(trial.positions[f], valid[f]).kinematics for f in range(trial.n_frames)]
    th = np.array([fr.angles[0] for fr in frames])
    assert np.isfinite(th[105:112]).all()              # held for up to 12 frames
    assert np.isnan(th[115:140]).all()                 # then reported missing, not invented
    assert np.isfinite(th[140:]).all()
    lag_free = np.abs(np.angle(np.exp(1j * (th[200:] - truth.theta_up[200:]))))
    assert np.rad2deg(np.max(lag_free)) < 15.0         # back on track (causal lag only)
    assert np.isfinite(frames[-1].rates[0])


def test_push_under_way_at_the_start_is_not_a_contact():
    d = np.array([0.186, 0.186, 0.19, 0.22, 0.25, 0.22, 0.19, 0.186, 0.186, 0.20, 0.24, 0.20, 0.187, 0.186])
    off = cycles.detect_pushes(d, push_distance=0.186, min_push_frames=2)    # the open push at 12-13: 2 frames
    assert off.contacts.tolist() == [6] and off.releases.tolist() == [8]
    det = cycles.OnlineCycleDetector(0.186, min_push_frames=2)
    turn = lambda f: np.array([np.cos(0.05 * f), np.sin(0.05 * f)])        # the hand turns in the rolling sense
    events = [e for f, v in enumerate(d) for e in det.step(f, v * turn(f), np.zeros(2))]
    assert [(k, f) for k, _, f in events] == [("contact", 6), ("release", 8), ("cycle", 12), ("contact", 12)]
