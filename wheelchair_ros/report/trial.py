"""Report kind ``trial``: an ``analyze`` output directory (thesis chapters 3-5).

Shows the 2D against the 3D joint angles (Figure 5.5), the segment and system energies of the
three energy models (Figures 4.11-4.14 for 3D, 5.9-5.12 for 2D), the share of rotational energy
(Figures 4.15-4.16), the per-cycle table of the ten clinical parameters, and the evidence for gap
filling, the filter cutoff and push detection (rejected candidates with their reasons, and the
accommodations made for the file), from analyze's report.yaml and its plots (reused as they are,
:mod:`wheelchair_ros.analysis.report.plots`), plus the recorded stroke animation. Every table the
page needs must be there: a missing one is refused by name (:data:`REQUIRED`).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from wheelchair_ros.report import animation
from wheelchair_ros.report.errors import ReportSourceError
from wheelchair_ros.report.figures import pyplot, shade_pushes
from wheelchair_ros.report.html import Figure, Page, Section, Table, bullets, para, png

NAME = "trial"
DESCRIBES = "an `analyze` output directory (report.yaml, angles.csv, energies.csv, cycles.csv, athlete.yaml)"
REQUIRED = ("report.yaml", "angles.csv", "energies.csv", "cycles.csv", "athlete.yaml")
"""The files of an analysis the page is made from (analyze writes them all)."""
ANIMATED_CYCLES = 3
MODELS = {"2d": "2D (Table 5.1, planar)", "3d_point": "3D point mass", "3d_frustum": "3D frustum (distributed mass)"}
ARM = ("upper_arm", "forearm")
CYCLE_COLUMNS = (("wheel_speed_deg_s", "wheel speed (deg/s)"), ("hub_distance", "D (m)"),
                 ("hub_angle_deg", "hub angle (deg)"), ("cycle_time", "cycle (s)"), ("recovery_time", "recovery (s)"),
                 ("wheel_contact_angle_deg", "contact (deg)"), ("wheel_release_angle_deg", "release (deg)"),
                 ("elbow_limit_deg", "elbow limit (deg)"), ("upper_arm_end_angle_deg", "R1 upper arm (deg)"),
                 ("release1_time", "R1 time (s)"))
"""The ten clinical parameters (thesis 9.1) as cycles.csv names them, with the table's headings."""


def recognise(path: Path) -> bool:
    return path.is_dir() and (path / "report.yaml").is_file()


