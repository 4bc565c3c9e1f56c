"""CSV and YAML outputs of :func:`wheelchair_ros.analysis.pipeline.analyze`."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import numpy as np
import yaml

from wheelchair_ros.analysis.availability import HUB_VECTOR, PLANAR_ARM, WHEEL
from wheelchair_ros.analysis.clinical import DEFAULT_WHEEL_SPEED, FIELDS, ClinicalParameters, clinical_parameters
from wheelchair_ros.analysis.cycles import inverse_trajectory
from wheelchair_ros.analysis.pipeline import AnalysisResult


def _write_columns(path: Path, columns: dict[str, np.ndarray]) -> None:
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], float) for k in names])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        isfinite = math.isfinite
        w.writerows(["" if not isfinite(v) else f"{v:.6g}" for v in row] for row in data.tolist())


def write_tables(result: AnalysisResult, out: Path, system: str = "athlete_piston.yaml", *,
                 wheel_speed: str = DEFAULT_WHEEL_SPEED, files: dict[str, str] | None = None) -> dict[str, Path]:
    """angles.csv (rad and rad/s, with _deg and _deg_s copies), energies.csv (J), cycles.csv/.yaml
    (the clinical parameters of each cycle), report.yaml, and the solver inputs (``system`` names
    the model configuration they are for). ``wheel_speed`` names the wheel-speed definition
    (:data:`wheelchair_ros.analysis.clinical.WHEEL_SPEED_DEFINITIONS`); ``files`` (what -> path:
    trial, marker set, athlete) goes into report.yaml, so the result names the files it used."""
    out.mkdir(parents=True, exist_ok=True)
    t = result.trial.times
    frame = result.trial.first_frame + np.arange(result.trial.n_frames)
    ang = {"frame": frame, "time": t}
    for k, v in result.angles.items():
        ang[k] = v
        ang[f"{k}_deg_s" if "omega" in k else f"{k}_deg"] = np.rad2deg(v)
    for joint, ja in result.joint3d.items():
        for comp in ("flexion", "abduction", "rotation"):
            ang[f"{joint}_{comp}_3d_deg"] = np.rad2deg(getattr(ja, comp))
        ang[f"{joint}_gimbal_flag"] = ja.gimbal.astype(float)
    en = {"frame": frame, "time": t}
    for model, e in result.energies.items():
        for seg, s in e.segments.items():
            en[f"{model}_{seg}_potential"] = s.potential
            en[f"{model}_{seg}_kinetic"] = s.kinetic
            en[f"{model}_{seg}_rotational"] = s.rotational
        if e.segments:
            en[f"{model}_total"] = e.total
    paths = {"angles": out / "angles.csv", "energies": out / "energies.csv", "cycles_csv": out / "cycles.csv",
             "cycles_yaml": out / "cycles.yaml", "report": out / "report.yaml"}
    _write_columns(paths["angles"], ang)
    _write_columns(paths["energies"], en)
    first = result.trial.first_frame      # capture frame numbers, like report.yaml
    rows = [{"contact_frame": c.contact_frame + first, "release_frame": c.release_frame + first,
             "next_contact_frame": c.next_contact_frame + first,
             **clinical_parameters(c, wheel_speed=wheel_speed).as_dict()} for c in result.cycles]
    with open(paths["cycles_csv"], "w", newline="") as fh:
        if rows:
            keys = [k for k in rows[0] if k != "notes"]
            w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
    paths["cycles_yaml"].write_text(yaml.safe_dump({"cycles": rows}, sort_keys=False))
    paths.update(_write_solver_inputs(result, out, system, wheel_speed))
    ev = result.cutoff_evidence
    report = {
        "source": result.trial.source, "files": dict(files or {"trial": str(result.trial.source)}),
        "rate_hz": result.trial.rate, "frames": result.trial.n_frames,
        "accommodations": list(result.trial.notes),
        "first_frame": result.trial.first_frame, "roles": dict(result.roles.label),
        "unavailable_roles": {r: result.roles.reasons.get(r, "") for r in result.roles.unavailable},
        "definitions": result.definitions, **result.availability.as_dict(),
        "hub_fit": result.fitted_hub,
        "gaps": result.gaps.as_dict(first_frame=result.trial.first_frame),
        "jumps_and_swaps": result.jumps.as_dict() if result.jumps is not None else {},
        "filter": {"kind": "Butterworth low-pass, designed order 2, forward-backward (zero lag, effective order 4),"
                           " cutoff corrected on the pre-warped frequency",
                   "cutoff_method": type(ev).__name__ if ev is not None else "fixed",
                   "cutoff_hz": {lab: [round(float(c), 3) for c in result.cutoff[i]]
                                 for i, lab in enumerate(result.trial.labels)}},
        "push_detection": {"push_distance_m": result.pushes.push_distance, "threshold_m": result.pushes.threshold,
                           "contacts": (result.pushes.contacts + result.trial.first_frame).tolist(),
                           "releases": (result.pushes.releases + result.trial.first_frame).tolist(),
                           "min_push_frames": result.pushes.min_push_frames,
                           "rejected": [{"first_frame": r.first + result.trial.first_frame,
                                         "last_frame": r.last + result.trial.first_frame, "reason": r.reason}
                                        for r in result.pushes.rejected],
                           "frame_numbering": "capture frame numbers (first_frame based)"},
        "messages": [*result.messages, *solver_input_notes(result)],
    }
    paths["report"].write_text(yaml.safe_dump(report, sort_keys=False))
    return paths


def median_clinical_parameters(result: AnalysisResult, *, wheel_speed: str = DEFAULT_WHEEL_SPEED
                               ) -> ClinicalParameters | None:
    """The ten clinical parameters, median over the cycles (None without cycles)."""
    per = [clinical_parameters(c, wheel_speed=wheel_speed) for c in result.cycles]
    if not per:
        return None
    with warnings.catch_warnings():          # a parameter unavailable in every cycle stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(np.array([[getattr(p, k) for k in FIELDS] for p in per]), axis=0)
    return ClinicalParameters.from_si(dict(zip(FIELDS, median)), wheel_speed_definition=wheel_speed,
                                      notes=(f"median over {len(per)} cycles",))


INVERSE_NEEDS_WHEEL = ("the inverse solution (wheelchair-ros inverse) needs the wheel angle through the recovery, "
                       "from a rim marker or a wheel cluster (the marker set's wheel: definition)")
"""Why a trial without a wheel measurement gets no inverse/ trajectories (analyze's note, inverse's error)."""

UNMEASURED_BECAUSE = {
    "wheel_speed_deg_s": (WHEEL, "no wheel angle in this trial"),
    "hub_distance_m": (HUB_VECTOR, "no shoulder-hub vector in this trial"),
    "hub_angle_deg": (HUB_VECTOR, "no shoulder-hub vector in this trial"),
    "elbow_limit_deg": (PLANAR_ARM, "no planar arm angles in this trial"),
    "upper_arm_end_deg": (PLANAR_ARM, "no planar arm angles in this trial"),
    "release1_time_s": (PLANAR_ARM, "no planar arm angles in this trial"),
}
"""Stroke parameter -> the chain output it is measured from (:mod:`..availability`) and what its
absence means; the other parameters need only the pushes and cycles."""


CYCLE_NOTE_ABOUT = {"wheel_speed_deg_s": "wheel speed", "elbow_limit_deg": "parameters 8-10",
                    "upper_arm_end_deg": "parameters 8-10", "release1_time_s": "parameters 8-10"}
"""Stroke parameter -> the words of the cycle note (:func:`..cycles.cycle_parameters`) that says
why a measured output still gives it no value (e.g. no free-wheel deceleration for Eq. 3.1)."""


def unmeasured_reason(result: AnalysisResult, name: str) -> str:
    """Why the stroke parameter ``name`` has no value in any cycle of ``result``."""
    output, short = UNMEASURED_BECAUSE.get(name, (None, ""))
    if output is not None and not result.availability.can(output):
        return f"{short}: {result.availability.not_computed[output]}"
    about = CYCLE_NOTE_ABOUT.get(name)
    said = [n for c in result.cycles for n in c.notes if about and about in n and "unavailable" in n]
    return said[0] if said else f"no value in any of the {len(result.cycles)} cycles (see cycles.csv)"


def forward_release_angle(result: AnalysisResult, wheel_speed: str) -> float:
    """The release angle (deg) as the solver's Push needs it: the contact angle plus the hand's
    forward turn about the hub (0-360 deg), each cycle's, median over the cycles. The recorded angles lie in
    (-180, 180] deg, so a push that passes 180 deg (the ktk session's, about 187 deg) has a release
    angle below its contact angle; the push detector only accepts forward turns, so the turn is
    taken modulo 360 deg. For a push that does not pass 180 deg this is the recorded release angle."""
    per = [clinical_parameters(c, wheel_speed=wheel_speed) for c in result.cycles]
    contact = np.array([p.wheel_contact_angle for p in per])
    turn = np.mod(np.array([p.wheel_release_angle for p in per]) - contact, 2 * np.pi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return math.degrees(float(np.nanmedian(contact + turn)))


def solver_input_notes(result: AnalysisResult) -> list[str]:
    """What the solver inputs lack, for analyze's notes and report.yaml: no inverse/ trajectories
    without a wheel angle."""
    if not result.cycles or "wheel_angle" in result.angles:
        return []
    why = result.availability.not_computed.get(WHEEL, "no wheel angle")
    return [f"no inverse/ trajectories written: {INVERSE_NEEDS_WHEEL}, which this trial lacks ({why})"]


def _write_solver_inputs(result: AnalysisResult, out: Path, system: str, wheel_speed: str) -> dict[str, Path]:
    """stroke_parameters.yaml (median over cycles, in the stroke solver's layout) and one
    inverse-solution CSV per cycle (``t_s,upper_arm_deg,forearm_deg,wheel_deg``).

    A parameter that no cycle measures is left out of ``parameters:``, with a comment naming it, why
    and how to give it (:func:`wheelchair_ros.model.clinical.unmeasured_comment`), never written as
    NaN: ``solve`` on the file then lists what to supply."""
    from wheelchair_ros.model.clinical import unmeasured_comment

    if not result.cycles:
        return {}
    median = median_clinical_parameters(result, wheel_speed=wheel_speed).to_stroke_parameters()
    measured = {name: getattr(median, name) for name in median.CLINICAL if math.isfinite(getattr(median, name))}
    wrapped = "release_angle_deg" in measured and measured["release_angle_deg"] < measured.get("contact_angle_deg",
                                                                                              -math.inf)
    if wrapped:      # a push past 180 deg: the solver turns the wheel forward from contact to release
        measured["release_angle_deg"] = forward_release_angle(result, wheel_speed)
    unmeasured = [name for name in median.CLINICAL if name not in measured]
    doc = {"source": result.trial.source, "cycles": len(result.cycles),
           "note": f"median over the trial's cycles; wheel speed definition {wheel_speed!r} "
                   f"(wheelchair_ros.analysis.clinical); pushrim radius = the planar wrist-hub push distance",
           "wheel_speed_definition": wheel_speed,
           "system": system, "pushrim_radius_m": float(result.pushrim_radius)}
    comments = [unmeasured_comment(name, unmeasured_reason(result, name)) for name in unmeasured]
    if wrapped:
        comments.append(f"# release_angle_deg: the contact angle plus the hand's forward turn about the hub; "
                        f"cycles.csv gives it in (-180, 180] deg ({median.release_angle_deg:.6g})")
    if "wheel_angle" not in result.angles:
        comments.append(f"# no inverse/ trajectories: {INVERSE_NEEDS_WHEEL}, which this trial lacks")
    text = (yaml.safe_dump(doc, sort_keys=False) + yaml.safe_dump({"parameters": measured}, sort_keys=False)
            + "".join(f"  {c}\n" for c in comments))     # the comments inside 'parameters:', written last
    paths = {"stroke_parameters": out / "stroke_parameters.yaml"}
    paths["stroke_parameters"].write_text(text)
    if "wheel_angle" not in result.angles:
        return paths
    inv = out / "inverse"
    inv.mkdir(exist_ok=True)
    for i, cp in enumerate(result.cycles):
        tr = inverse_trajectory(cp, result.trial.rate, result.angles["theta_up"], result.angles["theta_fore"],
                                result.angles["wheel_contact_angle"], result.angles["wheel_angle"])
        body = np.column_stack([tr["t_s"], np.degrees(tr["upper_arm"]), np.degrees(tr["forearm"]),
                                np.degrees(tr["wheel"])])
        path = inv / f"cycle_{i:03d}.csv"
        np.savetxt(path, body, delimiter=",", fmt="%.10g", comments="",
                   header=f"# release_time_s: {tr['release_time_s']!r}\nt_s,upper_arm_deg,forearm_deg,wheel_deg")
        paths[f"inverse_{i:03d}"] = path
    return paths
