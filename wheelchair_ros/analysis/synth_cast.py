"""A synthetic cluster-and-probe session (CAST, :mod:`cast`) with known landmarks.

Built on :func:`synth.generate` (whose default output is untouched): its noise-free run gives the
left arm's joint centres and the landmark markers LTUB, LLEP, LMEP, LRAD and LULN, and from them
each segment's frame:

* upper arm: origin the shoulder, x towards the elbow, z = the lateral direction (LLEP - LMEP),
  y = z cross x;
* forearm: origin the elbow, x towards the wrist, y along the styloid line (LRAD - LULN, which turns
  with the generator's pronation), z = x cross y.

LTUB, LLEP, LMEP are fixed in the upper arm's frame and LRAD, LULN in the forearm's, so rigid
plates of three markers in these frames (:data:`ARM_PLATE`, :data:`FOREARM_PLATE`: a few cm off the
segment) move exactly as the landmarks do. The session, as the ktk one (``test/data/ktk``):

* the clusters ``ArmL`` (the plate and LLEP, taped on the skin) and ``ForearmL`` (the plate);
* the landmarks ``acromion`` (LTUB), ``medial_epicondyle`` (LMEP), ``radial_styloid`` (LRAD) and
  ``ulnar_styloid`` (LULN), which are NOT markers of the trials: the truth holds them;
* a static trial (the pose of one frame held), one probing trial per landmark (another pose held,
  the probe's tip on the landmark, optionally drifting), and the propulsion trial (the generator's
  noisy trial without the four landmarks, with the plates).

Every marker gets Gaussian noise of ``noise`` (m, per coordinate), as the generator's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from wheelchair_ros.analysis import cast
from wheelchair_ros.analysis.synth import SynthConfig, SynthTruth, generate
from wheelchair_ros.analysis.trial import Trial

ARM_PLATE = {"ArmL1": (0.060, -0.045, 0.050), "ArmL2": (0.160, -0.045, 0.050), "ArmL3": (0.110, 0.045, 0.055)}
"""m in the upper arm's frame: a 100 mm plate on the proximal half of the arm, 50 mm lateral of its axis."""
FOREARM_PLATE = {"ForearmL1": (0.140, -0.045, 0.040), "ForearmL2": (0.240, -0.045, 0.040),
                 "ForearmL3": (0.190, 0.045, 0.045)}
"""m in the forearm's frame: a 100 mm plate on the distal forearm, 40 mm off its axis."""
PROBE = {"Pointer1": (0.0, 0.0, 0.100), "Pointer2": (0.0, 0.0, 0.200), "Pointer3": (0.060, 0.0, 0.200),
         "Pointer4": (-0.060, 0.0, 0.150)}
"""m in the probe's frame, the tip at the origin: a T-shaped pointer."""
LANDMARKS = {"acromion": ("LTUB", "ArmL"), "medial_epicondyle": ("LMEP", "ArmL"),
             "radial_styloid": ("LRAD", "ForearmL"), "ulnar_styloid": ("LULN", "ForearmL")}
"""Landmark -> (the generator's marker it is, the cluster carrying it)."""
CLUSTERS = {"ArmL": (*ARM_PLATE, "LLEP"), "ForearmL": tuple(FOREARM_PLATE)}
TIP_TOLERANCE_PER_NOISE = 8.0
"""The session's tip_tolerance in units of the marker noise: a probe held still on this geometry
shows a spread of 4.6-5.3 x the noise (the tip's jitter in the cluster's frame, seed 7), and the
default 5 mm suits the sub-millimetre noise of a lab, not this generator's 1 mm."""


@dataclass(frozen=True)
class CastConfig:
    """The session's knobs; ``synth`` is the propulsion trial's (no skin artefact: the bar is the
    marker noise). ``static_frame`` and ``probing_frames`` pick the held poses from that motion."""

    synth: SynthConfig = SynthConfig(duration=4.0, skin_artefact=0.0)
    static_frames: int = 240
    probing_length: int = 140
    static_frame: int = 0
    probing_frames: tuple[int, ...] = (30, 60, 90, 120)
    probe_drift: float = 0.0       # m the tip slides (linearly, along the segment) over each probing trial
    seed: int = 7

    @property
    def noise(self) -> float:
        return self.synth.noise


@dataclass(frozen=True)
class CastSession:
    """The trials, the probe and clusters as :mod:`cast` reads them, and the truth: ``truth``
    label -> (n, 3) landmark positions over the propulsion trial (labels ``acromion_L``, ...)."""

    static: Trial
    probing: dict[str, Trial]
    propulsion: Trial
    probe: cast.Probe
    spec: cast.ClusterSpec
    truth: dict[str, np.ndarray]
    synth_truth: SynthTruth
    config: CastConfig