def read_columns(path: Path) -> dict[str, np.ndarray]:
    """A CSV table with a header as name -> float column (empty cells NaN)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ReportSourceError(str(path), "empty: no header line; run analyze again")
    body = rows[1:]
    if any(len(r) != len(rows[0]) for r in body):
        raise ReportSourceError(str(path), f"rows of unequal length (header has {len(rows[0])} columns): truncated? "
                                "run analyze again")
    out = {}
    for i, name in enumerate(rows[0]):
        try:
            out[name] = np.array([float(r[i]) if r[i] != "" else math.nan for r in body], float)
        except ValueError:
            continue                        # a text column (e.g. wheel_speed_definition)
    return out


class Analysis:
    """The files of one analyze output directory, read (each required one checked first)."""

    def __init__(self, folder: Path) -> None:
        from wheelchair_ros.yamlsafe import read_yaml

        missing = [n for n in REQUIRED if not (folder / n).is_file()]
        if missing:
            raise ReportSourceError(str(folder), f"an analyze output directory without {', '.join(missing)}: the "
                                    f"report needs {', '.join(REQUIRED)}; run `wheelchair-ros analyze TRIAL --out "
                                    f"{folder}` again")
        self.folder = folder
        self.report = read_yaml(folder / "report.yaml")
        if not isinstance(self.report, dict) or "push_detection" not in self.report:
            raise ReportSourceError(str(folder / "report.yaml"), "not analyze's report.yaml (no push_detection)")
        self.angles = read_columns(folder / "angles.csv")
        self.energies = read_columns(folder / "energies.csv")
        self.cycles = read_columns(folder / "cycles.csv") if (folder / "cycles.csv").stat().st_size else {}
        sp = folder / "stroke_parameters.yaml"
        self.stroke = read_yaml(sp) if sp.is_file() else None
        for name, table in (("angles.csv", self.angles), ("energies.csv", self.energies)):
            if "time" not in table or len(table["time"]) < 2:
                raise ReportSourceError(str(folder / name), "no time column with at least two frames; run analyze "
                                        "again")
        self.first = int(self.report.get("first_frame", 1))
        pd = self.report["push_detection"]
        self.contacts = [int(c) - self.first for c in pd.get("contacts", [])]
        self.releases = [int(r) - self.first for r in pd.get("releases", [])]

    @property
    def t(self) -> np.ndarray:
        return self.angles["time"]

    def push_spans(self, upto: float) -> list[tuple[float, float]]:
        t = self.t
        return [(t[c], t[min(r, len(t) - 1)]) for c, r in zip(self.contacts, self.releases) if t[c] <= upto]

    def evidence_png(self, name: str) -> bytes | None:
        p = self.folder / name
        return p.read_bytes() if p.is_file() else None


def _shown(a: Analysis) -> np.ndarray:
    """The frames the time series show: the first :data:`PLOT_SECONDS` (as analyze's plots)."""
    from wheelchair_ros.analysis.report.plots import PLOT_SECONDS

    return a.t <= a.t[0] + PLOT_SECONDS


def joint_angle_figure(a: Analysis) -> Figure:
    plt = pyplot()
    m = _shown(a)
    t = a.t[m]
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, joint in zip(axes, ("shoulder", "elbow")):
        key3 = f"{joint}_flexion_3d_deg"
        if key3 in a.angles:
            ax.plot(t, a.angles[key3][m], color="0.65", lw=2.5, label=f"3D {joint} flexion/extension (Grood-Suntay)")
        key2 = f"{joint}_angle_deg"
        if key2 in a.angles:
            ax.plot(t, a.angles[key2][m], color="C0", lw=1, label=f"2D {joint} angle (Eq. 5.3)")
        shade_pushes(ax, a.push_spans(t[-1]), label=joint == "shoulder")
        ax.set_ylabel(f"{joint} angle (deg)")
        ax.legend(fontsize=7, loc="lower right")
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    return Figure(png(fig), "Dynamic joint angles of the shoulder and elbow: 2D (sagittal plane) in colour, 3D "
                            "flexion/extension in light gray; shaded: pushes (thesis Figure 5.5).")


def _energy(a: Analysis, model: str, seg: str, term: str) -> np.ndarray | None:
    return a.energies.get(f"{model}_{seg}_{term}")


def energy_figures(a: Analysis) -> list[Figure]:
    plt = pyplot()
    m = _shown(a)
    t = a.energies["time"][m]
    spans = a.push_spans(t[-1])
    models = [k for k in MODELS if f"{k}_total" in a.energies]
    out = []
    specs = (("potential", "potential energy (J)", "Potential energies of the arm segments above the lab floor "
              "(thesis Figures 4.11 and 5.9)."),
             ("rotational", "rotational kinetic energy (J)", "Rotational kinetic energies of the arm segments about "
              "their centres of mass (thesis Figures 4.12 and 5.10)."),
             ("total", "total energy (J)", "Total energies (potential + kinetic) of the arm segments (thesis Figures "
              "4.13 and 5.11)."))
    for term, ylabel, caption in specs:
        fig, ax = plt.subplots(figsize=(8, 3.4))
        for k, model in enumerate(models):
            for seg, ls in zip(ARM, ("-", "--")):
                if term == "total":
                    parts = [_energy(a, model, seg, x) for x in ("potential", "kinetic", "rotational")]
                    y = None if any(p is None for p in parts) else sum(parts)
                else:
                    y = _energy(a, model, seg, term)
                if y is not None:
                    ax.plot(t, y[m], ls=ls, color=f"C{k}", lw=1, label=f"{MODELS[model]}: {seg.replace('_', ' ')}")
        shade_pushes(ax, spans)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6, ncol=2, loc="lower right")
        fig.tight_layout()
        out.append(Figure(png(fig), caption))
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for k, model in enumerate(models):
        ax.plot(t, a.energies[f"{model}_total"][m], color=f"C{k}", lw=1, label=MODELS[model])
    shade_pushes(ax, spans)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("system total energy (J)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    out.append(Figure(png(fig), "Total energy of the athlete/chair system (arm segments and wheel) per energy model "
                                "(thesis Figures 4.14 and 5.12)."))
    return out


