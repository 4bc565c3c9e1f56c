"""Figure helpers shared by the report kinds: matplotlib (Agg), phase boundaries labelled by name."""

from __future__ import annotations

from collections.abc import Sequence


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def label_phases(ax, edges: Sequence[float], names: Sequence[str]) -> None:
    """Dashed lines at the inner phase boundaries ``edges[1:-1]`` and each phase's name over its span
    (``edges`` from the first phase's start to the last one's end, ``len(names) + 1`` of them)."""
    import matplotlib.transforms as mtransforms

    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    for b in edges[1:-1]:
        ax.axvline(b, ls="--", color="0.45", lw=0.8)
    for a, b, name in zip(edges[:-1], edges[1:], names):
        ax.text(0.5 * (a + b), 0.98, name, transform=trans, ha="center", va="top", fontsize=7, color="0.3")


def shade_pushes(ax, spans: Sequence[tuple[float, float]], *, label: bool = True) -> None:
    """Pushes (contact to release, s) shaded and named 'Push'; the gaps between are recovery."""
    import matplotlib.transforms as mtransforms

    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="tab:green", alpha=0.15, lw=0)
        if label:
            ax.text(0.5 * (a + b), 0.98, "Push", transform=trans, ha="center", va="top", fontsize=6, color="0.3")
    for (a0, b0), (a1, _) in zip(spans[:-1], spans[1:]):
        if label:
            ax.text(0.5 * (b0 + a1), 0.98, "Recovery", transform=trans, ha="center", va="top", fontsize=6,
                    color="0.3")
