"""Trial files (C3D, TRC, CSV), units, axes, validity masks, marker sets and their errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from quirk_cases import motion_analysis_trc

from wheelchair_ros.analysis import io, markerset, synth
from wheelchair_ros.analysis.errors import (C3DReadError, EmptyMarkerError, FrameRateMismatchError,
                                            MarkerSetError, MissingRoleError, TrialFormatError)
from wheelchair_ros.analysis.trial import Trial

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def small():
    trial, _ = synth.generate(synth.SynthConfig(duration=0.5, seed=4))
    return trial


def _same(a: Trial, b: Trial, tol: float) -> None:
    assert a.labels == b.labels and a.rate == b.rate and a.first_frame == b.first_frame
    assert np.array_equal(a.valid, b.valid)
    assert np.nanmax(np.abs(a.positions - b.positions)) < tol


@pytest.mark.timeout(60)
def test_round_trips_keep_positions_mask_rate_and_first_frame(small, tmp_path):
    io.write_c3d(small, tmp_path / "t.c3d")
    io.write_csv(small, tmp_path / "t.csv")
    io.write_trc(small, tmp_path / "t.trc")
    _same(small, io.read_trial(tmp_path / "t.c3d"), 1e-6)          # float32 millimetres
    _same(small, io.read_trial(tmp_path / "t.c3d", isolate=True), 1e-6)
    _same(small, io.read_trial(tmp_path / "t.csv"), 1e-6)
    _same(small, io.read_trial(tmp_path / "t.trc"), 1e-6)
    assert not small.valid.all()


def test_zeros_nan_and_empty_fields_become_invalid(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("# rate: 100\n# units: mm\nframe,time,A_x,A_y,A_z,B_x,B_y,B_z\n"
                    "1,0.00,1,2,3,0,0,0\n2,0.01,,,,4,5,6\n3,0.02,nan,1,1,4,5,6\n")
    t = io.read_csv(path)
    assert t.valid.tolist() == [[True, False], [False, True], [False, True]]
    assert np.allclose(t.positions[0, 0], [0.001, 0.002, 0.003])
    assert np.isnan(t.positions[1, 0]).all()


def test_y_up_lab_is_rotated_to_z_up():
    p = np.array([[1.0, 2.0, 3.0]])
    out = io.to_z_up(p, "y")
    assert np.allclose(out, [[1.0, -3.0, 2.0]])
    assert np.linalg.det(np.stack([io.to_z_up(np.eye(3)[i], "y") for i in range(3)])) == pytest.approx(1.0)


def test_truncated_and_corrupted_c3d_give_specific_errors(small, tmp_path):
    good = tmp_path / "g.c3d"
    io.write_c3d(small, good)
    data = good.read_bytes()
    (tmp_path / "trunc.c3d").write_bytes(data[:len(data) // 2])
    with pytest.raises(C3DReadError, match="truncated"):
        io.read_c3d(tmp_path / "trunc.c3d")
    (tmp_path / "tiny.c3d").write_bytes(data[:100])
    with pytest.raises(C3DReadError, match="shorter than one"):
        io.read_c3d(tmp_path / "tiny.c3d")
    bad_magic = bytearray(data)
    bad_magic[1] = 0x00
    (tmp_path / "magic.c3d").write_bytes(bytes(bad_magic))
    with pytest.raises(C3DReadError, match="not a C3D"):
        io.read_c3d(tmp_path / "magic.c3d")
    garbled = bytearray(data)
    garbled[516:1024] = np.random.default_rng(0).integers(0, 256, 508, dtype=np.uint8).tobytes()
    (tmp_path / "params.c3d").write_bytes(bytes(garbled))
    with pytest.raises(C3DReadError, match="child process"):
        io.read_c3d(tmp_path / "params.c3d", isolate=True)


def test_a_crashing_reader_does_not_take_the_caller_down(small, tmp_path, monkeypatch):
    good = tmp_path / "g.c3d"
    io.write_c3d(small, good)
    monkeypatch.setattr(io, "_CHILD", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)")
    with pytest.raises(C3DReadError, match="signal 11"):
        io.read_c3d(good, isolate=True)


def test_trc_header_disagreeing_with_columns(small, tmp_path):
    path = tmp_path / "t.trc"
    io.write_trc(small, path)
    lines = path.read_text().splitlines()
    vals = lines[2].split("\t")
    vals[3] = str(small.n_markers + 2)
    (tmp_path / "bad.trc").write_text("\n".join(lines[:2] + ["\t".join(vals)] + lines[3:]) + "\n")
    with pytest.raises(TrialFormatError, match="NumMarkers"):
        io.read_trc(tmp_path / "bad.trc")
    (tmp_path / "short.trc").write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(TrialFormatError, match="NumFrames"):
        io.read_trc(tmp_path / "short.trc")


def test_frame_rate_mismatches(small, tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("# rate: 120\nframe,time,A_x,A_y,A_z\n1,0.0,1,1,1\n2,0.01,1,1,1\n3,0.02,1,1,1\n")
    with pytest.raises(FrameRateMismatchError) as err:
        io.read_csv(path)
    assert err.value.declared == 120 and err.value.found == pytest.approx(100)
    io.write_csv(small, tmp_path / "ok.csv")
    with pytest.raises(FrameRateMismatchError):
        io.read_trial(tmp_path / "ok.csv", expected_rate=100.0)
    with pytest.raises(TrialFormatError, match="unknown trial format"):
        (tmp_path / "x.mat").write_text("")
        io.read_trial(tmp_path / "x.mat")


def test_missing_role_names_role_and_labels(small):
    """A role the plane needs is required (the error names the other plane definitions); any other
    missing role is only unavailable, with its reason."""
    ms = markerset.load_marker_set()
    with pytest.raises(MissingRoleError) as err:
        markerset.resolve(ms, small.select([x for x in small.labels if x != "C7"]))
    assert err.value.role == "C7" and "C7" in err.value.candidates and "L5" in err.value.found
    assert "choose another 'plane' definition" in str(err.value) and "chair" in str(err.value)
    roles = markerset.resolve(ms, small.select([x for x in small.labels if x != "LLEP"]))
    assert not roles.has("LLEP") and "LELB" in roles.reasons["LLEP"] and roles.has("LMEP")


def test_marker_missing_for_the_whole_trial(small):
    ms = markerset.load_marker_set()
    valid = small.valid.copy()
    valid[:, small.index("L5")] = False
    with pytest.raises(EmptyMarkerError, match="L5"):
        markerset.resolve(ms, small.with_positions(small.positions, valid))
    valid = small.valid.copy()
    valid[:, small.index("LRAD")] = False
    roles = markerset.resolve(ms, small.with_positions(small.positions, valid))
    assert "LRAD" in roles.unavailable and roles.reasons["LRAD"] == "label LRAD has no valid sample"


def test_alternative_landmark_serves_a_role(small):
    labels = tuple("LACR" if x == "LTUB" else x for x in small.labels)
    renamed = Trial(labels=labels, rate=small.rate, positions=small.positions, valid=small.valid)
    roles = markerset.resolve(markerset.load_marker_set(), renamed)
    assert roles.label["LTUB"] == "LACR"


def test_bad_marker_set_files(tmp_path):
    (tmp_path / "a.yaml").write_text("roles: {XX: [A]}\n")
    with pytest.raises(MarkerSetError, match="unknown role"):
        markerset.load_marker_set(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("roles: {C7: [C7]}\n")
    with pytest.raises(MarkerSetError, match="needed"):
        markerset.load_marker_set(tmp_path / "b.yaml")
    yup = markerset.load_marker_set(ROOT / "config" / "markers_yup.yaml")
    assert yup.side == "R" and yup.up_axis == "y"


@pytest.mark.timeout(60)
def test_c3d_frame_count_limit_is_an_error_not_a_silent_cut(tmp_path):
    n = io.C3D_MAX_FRAMES + 65
    long = Trial(labels=("A",), rate=120.0, positions=np.ones((n, 1, 3)), valid=np.ones((n, 1), bool))
    with pytest.raises(TrialFormatError, match="do not fit in a C3D file"):
        io.write_c3d(long, tmp_path / "long.c3d")
    import ezc3d                      # a file whose 16-bit header count stops short of its data
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [120.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A",)
    c["data"]["points"] = np.ones((4, 1, n))
    c.write(str(tmp_path / "cut.c3d"))
    with pytest.raises(C3DReadError, match="16-bit frame count"):
        io.read_trial(tmp_path / "cut.c3d")
    io.write_csv(long, tmp_path / "long.csv")
    assert io.read_trial(tmp_path / "long.csv").n_frames == n


def test_trc_export_with_virtual_marker_names_and_a_millisecond_time_column(tmp_path):
    """Issue 13's Motion Analysis TRC: 6 names without data columns (label k sits over column
    2 + 3k, so names past the last triplet have none) and a Time column rounded to 1 ms at 150 Hz
    (its median step gives 142.857 Hz). Both are accepted, each with a one-line note."""
    trial, _ = synth.generate(synth.SynthConfig(duration=0.5, rate=150.0, seed=4))
    virtual = tuple(f"V{i}" for i in range(6))
    motion_analysis_trc(trial, tmp_path / "ma.trc", virtual=virtual, decimals=3)
    got = io.read_trial(tmp_path / "ma.trc")
    _same(trial, got, 1e-6)
    assert len(got.notes) == 2, got.notes
    assert got.notes[0] == "6 label(s) have no data columns and were dropped: V0, V1, V2, V3, V4, V5"
    assert got.notes[1].startswith("time column printed to 1 ms: the rate is the declared 150 Hz "
                                   "(its steps give 142.857 Hz")
    worst = float(got.notes[1].split("every time within ")[1].split(" ms")[0])
    assert 0.3 <= worst <= 1.0                      # 1 ms rounding of both ends: at most 1 ms
    io.write_trc(trial, tmp_path / "clean.trc")     # the clean export: nothing to say
    assert io.read_trial(tmp_path / "clean.trc").notes == ()


def test_a_rounded_time_column_still_shows_a_dropped_frame(tmp_path):
    """The rounding allowance covers rounding only: a dropped frame (a step of two periods) is
    still refused, and so is a column too coarse to resolve frames (10 ms at 150 Hz)."""
    trial, _ = synth.generate(synth.SynthConfig(duration=0.5, rate=150.0, seed=4))
    motion_analysis_trc(trial, tmp_path / "ma.trc", virtual=(), decimals=3)
    lines = (tmp_path / "ma.trc").read_text().splitlines()
    dropped = lines[:5] + lines[5:30] + lines[31:]
    vals = dropped[2].split("\t")
    vals[2] = str(len(dropped) - 5)                  # NumFrames
    (tmp_path / "dropped.trc").write_text("\n".join(dropped[:2] + ["\t".join(vals)] + dropped[3:]) + "\n")
    with pytest.raises(TrialFormatError, match="not uniformly spaced"):
        io.read_trial(tmp_path / "dropped.trc")
    motion_analysis_trc(trial, tmp_path / "coarse.trc", virtual=(), decimals=2)
    with pytest.raises(TrialFormatError, match="not strictly increasing"):     # 0.00, 0.01, 0.01, ...
        io.read_trial(tmp_path / "coarse.trc")


def _prefixed(trial: Trial, prefix: str) -> Trial:
    return replace(trial, labels=tuple(f"{prefix}{x}" for x in trial.labels))


def test_asset_prefixed_labels_are_matched_only_when_the_marker_set_says_so(small, tmp_path):
    """OptiTrack-style ``BodyL:C7`` labels (issue 13): refused with the option named, matched
    with ``ignore_label_prefix: true`` to the same markers as the bare labels; an exact label
    wins over a prefixed one, and two assets sharing a bare name must be named in full."""
    ms = markerset.load_marker_set()
    asset = _prefixed(small, "BodyL:")
    with pytest.raises(MarkerSetError, match="'BodyL:C7', a label with an asset or subject prefix; "
                                             "set ignore_label_prefix: true"):
        markerset.resolve(ms, asset)
    text = (ROOT / "config" / "markers_thesis.yaml").read_text().replace("ignore_label_prefix: false",
                                                                        "ignore_label_prefix: true")
    (tmp_path / "ms.yaml").write_text(text)
    prefixed_ms = markerset.load_marker_set(tmp_path / "ms.yaml")
    plain, got = markerset.resolve(ms, small), markerset.resolve(prefixed_ms, asset)
    assert got.index == plain.index and got.label["C7"] == "BodyL:C7"
    twice = replace(asset, labels=tuple("BodyR:C7" if x == "BodyL:L5" else x for x in asset.labels))
    with pytest.raises(MarkerSetError, match="role 'C7': with ignore_label_prefix, BodyL:C7, BodyR:C7 all match "
                                             "'C7': name the one to use in full"):
        markerset.resolve(prefixed_ms, twice)
    shared = replace(asset, labels=asset.labels[:-2] + ("BodyL:Marker1", "Chair:Marker1"))   # no role's name
    assert markerset.resolve(prefixed_ms, shared).label["C7"] == "BodyL:C7"
    assert markerset.label_lookup(prefixed_ms, ("C7", "BodyL:C7"))[0]["C7"] == "C7"   # the exact label wins
    (tmp_path / "bad.yaml").write_text(text.replace("ignore_label_prefix: true", "ignore_label_prefix: 1"))
    with pytest.raises(MarkerSetError, match="ignore_label_prefix must be true or false"):
        markerset.load_marker_set(tmp_path / "bad.yaml")


# ------------------------------------------------------------------------------------ issue 13: readers

KTK = ROOT / "test" / "data" / "ktk" / "kinematics_racing_propulsion.c3d"


def test_non_integer_rates_read_exactly_from_every_format(small, tmp_path):
    """The ktk rates (69.992615, 69.9 and 69.5 Hz): a C3D stores a 32-bit float, read as its
    shortest decimal (69.9, not 69.9000015258789), and TRC/CSV write what reads back as the same
    float; the real propulsion file gives 69.992615 Hz and lists its six empty Probe markers once."""
    for rate in (69.992615, 69.9, 69.5):
        trial = replace(small, rate=rate)
        io.write_c3d(trial, tmp_path / "r.c3d")
        io.write_trc(trial, tmp_path / "r.trc")
        io.write_csv(trial, tmp_path / "r.csv")
        got = [io.read_trial(tmp_path / "r.c3d"), io.read_trial(tmp_path / "r.c3d", isolate=True),
               io.read_trial(tmp_path / "r.trc"), io.read_trial(tmp_path / "r.csv")]
        assert [t.rate for t in got] == [rate] * 4
        assert all(t.notes == () for t in got), [t.notes for t in got]
    real = io.read_trial(KTK, up_axis="y", isolate=True)
    assert real.rate == 69.992615 and real.first_frame == 1 and real.n_frames == 700
    assert real.notes == ("6 markers have no valid sample: Probe1, Probe2, Probe3, Probe4, Probe5, Probe6",)


def _c3d_with_units(path: Path, units: list[str], mm: np.ndarray) -> None:
    import ezc3d
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A",)
    c["parameters"]["POINT"]["UNITS"]["value"] = units
    pts = np.ones((4, 1, len(mm)))
    pts[:3, 0] = mm.T
    c["data"]["points"] = pts
    c.write(str(path))


def test_units_come_from_c3d_point_units_and_the_trc_units_field(small, tmp_path):
    """m, cm and mm give the same metres; an unknown unit is an error naming the field; a file
    without a unit is read in the format's default (mm) with a note."""
    metres = np.array([[0.1, 0.2, 1.3], [0.15, 0.25, 1.35], [0.2, 0.3, 1.4]])
    for unit, scale in (("m", 1.0), ("cm", 100.0), ("mm", 1000.0), ("MM", 1000.0)):
        _c3d_with_units(tmp_path / "u.c3d", [unit], metres * scale)
        got = io.read_trial(tmp_path / "u.c3d")
        np.testing.assert_allclose(got.positions[:, 0], metres, rtol=1e-6)   # float32 in the file
        assert got.notes == ()
    _c3d_with_units(tmp_path / "u.c3d", ["in"], metres)
    with pytest.raises(TrialFormatError, match=r"POINT:UNITS is 'in', not a length unit this reader knows "
                                               r"\(m, cm, mm\); correct the file's POINT:UNITS"):
        io.read_trial(tmp_path / "u.c3d", isolate=True)
    _c3d_with_units(tmp_path / "u.c3d", [], metres * 1000.0)
    got = io.read_trial(tmp_path / "u.c3d")
    np.testing.assert_allclose(got.positions[:, 0], metres, rtol=1e-6)
    assert got.notes == ("no POINT:UNITS: positions read as mm (the C3D default)",)

    io.write_trc(small, tmp_path / "t.trc")
    lines = (tmp_path / "t.trc").read_text().splitlines()
    keys, vals = lines[1].split("\t"), lines[2].split("\t")
    col = keys.index("Units")
    for unit, scale in (("m", 1.0), ("cm", 100.0)):
        rows = [ln.split("\t") for ln in lines[5:]]
        body = ["\t".join(r[:2] + [f"{float(x) / 1000.0 * scale:.7f}" if x else "" for x in r[2:]]) for r in rows]
        (tmp_path / "u.trc").write_text("\n".join(lines[:2] + ["\t".join(vals[:col] + [unit] + vals[col + 1:])]
                                                  + lines[3:5] + body) + "\n")
        _same(small, io.read_trial(tmp_path / "u.trc"), 1e-6)
    (tmp_path / "u.trc").write_text("\n".join(lines[:2] + ["\t".join(vals[:col] + ["ft"] + vals[col + 1:])]
                                              + lines[3:]) + "\n")
    with pytest.raises(TrialFormatError, match="Units is 'ft', not a length unit this reader knows"):
        io.read_trial(tmp_path / "u.trc")
    no_units = [k for k in keys if k != "Units"], [v for i, v in enumerate(vals) if i != col]
    (tmp_path / "u.trc").write_text("\n".join(lines[:1] + ["\t".join(x) for x in no_units] + lines[3:]) + "\n")
    got = io.read_trial(tmp_path / "u.trc")
    _same(small, got, 1e-6)
    assert got.notes == ("no Units field in the header: positions read as mm (the TRC default)",)