def segment_frames(clean: Trial, truth: SynthTruth) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(rotation (n, 3, 3), origin (n, 3)) of the left upper arm and forearm (module docstring)."""
    unit = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    jc = truth.joint_centres_3d
    x = unit(jc["Lelbow"] - jc["Lshoulder"])
    z = unit(clean.marker("LLEP") - clean.marker("LMEP"))
    arm = np.stack([x, np.cross(z, x), z], axis=-1)
    x = unit(jc["Lwrist"] - jc["Lelbow"])
    y = unit(clean.marker("LRAD") - clean.marker("LULN"))
    fore = np.stack([x, y, np.cross(x, y)], axis=-1)
    return {"ArmL": (arm, jc["Lshoulder"]), "ForearmL": (fore, jc["Lelbow"])}


def _place(frame: tuple[np.ndarray, np.ndarray], local: dict[str, tuple]) -> dict[str, np.ndarray]:
    rot, origin = frame
    return {k: origin + rot @ np.asarray(v, float) for k, v in local.items()}


def _held(pose: dict[str, np.ndarray], labels: tuple[str, ...], n: int, noise: float, rng) -> np.ndarray:
    """(n, m, 3): the pose of one frame held for n frames, with noise; absent labels NaN."""
    pos = np.full((n, len(labels), 3), np.nan)
    for j, label in enumerate(labels):
        if label in pose:
            pos[:, j] = pose[label] + rng.normal(0.0, noise, (n, 3))
    return pos


def session(config: CastConfig = CastConfig()) -> CastSession:
    """The synthetic cluster-and-probe session (module docstring)."""
    cfg = config.synth
    trial, truth = generate(cfg)
    clean, _ = generate(replace(cfg, noise=0.0, skin_artefact=0.0, n_gaps=0))
    frames = segment_frames(clean, truth)
    rng = np.random.default_rng(config.seed)
    n = trial.n_frames
    plates = {**_place(frames["ArmL"], ARM_PLATE), **_place(frames["ForearmL"], FOREARM_PLATE)}
    landmark_labels = {lm: marker for lm, (marker, _) in LANDMARKS.items()}
    keep = [x for x in trial.labels if x not in landmark_labels.values()]
    labels = (*keep, *ARM_PLATE, *FOREARM_PLATE, *PROBE)
    pos = np.concatenate([trial.positions[:, [trial.index(x) for x in keep]],
                          np.stack([plates[k] for k in (*ARM_PLATE, *FOREARM_PLATE)], axis=1)
                          + rng.normal(0.0, cfg.noise, (n, len(plates), 3)),
                          np.full((n, len(PROBE), 3), np.nan)], axis=1)
    valid = np.concatenate([trial.valid[:, [trial.index(x) for x in keep]], np.ones((n, len(plates)), bool),
                            np.zeros((n, len(PROBE)), bool)], axis=1)
    meta = {"generator": "wheelchair_ros.analysis.synth_cast"}
    propulsion = Trial(labels, cfg.rate, pos, valid, source="synthetic propulsion", meta=meta)

    def pose_at(k: int) -> dict[str, np.ndarray]:
        markers = {x: clean.positions[k, clean.index(x)] for x in keep}
        markers.update({x: p[k] for x, p in plates.items()})
        return markers

    static = Trial(labels, cfg.rate, _held(pose_at(config.static_frame), labels, config.static_frames, cfg.noise, rng),
                   np.ones((config.static_frames, len(labels)), bool), source="synthetic static", meta=meta)
    probe_geometry = np.array(list(PROBE.values()))
    probing = {}
    for (name, (marker, cluster)), k in zip(LANDMARKS.items(), config.probing_frames):
        m = config.probing_length
        pose = pose_at(k)
        held = _held(pose, labels, m, cfg.noise, rng)
        rot_seg = frames[cluster][0][k]
        tip = clean.positions[k, clean.index(marker)] + np.linspace(0.0, config.probe_drift, m)[:, None] * rot_seg[:, 0]
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        rot = q * np.sign(np.diag(r))
        rot = rot * np.linalg.det(rot)                     # a proper rotation: the probe's orientation
        for j, label in enumerate(PROBE):
            held[:, labels.index(label)] = tip + rot @ probe_geometry[j] + rng.normal(0.0, cfg.noise, (m, 3))
        probing[name] = Trial(labels, cfg.rate, held, np.isfinite(held).all(axis=-1),
                              source=f"synthetic probing {name}", meta=meta)
    spec = cast.ClusterSpec({k: tuple(v) for k, v in CLUSTERS.items()},
                            {lm: cl for lm, (_, cl) in LANDMARKS.items()}, side="L",
                            tip_tolerance=TIP_TOLERANCE_PER_NOISE * cfg.noise, name="synthetic_cast",
                            source="synthetic clusters")
    probe = cast.Probe("synthetic_pointer", tuple(PROBE), probe_geometry, "synthetic probe")
    true = {spec.label(lm): clean.marker(marker) for lm, marker in landmark_labels.items()}
    return CastSession(static, probing, propulsion, probe, spec, true, truth, config)


def save(s: CastSession, out_dir: str | Path) -> dict[str, Path]:
    """Write the session as ``calibrate`` reads it: static.c3d, probing_<landmark>.c3d,
    propulsion.c3d, probe.yaml, clusters.yaml, and truth.npz (the landmarks over the propulsion)."""
    from wheelchair_ros.analysis import io

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"static": out / "static.c3d", "propulsion": out / "propulsion.c3d",
             "probe": out / "probe.yaml", "clusters": out / "clusters.yaml", "truth": out / "truth.npz"}
    io.write_c3d(s.static, paths["static"])
    io.write_c3d(s.propulsion, paths["propulsion"])
    for name, trial in s.probing.items():
        paths[f"probing_{name}"] = out / f"probing_{name}.c3d"
        io.write_c3d(trial, paths[f"probing_{name}"])
    paths["probe"].write_text(yaml.safe_dump({"name": s.probe.name, "markers": {
        k: [float(v) for v in p] for k, p in zip(s.probe.markers, s.probe.geometry)}}, sort_keys=False))
    paths["clusters"].write_text(yaml.safe_dump({"name": s.spec.name, "side": s.spec.side,
                                                 "tip_tolerance": s.spec.tip_tolerance,
                                                 "clusters": {k: list(v) for k, v in s.spec.clusters.items()},
                                                 "landmarks": dict(s.spec.landmarks)}, sort_keys=False))
    np.savez_compressed(paths["truth"], **s.truth)
    return paths
