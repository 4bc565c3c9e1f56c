"""Report kind ``calibration``: a calibration file written by ``wheelchair-ros calibrate`` (CAST,
:mod:`wheelchair_ros.analysis.cast`; thesis 5.1 tracks taped landmarks, this is the probed variant).

The file holds each cluster's reference pose and each landmark's position in its cluster's frame
with its probe-tip spread; its ``provenance`` names the static and probing trials, the probe and
the clusters file. When those files are still there, the trials are read again (as ``calibrate``
reads them) and the page shows each cluster's fit residual per frame and per marker, and the tip's
distance from the landmark per probing frame; the landmarks found again must equal the file's
(:data:`AGREE_M`), otherwise the page warns. Without the trials it shows what the file holds and
says what it could not show. No thesis figure matches; there is no animation (nothing moves).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelchair_ros.report.errors import ReportSourceError
from wheelchair_ros.report.figures import pyplot
from wheelchair_ros.report.html import Figure, Page, Section, Table, bullets, png

NAME = "calibration"
DESCRIBES = "a `calibrate --out` file (YAML with format: wheelchair_ros.calibration/1)"
AGREE_M = 1e-9
"""A landmark found again from the same trials must equal the file's to this (m): the same code on
the same files (the file prints 17 significant digits)."""
MM = 1000.0


def recognise(path: Path) -> bool:
    from wheelchair_ros.analysis.cast import FORMAT

    if not (path.is_file() and path.suffix in (".yaml", ".yml")):
        return False
    head = path.read_bytes()[:4096].decode("utf-8", "replace")
    return "wheelchair-ros calibration" in head or FORMAT in head


def _found(name: str | None, cal_path: Path) -> Path | None:
    """A provenance file as recorded, else beside the calibration file (a folder moved whole)."""
    if not name:
        return None
    p = Path(name)
    for cand in (p, cal_path.parent / p.name):
        if cand.is_file():
            return cand
    return None


def trials_again(cal, path: Path):
    """(static trial, probe, {landmark: probing trial}) read as ``calibrate`` reads them, or the
    names of the files that are missing."""
    from wheelchair_ros.analysis import cast, io

    prov = cal.provenance
    names = {"static": prov.get("static"), "probe": prov.get("probe"),
             **{f"probing {k}": v for k, v in (prov.get("probing") or {}).items()}}
    found = {k: _found(v, path) for k, v in names.items()}
    missing = [f"{k} ({names[k]})" for k, v in found.items() if v is None]
    wanted = {lm.name for lm in cal.landmarks}
    missing += [f"probing {n} (not in the provenance)" for n in sorted(wanted - set(prov.get("probing") or {}))]
    if missing:
        return None, missing
    static = io.read_trial(str(found["static"]), isolate=True)
    probing = {lm.name: io.read_trial(str(found[f"probing {lm.name}"]), isolate=True) for lm in cal.landmarks}
    return (static, cast.read_probe(str(found["probe"])), probing), []


def marker_misses(cluster, trial) -> np.ndarray:
    """(n, m) distance (m) of each of the cluster's markers from where the fitted reference puts it
    (NaN where the marker or the fit is missing)."""
    from wheelchair_ros.analysis.cast import track_cluster

    fit = track_cluster(cluster, trial.labels, trial.positions, trial.valid, trial.source)
    idx = [trial.labels.index(m) for m in cluster.markers]
    miss = np.linalg.norm(fit.apply(cluster.reference) - trial.positions[:, idx, :], axis=-1)
    return np.where(fit.fitted[:, None] & trial.valid[:, idx], miss, np.nan)


def _stats(x) -> tuple:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return (float("nan"),) * 3
    return float(np.median(x)) * MM, float(np.percentile(x, 95)) * MM, float(np.max(x)) * MM


def residual_section(cal, static, probing, warnings: list[str]) -> Section:
    from wheelchair_ros.analysis.cast import track_cluster

    plt = pyplot()
    trials = {"static": static, **{f"probing {k}": t for k, t in probing.items()}}
    fig, axes = plt.subplots(len(trials), 1, figsize=(8, 1.7 * len(trials) + 0.8), squeeze=False, sharex=False)
    rows = []
    for ax, (key, trial) in zip(axes[:, 0], trials.items()):
        frames = trial.first_frame + np.arange(trial.n_frames)
        for c in cal.clusters:
            if not set(c.markers) <= set(trial.labels):
                continue
            res = track_cluster(c, trial.labels, trial.positions, trial.valid, trial.source).residual
            ax.plot(frames, MM * res, lw=0.8, label=c.name)
            over = int(np.sum(res > cal.residual_threshold))
            rows.append((key, c.name, int(np.sum(np.isfinite(res))), trial.n_frames, *_stats(res), over))
            if over:
                warnings.append(f"{key}: cluster {c.name} fit residual above residual_threshold "
                                f"({MM * cal.residual_threshold:g} mm) in {over} of {trial.n_frames} frames: those "
                                f"frames lose its landmarks")
        ax.axhline(MM * cal.residual_threshold, color="r", lw=0.7, ls="--", label="residual_threshold")
        ax.set_title(f"{key}: {trial.source}", fontsize=7)
        ax.set_ylabel("RMS fit residual (mm)", fontsize=7)
        ax.set_xlabel("capture frame number", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    per_frame = Figure(png(fig), "Each cluster's RMS rigid-fit residual per capture frame, per trial, with the "
                                 "residual threshold (no thesis figure).")
    table = Table(("trial", "cluster", "frames fitted", "frames", "median (mm)", "95th pct (mm)", "max (mm)",
                   "frames over threshold"), tuple(rows),
                  "Cluster fit residual (RMS distance of its markers from the fitted reference pose) per trial.")
    mrows, labels, medians = [], [], []
    for c in cal.clusters:
        misses = [marker_misses(c, t) for t in trials.values() if set(c.markers) <= set(t.labels)]
        allm = np.concatenate(misses) if misses else np.full((0, len(c.markers)), np.nan)
        for k, m in enumerate(c.markers):
            s = _stats(allm[:, k])
            mrows.append((c.name, m, *s))
            labels.append(m)
            medians.append(s[0])
    fig, ax = plt.subplots(figsize=(8, 3.0))
    ax.bar(range(len(labels)), medians, color="C0")
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=6)
    ax.set_ylabel("median distance from the fit (mm)")
    ax.set_xlabel("cluster marker")
    fig.tight_layout()
    per_marker = Figure(png(fig), "Each cluster marker's median distance from where the fitted reference pose puts "
                                  "it, over all trials (no thesis figure).")
    mtable = Table(("cluster", "marker", "median (mm)", "95th pct (mm)", "max (mm)"), tuple(mrows),
                   "Per marker: distance from the fitted reference pose over every frame of every trial.")
    return Section("Cluster fit residuals", (per_frame, table, per_marker, mtable))


def spread_section(cal, probe, probing, warnings: list[str]) -> Section:
    from wheelchair_ros.analysis.cast import probe_landmark

    plt = pyplot()
    parts = []
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar([lm.label for lm in cal.landmarks], [MM * lm.tip_spread for lm in cal.landmarks], color="C0")
    ax.axhline(MM * cal.tip_tolerance, color="r", lw=0.8, ls="--", label="tip_tolerance")
    ax.set_ylabel("probe-tip spread, 95th pct (mm)")
    ax.set_xlabel("landmark")
    ax.tick_params(axis="x", labelsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    parts.append(Figure(png(fig), "Each landmark's probe-tip spread (95th percentile of the tip's distance from the "
                                  "landmark, in its cluster's frame) against the tolerance (no thesis figure)."))
    if probing is not None:
        fig, axes = plt.subplots(len(cal.landmarks), 1, figsize=(8, 1.5 * len(cal.landmarks) + 0.8), squeeze=False)
        for ax, lm in zip(axes[:, 0], cal.landmarks):
            trial = probing[lm.name]
            r = probe_landmark(probe, cal.cluster(lm.cluster), trial, lm.name,
                               residual_threshold=cal.residual_threshold, tip_tolerance=np.inf)
            d = np.where(r.used, np.linalg.norm(r.tip_local - r.position, axis=-1), np.nan)
            ax.plot(trial.first_frame + np.arange(trial.n_frames), MM * d, lw=0.8)
            ax.axhline(MM * r.spread, color="k", lw=0.6, ls="--", label="spread (95th pct)")
            ax.set_title(f"{lm.label} in {lm.cluster}: {trial.source}", fontsize=7)
            ax.set_ylabel("tip distance (mm)", fontsize=7)
            ax.set_xlabel("capture frame number", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.legend(fontsize=6, loc="upper right")
            off = float(np.linalg.norm(r.position - lm.position))
            if off > AGREE_M or abs(r.spread - lm.tip_spread) > AGREE_M:
                warnings.append(f"landmark {lm.label}: its probing trial gives it {MM * off:.3g} mm from the file's "
                                f"position (spread {MM * r.spread:.3g} mm, the file {MM * lm.tip_spread:.3g} mm): the "
                                f"trial changed since the calibration was written; calibrate again")
        fig.tight_layout()
        parts.append(Figure(png(fig), "The probe tip's distance from the landmark (its median) per probing frame, "
                                      "in the cluster's frame (no thesis figure)."))
    rows = []
    for lm in cal.landmarks:
        rows.append((lm.label, lm.cluster, MM * lm.tip_spread, MM * cal.tip_tolerance, lm.frames))
        if not lm.tip_spread <= cal.tip_tolerance:
            warnings.append(f"landmark {lm.label}: tip spread {MM * lm.tip_spread:.3g} mm is not within tip_tolerance "
                            f"{MM * cal.tip_tolerance:g} mm: the probe moved on the skin; probe it again")
    parts.append(Table(("landmark", "cluster", "tip spread (mm)", "tolerance (mm)", "probing frames used"),
                       tuple(rows), "Probe-tip spread per landmark, as the calibration file holds it."))
    return Section("Probe-tip spreads per landmark", tuple(parts))


def landmarks_section(cal) -> Section:
    plt = pyplot()
    n = len(cal.clusters)
    fig, axes = plt.subplots(n, 2, figsize=(8, 3.2 * n), squeeze=False)
    rows = []
    for (axy, axz), c in zip(axes, cal.clusters):
        lms = [lm for lm in cal.landmarks if lm.cluster == c.name]
        for ax, (i, j, yl) in ((axy, (0, 1, "y (mm)")), (axz, (0, 2, "z (mm)"))):
            ax.plot(MM * c.reference[:, i], MM * c.reference[:, j], "o", color="C0", label="cluster markers")
            for m, p in zip(c.markers, c.reference):
                ax.annotate(m, (MM * p[i], MM * p[j]), fontsize=6)
            for lm in lms:
                ax.plot(MM * lm.position[i], MM * lm.position[j], "^", color="C3")
                ax.annotate(lm.label, (MM * lm.position[i], MM * lm.position[j]), fontsize=6, color="C3")
            ax.plot([0], [0], "k+", ms=8)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel(yl)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"cluster {c.name} frame", fontsize=8)
        for lm in lms:
            rows.append((lm.label, c.name, *(MM * lm.position)))
    fig.tight_layout()
    return Section("Landmarks in their cluster frames", (
        Figure(png(fig), "Each cluster's markers (blue) and its probed landmarks (red triangles) in the cluster's "
                         "frame, x-y and x-z, origin + at the markers' centroid (no thesis figure)."),
        Table(("landmark", "cluster", "x (mm)", "y (mm)", "z (mm)"), tuple(rows),
              "Landmark positions in their cluster's frame.")))


def build(path: Path, out: Path, **_) -> Page:
    import yaml

    from wheelchair_ros.analysis.cast import read_calibration
    from wheelchair_ros.errors import WheelchairError

    try:
        cal = read_calibration(path)
    except (WheelchairError, yaml.YAMLError, OSError) as exc:     # a YAML syntax error, a missing or bad field
        problem = getattr(exc, "problem", None) or str(exc).replace("\n", " ")
        raise ReportSourceError(str(path), f"the calibration file does not parse: {problem}; write it again with "
                                           f"`wheelchair-ros calibrate`") from None
    warnings: list[str] = []
    got, missing = trials_again(cal, path)
    sections = []
    if got is None:
        warnings.append("the trials the calibration was made from are not found (" + "; ".join(missing) + "): the "
                        "per-frame residuals and tip distances are not shown, only what the file holds")
        sections.append(spread_section(cal, None, None, warnings))
    else:
        static, probe, probing = got
        sections.append(residual_section(cal, static, probing, warnings))
        sections.append(spread_section(cal, probe, probing, warnings))
    sections.append(landmarks_section(cal))
    clusters = Table(("cluster", "markers", "static frames"),
                     tuple((c.name, ", ".join(c.markers), c.static_frames) for c in cal.clusters),
                     "The clusters and the static frames their reference pose was averaged over.")
    sections.append(Section("Clusters and provenance", (clusters, bullets(
        [f"{k}: {v}" for k, v in cal.provenance.items()]
        + [f"residual_threshold: {MM * cal.residual_threshold:g} mm", f"tip_tolerance: {MM * cal.tip_tolerance:g} mm"]))))
    return Page(title=f"Calibration: {len(cal.clusters)} clusters, {len(cal.landmarks)} landmarks "
                      f"({', '.join(lm.label for lm in cal.landmarks)})",
                meta=(f"source: {path} (calibrate --out)",), sections=tuple(sections), warnings=tuple(warnings))
