"""Reading and writing marker trials: C3D (through ezc3d), TRC and CSV.

Every reader returns a :class:`~wheelchair_ros.analysis.trial.Trial` in metres in a z-up lab
frame, with the frame rate and first frame kept. Missing samples may arrive as NaN, as all-zero
coordinates (the VICON/C3D convention), as empty fields (a TRC row may also stop early, its
trailing empty fields left out) or as a negative C3D residual: all of them become
``valid == False``.

Units come from the file: C3D ``POINT:UNITS``, the TRC header's ``Units`` field, the CSV
``# units:`` line (m, cm or mm; anything else is an error naming the field). The up axis comes
from the marker set, because no format states it. The rate is the declared one: a C3D stores it
as a 32-bit float, read as the shortest decimal that is that float (69.992615 Hz, not
69.99261474609375), so it prints and compares as the lab wrote it.

Every accommodation is one line in ``Trial.notes`` (reported by ``analyze`` and the live file
source, listed in report.yaml): a missing unit read as the format's default, TRC samples with only
some coordinates, rows without a time, labels without data columns, a rounded time column, and
the markers with no valid sample at all (listed once).

C3D isolation: the C library can crash the interpreter on a corrupt file, so the header is
validated in Python first (magic byte, block pointers, and that the declared frames fit in the
file); a file that fails is rejected with :class:`C3DReadError` before ezc3d sees it. With
``isolate=True`` ezc3d additionally runs in a child process, so even a crash inside the library
comes back as a :class:`C3DReadError`.
"""

from __future__ import annotations

import csv
import json
import os
import struct
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from wheelchair_ros.analysis.deceleration import KEY as DECELERATION_KEY
from wheelchair_ros.analysis.errors import C3DReadError, FrameRateMismatchError, TrialFormatError
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.analysis.normalise import to_z_up

UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
RATE_TOLERANCE = 1e-3  # relative; declared rate vs time-column spacing
C3D_MAX_FRAMES = 65535  # the C3D header and POINT:FRAMES hold a 16-bit frame count


def to_metres(positions: np.ndarray, units: str, path: str = "", field: str = "units") -> np.ndarray:
    """Scale positions given in ``units`` (m, cm or mm, any case) to metres; ``field`` names where
    the unit was read (``POINT:UNITS``, ``Units``) in the error for an unknown one."""
    key = units.strip().lower()
    if key not in UNIT_SCALE:
        raise TrialFormatError(path, f"{field} is {units!r}, not a length unit this reader knows "
                                     f"({', '.join(UNIT_SCALE)}); correct the file's {field}")
    return positions * UNIT_SCALE[key]


def declared_rate(value: float) -> float:
    """A rate stored as a 32-bit float (C3D POINT:RATE) as the shortest decimal that is that float:
    69.99261474609375 -> 69.992615, 69.9000015258789 -> 69.9 (exact for integers)."""
    return float(str(np.float32(value)))


def rate_text(rate: float) -> str:
    """A rate as text that reads back as the same float: ``120`` for 120.0, else the shortest repr."""
    short = f"{rate:g}"
    return short if float(short) == rate else repr(float(rate))


def _absent_markers_note(labels: list[str], valid: np.ndarray) -> str:
    """One note listing the markers without a single valid sample ('' when none)."""
    absent = [x for x, any_valid in zip(labels, valid.any(axis=0)) if not any_valid]
    if not absent:
        return ""
    many = f"{len(absent)} markers have" if len(absent) > 1 else "1 marker has"
    return f"{many} no valid sample: {', '.join(absent)}"


def missing_mask(positions: np.ndarray) -> np.ndarray:
    """True where a sample is usable: finite and not the all-zero 'no data' convention."""
    finite = np.isfinite(positions).all(axis=-1)
    zero = (positions == 0.0).all(axis=-1)
    return finite & ~zero


def time_resolution(texts: list[str]) -> float:
    """The printed resolution of a time column (s): 1e-3 for ``0.007``; 0.0 when it cannot be told."""
    decimals = [len(t.strip().partition(".")[2]) for t in texts if t.strip() and "e" not in t.lower()]
    return 10.0 ** -max(decimals) if decimals else 0.0


