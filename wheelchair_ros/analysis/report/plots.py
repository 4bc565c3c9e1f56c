"""Plots of an analysis: angles, energies, and the cutoff evidence (spectrum or residual curve)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelchair_ros.analysis.filters import ResidualCutoff, SpectrumCutoff
from wheelchair_ros.analysis.pipeline import AnalysisResult


PLOT_SECONDS = 20.0   # time series show at most this much of the trial (the tables hold all of it)
LABELS = {"theta_up": "upper arm", "theta_fore": "forearm", "wheel_contact_angle": "wrist -> hub (wheel angle)",
          "shoulder_angle": "shoulder (Eq. 5.3)", "elbow_angle": "elbow (Eq. 5.3)",
          "pushrim_contact_angle": "pushrim contact alpha_wh (Eq. 5.4)"}


def write_plots(result: AnalysisResult, out: Path, *, evidence_only: bool = False) -> dict[str, Path]:
    """angles.png, energies.png, cutoff.png and pushes.png (:func:`plot_pushes`) in ``out``; with
    ``evidence_only`` just the last two (the cutoff's and the push detection's evidence).

    The time series show the first :data:`PLOT_SECONDS` of a longer trial (said in the title).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = {"cutoff": plot_cutoff(result, out / "cutoff.png"), "pushes": plot_pushes(result, out / "pushes.png")}
    if evidence_only:
        return paths
    shown = min(result.trial.n_frames, int(PLOT_SECONDS * result.trial.rate))
    t = result.trial.times[:shown]
    contacts = [c for c in result.pushes.contacts if c < shown]
    span = "" if shown == result.trial.n_frames else \
        f" (first {t[-1]:.0f} s of {result.trial.n_frames / result.trial.rate:.0f} s)"
    paths.update(angles=out / "angles.png", energies=out / "energies.png")
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k in ("theta_up", "theta_fore", "wheel_contact_angle"):
        ax[0].plot(t, np.rad2deg(result.angles[k][:shown]), label=LABELS[k])
    for k in ("shoulder_angle", "elbow_angle", "pushrim_contact_angle"):
        ax[1].plot(t, np.rad2deg(result.angles[k][:shown]), label=LABELS[k])
    for c in contacts:
        for a in ax:
            a.axvline(t[c], color="0.8", lw=0.8)
    ax[0].set_title(f"sagittal-plane angles{span}; vertical lines: pushrim contacts", fontsize=9)
    ax[0].set_ylabel("horizon angle (deg)")
    ax[1].set_ylabel("joint angle (deg)")
    ax[1].set_xlabel("time (s)")
    for a in ax:
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(paths["angles"], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for model, e in result.energies.items():
        for seg, s in e.segments.items():
            kinetic = (s.kinetic + s.rotational)[:shown]
            if seg == "wheel":
                ax[2].plot(t, kinetic, lw=1, label=model)
            else:
                ax[0].plot(t, kinetic, lw=1, label=f"{model} {seg}")
                ax[1].plot(t, s.potential[:shown], lw=1, label=f"{model} {seg}")
    missing = {why for e in result.energies.values() for seg, why in e.unavailable.items() if seg == "wheel"}
    if missing:
        ax[2].text(0.5, 0.5, f"wheel energy unavailable: {'; '.join(sorted(missing))}", ha="center",
                   transform=ax[2].transAxes)
    ax[0].set_ylabel("arm kinetic (J)\ntranslation + rotation")
    ax[1].set_ylabel("arm potential (J)\nabove the lab floor")
    ax[2].set_ylabel("wheel kinetic (J)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        for c in contacts:
            a.axvline(t[c], color="0.85", lw=0.6, zorder=0)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=6, ncol=3, loc="upper right")
    ax[0].set_title(f"segment energies{span} (Table 5.1 planar, 3D point mass, 3D frustum; "
                    "vertical lines: contacts)", fontsize=9)
    fig.tight_layout()
    fig.savefig(paths["energies"], dpi=100)
    plt.close(fig)
    return paths


def plot_cutoff(result: AnalysisResult, path: Path) -> Path:
    """cutoff.png: the evidence for the filter's cutoff (Winter's residual curves with the chosen
    cutoffs, or the spectrum with its cumulative-power cutoff; thesis 3.3)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ev = result.cutoff_evidence
    if isinstance(ev, ResidualCutoff):
        for i, lab in enumerate(result.trial.labels):
            line, = ax.semilogy(ev.cutoffs, 1000 * ev.residual[:, i, 0], lw=0.8, label=lab)
            ax.plot(ev.cutoff[i, 0], 1000 * ev.intercept[i, 0], "o", ms=3, color=line.get_color())
        ax.set_xlabel("cutoff (Hz)")
        ax.set_ylabel("RMS residual, x axis (mm)")
        ax.set_title("Winter residual analysis (dots: chosen cutoff at the noise intercept)")
        ax.legend(fontsize=6, ncol=3)
    elif isinstance(ev, SpectrumCutoff):
        ax.semilogy(ev.frequencies, ev.power[:, :, 0] + 1e-18, lw=0.8)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("power (m^2/Hz)")
        ax.set_title(f"spectrum (x); cutoff at {ev.fraction:.0%} cumulative power")
    else:
        ax.text(0.5, 0.5, "fixed cutoff: no evidence", ha="center")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_pushes(result: AnalysisResult, path: Path) -> Path:
    """pushes.png: the wrist-hub distance against time with the contact band (push distance, its
    tolerance, the release hysteresis), the pushes (contact to release, shaded) and the rejected
    candidates (red, with their reasons; issue 13), over the first :data:`PLOT_SECONDS`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wheelchair_ros.analysis.cycles import DEFAULT_HYSTERESIS

    p, first = result.pushes, result.trial.first_frame
    shown = min(result.trial.n_frames, int(PLOT_SECONDS * result.trial.rate))
    t = result.trial.times[:shown]
    d = np.linalg.norm(result.points2d["wrist"] - result.points2d["hub"], axis=1)[:shown]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, 1000 * d, lw=0.8, color="k", label="wrist-hub distance")
    for y, style, label in ((p.push_distance, "-", "push distance"), (p.threshold, "--", "contact band"),
                            (p.threshold + DEFAULT_HYSTERESIS, ":", "release (band + hysteresis)")):
        ax.axhline(1000 * y, color="tab:blue", ls=style, lw=0.8, label=label)
    for k, (c, r) in enumerate(zip(p.contacts, p.releases)):
        if c < shown:
            ax.axvspan(t[c], t[min(r, shown - 1)], color="tab:green", alpha=0.3, lw=0,
                       label=None if k else "push (contact to release)")
    for k, rej in enumerate(x for x in p.rejected if x.first < shown):
        ax.axvspan(t[rej.first], t[min(rej.last, shown - 1)] + 0.5 / result.trial.rate, color="tab:red", alpha=0.4,
                   lw=0, label=None if k else "rejected candidate")
        ax.annotate(f"{rej.first + first}: {rej.reason}", (t[rej.first], 1000 * d[rej.first]), fontsize=6,
                    color="tab:red", rotation=90, va="bottom", xytext=(0, 12), textcoords="offset points")
    ax.set_ylim(1000 * (p.push_distance - 0.03), 1000 * (p.threshold + 0.12))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wrist-hub distance (mm)")
    ax.set_title(f"push detection: {len(p.contacts)} pushes, {len(p.rejected)} rejected candidates "
                 f"(min {p.min_push_frames} frames, moving in the rolling sense; labels: capture frame)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
