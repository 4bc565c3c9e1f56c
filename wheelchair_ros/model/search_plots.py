"""Plots of a motion-space search table (thesis 9.4), drawn with matplotlib (Agg) from the folder
`wheelchair-ros search` writes (search.parquet, best_paths.parquet).

* ``fig9_12_cloud.png``: Figure 9.12's point cloud, elbow limit x upper-arm angle at the end of
  Release 1 x Release 1 time (a 3-D scatter), each point coloured by its muscle energy per metre;
  points that did not solve are grey crosses.
* ``fig9_13_muscle_trends.png``: Figure 9.13's trends of muscle energy: against Release 1 time,
  one curve per upper-arm angle, and against the upper-arm angle, one curve per Release 1 time.
* ``fig9_14_impact_trends.png``: Figure 9.14's impact loss against the upper-arm angle, one curve
  per Release 1 time (the thesis: local extrema for Release 1 times 0.04-0.10 s).
* ``fig9_15_trends.png``: Figure 9.15, upper-arm angle fixed, against Release 1 time. Its caption
  says muscle cost while the text discusses impact loss (local minima for angles -43 to -24 deg),
  so both are drawn.
* ``heatmap_<axis>_<value>.png``: one per elbow limit in Table 9.2's layout (rows upper-arm angle,
  high at the top; columns Release 1 time), muscle energy coloured, each cell "muscle (impact)".
* ``pareto.png``: muscle energy against impact loss of every solved point, the front marked.
* ``best_paths.png``: the best strokes' wrist paths over the pushrim circle (planar frame).

A table whose axes are not Table 9.2's three is drawn over its first axes instead: the cloud over
the first three, heatmaps over the first two (one per value of a third), the trends with the first
two in the roles of Release 1 time and upper-arm angle. What cannot be drawn (e.g. a heatmap of a
sampled space, a cloud of two axes) is returned as ``"not drawn: needs ..."``, which the command
puts into summary.yaml. Angles are shown in degrees, as on the clinical axes of the thesis.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

TABLE_92_AXES = ("elbow_limit", "upper_arm_end_angle", "release1_time")
"""Figure 9.12's / Table 9.2's axes: the slice axis, the rows, the columns."""
THESIS_ELBOW_LIMIT = math.radians(160.0)
"""Table 9.2's slice (and the one the trend figures use when the elbow limit is varied)."""
COLUMNS = ("kind", "muscle_energy_J", "impact_loss_J", "cost_J_per_m", "feasible", "pareto", "best_rank")
LABELS = {"wheel_speed": "wheel speed", "hub_distance": "shoulder-hub distance D", "hub_angle": "shoulder-hub angle",
          "cycle_time": "cycle time", "recovery_time": "recovery time", "wheel_contact_angle": "wheel contact angle",
          "wheel_release_angle": "wheel release angle", "elbow_limit": "elbow limit (Release 1)",
          "upper_arm_end_angle": "upper-arm angle at the end of Release 1", "release1_time": "Release 1 time",
          "lock_time": "elbow-lock time after release", "pushrim_radius": "pushrim radius",
          "free_wheel_deceleration": "free-wheel deceleration"}


class Table:
    """The columns the plots read, as numpy arrays (angles in radians, as stored)."""

    def __init__(self, folder: Path) -> None:
        import pyarrow.parquet as pq

        from wheelchair_ros.model.search_table import read_table

        table = read_table(folder / "search.parquet")
        meta = table.schema.metadata or {}
        self.axes: list[str] = json.loads(meta.get(b"axes", b"[]"))
        sample = meta.get(b"sample", b"").decode()
        self.sampled = sample not in ("", "grid")
        names = set(table.column_names)
        self.col = {c: table.column(c).to_numpy(zero_copy_only=False) for c in (*COLUMNS, *self.axes, *TABLE_92_AXES)
                    if c in names}
        self.solved = self.col["kind"] == "solved"
        self.paths = pq.read_table(folder / "best_paths.parquet") if (folder / "best_paths.parquet").exists() else None

    def values(self, name: str) -> np.ndarray:
        return np.unique(self.col[name])


def unit_of(name: str) -> tuple[str, float]:
    """The display unit of an axis and the factor from SI (radians shown as degrees)."""
    from wheelchair_ros.model.search import AXIS_UNITS

    unit = AXIS_UNITS.get(name, "")
    if unit.startswith("rad"):
        return "deg" + unit[3:], 180.0 / math.pi
    return unit, 1.0