def test_trc_empty_fields_are_invalid_samples(small, tmp_path):
    """A missing marker is three empty fields, and exporters drop a row's trailing tabs: both read
    as invalid samples, silently (it is the format). A sample with only some of its coordinates
    is invalid too, and that is unusual enough for a note naming the first one (capture frames)."""
    valid = small.valid.copy()
    valid[5:9, -1] = False                                       # the last marker (RRIM) missing
    trial = replace(small.with_positions(small.positions, valid), first_frame=41)
    io.write_trc(trial, tmp_path / "t.trc")
    lines = (tmp_path / "t.trc").read_text().splitlines()
    stripped = lines[:5] + [ln.rstrip("\t") for ln in lines[5:]]
    assert any(len(a) != len(b) for a, b in zip(lines, stripped))      # some rows ended in empty fields
    (tmp_path / "s.trc").write_text("\n".join(stripped) + "\n")
    got = io.read_trial(tmp_path / "s.trc")
    _same(trial, got, 1e-6)
    assert got.notes == ()
    rows = [ln.split("\t") for ln in lines[5:]]
    k = 2 + 3 * trial.index("LRAD") + 1                          # LRAD's Y field in frames 10 and 11
    rows[10][k] = rows[11][k] = ""
    (tmp_path / "p.trc").write_text("\n".join(lines[:5] + ["\t".join(r) for r in rows]) + "\n")
    got = io.read_trial(tmp_path / "p.trc")
    assert not got.valid[10:12, trial.index("LRAD")].any()
    assert got.notes == ("2 sample(s) have only some of their X/Y/Z fields (first: LRAD in frame 51): read as invalid",)