def _check_rate_against_times(path: str, rate: float, times: np.ndarray, resolution: float = 0.0) -> str:
    """Check the time column against the declared ``rate``; returns a note ('' when none).

    A column printed with a coarse ``resolution`` (e.g. rounded to the millisecond) cannot give
    the rate from its steps (150 Hz rounded to 1 ms steps 7, 7, 6, 7 ... ms: 142.9 Hz from the
    median step). It is accepted when every time lies within one resolution step of
    ``t_0 + k / rate`` (both ends rounded by at most half a step), provided that step is at most a
    quarter of a frame period; the rate is then the declared one and the note says so, with the
    largest disagreement; a step off by more than a quarter period plus the rounding is a dropped
    or repeated frame. Anything else must pass the strict checks (median step within
    ``RATE_TOLERANCE``, no step off by more than a quarter period)."""
    ok = np.isfinite(times)
    t, k = times[ok], np.flatnonzero(ok)
    steps = np.diff(t)
    if steps.size == 0:
        return ""
    if np.any(steps <= 0):
        raise TrialFormatError(path, "time column is not strictly increasing")
    found = 1.0 / np.median(steps)
    strict = abs(found - rate) <= RATE_TOLERANCE * rate and np.max(np.abs(steps - 1.0 / rate)) <= 0.25 / rate
    if not strict and 0.0 < resolution <= 0.25 / rate:
        worst = float(np.max(np.abs(t - t[0] - (k - k[0]) / rate)))
        if worst <= resolution * (1.0 + 1e-6):
            return (f"time column printed to {resolution * 1e3:g} ms: the rate is the declared {rate:g} Hz "
                    f"(its steps give {found:.6g} Hz; every time within {worst * 1e3:.3g} ms of the declared "
                    f"rate's, inside the rounding)")
        if np.max(np.abs(steps - 1.0 / rate)) > 0.25 / rate + resolution:
            raise TrialFormatError(path, "time column is not uniformly spaced (dropped or repeated frames)")
    if abs(found - rate) > RATE_TOLERANCE * rate:
        raise FrameRateMismatchError(path, rate, found)
    if np.max(np.abs(steps - 1.0 / rate)) > 0.25 / rate:
        raise TrialFormatError(path, "time column is not uniformly spaced (dropped or repeated frames)")
    return ""


def _finish(path: str, labels: list[str], rate: float, raw: np.ndarray, units: str,
            first_frame: int, up_axis: str, expected_rate: float | None, notes: tuple[str, ...] = (),
            units_field: str = "units") -> Trial:
    if expected_rate is not None and abs(rate - expected_rate) > RATE_TOLERANCE * expected_rate:
        raise FrameRateMismatchError(path, expected_rate, rate, wording=("expected", "in the trial"))
    valid = missing_mask(raw)
    pos = to_z_up(to_metres(raw, units, path, units_field), up_axis)
    notes = (*notes, _absent_markers_note(labels, valid))
    return Trial(labels=tuple(labels), rate=rate, positions=pos, valid=valid,
                 first_frame=int(first_frame), units="m", source=str(path), notes=tuple(n for n in notes if n))


# --------------------------------------------------------------------------- C3D