def label(name: str) -> str:
    unit, _ = unit_of(name)
    return f"{LABELS.get(name, name)} ({unit})" if unit else LABELS.get(name, name)


def shown(name: str, v):
    """A value (or array) of ``name`` in display units."""
    return np.asarray(v, float) * unit_of(name)[1]


def fmt(name: str, v: float) -> str:
    unit, k = unit_of(name)
    return f"{v * k:.4g} {unit}".strip()


def draw_all(folder: str | Path, plots: str | Path) -> dict[str, str | list[str]]:
    """Every plot of the search in ``folder`` into ``plots``: name -> file name(s) (relative to
    ``folder``), or ``"not drawn: needs ..."``."""
    import matplotlib

    matplotlib.use("Agg")
    folder, plots = Path(folder), Path(plots)
    plots.mkdir(parents=True, exist_ok=True)
    t = Table(folder)
    out: dict[str, str | list[str]] = {}
    for name, draw in (("cloud", cloud), ("trends", trends), ("heatmaps", heatmaps), ("pareto", pareto),
                       ("best_paths", best_paths)):
        got = draw(t, plots)
        if isinstance(got, list):
            got = [str((plots / f).relative_to(folder)) for f in got]
            out[name] = got[0] if len(got) == 1 else got
        else:
            out[name] = got
    return out


def _save(fig, plots: Path, name: str, caption: str) -> str:
    fig.text(0.01, 0.005, caption, fontsize=7.5, ha="left", va="bottom", wrap=True)
    fig.savefig(plots / name, dpi=100)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return name


def cloud_axes(t: Table) -> list[str] | None:
    if set(TABLE_92_AXES) <= set(t.axes):
        return list(TABLE_92_AXES)
    return t.axes[:3] if len(t.axes) >= 3 else None


def cloud(t: Table, plots: Path):
    """Figure 9.12: the searched volume, each point coloured by its cost."""
    import matplotlib.pyplot as plt

    names = cloud_axes(t)
    if names is None:
        return f"not drawn: needs three axes (the table has {len(t.axes)}: {', '.join(t.axes)})"
    if not t.solved.any():
        return "not drawn: needs a solved point (none solved)"
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    xyz = [shown(n, t.col[n]) for n in names]
    s = t.solved
    sc = ax.scatter(*(c[s] for c in xyz), c=t.col["cost_J_per_m"][s], cmap="viridis", s=22, depthshade=False)
    if (~s).any():
        ax.scatter(*(c[~s] for c in xyz), c="0.6", marker="x", s=18, label="not solved")
        ax.legend(loc="upper left", fontsize=8)
    for setter, n in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), names):
        setter(label(n), fontsize=8)
    fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.1, label="muscle energy per metre (J/m)")
    ax.set_title(f"searched motion space: {int(s.sum())} of {len(s)} strokes solved")
    return [_save(fig, plots, "fig9_12_cloud.png",
                  "Thesis Figure 9.12: a three-dimensional subspace of the athlete's motion space; "
                  "each point one solved stroke, coloured by muscle energy per metre")]


def roles(t: Table) -> tuple[str, str] | None:
    """(the Release 1 time role, the upper-arm angle role): Table 9.2's, else the first two axes."""
    if t.sampled or len(t.axes) < 2:
        return None
    if {"release1_time", "upper_arm_end_angle"} <= set(t.axes):
        return "release1_time", "upper_arm_end_angle"
    return t.axes[0], t.axes[1]


def one_slice(t: Table, keep: tuple[str, ...]) -> tuple[np.ndarray, str]:
    """Rows with every axis not in ``keep`` at one value (the elbow limit nearest 160 deg, else
    the axis's first value) and the words saying which."""
    rows = np.ones(len(t.solved), bool)
    fixed = []
    for n in t.axes:
        if n in keep:
            continue
        vals = t.values(n)
        v = vals[np.argmin(np.abs(vals - THESIS_ELBOW_LIMIT))] if n == "elbow_limit" else vals[0]
        rows &= t.col[n] == v
        fixed.append(f"{LABELS.get(n, n)} {fmt(n, v)}")
    return rows, ", ".join(fixed)


