"""Files of ``analyze --causal``: what each live topic carries, one CSV per topic, full precision.

Rows are capture frame numbers (index + the trial's first frame), as on the topics. Values are
written with 17 significant digits, so a comparison with the topics is not limited by the files.

* ``markers_filtered.csv`` -- ``markers/filtered``: per marker x, y, z (m, z-up) and valid;
* ``sagittal.csv`` -- ``sagittal``: the plane (origin, normal, e_x, e_y) and per marker x, y,
  out_of_plane (m) and valid;
* ``angles.csv`` -- ``angles``: the seven angles (rad) and their rates (rad/s), on frames with rates;
* ``energies.csv`` -- ``energies``: potential, kinetic and rotational energy (J) per segment;
* ``events.csv`` -- ``events``: kind and frame, in the order the stream emits them;
* ``cycles.yaml`` -- ``cycles``: each closed cycle's frames and its ten clinical parameters, and
  ``files``: what -> path of every file the run was made from (trial, marker set, athlete, the
  nodes' parameter file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from wheelchair_ros.analysis.angles import ANGLE_KEYS
from wheelchair_ros.analysis.clinical import clinical_parameters
from wheelchair_ros.analysis.kinematics import SEGMENTS, TERMS
from wheelchair_ros.analysis.streaming import CausalResult


def _write(path: Path, header: list[str], rows: np.ndarray) -> Path:
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    return path


def write_causal(result: CausalResult, out: Path, *, files: dict[str, str] | None = None) -> dict[str, Path]:
    """Write the per-topic files of a causal run into ``out``; returns name -> path. ``files``
    (what -> path) goes into cycles.yaml (default: the trial's own file only)."""
    out.mkdir(parents=True, exist_ok=True)
    t = result.trial
    frame = (np.arange(t.n_frames) + t.first_frame)[:, None].astype(float)
    labels = t.labels
    paths = {}
    cols = [f"{m}_{a}" for m in labels for a in ("x", "y", "z", "valid")]
    rows = np.concatenate([result.filtered, result.valid[..., None]], axis=-1).reshape(t.n_frames, -1)
    paths["markers_filtered"] = _write(out / "markers_filtered.csv", ["frame"] + cols, np.hstack([frame, rows]))
    p = result.plane
    plane_cols = [f"{v}_{a}" for v in ("origin", "normal", "e_x", "e_y") for a in "xyz"]
    cols = [f"{m}_{a}" for m in labels for a in ("x", "y", "out_of_plane", "valid")]
    rows = np.concatenate([result.xy, result.out_of_plane[..., None], result.valid[..., None]], axis=-1)
    paths["sagittal"] = _write(out / "sagittal.csv", ["frame"] + plane_cols + cols,
                               np.hstack([frame, p.origin, p.normal, p.e_x, p.e_y, rows.reshape(t.n_frames, -1)]))
    k = result.kinematics
    rated = np.ones(t.n_frames, bool)                # the frames the stream gives rates for
    rated[[0, -1] if result.options.rate_estimate == "central" else [0]] = False
    paths["angles"] = _write(out / "angles.csv", ["frame"] + list(ANGLE_KEYS) + [f"{a}_rate" for a in ANGLE_KEYS],
                             np.hstack([frame, k.angles, k.rates])[rated])
    paths["energies"] = _write(out / "energies.csv", ["frame"] + [f"{s}_{e}" for s in SEGMENTS for e in TERMS],
                               np.hstack([frame, k.energies.reshape(t.n_frames, -1)])[rated])
    (out / "events.csv").write_text("kind,frame\n" + "".join(f"{kind},{f + t.first_frame}\n"
                                                             for kind, f in result.events))
    paths["events"] = out / "events.csv"
    cycles = []
    for cp in result.cycles:
        c = clinical_parameters(cp, wheel_speed=result.options.wheel_speed)
        cycles.append({"contact_frame": cp.contact_frame + t.first_frame,
                       "release_frame": cp.release_frame + t.first_frame,
                       "next_contact_frame": cp.next_contact_frame + t.first_frame, **c.as_dict()})
    used = dict(files or {"trial": str(t.source)})
    doc = {"files": used, "definitions": dict(result.definitions),
           **(result.availability.as_dict() if result.availability is not None else {}),
           "messages": list(result.messages), "cycles": cycles}
    (out / "cycles.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    paths["cycles"] = out / "cycles.yaml"
    return paths
