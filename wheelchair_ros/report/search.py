"""Report kind ``search``: a ``wheelchair-ros search --out DIR`` folder (the motion-space search, thesis 9.4).

Shows the counts by kind, a banner when ``summary.yaml`` says ``complete: false``, the heatmaps per
elbow limit (Table 9.2's layout), the trend curves (Figures 9.13-9.15), the Pareto front, the best
strokes (their parameters and ledger, their wrist paths over the pushrim) and the animation of the
best stroke. The figures are the search's own (:mod:`wheelchair_ros.model.search_plots`): the
folder's ``plots/*.png`` when summary.yaml names them all, else drawn again from the table by the
same functions. The best stroke is solved again (from ``best/01_params.yaml`` when it was exported,
else from its table row) and must give the table's muscle energy (:data:`AGREE_J`); otherwise the
page says so.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from wheelchair_ros.report import animation
from wheelchair_ros.report import stroke as stroke_kind
from wheelchair_ros.report.errors import ReportSourceError
from wheelchair_ros.report.html import Figure, Page, Section, Table, bullets, para

NAME = "search"
DESCRIBES = "a `search --out DIR` folder (a directory with summary.yaml and search.parquet)"
KIND_NAMES = ("solved", "unreachable", "not_converged", "invalid", "cancelled")
AGREE_J = 1e-9
"""The best stroke solved again must give the table's muscle energy to this (J): the same code on
the same parameters (docs/search_cli.md: an exported file gives it to 1e-9 J)."""
CAPTIONS = {
    "fig9_13_muscle_trends.png": "Muscle energy of the solved strokes against Release 1 time and against the "
                                 "upper-arm angle at the end of Release 1 (thesis Figure 9.13).",
    "fig9_14_impact_trends.png": "Impact loss against the upper-arm angle, one curve per Release 1 time "
                                 "(thesis Figure 9.14).",
    "fig9_15_trends.png": "Upper-arm angle fixed, against Release 1 time: muscle energy (the caption's reading) and "
                          "impact loss (the text's) side by side (thesis Figure 9.15).",
    "fig9_12_cloud.png": "The searched volume, each solved stroke coloured by muscle energy per metre "
                         "(thesis Figure 9.12).",
    "pareto.png": "Muscle energy against impact loss of every solved stroke, the Pareto front and the best point "
                  "(no thesis figure; the trade-off of thesis 9.4 and 10.2).",
    "best_paths.png": "The best strokes' wrist paths over the pushrim circle (dashed), planar frame, shoulder at the "
                      "origin (no thesis figure; thesis 9.4's best strokes).",
}


def recognise(path: Path) -> bool:
    return path.is_dir() and (path / "summary.yaml").is_file() and not (path / "report.yaml").exists()


def read_summary(path: Path) -> dict:
    import yaml

    from wheelchair_ros.errors import WheelchairError
    from wheelchair_ros.yamlsafe import read_yaml

    try:
        data = read_yaml(path / "summary.yaml")
    except (yaml.YAMLError, OSError, WheelchairError) as exc:
        raise ReportSourceError(str(path / "summary.yaml"), f"does not parse ({exc}); run the search again") from None
    if not isinstance(data, dict) or "complete" not in data:
        raise ReportSourceError(str(path / "summary.yaml"), "is not a search summary (no `complete`): not a "
                                "`wheelchair-ros search --out` folder")
    return data


def _table(path: Path):
    from wheelchair_ros.model.search_plots import Table as PlotTable

    for name in ("search.parquet", "best_paths.parquet"):
        if not (path / name).is_file():
            partial = "" if name != "search.parquet" else " (an interrupted search writes none: run the same command " \
                                                          "again to finish it from its cache)"
            raise ReportSourceError(str(path), f"a search folder without {name}{partial}; run `wheelchair-ros search "
                                    f"--out DIR` again")
    try:
        return PlotTable(path)
    except (OSError, ValueError) as exc:        # a damaged Parquet file (pyarrow's ArrowInvalid is a ValueError)
        raise ReportSourceError(str(path / "search.parquet"), f"cannot be read ({exc}); run the search again") from None


def plot_files(path: Path, summary: dict, t, tmp: Path) -> list[Path]:
    """The search's PNGs: the folder's when summary.yaml names them all and they exist, else drawn
    again into ``tmp`` from the table by the search's own plot functions."""
    from wheelchair_ros.model import search_plots as sp

    named = []
    for key in ("trends", "heatmaps", "pareto", "best_paths"):
        v = (summary.get("plots") or {}).get(key)
        if v is None:
            named = None
            break
        named += [path / f for f in ([v] if isinstance(v, str) else v) if not f.startswith("not drawn")]
    if named is not None and all(p.is_file() for p in named):
        return named
    files = []
    for draw in (sp.trends, sp.heatmaps, sp.pareto, sp.best_paths):
        got = draw(t, tmp)
        files += [tmp / f for f in got] if isinstance(got, list) else []
    return files