def rotation_share_figures(a: Analysis) -> list[Figure]:
    """Figures 4.15-4.16: rotation about the centres of mass (J) and its percent of each segment's kinetic energy."""
    plt = pyplot()
    m = _shown(a)
    t = a.energies["time"][m]
    spans = a.push_spans(t[-1])
    fig1, ax1 = plt.subplots(figsize=(8, 3.2))
    fig2, ax2 = plt.subplots(figsize=(8, 3.2))
    for k, model in enumerate(x for x in ("3d_frustum", "2d") if f"{x}_total" in a.energies):
        for seg, ls in zip(ARM, ("-", "--")):
            rot, kin = _energy(a, model, seg, "rotational"), _energy(a, model, seg, "kinetic")
            if rot is None or kin is None:
                continue
            lab = f"{MODELS[model]}: {seg.replace('_', ' ')}"
            ax1.plot(t, rot[m], ls=ls, color=f"C{k}", lw=1, label=lab)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = 100.0 * rot / (rot + kin)
            ax2.plot(t, share[m], ls=ls, color=f"C{k}", lw=1, label=lab)
    for ax, ylabel in ((ax1, "rotational kinetic energy (J)"), (ax2, "rotation's share of kinetic energy (%)")):
        shade_pushes(ax, spans)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6, loc="upper right")
        ax.figure.tight_layout()
    return [Figure(png(fig1), "Rotational kinetic energy of the arm segments about their centres of mass "
                              "(thesis Figure 4.15)."),
            Figure(png(fig2), "Percent of the arm segments' kinetic energies provided by rotation about their centres "
                              "of mass (thesis Figure 4.16).")]


def cycle_table(a: Analysis) -> Table:
    """The ten clinical parameters per cycle (capture frame numbers)."""
    c = a.cycles
    n = len(c.get("contact_frame", []))
    head = ["cycle", "contact frame", "release frame", *(h for _, h in CYCLE_COLUMNS)]
    rows = []
    for i in range(n):
        row = [i, int(c["contact_frame"][i]), int(c["release_frame"][i]),
               *(float(c[k][i]) if k in c else math.nan for k, _ in CYCLE_COLUMNS)]
        rows.append(tuple(row))
    return Table(tuple(head), tuple(rows), "The ten clinical parameters of each cycle (thesis 9.1); frames are "
                                           "the file's capture frame numbers.")


def evidence(a: Analysis) -> tuple:
    r = a.report
    parts = []
    acc = r.get("accommodations") or []
    parts.append(para("Accommodations made to read the file: " + ("none" if not acc else "")))
    parts.append(bullets(acc))
    gaps = r.get("gaps") or {}
    fills = gaps.get("fills") or []
    parts.append(Table(("marker", "first frame", "last frame", "method"),
                       tuple((f["marker"], f["start"], f["stop"] - 1, f["method"]) for f in fills),
                       f"Gap filling: {len(fills)} gaps filled (capture frames)."))
    for key, what in (("unfilled", "gaps left unfilled"), ("missing_for_whole_trial", "markers missing for the "
                                                                                        "whole trial")):
        if gaps.get(key):
            parts.append(para(f"{what}: {gaps[key]}"))
    js = r.get("jumps_and_swaps") or {}
    if js:
        parts.append(para(f"Jumps and swaps: {len(js.get('jumps') or [])} jumps, {len(js.get('swaps') or [])} swaps "
                          f"cut. Rule: {js.get('rule', '')}"))
    f = r.get("filter") or {}
    cut = f.get("cutoff_hz") or {}
    parts.append(Table(("marker", "x (Hz)", "y (Hz)", "z (Hz)"), tuple((m, *v) for m, v in cut.items()),
                       f"Filter cutoff per marker axis, by {f.get('cutoff_method', '?')}: {f.get('kind', '')}."))
    img = a.evidence_png("cutoff.png")
    parts.append(Figure(img, "The cutoff's evidence: Winter's residual analysis or the spectrum, as analyze "
                             "chose (thesis 3.3).") if img else para("cutoff.png not written (analyze --plots none)."))
    pd = r["push_detection"]
    rej = pd.get("rejected") or []
    parts.append(para(f"Push detection: {len(pd.get('contacts') or [])} contacts; push distance "
                      f"{pd.get('push_distance_m', math.nan):.4f} m, contact band {pd.get('threshold_m', math.nan):.4f}"
                      f" m, at least {pd.get('min_push_frames')} frames."))
    parts.append(Table(("first frame", "last frame", "reason rejected"),
                       tuple((x["first_frame"], x["last_frame"], x["reason"]) for x in rej),
                       f"Rejected push candidates: {len(rej)}."))
    img = a.evidence_png("pushes.png")
    parts.append(Figure(img, "Push detection: the wrist-hub distance with the contact band, the pushes and the "
                             "rejected candidates (thesis 5.3).") if img else para("pushes.png not written."))
    msgs = r.get("messages") or []
    if msgs:
        parts.append(para("Messages of the analysis:"))
        parts.append(bullets(msgs))
    return tuple(parts)