def validate_c3d_header(path: str | os.PathLike) -> dict:
    """Check a C3D file's header before any C library reads it; return the header fields.

    Checks: at least one 512-byte block, the 0x50 magic byte, parameter and data blocks inside
    the file, a sane frame range, and that the declared frames fit in the bytes present.
    ``frames_in_file`` is how many frames the data section could hold (more than the header's
    16-bit count in a trial longer than :data:`C3D_MAX_FRAMES`).
    """
    path = str(path)
    size = os.path.getsize(path)
    if size < 512:
        raise C3DReadError(path, f"file is {size} bytes, shorter than one 512-byte header block")
    with open(path, "rb") as fh:
        header = fh.read(512)
        param_block = header[0]
        if header[1] != 0x50:
            raise C3DReadError(path, f"not a C3D file (byte 2 is 0x{header[1]:02x}, expected 0x50)")
        if param_block < 2 or (param_block - 1) * 512 + 4 > size:
            raise C3DReadError(path, f"parameter block {param_block} lies outside the {size}-byte file")
        fh.seek((param_block - 1) * 512)
        processor = fh.read(4)[3]
    if processor not in (84, 85, 86):
        raise C3DReadError(path, f"unknown processor type {processor} in the parameter header")
    endian = ">" if processor == 86 else "<"
    words = struct.unpack(endian + "10H", header[2:22])
    n_points, n_analog, first, last, _gap = words[:5]
    scale = struct.unpack(endian + "f", header[12:16])[0] if processor != 85 else -1.0
    data_block = words[7]
    if last < first:
        raise C3DReadError(path, f"last frame {last} precedes first frame {first}")
    if data_block <= param_block or (data_block - 1) * 512 > size:
        raise C3DReadError(path, f"data block {data_block} lies outside the {size}-byte file")
    word_bytes = 4 if scale < 0 else 2
    n_frames = last - first + 1
    frame_bytes = word_bytes * (4 * n_points + n_analog)
    needed = (data_block - 1) * 512 + n_frames * frame_bytes
    if needed > size:
        raise C3DReadError(path, f"truncated: {n_frames} frames of {n_points} points need "
                                 f"{needed} bytes, file has {size}")
    return {"n_points": n_points, "first_frame": first, "last_frame": last, "n_frames": n_frames,
            "frames_in_file": (size - (data_block - 1) * 512) // frame_bytes if frame_bytes else n_frames}


def _c3d_meta(c) -> dict:
    """Labels, rate (POINT:RATE, else the header's), units (POINT:UNITS, None when absent or empty)
    and first frame of an ``ezc3d.c3d``; run in the child process too (so plain types only)."""
    p = c["parameters"]["POINT"]
    rate = list(p["RATE"]["value"]) if "RATE" in p else []
    units = [str(u).strip() for u in p["UNITS"]["value"]] if "UNITS" in p else []
    return {"labels": [str(x) for x in p["LABELS"]["value"]],
            "rate": float(rate[0]) if rate and rate[0] > 0 else float(c["header"]["points"]["frame_rate"]),
            "units": units[0] if units and units[0] else None,
            "first_frame": int(c["header"]["points"]["first_frame"])}


_CHILD = r"""
import sys, json, numpy as np, ezc3d
from wheelchair_ros.analysis.io import _c3d_meta
c = ezc3d.c3d(sys.argv[1])
np.savez(sys.argv[2], points=c['data']['points'], residuals=c['data']['meta_points']['residuals'])
json.dump(_c3d_meta(c), open(sys.argv[3], 'w'))
"""


def _c3d_contents(path: str, isolate: bool) -> tuple[np.ndarray, np.ndarray, dict]:
    if not isolate:
        import ezc3d
        try:
            c = ezc3d.c3d(path)
        except Exception as exc:  # ezc3d raises plain RuntimeError/IOError on bad content
            raise C3DReadError(path, f"ezc3d could not read the file: {exc}") from exc
        return c["data"]["points"], c["data"]["meta_points"]["residuals"], _c3d_meta(c)
    with tempfile.TemporaryDirectory() as tmp:
        arrays, meta_file = os.path.join(tmp, "a.npz"), os.path.join(tmp, "m.json")
        proc = subprocess.run([sys.executable, "-c", _CHILD, path, arrays, meta_file], capture_output=True,
                              text=True, timeout=120, env=_child_env())
        if proc.returncode != 0:
            how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
            last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
            raise C3DReadError(path, f"the C3D reader failed in its child process ({how}): {last}")
        with np.load(arrays) as data:
            points, residuals = data["points"], data["residuals"]
        with open(meta_file) as fh:
            meta = json.load(fh)
    return points, residuals, meta


def _child_env() -> dict:
    """The environment of the child reader: this package importable as in the parent."""
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def read_c3d(path: str | os.PathLike, up_axis: str = "z", expected_rate: float | None = None,
             isolate: bool = False) -> Trial:
    """Read marker points from a C3D file (ezc3d) after validating its header.

    Rate: POINT:RATE (the header's when absent) through :func:`declared_rate`. Units: POINT:UNITS;
    absent or empty, millimetres (the C3D default) with a note."""
    path = str(path)
    header = validate_c3d_header(path)
    points, residuals, meta = _c3d_contents(path, isolate)
    if points.shape[2] == C3D_MAX_FRAMES and header["frames_in_file"] > C3D_MAX_FRAMES:
        raise C3DReadError(path, f"the C3D reader stopped at the 16-bit frame count ({C3D_MAX_FRAMES} frames) but "
                                 f"the file holds about {header['frames_in_file']}; export the trial as TRC or CSV")
    raw = np.transpose(points[:3], (2, 1, 0)).astype(np.float64)
    res = np.transpose(residuals[0], (1, 0)) if residuals.size else np.zeros(raw.shape[:2])
    raw[res < 0] = np.nan
    if len(meta["labels"]) != raw.shape[1]:
        raise C3DReadError(path, f"{len(meta['labels'])} labels for {raw.shape[1]} points")
    notes = [] if meta["units"] else ["no POINT:UNITS: positions read as mm (the C3D default)"]
    return _finish(path, [str(x).strip() for x in meta["labels"]], declared_rate(meta["rate"]), raw,
                   meta["units"] or "mm", meta["first_frame"] + 1, up_axis, expected_rate, tuple(notes),
                   units_field="POINT:UNITS")


def write_c3d(trial: Trial, path: str | os.PathLike) -> None:
    """Write a trial to C3D (millimetres, invalid samples with residual -1).

    A trial longer than :data:`C3D_MAX_FRAMES` raises :class:`TrialFormatError` (the C3D writer
    would silently keep only the first 65535 frames); write TRC or CSV instead.
    """
    if trial.n_frames > C3D_MAX_FRAMES:
        raise TrialFormatError(str(path), f"{trial.n_frames} frames do not fit in a C3D file (at most "
                                          f"{C3D_MAX_FRAMES}); write TRC or CSV instead")
    import ezc3d
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [trial.rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(trial.labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, trial.n_markers, trial.n_frames))
    pts[:3] = np.transpose(trial.positions * 1000.0, (2, 1, 0))
    pts[:3][:, ~trial.valid.T] = np.nan
    c["data"]["points"] = pts
    c["header"]["points"]["first_frame"] = max(trial.first_frame - 1, 0)
    c.write(str(path))


# --------------------------------------------------------------------------- TRC

def read_trc(path: str | os.PathLike, up_axis: str = "z", expected_rate: float | None = None) -> Trial:
    """Read an OpenSim/Motion-Analysis TRC file (tab separated, 5 header lines).

    A marker missing in a row is written as three empty fields, and a row may stop before its
    last fields (trailing tabs left out): both read as invalid samples, without a note. Notes
    are given for what is unusual: samples with only some of their three coordinates (invalid),
    rows without a time (left out of the time check), a header without ``Units`` (mm assumed)."""
    path = str(path)
    with open(path, newline="") as fh:
        lines = fh.read().splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise TrialFormatError(path, "not a TRC file (first line must start with 'PathFileType')")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    if len(vals) < len(keys):
        raise TrialFormatError(path, f"header has {len(keys)} keys but {len(vals)} values")
    head = dict(zip([k.strip() for k in keys], [v.strip() for v in vals]))
    try:
        rate = float(head["DataRate"])
        n_markers = int(head["NumMarkers"])
        n_frames = int(head["NumFrames"])
        units = head.get("Units", "")
        first = int(head.get("OrigDataStartFrame", 1) or 1)
    except (KeyError, ValueError) as exc:
        raise TrialFormatError(path, f"bad TRC header value: {exc}") from exc
    labels, without_columns = trc_labels(lines[3], n_markers)
    if len(labels) != n_markers:
        raise TrialFormatError(path, f"header says NumMarkers={n_markers} but {len(labels)} "
                                     f"marker labels are listed")
    notes = [f"{len(without_columns)} label(s) have no data columns and were dropped: "
             f"{', '.join(without_columns)}"] if without_columns else []
    if not units:
        notes.append("no Units field in the header: positions read as mm (the TRC default)")
    rows = [r for r in lines[5:] if r.strip()]
    if len(rows) != n_frames:
        raise TrialFormatError(path, f"header says NumFrames={n_frames} but {len(rows)} data rows follow")
    width = 2 + 3 * n_markers
    data = np.full((n_frames, width), np.nan)
    time_texts = []
    for i, row in enumerate(rows):
        fields = row.split("\t")
        time_texts.append(fields[1] if len(fields) > 1 else "")
        if len(fields) > width and any(f.strip() for f in fields[width:]):
            raise TrialFormatError(path, f"data row {i + 1} has {len(fields)} columns, header implies {width}")
        for j, f in enumerate(fields[:width]):
            f = f.strip()
            if f:
                try:
                    data[i, j] = float(f)
                except ValueError:
                    raise TrialFormatError(path, f"data row {i + 1} column {j + 1}: {f!r} is not a number") from None
    notes.append(_check_rate_against_times(path, rate, data[:, 1], time_resolution(time_texts)))
    raw = data[:, 2:].reshape(n_frames, n_markers, 3)
    notes += _trc_field_notes(raw, data[:, 1], labels, first)
    return _finish(path, labels, rate, raw, units or "mm", first, up_axis, expected_rate, tuple(notes),
                   units_field="Units")


def _trc_field_notes(raw: np.ndarray, times: np.ndarray, labels: list[str], first: int) -> list[str]:
    """Notes on unusual empty fields of a TRC body (capture frame numbers from ``first``)."""
    notes = []
    given = np.isfinite(raw)
    partial = given.any(axis=2) & ~given.all(axis=2)
    if partial.any():
        f, m = np.argwhere(partial)[0]
        notes.append(f"{int(partial.sum())} sample(s) have only some of their X/Y/Z fields (first: {labels[m]} "
                     f"in frame {first + int(f)}): read as invalid")
    no_time = ~np.isfinite(times)
    if no_time.any():
        notes.append(f"{int(no_time.sum())} row(s) have no time (first: frame {first + int(np.argmax(no_time))}): "
                     f"the rate check uses the others")
    return notes


def trc_labels(row: str, n_markers: int) -> tuple[list[str], list[str]]:
    """(labels of the ``n_markers`` data triplets, names without data columns) from a TRC label row.

    A label stands over the X column of its triplet (label k at column 2 + 3k, Y and Z columns
    left empty): aligned by position, a name past the last triplet has no data (Motion Analysis
    lists virtual markers that way). A row whose names do not sit at those positions is read in
    order, as before."""
    fields = row.split("\t")
    named = [(c, f.strip()) for c, f in enumerate(fields) if c >= 2 and f.strip()]
    if not all((c - 2) % 3 == 0 for c, _ in named):
        return [name for _, name in named], []
    labels = [name for c, name in named if (c - 2) // 3 < n_markers]
    return labels, [name for c, name in named if (c - 2) // 3 >= n_markers]


def write_trc(trial: Trial, path: str | os.PathLike) -> None:
    """Write a trial to TRC in millimetres (invalid samples as empty fields)."""
    mm = trial.positions * 1000.0
    with open(path, "w", newline="") as fh:
        fh.write(f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}\n")
        fh.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
                 "OrigDataStartFrame\tOrigNumFrames\n")
        rate = rate_text(trial.rate)
        fh.write(f"{rate}\t{rate}\t{trial.n_frames}\t{trial.n_markers}\tmm\t{rate}\t{trial.first_frame}\t"
                 f"{trial.n_frames}\n")
        fh.write("Frame#\tTime\t" + "\t".join(f"{x}\t\t" for x in trial.labels) + "\n")
        fh.write("\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(trial.n_markers)) + "\n")
        for f in range(trial.n_frames):
            cells = [str(trial.first_frame + f), f"{f / trial.rate:.6f}"]
            for m in range(trial.n_markers):
                cells += [f"{v:.4f}" for v in mm[f, m]] if trial.valid[f, m] else ["", "", ""]
            fh.write("\t".join(cells) + "\n")


# --------------------------------------------------------------------------- CSV

def read_csv(path: str | os.PathLike, up_axis: str = "z", expected_rate: float | None = None) -> Trial:
    """Read the project's CSV layout.

    Optional leading comment lines ``# rate: 120``, ``# units: mm``, ``# first_frame: 1``,
    ``# free_wheel_deceleration_deg_s2: 72.19`` (kept in ``Trial.meta``: :mod:`deceleration`); then a
    header ``frame,time,<label>_x,<label>_y,<label>_z,...``; empty fields are missing samples. The
    rate comes from the comment or, failing that, from the time column; when both exist they must
    agree.
    """
    path = str(path)
    meta: dict[str, str] = {}
    with open(path, newline="") as fh:
        lines = fh.read().splitlines()
    body = []
    for line in lines:
        if line.startswith("#"):
            key, _, val = line[1:].partition(":")
            meta[key.strip().lower()] = val.strip()
        elif line.strip():
            body.append(line)
    if not body:
        raise TrialFormatError(path, "no header row")
    reader = list(csv.reader(body))
    header = [h.strip() for h in reader[0]]
    if header[:2] != ["frame", "time"]:
        raise TrialFormatError(path, f"header must start with 'frame,time', got {header[:2]}")
    cols = header[2:]
    if len(cols) % 3:
        raise TrialFormatError(path, f"{len(cols)} coordinate columns is not a multiple of 3"
                                     f"{_incomplete_markers(cols)}")
    labels = []
    for i in range(0, len(cols), 3):
        stems = {c.rsplit("_", 1)[0] for c in cols[i:i + 3]}
        axes = [c.rsplit("_", 1)[-1].lower() for c in cols[i:i + 3]]
        if len(stems) != 1 or axes != ["x", "y", "z"]:
            raise TrialFormatError(path, f"columns {cols[i:i + 3]} are not one marker's _x,_y,_z")
        labels.append(stems.pop())
    if len(reader) == 1:
        raise TrialFormatError(path, "a header but no data rows")
    data = np.full((len(reader) - 1, len(header)), np.nan)
    for i, row in enumerate(reader[1:]):
        if len(row) != len(header):
            raise TrialFormatError(path, f"data row {i + 1} has {len(row)} fields, header has {len(header)}")
        for j, f in enumerate(row):
            f = f.strip()
            if f and f.lower() != "nan":
                try:
                    data[i, j] = float(f)
                except ValueError:
                    raise TrialFormatError(path, f"data row {i + 1} column {header[j]!r}: {f!r} "
                                                 f"is not a number") from None
    notes = []
    if "rate" in meta:
        rate = _positive_rate(path, meta["rate"])
        notes.append(_check_rate_against_times(path, rate, data[:, 1], time_resolution([r[1] for r in reader[1:]])))
    else:
        steps = np.diff(data[:, 1])
        if steps.size == 0 or not np.all(np.isfinite(steps)):
            raise TrialFormatError(path, "no '# rate:' line and no usable time column")
        rate = 1.0 / float(np.median(steps))
        _check_rate_against_times(path, rate, data[:, 1])
    first = int(meta.get("first_frame", data[0, 0] if np.isfinite(data[0, 0]) else 1))
    raw = data[:, 2:].reshape(len(data), len(labels), 3)
    trial = _finish(path, labels, rate, raw, meta.get("units", "m"), first, up_axis, expected_rate, tuple(notes),
                    units_field="'# units:' line")
    return replace(trial, meta={DECELERATION_KEY: meta[DECELERATION_KEY]}) if DECELERATION_KEY in meta else trial


def _incomplete_markers(cols: list[str]) -> str:
    """Markers lacking exactly one _x, _y and _z column, as a message suffix ('' when none)."""
    axes: dict[str, list[str]] = {}
    for c in cols:
        stem, _, axis = c.rpartition("_")
        axes.setdefault(stem or c, []).append(axis.lower())
    bad = [f"{stem} has {'/'.join(a) or 'none'}" for stem, a in axes.items() if sorted(a) != ["x", "y", "z"]]
    return f"; markers without exactly one _x, _y and _z column: {', '.join(bad)}" if bad else ""


def _positive_rate(path: str, text: str) -> float:
    try:
        rate = float(text)
    except ValueError:
        raise TrialFormatError(path, f"'# rate: {text}' is not a number") from None
    if not rate > 0 or not np.isfinite(rate):
        raise TrialFormatError(path, f"'# rate: {text}' must be a positive frame rate in Hz")
    return rate


def write_csv(trial: Trial, path: str | os.PathLike) -> None:
    """Write a trial in the project's CSV layout (metres; invalid samples as empty fields)."""
    with open(path, "w", newline="") as fh:
        fh.write(f"# rate: {rate_text(trial.rate)}\n# units: m\n# first_frame: {trial.first_frame}\n")
        if DECELERATION_KEY in trial.meta:
            fh.write(f"# {DECELERATION_KEY}: {trial.meta[DECELERATION_KEY]}\n")
        w = csv.writer(fh)
        w.writerow(["frame", "time"] + [f"{x}_{a}" for x in trial.labels for a in "xyz"])
        for f in range(trial.n_frames):
            row = [trial.first_frame + f, f"{f / trial.rate:.6f}"]
            for m in range(trial.n_markers):
                row += [f"{v:.6f}" for v in trial.positions[f, m]] if trial.valid[f, m] else ["", "", ""]
            w.writerow(row)


def read_trial(path: str | os.PathLike, up_axis: str = "z", expected_rate: float | None = None,
               isolate: bool = False) -> Trial:
    """Read a C3D, TRC or CSV file, chosen by its suffix."""
    suffix = Path(path).suffix.lower()
    if Path(path).is_dir():
        raise TrialFormatError(str(path), "is a directory, not a trial file")
    if not Path(path).is_file():
        raise TrialFormatError(str(path), "no such file")
    if suffix == ".c3d":
        return read_c3d(path, up_axis, expected_rate, isolate)
    try:
        if suffix == ".trc":
            return read_trc(path, up_axis, expected_rate)
        if suffix == ".csv":
            return read_csv(path, up_axis, expected_rate)
    except UnicodeDecodeError as exc:
        raise TrialFormatError(str(path), f"not UTF-8 text: {exc.reason} at byte {exc.start}") from exc
    raise TrialFormatError(str(path), f"unknown trial format {suffix!r} (use .c3d, .trc or .csv)")
