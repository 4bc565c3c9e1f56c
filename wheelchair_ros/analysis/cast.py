"""Landmarks from technical clusters and a probe: the CAST protocol (Cappozzo et al. 1995).

Many labs do not tape the thesis's landmarks (Table 3.1): they put rigid clusters of markers on the
segments and point at each landmark once with a probe. Three steps, one function each:

1. **Reference pose** (:func:`reference_pose`, static trial). A cluster is a list of at least three
   markers (a marker taped on the skin, e.g. a lateral epicondyle, may join one). In every static
   frame where all its markers are visible the cluster frame is built from its first three markers
   a, b, c: origin at the centroid of ALL the cluster's markers, x = unit(b - a),
   z = unit(x cross (c - a)), y = z cross x. The reference pose is each marker's mean position in
   that frame over those frames, re-centred on its centroid.
2. **Probing** (:func:`probe_landmark`, one trial per landmark). The probe's geometry (its markers
   in its own frame, the tip at the origin) is fitted to its visible markers each frame; the tip is
   then the fit's translation. The tip is expressed in the frame of the cluster that carries the
   landmark (tracked as in 3). Its componentwise median over the frames where both fits hold is the
   landmark's local position; its spread is the 95th percentile of the tip's distance from that
   median. A spread above ``tip_tolerance`` means the probe moved on the skin: an error.
3. **Tracking** (:func:`track`, :class:`CalibratedLandmarks`, any trial). Each cluster's best-fit
   rigid transform (R, t) from its reference pose to its visible markers (:func:`fit_rigid`:
   weighted Kabsch/SVD, thesis Appendix B, Eq. 4.10, with the reflection guard of
   :func:`rigid.closest_rotation`); its landmarks are R p + t. The fit residual is the RMS distance
   of the visible markers from their fitted positions. A frame with fewer than three visible
   markers, or a residual above ``residual_threshold``, loses the cluster's landmarks.

Every function takes (..., m, 3) positions and (..., m) validity and broadcasts over the leading
axes: one frame (m, 3) and a whole trial (n, m, 3) run the same code.

:class:`Calibration` is the calibration file (:func:`write_calibration`, :func:`read_calibration`).
No rclpy here.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.rigid import closest_rotation
from wheelchair_ros.analysis.trial import Trial

FORMAT = "wheelchair_ros.calibration/1"
MIN_MARKERS = 3
"""Markers a rigid fit needs (fewer leave the rotation about their line undetermined)."""
DEFAULT_RESIDUAL_THRESHOLD = 0.010
"""m. A cluster fit whose RMS residual exceeds this loses its landmarks in that frame. On the ktk
propulsion trial the rigid three-marker plates stay below 2 mm (ForearmR 95th percentile 0.33 mm,
ArmR1-3 0.09 mm); the upper-arm cluster with the skin-taped LateralEpicondyleR reaches 7.2 mm (its
95th percentile 7.0 mm: the skin slides over the epicondyle), so 10 mm keeps every frame of a
sound cluster, 1.4 x margin over that maximum, and still drops a frame where one of its plate
markers (43 mm apart) is swapped or mislabelled (residuals of 20 mm and more)."""
DEFAULT_TIP_TOLERANCE = 0.005
"""m. The largest probe-tip spread (95th percentile of the tip's distance from its median, in the
cluster's frame) a probing trial may have. The five ktk probing trials measure 0.6-2.4 mm (a probe
held by hand on the skin; the radial styloid's is the largest); 5 mm is 2.1 x the largest, and a
probe that slides 1 cm over the trial is refused."""
MIN_PROBING_FRAMES = 10
"""Frames (probe and cluster both tracked) a probing trial needs at least: a median and a 95th
percentile from fewer say little (0.14 s at the ktk trials' 69.5 Hz)."""
FRAME_RULE = ("origin: centroid of all the cluster's markers; x: unit(b - a); z: unit(x cross (c - a)); "
              "y: z cross x; a, b, c: the cluster's first three markers; reference: each marker's mean "
              "position in that frame over the static frames that see all of them, re-centred")


class CalibrationError(AnalysisError):
    """A clusters, probe or calibration file, or a trial, that a calibration cannot use. The message
    names the file (or trial), the cluster, landmark or field, and the rule."""

    def __init__(self, source: str, problem: str) -> None:
        self.source, self.problem = str(source), problem
        super().__init__(f"{self.source}: {problem}")


# --------------------------------------------------------------------------- the rigid fit

@dataclass(frozen=True)
class RigidFit:
    """A best-fit rigid transform per frame: ``target ~ rotation @ source + translation``.

    ``rotation`` (..., 3, 3), ``translation`` (..., 3), ``residual`` (...,) RMS distance (m) of the
    visible markers from their fitted positions, ``used`` (..., m) the markers fitted; ``fitted``
    (...,) True where at least :data:`MIN_MARKERS` were visible (else the rest is NaN)."""

    rotation: np.ndarray
    translation: np.ndarray
    residual: np.ndarray
    used: np.ndarray
    fitted: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Points (k, 3) given in the source's frame, in the target's: (..., k, 3)."""
        return np.einsum("...ij,kj->...ki", self.rotation, points) + self.translation[..., None, :]

    def inverse_apply(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) in the target's frame, in the source's: R^T (x - t)."""
        return np.einsum("...ji,...j->...i", self.rotation, points - self.translation)


def fit_rigid(source: np.ndarray, target: np.ndarray, valid: np.ndarray) -> RigidFit:
    """The rigid transform taking ``source`` (m, 3) onto the visible points of ``target`` (..., m, 3).

    Weighted Kabsch: centroids of the visible points only, C = sum_i y_i x_i^T over them, the
    closest proper rotation of C (Eq. 4.10, :func:`rigid.closest_rotation`, which replaces a
    reflection by the nearest rotation), t = y_bar - R x_bar. Frames with fewer than
    :data:`MIN_MARKERS` visible points get NaN and ``fitted`` False."""
    source = np.asarray(source, float)
    valid = np.asarray(valid, bool) & np.isfinite(target).all(axis=-1)
    w = valid.astype(float)[..., None]
    count = valid.sum(axis=-1)
    fitted = count >= MIN_MARKERS
    per = np.maximum(count, 1)[..., None]
    y = np.where(valid[..., None], target, 0.0)
    cy = y.sum(axis=-2) / per
    cx = (w * source).sum(axis=-2) / per
    rot = closest_rotation(w * (source - cx[..., None, :]), w * (y - cy[..., None, :]))
    trans = cy - np.einsum("...ij,...j->...i", rot, cx)
    miss = np.einsum("...ij,mj->...mi", rot, source) + trans[..., None, :] - y
    residual = np.sqrt((w[..., 0] * (miss ** 2).sum(axis=-1)).sum(axis=-1) / per[..., 0])
    rot = np.where(fitted[..., None, None], rot, np.nan)
    trans = np.where(fitted[..., None], trans, np.nan)
    residual = np.where(fitted, residual, np.nan)
    return RigidFit(rot, trans, residual, valid, fitted)


# --------------------------------------------------------------------------- input files

@dataclass(frozen=True)
class Probe:
    """A pointer: its markers' labels and positions (m) in its own frame, the tip at the origin."""

    name: str
    markers: tuple[str, ...]
    geometry: np.ndarray          # (m, 3)
    source: str = ""


@dataclass(frozen=True)
class ClusterSpec:
    """The clusters file: ``clusters`` name -> markers, ``landmarks`` name -> the cluster carrying it,
    ``side`` (the landmark labels are ``NAME_SIDE``, or ``NAME`` without a side)."""

    clusters: dict[str, tuple[str, ...]]
    landmarks: dict[str, str]
    side: str = ""
    residual_threshold: float = DEFAULT_RESIDUAL_THRESHOLD
    tip_tolerance: float = DEFAULT_TIP_TOLERANCE
    name: str = ""
    source: str = ""

    def label(self, landmark: str) -> str:
        return f"{landmark}_{self.side}" if self.side else landmark


def _mapping(data, source: str, what: str) -> dict:
    if not isinstance(data, dict) or not data:
        raise CalibrationError(source, f"{what} must be a non-empty mapping, got {type(data).__name__}")
    return data


def _name(value, source: str, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise CalibrationError(source, f"{what} must be a non-empty text, got {value!r}")
    return value


def _vector(value, source: str, what: str) -> np.ndarray:
    try:
        x = np.array(value, dtype=float)
    except (TypeError, ValueError):
        x = np.empty(0)
    if isinstance(value, (str, bytes)) or x.shape != (3,) or not np.isfinite(x).all():
        raise CalibrationError(source, f"{what} must be three finite numbers (x, y, z in m), got {value!r}")
    return x


def _positive(data: dict, key: str, default: float, source: str) -> float:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (np.isfinite(value) and value > 0):
        raise CalibrationError(source, f"{key} must be a positive number of metres, got {value!r}")
    return float(value)


def _number(data: dict, key: str, default: float, source: str, what: str) -> float:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CalibrationError(source, f"{what}.{key} must be a number, got {value!r}")
    return float(value)


def _count(data: dict, key: str, source: str, what: str) -> int:
    value = data.get(key, 0)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise CalibrationError(source, f"{what}.{key} must be a whole number >= 0, got {value!r}")
    return value


def _known(data: dict, keys: tuple[str, ...], source: str, what: str) -> None:
    extra = sorted(set(map(str, data)) - set(keys))
    if extra:
        raise CalibrationError(source, f"{what}: unknown field(s) {', '.join(extra)}; known: {', '.join(keys)}")


def _markers(value, source: str, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) and x for x in value):
        raise CalibrationError(source, f"{what} must be a list of marker labels, got {value!r}")
    if len(value) < MIN_MARKERS:
        raise CalibrationError(source, f"{what} lists {len(value)} marker(s); a cluster needs at least "
                                       f"{MIN_MARKERS} for a rigid fit")
    if len(set(value)) != len(value):
        raise CalibrationError(source, f"{what} lists a marker twice: {value}")
    return tuple(value)


def read_probe(path: str | Path) -> Probe:
    """A probe file: ``name`` (optional) and ``markers: {LABEL: [x, y, z], ...}`` in metres in the
    probe's frame, whose origin is the tip."""
    from wheelchair_ros.yamlsafe import read_yaml

    source = str(path)
    data = _mapping(read_yaml(path), source, "the probe file")
    _known(data, ("name", "markers"), source, "the probe file")
    markers = _mapping(data.get("markers"), source, "markers (label: [x, y, z] in the probe's frame, tip at 0)")
    if len(markers) < MIN_MARKERS:
        raise CalibrationError(source, f"markers: {len(markers)} given; a probe needs at least {MIN_MARKERS}")
    geometry = np.array([_vector(v, source, f"markers.{k}") for k, v in markers.items()])
    return Probe(str(data.get("name", Path(source).stem)), tuple(str(k) for k in markers), geometry, source)


def read_clusters(path: str | Path) -> ClusterSpec:
    """A clusters file: ``clusters: {NAME: [marker, ...]}``, ``landmarks: {NAME: CLUSTER}``, and
    optionally ``side``, ``residual_threshold`` and ``tip_tolerance`` (m), ``name``."""
    from wheelchair_ros.yamlsafe import read_yaml

    source = str(path)
    data = _mapping(read_yaml(path), source, "the clusters file")
    _known(data, ("name", "side", "clusters", "landmarks", "residual_threshold", "tip_tolerance"), source,
           "the clusters file")
    clusters = {_name(k, source, "a cluster name"): _markers(v, source, f"clusters.{k}")
                for k, v in _mapping(data.get("clusters"), source, "clusters").items()}
    owner: dict[str, str] = {}
    for name, markers in clusters.items():
        for m in markers:
            if m in owner:
                raise CalibrationError(source, f"marker {m} is in clusters {owner[m]} and {name}; a marker "
                                               f"belongs to one cluster")
            owner[m] = name
    landmarks = {}
    for k, v in _mapping(data.get("landmarks"), source, "landmarks (name: the cluster carrying it)").items():
        if not isinstance(v, str) or v not in clusters:
            raise CalibrationError(source, f"landmarks.{k}: cluster {v!r} is not among the clusters "
                                           f"({', '.join(clusters)})")
        landmarks[_name(k, source, "a landmark name")] = v
    side = data.get("side", "")
    if not isinstance(side, str):
        raise CalibrationError(source, f"side must be a text such as R or L, got {side!r}")
    return ClusterSpec(clusters, landmarks, side,
                       _positive(data, "residual_threshold", DEFAULT_RESIDUAL_THRESHOLD, source),
                       _positive(data, "tip_tolerance", DEFAULT_TIP_TOLERANCE, source),
                       str(data.get("name", Path(source).stem)), source)


# --------------------------------------------------------------------------- calibration

@dataclass(frozen=True)
class Cluster:
    """A cluster's markers and reference pose (m, in its frame: :data:`FRAME_RULE`)."""

    name: str
    markers: tuple[str, ...]
    reference: np.ndarray          # (m, 3)
    static_frames: int = 0         # static frames the reference was averaged over


@dataclass(frozen=True)
class Landmark:
    """A probed landmark: fixed in ``cluster``'s frame at ``position`` (m)."""

    name: str                      # as in the clusters file, e.g. acromion
    label: str                     # the column it becomes, e.g. acromion_R
    cluster: str
    position: np.ndarray           # (3,)
    tip_spread: float = float("nan")   # m, over its probing trial
    frames: int = 0                # probing frames the median was taken over


@dataclass(frozen=True)
class Calibration:
    """The calibration file's content. ``labels``: the marker labels it was made for (its clusters'
    markers, in order): a trial to track must have them all."""

    clusters: tuple[Cluster, ...]
    landmarks: tuple[Landmark, ...]
    residual_threshold: float = DEFAULT_RESIDUAL_THRESHOLD
    tip_tolerance: float = DEFAULT_TIP_TOLERANCE
    provenance: dict = field(default_factory=dict)
    source: str = ""

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m for c in self.clusters for m in c.markers)

    def cluster(self, name: str) -> Cluster:
        return next(c for c in self.clusters if c.name == name)


def _cluster_frame(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations whose columns are the axes x, y, z of :data:`FRAME_RULE`."""
    x = b - a
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, c - a)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def reference_pose(static: Trial, name: str, markers: tuple[str, ...]) -> Cluster:
    """A cluster's reference pose from the static trial (:data:`FRAME_RULE`); its markers must all
    be in the trial and seen together in at least one frame."""
    absent = [m for m in markers if m not in static.labels]
    if absent:
        raise CalibrationError(static.source, f"static trial: cluster {name}: no marker {', '.join(absent)} in the "
                                              f"trial (labels: {', '.join(static.labels)})")
    idx = [static.index(m) for m in markers]
    seen = static.valid[:, idx]
    counts = seen.sum(axis=0)
    if (counts > 0).sum() < MIN_MARKERS:
        shown = ", ".join(f"{m} in {int(k)}" for m, k in zip(markers, counts))
        raise CalibrationError(static.source, f"static trial: cluster {name} has fewer than {MIN_MARKERS} markers "
                                              f"visible (frames seen of {static.n_frames}: {shown}); a cluster "
                                              f"frame needs {MIN_MARKERS}: record a static trial that sees them")
    whole = seen.all(axis=1)
    if not whole.any():
        shown = ", ".join(f"{m} in {int(k)}" for m, k in zip(markers, counts))
        raise CalibrationError(static.source, f"static trial: cluster {name}: no frame sees all its markers "
                                              f"(frames seen of {static.n_frames}: {shown}); each needs a "
                                              f"reference position: drop the unseen one from the cluster")
    p = static.positions[whole][:, idx]
    frame = _cluster_frame(p[:, 0], p[:, 1], p[:, 2])
    local = np.einsum("nji,nmj->nmi", frame, p - p.mean(axis=1, keepdims=True)).mean(axis=0)
    local -= local.mean(axis=0)
    spread = np.linalg.svd(local, compute_uv=False)
    if spread[1] < 1e-3 * spread[0]:
        raise CalibrationError(static.source, f"static trial: cluster {name}: its markers lie on a line; a rigid "
                                              f"fit cannot tell its rotation about it")
    return Cluster(name, tuple(markers), local, int(whole.sum()))


@dataclass(frozen=True)
class ProbingResult:
    """One probing trial: per frame the tip in the cluster's frame (n, 3) and whether both fits held,
    the cluster's and the probe's fit residuals; the landmark's median position and the spread."""

    landmark: str
    source: str
    tip_local: np.ndarray
    used: np.ndarray
    cluster_residual: np.ndarray
    probe_residual: np.ndarray
    position: np.ndarray
    spread: float


def probe_tip(probe: Probe, trial: Trial) -> RigidFit:
    """The probe's fit in every frame of ``trial``; its ``translation`` is the tip (lab, m)."""
    absent = [m for m in probe.markers if m not in trial.labels]
    if absent:
        raise CalibrationError(trial.source, f"probing trial: no probe marker {', '.join(absent)} (probe "
                                             f"{probe.source or probe.name})")
    idx = [trial.index(m) for m in probe.markers]
    return fit_rigid(probe.geometry, trial.positions[:, idx], trial.valid[:, idx])


def probe_landmark(probe: Probe, cluster: Cluster, trial: Trial, landmark: str, *,
                   residual_threshold: float, tip_tolerance: float) -> ProbingResult:
    """The landmark's position in ``cluster``'s frame from one probing trial (module docstring, 2)."""
    tip = probe_tip(probe, trial)
    if not tip.fitted.any():
        seen = trial.valid[:, [trial.index(m) for m in probe.markers]].sum(axis=0)
        raise CalibrationError(trial.source, f"probing trial for {landmark}: the probe ({', '.join(probe.markers)}) "
                                             f"is never visible with {MIN_MARKERS} or more markers (frames seen: "
                                             f"{', '.join(f'{m} {int(k)}' for m, k in zip(probe.markers, seen))})")
    body = track_cluster(cluster, trial.labels, trial.positions, trial.valid, trial.source)
    ok = body.fitted & (body.residual <= residual_threshold) & tip.fitted & (tip.residual <= residual_threshold)
    if ok.sum() < MIN_PROBING_FRAMES:
        raise CalibrationError(trial.source, f"probing trial for {landmark}: only {int(ok.sum())} frames see both "
                                             f"the probe and cluster {cluster.name} with fit residuals at most "
                                             f"{residual_threshold * 1000:g} mm (probe fitted in "
                                             f"{int(tip.fitted.sum())}, cluster in {int(body.fitted.sum())}); need "
                                             f"{MIN_PROBING_FRAMES}")
    local = body.inverse_apply(tip.translation)
    position = np.median(local[ok], axis=0)
    spread = float(np.percentile(np.linalg.norm(local[ok] - position, axis=-1), 95))
    if spread > tip_tolerance:
        raise CalibrationError(trial.source, f"probing trial for {landmark}: the probe tip moves {spread * 1000:.1f} "
                                             f"mm in cluster {cluster.name}'s frame (95th percentile of its distance "
                                             f"from the median), more than tip_tolerance "
                                             f"{tip_tolerance * 1000:g} mm: repeat the trial holding the probe still, "
                                             f"or raise tip_tolerance in the clusters file")
    return ProbingResult(landmark, trial.source, local, ok, body.residual, tip.residual, position, spread)


@dataclass(frozen=True)
class CalibrationRun:
    """A calibration and what it was made from: ``residual`` trial ("static" or the landmark probed)
    -> cluster -> its fit residual per frame (n,) (every cluster whose markers the trial has), and
    each probing trial's :class:`ProbingResult` (``calibrate`` plots and reports them)."""

    calibration: Calibration
    residual: dict[str, dict[str, np.ndarray]]
    probing: dict[str, ProbingResult]


def check_probing(spec: ClusterSpec, landmarks: tuple[str, ...]) -> None:
    """Raise :class:`CalibrationError` unless ``landmarks`` (those with a probing trial) are exactly
    the clusters file's."""
    unknown = [k for k in landmarks if k not in spec.landmarks]
    if unknown:
        raise CalibrationError(spec.source, f"a probing trial for {', '.join(unknown)}, not among the landmarks "
                                            f"({', '.join(spec.landmarks)})")
    lacking = [k for k in spec.landmarks if k not in landmarks]
    if lacking:
        raise CalibrationError(spec.source, f"landmark(s) {', '.join(lacking)} have no probing trial: give "
                                            f"--probing {lacking[0]}=FILE")


def calibrate(static: Trial, probing: Mapping[str, Trial], probe: Probe, spec: ClusterSpec, *,
              provenance: Mapping | None = None) -> CalibrationRun:
    """The calibration (module docstring, steps 1-2) from a static trial and one probing trial per
    landmark of ``spec`` (``probing``: landmark name -> trial)."""
    check_probing(spec, tuple(probing))
    clusters = tuple(reference_pose(static, name, markers) for name, markers in spec.clusters.items())
    by_name = {c.name: c for c in clusters}
    residual = {key: {c.name: track_cluster(c, t.labels, t.positions, t.valid, t.source).residual
                      for c in clusters if set(c.markers) <= set(t.labels)}
                for key, t in (("static", static), *probing.items())}
    results = {name: probe_landmark(probe, by_name[spec.landmarks[name]], probing[name], name,
                                    residual_threshold=spec.residual_threshold, tip_tolerance=spec.tip_tolerance)
               for name in spec.landmarks}
    landmarks = tuple(Landmark(name, spec.label(name), spec.landmarks[name], r.position, r.spread, int(r.used.sum()))
                      for name, r in results.items())
    made = {"static": static.source, "probe": probe.source, "clusters": spec.source,
            "probing": {k: t.source for k, t in probing.items()},
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    made.update(provenance or {})
    cal = Calibration(clusters, landmarks, spec.residual_threshold, spec.tip_tolerance, made)
    return CalibrationRun(cal, residual, results)


# --------------------------------------------------------------------------- tracking

def _indices(calibration: Calibration, labels: tuple[str, ...], source: str) -> list[list[int]]:
    absent = [m for m in calibration.labels if m not in labels]
    if absent:
        named = f" {calibration.source}" if calibration.source else ""
        raise CalibrationError(source, f"the calibration{named} was made for labels "
                                       f"{', '.join(calibration.labels)}; the trial lacks {', '.join(absent)} "
                                       f"(labels: {', '.join(labels)}): calibrate with this marker set")
    return [[labels.index(m) for m in c.markers] for c in calibration.clusters]


def track_cluster(cluster: Cluster, labels: tuple[str, ...], positions: np.ndarray, valid: np.ndarray,
                  source: str = "trial") -> RigidFit:
    """One cluster's rigid fit (:func:`fit_rigid` of its reference pose) on a trial's (or a frame's)
    ``labels``, ``positions`` and ``valid``; the residual threshold is the caller's to apply."""
    absent = [m for m in cluster.markers if m not in labels]
    if absent:
        raise CalibrationError(source, f"cluster {cluster.name}: no marker {', '.join(absent)} in the trial")
    idx = [labels.index(m) for m in cluster.markers]
    return fit_rigid(cluster.reference, positions[..., idx, :], valid[..., idx])


@dataclass(frozen=True)
class Tracking:
    """Tracking of a calibration's clusters and landmarks (leading axes ``...`` = frames).

    ``positions`` (..., k, 3) and ``valid`` (..., k) of the landmarks (``labels``); ``residual``
    (..., n_clusters) the fit residuals (NaN where fewer than 3 markers); ``used`` per cluster
    (..., m) the markers fitted; ``too_few`` and ``over_threshold`` (..., n_clusters) why a cluster
    lost its landmarks in a frame, by the calibration's ``residual_threshold``."""

    labels: tuple[str, ...]
    clusters: tuple[str, ...]
    positions: np.ndarray
    valid: np.ndarray
    residual: np.ndarray
    used: dict[str, np.ndarray]
    too_few: np.ndarray
    over_threshold: np.ndarray
    residual_threshold: float = DEFAULT_RESIDUAL_THRESHOLD
    _owners: tuple[tuple[str, str], ...] = ()      # (landmark label, its cluster)

    def lost(self, cluster: str) -> np.ndarray:
        """0-based frame indices where ``cluster`` lost its landmarks (a trial: leading axis = frames)."""
        k = self.clusters.index(cluster)
        return np.flatnonzero(self.too_few[..., k] | self.over_threshold[..., k])

    def report(self, first_frame: int) -> tuple[str, ...]:
        """One line per cluster that lost its landmarks in some frames of a trial: how many, why, and
        where (capture frame numbers, ``first_frame`` + index; runs as FIRST-LAST)."""
        lines = []
        for k, name in enumerate(self.clusters):
            lost = self.lost(name)
            if not len(lost):
                continue
            cuts = np.flatnonzero(np.diff(lost) > 1)
            runs = [(lost[a], lost[b]) for a, b in zip(np.r_[0, cuts + 1], np.r_[cuts, len(lost) - 1])]
            where = ", ".join(f"{a + first_frame}" if a == b else f"{a + first_frame}-{b + first_frame}"
                              for a, b in runs)
            lines.append(f"cluster {name} lost its landmarks ({', '.join(lm for lm, c in self._owners if c == name)}) "
                         f"in {len(lost)} of {self.too_few.shape[0]} frames: fewer than {MIN_MARKERS} markers "
                         f"visible in {int(self.too_few[:, k].sum())}, fit residual over "
                         f"{self.residual_threshold * 1000:g} mm in {int(self.over_threshold[:, k].sum())}; "
                         f"frames {where}")
        return tuple(lines)


class CalibratedLandmarks:
    """A calibration planned on a source's ``labels``: the landmark columns it adds (``labels``,
    e.g. ``acromion_R``), computed per frame or per trial with the same code (:meth:`compute`).

    Raises :class:`CalibrationError` when ``labels`` lack a marker of the calibration's clusters
    (a calibration made for other labels)."""

    def __init__(self, calibration: Calibration, labels: tuple[str, ...], *, source: str = "trial") -> None:
        self.calibration = calibration
        self.source_labels = tuple(labels)
        self._idx = _indices(calibration, self.source_labels, source)
        self.clusters = tuple(c.name for c in calibration.clusters)
        self.labels = tuple(lm.label for lm in calibration.landmarks)
        self._owner = [self.clusters.index(lm.cluster) for lm in calibration.landmarks]
        self._local = [np.array([lm.position for lm in calibration.landmarks if lm.cluster == c.name]).reshape(-1, 3)
                       for c in calibration.clusters]
        self._order = np.argsort(np.concatenate([[j for j, lm in enumerate(calibration.landmarks)
                                                  if lm.cluster == c.name] for c in calibration.clusters]
                                                ).astype(int), kind="stable")

    def track(self, positions: np.ndarray, valid: np.ndarray) -> Tracking:
        """Every cluster's fit and the landmarks on ``positions`` (..., m, 3), ``valid`` (..., m)."""
        positions = np.asarray(positions, float)
        valid = np.asarray(valid, bool)
        lead = positions.shape[:-2]
        threshold = self.calibration.residual_threshold
        points, oks, residuals, too_few, over, used = [], [], [], [], [], {}
        for c, idx, local in zip(self.calibration.clusters, self._idx, self._local):
            fit = fit_rigid(c.reference, positions[..., idx, :], valid[..., idx])
            high = fit.fitted & ~(fit.residual <= threshold)
            ok = fit.fitted & ~high
            points.append(np.where(ok[..., None, None], fit.apply(local), np.nan))
            oks.append(np.broadcast_to(ok[..., None], lead + (len(local),)))
            residuals.append(fit.residual)
            too_few.append(~fit.fitted)
            over.append(high)
            used[c.name] = fit.used
        pos = np.concatenate(points, axis=-2)[..., self._order, :]
        ok = np.concatenate(oks, axis=-1)[..., self._order]
        return Tracking(self.labels, self.clusters, pos, ok, np.stack(residuals, axis=-1), used,
                        np.stack(too_few, axis=-1), np.stack(over, axis=-1), threshold,
                        tuple((lm.label, lm.cluster) for lm in self.calibration.landmarks))

    def compute(self, positions: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Landmark positions (..., k, 3) (NaN where lost), their validity (..., k) and the clusters'
        fit residuals (..., n_clusters), from ``positions`` (..., m, 3) and ``valid`` (..., m)."""
        t = self.track(positions, valid)
        return t.positions, t.valid, t.residual


def track(calibration: Calibration, trial: Trial) -> Tracking:
    """:meth:`CalibratedLandmarks.track` over a whole trial."""
    return CalibratedLandmarks(calibration, trial.labels, source=trial.source).track(trial.positions, trial.valid)


# --------------------------------------------------------------------------- the file

def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, float).ravel()]


def calibration_dict(cal: Calibration) -> dict:
    """The calibration file's content as plain YAML types (see :func:`write_calibration`)."""
    return {
        "format": FORMAT,
        "labels": list(cal.labels),
        "residual_threshold": float(cal.residual_threshold),
        "tip_tolerance": float(cal.tip_tolerance),
        "frame": FRAME_RULE,
        "clusters": {c.name: {"markers": list(c.markers),
                              "reference": {m: _floats(p) for m, p in zip(c.markers, c.reference)},
                              "static_frames": int(c.static_frames)} for c in cal.clusters},
        "landmarks": {lm.label: {"landmark": lm.name, "cluster": lm.cluster, "position": _floats(lm.position),
                                 "tip_spread": float(lm.tip_spread), "probing_frames": int(lm.frames)}
                      for lm in cal.landmarks},
        "provenance": {k: (dict(v) if isinstance(v, Mapping) else str(v)) for k, v in cal.provenance.items()},
    }


HEADER = """# wheelchair-ros calibration (CAST): clusters' reference poses and probed landmarks, metres.
# Made by `wheelchair-ros calibrate`; read by `analyze --calibration` and `launch --calibration`.
# clusters.NAME.reference: each marker in the cluster's frame (see `frame`); landmarks.LABEL.position:
# the landmark in its cluster's frame. A trial to track needs every label in `labels`; a frame whose
# cluster fit residual (RMS, m) exceeds residual_threshold loses that cluster's landmarks.
"""


def write_calibration(cal: Calibration, path: str | Path) -> Path:
    """Write the calibration file (YAML, :data:`HEADER` then :func:`calibration_dict`)."""
    import yaml

    path = Path(path)
    path.write_text(HEADER + yaml.safe_dump(calibration_dict(cal), sort_keys=False, width=110, default_flow_style=None))
    return path


def read_calibration(path: str | Path) -> Calibration:
    """A calibration file (through :mod:`wheelchair_ros.yamlsafe`); every field is checked and a
    bad one raises :class:`CalibrationError` naming it."""
    from wheelchair_ros.yamlsafe import read_yaml

    source = str(path)
    data = _mapping(read_yaml(path), source, "the calibration file")
    if data.get("format") != FORMAT:
        raise CalibrationError(source, f"format: {data.get('format')!r}, expected {FORMAT!r} (a file written by "
                                       f"`wheelchair-ros calibrate`)")
    clusters = []
    for name, c in _mapping(data.get("clusters"), source, "clusters").items():
        c = _mapping(c, source, f"clusters.{name}")
        markers = _markers(c.get("markers"), source, f"clusters.{name}.markers")
        ref = _mapping(c.get("reference"), source, f"clusters.{name}.reference")
        if sorted(ref) != sorted(markers):
            raise CalibrationError(source, f"clusters.{name}.reference must give each of its markers "
                                           f"({', '.join(markers)}), got {', '.join(map(str, ref))}")
        clusters.append(Cluster(str(name), markers,
                                np.array([_vector(ref[m], source, f"clusters.{name}.reference.{m}") for m in markers]),
                                _count(c, "static_frames", source, f"clusters.{name}")))
    names = [c.name for c in clusters]
    landmarks = []
    for label, lm in _mapping(data.get("landmarks"), source, "landmarks").items():
        lm = _mapping(lm, source, f"landmarks.{label}")
        if lm.get("cluster") not in names:
            raise CalibrationError(source, f"landmarks.{label}.cluster: {lm.get('cluster')!r} is not among the "
                                           f"clusters ({', '.join(names)})")
        landmarks.append(Landmark(str(lm.get("landmark", label)), str(label), lm["cluster"],
                                  _vector(lm.get("position"), source, f"landmarks.{label}.position"),
                                  _number(lm, "tip_spread", float("nan"), source, f"landmarks.{label}"),
                                  _count(lm, "probing_frames", source, f"landmarks.{label}")))
    labels = [m for c in clusters for m in c.markers]
    if data.get("labels") != labels:
        raise CalibrationError(source, f"labels: {data.get('labels')!r} are not the clusters' markers "
                                       f"{labels!r}")
    prov = data.get("provenance", {})
    return Calibration(tuple(clusters), tuple(landmarks),
                       _positive(data, "residual_threshold", DEFAULT_RESIDUAL_THRESHOLD, source),
                       _positive(data, "tip_tolerance", DEFAULT_TIP_TOLERANCE, source),
                       prov if isinstance(prov, dict) else {}, source)


def landmark_notes(calibration: Calibration, trial) -> list[str]:
    """One line per cluster of a calibration tracked over ``trial``: its landmarks, the fit residual
    (median, 95th percentile) and the frames lost (with :meth:`Tracking.report`'s reasons)."""
    tracking = track(calibration, trial)
    lines = []
    for k, name in enumerate(tracking.clusters):
        r = tracking.residual[:, k]
        ok = np.isfinite(r)
        owned = [lm.label for lm in calibration.landmarks if lm.cluster == name]
        stats = (f"fit residual median {np.median(r[ok]) * 1000:.2f} mm, 95th percentile "
                 f"{np.percentile(r[ok], 95) * 1000:.2f} mm" if ok.any() else "never tracked")
        lines.append(f"landmarks {', '.join(owned)} from cluster {name} ({calibration.source}): {stats}, "
                     f"{len(tracking.lost(name))} of {trial.n_frames} frames lost")
    return lines + list(tracking.report(trial.first_frame))