def trial_motion(a: Analysis) -> animation.ArmMotion | None:
    """The recorded arm over the first :data:`ANIMATED_CYCLES` cycles (None without a cycle or a
    stroke_parameters.yaml): the measured segment lengths (athlete.yaml), the hub at the median
    shoulder-hub vector (stroke_parameters.yaml), so the recorded wrist need not lie on the drawn rim."""
    from wheelchair_ros.model import load_config

    if not a.contacts or a.stroke is None or len(a.contacts) < 2:
        return None
    cfg = load_config(str(a.folder / "athlete.yaml"))
    p = a.stroke.get("parameters") or {}
    if "hub_distance_m" not in p or "hub_angle_deg" not in p:
        return None
    first, last = a.contacts[0], a.contacts[min(ANIMATED_CYCLES, len(a.contacts) - 1)]
    sl = slice(first, last + 1)
    wheel = a.angles["wheel_contact_angle"][sl]         # the hand's angle about the hub, without a wheel angle
    if "wheel_angle" in a.angles:                       # the wheel's turn, its radial line through the hand at contact
        wheel = a.angles["wheel_angle"][sl] - a.angles["wheel_angle"][first] + a.angles["wheel_contact_angle"][first]
    frames = np.arange(first, last + 1)
    on = np.ones(len(frames), int)                  # Recovery, but in a push (contact to release)
    for c, r in zip(a.contacts, a.releases):
        on[(frames >= c) & (frames <= r)] = 0
    hub = p["hub_distance_m"] * np.array([math.cos(math.radians(p["hub_angle_deg"])),
                                          math.sin(math.radians(p["hub_angle_deg"]))])
    return animation.ArmMotion.from_angles(
        a.t[sl] - a.t[first], a.angles["theta_up"][sl], a.angles["theta_fore"][sl], wheel,
        upper_arm=cfg.segments[0].length, forearm=cfg.segments[1].length, hub=hub,
        pushrim_radius=float(a.stroke.get("pushrim_radius_m", cfg.wheel.pushrim_radius)),
        wheel_radius=cfg.wheel.radius, phase=on, phase_names=("Push", "Recovery"))


def sections(a: Analysis) -> tuple[list[Section], list[str], dict]:
    """The trial's sections, its warnings and the files beside the page (shared with the bag kind)."""
    warnings, beside, out = [], {}, []
    motion = trial_motion(a)
    if motion is None:
        warnings.append("no stroke animation: the analysis found fewer than two pushes (or no stroke_parameters.yaml)")
    else:
        cap = ("The recorded arm over the first cycles, in the planar frame (x backwards, y up): measured segment "
               "lengths, the hub at the median shoulder-hub vector (so the recorded wrist need not lie on the drawn "
               f"pushrim exactly), the wrist path in blue; {animation.SLOW_MOTION:g}x.")
        out.append(Section("Stroke animation", (animation.canvas_html(motion, cap),
                                                '<p><a href="stroke.gif">stroke.gif</a> (for slides)</p>')))
        beside["stroke.gif"] = animation.gif(motion, "recorded stroke")
    if not a.cycles:
        warnings.append("no complete cycle: no clinical parameters")
    out.append(Section("Clinical parameters per cycle", (cycle_table(a),)))
    out.append(Section("2D and 3D joint angles (Figure 5.5)", (joint_angle_figure(a),)))
    out.append(Section("Segment and system energies (Figures 4.11-4.14, 5.9-5.12)", tuple(energy_figures(a))))
    out.append(Section("Share of rotational energy (Figures 4.15-4.16)", tuple(rotation_share_figures(a))))
    out.append(Section("Evidence: gap filling, filter cutoff, push detection", evidence(a)))
    return out, warnings, beside


def build(path: Path, out: Path, **_) -> Page:
    a = Analysis(path)
    secs, warnings, beside = sections(a)
    r = a.report
    return Page(title=f"Trial analysis: {Path(str(r.get('source', path))).name}",
                meta=(f"source: {path} (analyze output)",
                      f"{r.get('frames')} frames at {r.get('rate_hz')} Hz; {len(a.contacts)} pushes, "
                      f"{len(a.cycles.get('contact_frame', []))} cycles",
                      *(f"{k}: {v}" for k, v in (r.get("files") or {}).items())),
                warnings=tuple(warnings) + tuple(r.get("messages") or ()), sections=tuple(secs), beside=beside)