def caption_of(name: str) -> str:
    if name.startswith("heatmap"):
        stem = name[len("heatmap"):].removesuffix(".png").strip("_")
        where = f" ({stem.replace('_', ' ')})" if stem else ""
        return (f"Muscle energy (impact loss) of each stroke of the grid{where}, failed points by kind "
                f"(thesis Table 9.2's layout).")
    return CAPTIONS.get(name, f"{name} (no thesis figure)")


def _columns(path: Path) -> tuple[dict, dict]:
    """The table's columns (name -> array) and its schema metadata."""
    from wheelchair_ros.model.search_table import read_table

    table = read_table(path / "search.parquet")
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}, table.schema.metadata


def best_table(cols: dict, axes: list[str]) -> Table:
    from wheelchair_ros.model.search_plots import label, shown

    rank = cols["best_rank"]
    rows = []
    for i in np.argsort(np.where(rank >= 0, rank, np.iinfo(np.int64).max)):
        if rank[i] < 0:
            break
        rows.append((f"#{rank[i] + 1}", int(cols["index"][i]), *(float(shown(a, cols[a][i])) for a in axes),
                     float(cols["muscle_energy_J"][i]), float(cols["impact_loss_J"][i]),
                     float(cols["cost_J_per_m"][i]), float(cols["lock_time_s"][i]),
                     math.degrees(cols["max_shoulder_extension"][i]), math.degrees(cols["min_elbow_angle"][i])))
    return Table(("rank", "point", *(label(a) for a in axes), "muscle energy (J)", "impact loss (J)", "cost (J/m)",
                  "elbow lock (s after release)", "max shoulder extension (deg)", "min elbow angle (deg)"),
                 tuple(rows), "The best feasible strokes by the search's objective: the point's searched values, "
                              "its ledger and characteristics (table 9.3's sense).")


def counts_table(cols: dict) -> Table:
    kinds = cols["kind"]
    rows = [(k.replace("_", " "), int(np.sum(kinds == k))) for k in KIND_NAMES]
    rows += [("total", len(kinds)), ("feasible (solved, no limit broken)", int(np.sum(cols["feasible"])))]
    return Table(("kind", "points"), tuple(rows), "Every point of the search by its outcome.")


def solve_best(path: Path, cols: dict, meta: dict, axes: list[str]):
    """The best stroke solved again: (StrokeResult, where from, warning or None)."""
    import json

    from wheelchair_ros.model.search import Axis, evaluate_point, make_space
    from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

    i = int(np.flatnonzero(cols["best_rank"] == 0)[0])
    want = float(cols["muscle_energy_J"][i])
    exported = path / "best" / "01_params.yaml"
    if exported.is_file():
        result, where = solve_stroke(load_stroke_parameters(str(exported))), str(exported)
    else:
        from wheelchair_ros.model.clinical import StrokeParameters

        base = json.loads(meta[b"space"])["base"]
        values = {a: float(cols[a][i]) for a in axes}
        space = make_space(StrokeParameters(**base), [Axis(a, (v,)) for a, v in values.items()])
        result = evaluate_point(space, values, keep_result=True).result
        where = f"row {int(cols['index'][i])} of search.parquet"
    got = result.ledger.muscle_energy if result is not None and result.ledger else float("nan")
    warning = None if abs(got - want) <= AGREE_J else (
        f"the best stroke solved again from {where} gives a muscle energy of {got!r} J, the table says {want!r} J: "
        f"an input changed since the search; the animation is of the stroke solved now")
    return result, where, warning


