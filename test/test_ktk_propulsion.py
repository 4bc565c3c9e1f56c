"""The Kinetics Toolkit racing propulsion trial (test/data/ktk): chair frame, fitted hub, pushes.

The session has no trunk, hub or rim marker (test/data/ktk/README.md). The chair's three markers
give the chair frame, the right hand cluster's centre (mean of GloveR1-3) stands in for the wrist,
and the hub is fitted to its path during the pushes (issue 13). The pushes are then checked against
a count that uses neither the hub nor the detector: the hand's forward position in the chair frame,
mean removed, crosses zero twice per cycle.

Run with ``-s`` to see the numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wheelchair_ros.analysis.chairframe import KTK_LABELS, chair_frame
from wheelchair_ros.analysis.cycles import detect_pushes
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.gaps import fill_gaps
from wheelchair_ros.analysis.hubfit import fit_hub
from wheelchair_ros.analysis.io import read_trial

TRIAL = Path(__file__).parent / "data" / "ktk" / "kinematics_racing_propulsion.c3d"
# The glove cluster's centre is not at a constant distance from the hub over a push: it dips twice
# (a W, about 2 cm deep) as the hand strikes the rim in front and rolls round its bottom. The
# wrist's 6 mm band (cycles.DEFAULT_TOLERANCE) keeps only the bottoms of the W (pushes of 1-5
# frames); a 25 mm band holds the whole push (8-10 frames, 0.11-0.14 s).
GLOVE_TOLERANCE = 0.025


def hand_cycles(forward: np.ndarray) -> tuple[int, int]:
    """Complete cycles of the hand's forward position, and its zero crossings: ``forward`` with its
    mean removed crosses zero twice per cycle; a crossing counts once the signal is past
    +-0.1 standard deviation (a Schmitt trigger: noise near zero does not count twice). A cycle is
    an upward crossing followed by a downward one (the downward crossing falls in the push, as the
    hand moves back round the bottom of the rim), so a push still under way at the end is not one."""
    x = forward - np.nanmean(forward)
    band = 0.1 * np.nanstd(x)
    state, cycles, crossings = 0, 0, 0
    for v in x[np.isfinite(x)]:
        side = 1 if v > band else -1 if v < -band else 0
        if side and side != state:
            crossings += state != 0
            cycles += state == 1 and side == -1
            state = side
    return cycles, crossings


@pytest.fixture(scope="module")
def ktk():
    trial, gaps = fill_gaps(read_trial(TRIAL, up_axis="y"))
    return trial, gaps


def _hand(trial, side):
    return np.mean([trial.marker(f"Glove{side}{i}") for i in (1, 2, 3)], axis=0)


def test_ktk_rear_chair_labels_are_swapped_and_the_chair_frame_says_so(ktk):
    trial, _ = ktk
    # read with up_axis 'y': (X forward, Y up, Z right) -> (x, -z, y), so lab y points to the left:
    # the right glove is at -y, the left at +y -- and WheelchairRearR is at +y, left of RearL
    y = {k: float(np.nanmean(trial.marker(k)[:, 1])) for k in ("GloveR1", "GloveL1") + KTK_LABELS}
    print(f"\nlab y (left) of the gloves and chair markers, m: {y}")
    assert y["GloveR1"] < y["WheelchairFront"] < y["GloveL1"]
    assert y["WheelchairRearR"] > y["WheelchairRearL"]
    rear_r, rear_l, front = (trial.marker(k) for k in KTK_LABELS)
    with pytest.raises(AnalysisError, match="'WheelchairRearR' and 'WheelchairRearL' look swapped"):
        chair_frame(rear_r, rear_l, front, labels=KTK_LABELS)
    frame = chair_frame(rear_l, rear_r, front)
    print(f"chair frame: pitch {np.degrees(np.mean(frame.pitch)):.1f} deg (front marker lower), rear markers "
          f"{np.mean(np.linalg.norm(rear_r - rear_l, axis=1)):.3f} m apart")
    assert np.all(frame.e_z[:, 2] > 0.9)


def test_ktk_fitted_hub_and_pushes_equal_the_hand_cycles(ktk):
    trial, gaps = ktk
    frame = chair_frame(trial.marker("WheelchairRearL"), trial.marker("WheelchairRearR"),
                        trial.marker("WheelchairFront"))          # the file's rear labels swapped back
    moves = {s: float(np.ptp(frame.to_chair(_hand(trial, s))[:, 0])) for s in "RL"}
    print(f"\nforward range of the hand clusters in the chair frame, m: {moves}; glove fills: "
          f"{[(f.marker, f.start + trial.first_frame) for f in gaps.fills if f.marker.startswith('GloveR')]}")
    assert min(moves.values()) > 0.3          # both hands propel; the right side is the analysed one
    hand = frame.sagittal(_hand(trial, "R"))
    glove = lambda w, h: detect_pushes(np.linalg.norm(w - h, axis=1), tolerance=GLOVE_TOLERANCE)
    fit = fit_hub(hand, detect=glove)
    pushes = glove(hand, fit.centre)
    cycles, crossings = hand_cycles(hand[:, 0])
    durations = pushes.releases - pushes.contacts + 1
    print(f"hub fit (right glove, {GLOVE_TOLERANCE * 1000:g} mm band): {fit.message}")
    print(f"  rounds {fit.rounds}, centres per round {np.round(fit.history, 4).tolist()}")
    print(f"  pushes with the fitted hub: {len(pushes.contacts)} at capture frames "
          f"{(pushes.contacts + trial.first_frame).tolist()}, {durations.min()}-{durations.max()} frames long; "
          f"{pushes.message}")
    print(f"  hand cycles: {cycles} (forward position, mean removed, crosses zero {crossings} times)")
    assert fit.success and fit.fixed_point and not fit.warnings, fit.message
    assert len(pushes.contacts) == cycles == 18
    assert durations.min() >= 5               # >= 0.07 s: a racing push, not a graze of the band
    # a racing pushrim is 0.17-0.19 m in radius and the glove cluster's centre sits a few cm (at most
    # ~5) off the rim, in or out: 0.12-0.23 m. Measured 0.151 m: the cluster's centre runs 2-4 cm
    # inside the rim's radius (if the pushrim is 0.17-0.19 m; this session does not state it)
    assert 0.12 <= fit.grip_radius <= 0.23
    # the hand passes under the hub at the bottom of the rim: the hub sits about a grip radius above
    # the hand's lowest point, and between its front- and rearmost push positions
    push = np.concatenate([hand[c:r + 1] for c, r in zip(pushes.contacts, pushes.releases)])
    assert 0.12 <= fit.centre[1] - np.nanmin(hand[:, 1]) <= 0.23
    assert push[:, 0].min() < fit.centre[0] < push[:, 0].max()
    assert fit.rms_residual < 0.010           # the W: measured 7.7 mm

    # the left wheel shares the axle, so the left glove's hub must sit at the same chair (x, z)
    left = fit_hub(frame.sagittal(_hand(trial, "L")), detect=glove)
    print(f"hub fit (left glove): {left.message}; {np.hypot(*(left.centre - fit.centre)) * 1000:.0f} mm from the "
          f"right one")
    assert left.success and np.hypot(*(left.centre - fit.centre)) < 0.025     # measured 17 mm

    # the wrist's 6 mm band on the glove, for the record: the same hub within 3 cm, shorter pushes
    narrow = fit_hub(hand)
    short = detect_pushes(np.linalg.norm(hand - narrow.centre, axis=1))
    print(f"hub fit (6 mm band): {narrow.message}; pushes {len(short.contacts)}, "
          f"{(short.releases - short.contacts + 1).tolist()} frames long")
    assert narrow.success and np.hypot(*(narrow.centre - fit.centre)) < 0.03


def test_ktk_through_analyze_with_the_chair_plane_a_fitted_hub_and_no_wheel(tmp_path, capsys):
    """The whole offline chain as a user runs it (`wheelchair-ros analyze` with the session's marker
    set, test/data/ktk/markers_ktk_chair.yaml): the note gives the fitted hub and grip radius, the
    pushes equal the hand cycles counted above without the detector, and no new rule fires
    except the accommodations this session needs (README's table in the issue note)."""
    import yaml

    from wheelchair_ros import cli

    markers = TRIAL.parent / "markers_ktk_chair.yaml"
    rc = cli.main(["analyze", str(TRIAL), "--markers", str(markers), "--push-tolerance", str(GLOVE_TOLERANCE),
                   "--no-plots", "--out", str(tmp_path)])
    err = capsys.readouterr()
    assert rc == 0, err.err
    notes = [x for x in err.err.splitlines() if x.startswith("note:")]
    print("\n" + "\n".join(notes) + "\n" + err.out)
    (hub,) = [x for x in notes if x.startswith("note: hub fitted at")]
    assert "grip radius" in hub and "18 pushes" in hub and "for a live session: hub: {from: chair" in hub
    report = yaml.safe_load((tmp_path / "report.yaml").read_text())
    trial, _ = fill_gaps(read_trial(TRIAL, up_axis="y"))
    frame = chair_frame(trial.marker("WheelchairRearL"), trial.marker("WheelchairRearR"),
                        trial.marker("WheelchairFront"))
    cycles, _ = hand_cycles(frame.sagittal(_hand(trial, "R"))[:, 0])
    pushes = report["push_detection"]
    assert len(pushes["contacts"]) == cycles == 18 and not pushes["rejected"]
    assert "18 pushes, 17 cycles" in err.out
    fit = report["hub_fit"]
    assert fit["fixed_point"] and not fit["warnings"] and 0.12 <= fit["grip_radius_m"] <= 0.23   # as above
    assert fit["position_m"][1] < 0                      # the right wheel: to the chair's right
    assert report["definitions"]["plane"].startswith("chair") and report["definitions"]["wheel"].startswith("none")
    assert "wheel angle, speed and energy (parameter 1, 4.5.1)" in report["not_computed"]
    assert report["computed"] == {"pushes and cycles (3.1.1)": next(iter(report["computed"].values()))}
    assert not report["jumps_and_swaps"]["jumps"] and not report["jumps_and_swaps"]["swaps"]
    assert report["accommodations"] == ["6 markers have no valid sample: Probe1, Probe2, Probe3, Probe4, Probe5, Probe6"]
