"""Issue 13's lab quirks reproduced with the synthetic generator: each case writes a trial file as a
lab would export it and the marker set a user would write for it.

``build(name, out_dir) -> (trial_path, marker_set_path)``. The offline tests use them one rule at a
time; ``test_nodes_sci_quirk_replays.py`` replays each through the launched pipeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from wheelchair_ros.analysis import io, synth
from wheelchair_ros.analysis.trial import Trial

ROOT = Path(__file__).resolve().parents[1]
CHAIR_ROLES = {"CHAIR_REAR_L": {"labels": ["WheelchairRearL"]}, "CHAIR_REAR_R": {"labels": ["WheelchairRearR"]},
               "CHAIR_FRONT": {"labels": ["WheelchairFront"]}}


def hub_in_chair() -> np.ndarray:
    """The left hub in the chair frame, from the generator's layout in the athlete's plane (x back,
    y up): the rear chair markers 0.10 m behind the hubs at their height and 0.22 m to each side,
    the front one 0.80 m ahead and 0.15 m lower; the left hub 0.24 m to the left of the mid-plane."""
    forward = np.array([-0.90, -0.15]) / np.hypot(0.90, 0.15)       # rear midpoint -> front marker
    up = np.array([forward[1], -forward[0]])                          # its normal, pointing up
    hub = np.array([-0.10, 0.0])                                      # rear midpoint -> hub
    return np.array([hub @ forward, 0.24, hub @ up])


def motion_analysis_trc(trial: Trial, path: Path, *, virtual: tuple[str, ...], decimals: int) -> None:
    """``trial`` as a Motion Analysis export: names of virtual markers past the last data triplet
    (no columns), and a Time column printed to ``decimals`` places."""
    io.write_trc(trial, path)
    lines = path.read_text().splitlines()
    lines[3] += "".join(f"\t{name}\t\t" for name in virtual)
    for i in range(5, len(lines)):
        cells = lines[i].split("\t")
        cells[1] = f"{float(cells[1]):.{decimals}f}"
        lines[i] = "\t".join(cells)
    path.write_text("\n".join(lines) + "\n")


def marker_set(path: Path, roles: dict | None = None, **keys) -> Path:
    """The thesis marker set with top-level keys replaced and roles added, written to ``path``."""
    doc = yaml.safe_load((ROOT / "config" / "markers_thesis.yaml").read_text())
    doc["roles"].update(roles or {})
    doc.update(keys)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _without(trial: Trial, *suffixes: str) -> Trial:
    return trial.select([x for x in trial.labels if not x.endswith(suffixes)])


DURATION = 3.0          # s: 6 cycles of Piston Cycle 1 at 120 Hz


def build(name: str, out: Path) -> tuple[Path, Path]:
    """Write case ``name``'s trial and marker set into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    cfg = synth.SynthConfig(duration=DURATION, chair_markers=True, wheel_cluster=True)
    trial_path, ms = out / f"{name}.c3d", out / f"{name}_markers.yaml"
    if name == "chair_plane_no_trunk":
        trial, _ = synth.generate(cfg)
        io.write_c3d(_without(trial, "C7", "L5"), trial_path)
        marker_set(ms, CHAIR_ROLES, plane={"from": "chair", "offset": 0.19})
    elif name == "chair_hub_no_hub_marker":          # the hub as a previous analysis gives it
        trial, _ = synth.generate(cfg)
        io.write_c3d(_without(trial, "HUB"), trial_path)
        marker_set(ms, CHAIR_ROLES, hub={"from": "chair", "position": hub_in_chair().round(5).tolist()})
    elif name == "wheel_cluster":
        trial, _ = synth.generate(cfg)
        io.write_c3d(_without(trial, "RIM"), trial_path)
        marker_set(ms, wheel={"from": "cluster", "labels": list(synth.WHEEL_CLUSTER_LABELS)})
    elif name == "asset_prefix":
        trial, _ = synth.generate(synth.SynthConfig(duration=DURATION))
        labels = tuple(("BodyR:" if x.startswith("R") else "BodyL:") + x for x in trial.labels)
        io.write_c3d(Trial(labels=labels, rate=trial.rate, positions=trial.positions, valid=trial.valid), trial_path)
        marker_set(ms, ignore_label_prefix=True)
    elif name == "lab_export_trc":
        trial, _ = synth.generate(synth.SynthConfig(duration=DURATION, rate=150.0))
        trial_path = out / f"{name}.trc"
        motion_analysis_trc(trial, trial_path, virtual=tuple(f"V{i}" for i in range(6)), decimals=3)
        marker_set(ms)
    elif name == "hub_swap":
        _, corrupted, _, _ = synth.label_swap(synth.SynthConfig(duration=8.0))
        io.write_c3d(corrupted, trial_path)
        marker_set(ms)
    elif name == "recovery_pass":                    # the recovering hand dips to the rim moving backwards
        trial, _ = synth.generate(synth.SynthConfig(duration=DURATION, recovery_pass_depth=0.006,
                                                    recovery_pass_phase=0.3, recovery_pass_length=0.1))
        io.write_c3d(trial, trial_path)
        marker_set(ms)
    elif name == "overground":
        trial, _ = synth.generate(synth.SynthConfig(duration=DURATION, overground=True, volume_length=16.0))
        io.write_c3d(trial, trial_path)
        marker_set(ms)
    else:
        raise KeyError(name)
    return trial_path, ms


CASES = ("chair_plane_no_trunk", "chair_hub_no_hub_marker", "wheel_cluster", "asset_prefix", "lab_export_trc",
         "hub_swap", "recovery_pass", "overground")