def _curves(ax, t: Table, rows: np.ndarray, x: str, per: str, y: str) -> None:
    import matplotlib.pyplot as plt

    groups = t.values(per)
    colours = plt.cm.viridis(np.linspace(0, 1, max(len(groups), 2)))
    for c, g in zip(colours, groups):
        m = rows & (t.col[per] == g) & t.solved
        if not m.any():
            continue
        order = np.argsort(t.col[x][m])
        ax.plot(shown(x, t.col[x][m][order]), t.col[y][m][order], "o-", ms=3, color=c, label=fmt(per, g))
    ax.set_xlabel(label(x))
    ax.legend(fontsize=6.5, title=LABELS.get(per, per), title_fontsize=7, ncol=2 if len(groups) > 6 else 1)


def trends(t: Table, plots: Path):
    """Figures 9.13-9.15: muscle energy and impact loss along the two table axes."""
    import matplotlib.pyplot as plt

    r = roles(t)
    if r is None:
        return ("not drawn: needs a grid of at least two axes" + (" (this space is sampled)" if t.sampled else
                                                                  f" (the table has {len(t.axes)})"))
    if not t.solved.any():
        return "not drawn: needs a solved point (none solved)"
    time_axis, angle_axis = r
    rows, fixed = one_slice(t, r)
    where = f" at {fixed}" if fixed else ""
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    _curves(axes[0], t, rows, time_axis, angle_axis, "muscle_energy_J")
    _curves(axes[1], t, rows, angle_axis, time_axis, "muscle_energy_J")
    for ax in axes:
        ax.set_ylabel("muscle energy (J)")
    fig.suptitle(f"muscle energy of the solved strokes{where}")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    files.append(_save(fig, plots, "fig9_13_muscle_trends.png",
                       "Thesis Figure 9.13: trends in muscular energy costs of several model solutions "
                       "(left: upper-arm angle fixed; right: Release 1 time fixed)"))
    fig, ax = plt.subplots(figsize=(7, 4.8))
    _curves(ax, t, rows, angle_axis, time_axis, "impact_loss_J")
    ax.set_ylabel("impact loss (J)")
    ax.set_title(f"impact loss{where}")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    files.append(_save(fig, plots, "fig9_14_impact_trends.png",
                       "Thesis Figure 9.14: trends in impact energy losses of several model solutions "
                       "(Release 1 times fixed)"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    _curves(axes[0], t, rows, time_axis, angle_axis, "muscle_energy_J")
    _curves(axes[1], t, rows, time_axis, angle_axis, "impact_loss_J")
    axes[0].set_ylabel("muscle energy (J)")
    axes[1].set_ylabel("impact loss (J)")
    fig.suptitle(f"{LABELS.get(angle_axis, angle_axis)} fixed{where}")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    files.append(_save(fig, plots, "fig9_15_trends.png",
                       "Thesis Figure 9.15 (upper-arm angle at the end of Release 1 fixed): its caption says muscular "
                       "energy costs, its text discusses impact energy losses; both are drawn"))
    return files


def heatmaps(t: Table, plots: Path):
    """Table 9.2's layout, one PNG per value of the slice axis (the elbow limit)."""
    import matplotlib.pyplot as plt

    r = roles(t)
    if r is None:
        return ("not drawn: needs a grid of at least two axes" + (" (this space is sampled)" if t.sampled else
                                                                  f" (the table has {len(t.axes)})"))
    col_axis, row_axis = r
    rest = [n for n in t.axes if n not in r]
    if len(rest) > 1:
        return f"not drawn: needs at most three grid axes (the table has {len(t.axes)}: {', '.join(t.axes)})"
    slices = [(None, None)] if not rest else [(rest[0], v) for v in t.values(rest[0])]
    cols, rows_v = t.values(col_axis), t.values(row_axis)
    files = []
    for axis, value in slices:
        rows = np.ones(len(t.solved), bool) if axis is None else t.col[axis] == value
        grid = np.full((len(rows_v), len(cols)), np.nan)
        text = [["" for _ in cols] for _ in rows_v]
        for i in np.flatnonzero(rows):
            a = int(np.searchsorted(rows_v, t.col[row_axis][i]))
            b = int(np.searchsorted(cols, t.col[col_axis][i]))
            if t.solved[i]:
                grid[a, b] = t.col["muscle_energy_J"][i]
                text[a][b] = f"{t.col['muscle_energy_J'][i]:.3f}\n({t.col['impact_loss_J'][i]:.3f})"
            else:
                text[a][b] = str(t.col["kind"][i]).replace("_", "\n")
        fig, ax = plt.subplots(figsize=(1.3 * len(cols) + 2.5, 0.65 * len(rows_v) + 2.2))
        im = ax.imshow(grid, origin="lower", cmap="viridis_r", aspect="auto")
        for a in range(len(rows_v)):
            for b in range(len(cols)):
                ax.text(b, a, text[a][b], ha="center", va="center", fontsize=7, color=_ink(im, grid[a, b]))
        ax.set_xticks(range(len(cols)), [f"{v:.4g}" for v in shown(col_axis, cols)])
        ax.set_yticks(range(len(rows_v)), [f"{v:.4g}" for v in shown(row_axis, rows_v)])
        ax.set_xlabel(label(col_axis))
        ax.set_ylabel(label(row_axis))
        fig.colorbar(im, ax=ax, label="muscle energy (J)")
        title = "muscle energy (impact loss), J" + (f": {LABELS.get(axis, axis)} {fmt(axis, value)}" if axis else "")
        ax.set_title(title, fontsize=10)
        fig.tight_layout(rect=(0, 0.06, 1, 1))
        name = "heatmap.png" if axis is None else f"heatmap_{axis}_{shown(axis, value):.4g}{unit_of(axis)[0].replace('/', '_')}.png"
        files.append(_save(fig, plots, name, "Thesis Table 9.2's layout: muscle energy cost (impact energy loss) "
                                             "of each model solution"))
    return files


def pareto(t: Table, plots: Path):
    """Muscle energy against impact loss of every solved point, with the Pareto front."""
    import matplotlib.pyplot as plt

    s = t.solved
    if not s.any():
        return "not drawn: needs a solved point (none solved)"
    m, i = t.col["muscle_energy_J"], t.col["impact_loss_J"]
    feas = s & t.col["feasible"].astype(bool)
    front = s & t.col["pareto"].astype(bool)
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.scatter(i[s & ~feas], m[s & ~feas], s=14, c="0.65", label="solved, breaks a limit")
    ax.scatter(i[feas], m[feas], s=14, c="C0", label="solved, feasible")
    order = np.argsort(i[front])
    ax.plot(i[front][order], m[front][order], "o-", color="C3", ms=5, mfc="none", label="Pareto front")
    best = t.col["best_rank"] == 0
    if best.any():
        ax.plot(i[best], m[best], "k*", ms=13, label="best by the objective")
    ax.set_xlabel("impact loss (J)")
    ax.set_ylabel("muscle energy (J)")
    ax.legend(fontsize=8)
    ax.set_title(f"muscle energy against impact loss: {int(front.sum())} of {int(s.sum())} solved strokes on the front")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return [_save(fig, plots, "pareto.png", "Thesis 9.4 and 10.2: the muscle/impact trade-off; no solved stroke "
                                            "is cheaper than a front point in both muscle energy and impact loss")]


def best_paths(t: Table, plots: Path):
    """The best strokes' wrist paths over the pushrim circle (the stroke solver's planar frame)."""
    import matplotlib.pyplot as plt

    if t.paths is None or t.paths.num_rows == 0:
        return "not drawn: needs a feasible solved stroke (best_paths.parquet is empty)"
    p = t.paths.to_pydict()
    fig, ax = plt.subplots(figsize=(7, 6.5))
    circle = np.linspace(0, 2 * np.pi, 361)
    for k in np.argsort(p["best_rank"]):
        c = f"C{k % 10}"
        ax.plot(p["x_m"][k], p["y_m"][k], color=c, lw=1.4, label=f"#{p['best_rank'][k] + 1}: point {p['index'][k]}")
        hx, hy, r = p["hub_x_m"][k], p["hub_y_m"][k], p["pushrim_radius_m"][k]
        ax.plot(hx + r * np.cos(circle), hy + r * np.sin(circle), ls="--", lw=0.8, color=c)
        ax.plot([hx], [hy], "+", color=c, ms=9)
    ax.plot([0], [0], "ko", ms=5, label="shoulder")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), along the horizon reference: backwards, opposite to where the athlete faces")
    ax.set_ylabel("y (m), up")
    ax.legend(fontsize=8)
    ax.set_title("wrist paths of the best strokes over the pushrim (dashed)")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return [_save(fig, plots, "best_paths.png", "The best strokes' wrist paths over the cycle, planar frame "
                                                "of the stroke solver, pushrim circle dashed, hub +")]


def _ink(image, value: float) -> str:
    """Black or white, whichever reads better on ``image``'s colour at ``value`` (its relative
    luminance, ITU-R BT.709); black on an empty (NaN) cell."""
    if not np.isfinite(value):
        return "k"
    r, g, b, _ = image.cmap(image.norm(value))
    return "k" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.45 else "w"