def build(path: Path, out: Path, **_) -> Page:
    summary = read_summary(path)
    t = _table(path)
    cols, meta = _columns(path)
    axes = list(t.axes)
    warnings = []
    if summary.get("complete") is not True:
        warnings.append(f"PARTIAL SEARCH: summary.yaml says complete: {summary.get('complete')!r} "
                        f"({summary.get('done')} of {summary.get('total')} points done): every figure and table below "
                        f"covers only the points computed; run the same search command again to finish it")
    banner = ('<div class="warn" id="partial"><b>This search is partial</b>: not every point was computed.</div>'
              if summary.get("complete") is not True else "")
    with tempfile.TemporaryDirectory() as tmp:
        files = plot_files(path, summary, t, Path(tmp))
        figs = {f.name: Figure(f.read_bytes(), caption_of(f.name)) for f in files}
    heat = tuple(f for n, f in figs.items() if n.startswith("heatmap"))
    trend = tuple(figs[n] for n in ("fig9_13_muscle_trends.png", "fig9_14_impact_trends.png", "fig9_15_trends.png")
                  if n in figs)
    not_drawn = [f"{k}: {v}" for k, v in (summary.get("plots") or {}).items() if str(v).startswith("not drawn")]
    sections = [Section("Points by kind", (banner, counts_table(cols)))]
    sections.append(Section("Heatmaps per elbow limit (Table 9.2)", heat or (para("No heatmap: " + "; ".join(
        not_drawn or ["the search's plots name none"])),)))
    sections.append(Section("Trend curves (Figures 9.13-9.15)", trend or (para("No trend curves: " + "; ".join(
        not_drawn or ["the search's plots name none"])),)))
    if "pareto.png" in figs:
        sections.append(Section("Pareto front", (figs["pareto.png"],)))
    beside = {}
    if (cols["best_rank"] == 0).any():
        result, where, warning = solve_best(path, cols, meta, axes)
        if warning:
            warnings.append(warning)
        edges = stroke_kind._edges(result)
        ts = np.linspace(0.0, edges[-1], stroke_kind.SAMPLES)
        theta, _, _ = result.sample_cycle(ts)
        motion = stroke_kind.stroke_motion(result, ts, theta)
        cap = (f"The best stroke (solved again from {where}): arm (shoulder at the origin), wheel with a radial line "
               f"turning with it, pushrim (green) and the wrist path (blue), planar frame (x backwards, y up); played "
               f"at {animation.SLOW_MOTION:g}x. stroke.gif beside this page holds the same for slides.")
        best_parts = [best_table(cols, axes)]
        if "best_paths.png" in figs:
            best_parts.append(figs["best_paths.png"])
        sections.insert(0, Section("Best stroke animation", (animation.canvas_html(motion, cap),
                                                             '<p><a href="stroke.gif">stroke.gif</a> (for slides)</p>')))
        sections.append(Section("Best strokes", tuple(best_parts)))
        beside["stroke.gif"] = animation.gif(motion, "best stroke of the search")
    else:
        warnings.append("no feasible stroke: there is no best stroke to show or animate")
    c = summary.get("counts") or {}
    sections.append(Section("How it was run", (bullets([f"command: {summary.get('command')}",
                                                        f"objective: {summary.get('objective')}",
                                                        f"limits: {summary.get('limits')}",
                                                        f"backend: {summary.get('backend')}",
                                                        f"summary counts: {c}", *not_drawn]),)))
    feasible = int(np.sum(cols["feasible"]))
    return Page(title=f"Motion-space search: {len(cols['kind'])} points over {', '.join(axes)}, {feasible} feasible"
                      + ("" if summary.get("complete") is True else " (PARTIAL)"),
                meta=(f"source: {path} (search --out)", f"complete: {summary.get('complete')}"),
                sections=tuple(sections), warnings=tuple(warnings), beside=beside)
