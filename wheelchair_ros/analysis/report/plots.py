"""Plots of an analysis: angles, energies, and the cutoff evidence (spectrum or residual curve)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelchair_ros.analysis.filters import ResidualCutoff, SpectrumCutoff
from wheelchair_ros.analysis.pipeline import AnalysisResult


def write_plots(result: AnalysisResult, out: Path) -> dict[str, Path]:
    """angles.png, energies.png and cutoff.png in ``out``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = result.trial.times
    paths = {"angles": out / "angles.png", "energies": out / "energies.png", "cutoff": out / "cutoff.png"}
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k in ("theta_up", "theta_fore", "wheel_contact_angle"):
        ax[0].plot(t, np.rad2deg(result.angles[k]), label=k)
    for k in ("shoulder_angle", "elbow_angle", "pushrim_contact_angle"):
        ax[1].plot(t, np.rad2deg(result.angles[k]), label=k)
    for c in result.pushes.contacts:
        for a in ax:
            a.axvline(t[c], color="0.8", lw=0.8)
    ax[0].set_ylabel("horizon angle (deg)")
    ax[1].set_ylabel("joint angle (deg)")
    ax[1].set_xlabel("time (s)")
    for a in ax:
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(paths["angles"], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    for model, e in result.energies.items():
        for seg, s in e.segments.items():
            if seg != "wheel":
                ax.plot(t, s.kinetic + s.rotational, label=f"{model} {seg} kinetic")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("energy (J)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(paths["energies"], dpi=100)
    plt.close(fig)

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
    fig.savefig(paths["cutoff"], dpi=100)
    plt.close(fig)
    return paths
