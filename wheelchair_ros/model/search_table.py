"""The search table (docs/search.md#table): one row per point, Parquet (pyarrow) and CSV, plus the
wrist paths of the best strokes (``best_paths.parquet``).

Columns, all SI: index, chunk, order (continuation order inside the chunk), guess_from (the index
whose solution was the first guess, -1 none); the searched axes by name; then every one of the
ten clinical parameters and the three options at the point (so a plot can read e.g.
``elbow_limit`` when it was not varied; ``lock_time`` is NaN when the lock rule chose it);
kind, status, message; the ledger (muscle_energy_J, impact_loss_J, cost_J_per_m), objective,
lock_time_s (the lock found), the characteristics (:mod:`.characteristics`), unreachable_by_m,
residual, iterations (-1 n/a), balance_residual_J (the ledger's jumps minus dissipation), feasible, violations ("; "-joined), pareto, best_rank (-1 n/a).
"""

from __future__ import annotations

import json
import pathlib

import pyarrow as pa

from wheelchair_ros.model.search import AXIS_NAMES

OUTCOME_COLUMNS = [
    ("kind", pa.string()), ("status", pa.int32()), ("message", pa.string()),
    ("muscle_energy_J", pa.float64()), ("impact_loss_J", pa.float64()), ("cost_J_per_m", pa.float64()),
    ("objective", pa.float64()), ("lock_time_s", pa.float64()), ("max_shoulder_extension", pa.float64()),
    ("min_elbow_angle", pa.float64()), ("peak_wrist_height_m", pa.float64()), ("unreachable_by_m", pa.float64()),
    ("residual", pa.float64()), ("iterations", pa.int64()), ("balance_residual_J", pa.float64()),
    ("feasible", pa.bool_()), ("violations", pa.string()),
    ("pareto", pa.bool_()), ("best_rank", pa.int64()),
]
HEAD_COLUMNS = [("index", pa.int64()), ("chunk", pa.int64()), ("order", pa.int64()), ("guess_from", pa.int64())]
PATH_SCHEMA = pa.schema([("index", pa.int64()), ("best_rank", pa.int64()), ("x_m", pa.list_(pa.float64())),
                         ("y_m", pa.list_(pa.float64())), ("hub_x_m", pa.float64()), ("hub_y_m", pa.float64()),
                         ("pushrim_radius_m", pa.float64())])


def schema(axis_names) -> pa.Schema:
    """The table's schema for a search over ``axis_names`` (they come first after the head)."""
    values = [*axis_names, *(n for n in AXIS_NAMES if n not in axis_names)]
    return pa.schema([*HEAD_COLUMNS, *((n, pa.float64()) for n in values), *OUTCOME_COLUMNS])


SCHEMA = schema(())
"""The columns of every table (the searched axes move to the front in a search's own table)."""


def metadata(result) -> dict[bytes, bytes]:
    limits = {k: getattr(result.limits, k) for k in ("max_impact_loss_J", "min_elbow_angle", "max_shoulder_extension")}
    objective = {"kind": result.objective.kind, "weights": list(result.objective.weights)}
    return {b"axes": json.dumps(list(result.space.names)).encode(), b"objective": json.dumps(objective).encode(),
            b"limits": json.dumps(limits).encode(), b"sample": str(result.space.sample or "grid").encode(),
            b"cache_key": result.cache_key.encode(), b"space": json.dumps(result.space.describe(), default=repr).encode()}


def to_table(result) -> pa.Table:
    """The SearchResult as a pyarrow Table (module docstring)."""
    sch = schema(result.space.names)
    pareto, rank = set(result.pareto), {i: r for r, i in enumerate(result.best)}
    cols: dict[str, list] = {f.name: [] for f in sch}
    for o in result.outcomes:
        cols["index"].append(o.index)
        cols["chunk"].append(o.chunk)
        cols["order"].append(o.order)
        cols["guess_from"].append(o.guess_from)
        for name, v in result.space.all_values(o.values).items():
            cols[name].append(v)
        cols["kind"].append(o.kind)
        cols["status"].append(int(o.status))
        cols["message"].append(o.message)
        for name in ("muscle_energy_J", "impact_loss_J", "cost_J_per_m", "objective", "lock_time_s",
                     "max_shoulder_extension", "min_elbow_angle", "peak_wrist_height_m", "unreachable_by_m",
                     "residual", "balance_residual_J"):
            cols[name].append(float(getattr(o, name)))
        cols["iterations"].append(int(o.iterations))
        cols["feasible"].append(bool(o.feasible))
        cols["violations"].append("; ".join(o.violations))
        cols["pareto"].append(o.index in pareto)
        cols["best_rank"].append(rank.get(o.index, -1))
    return pa.Table.from_pydict(cols, schema=sch.with_metadata(metadata(result)))


def best_paths(result) -> pa.Table:
    """The best strokes' wrist paths (planar frame, shoulder at the origin), best first."""
    rows = {f.name: [] for f in PATH_SCHEMA}
    for rank, index in enumerate(result.best):
        o = result.outcomes[index]
        if o.wrist_path is None:
            continue
        rows["index"].append(index)
        rows["best_rank"].append(rank)
        rows["x_m"].append(o.wrist_path[:, 0].tolist())
        rows["y_m"].append(o.wrist_path[:, 1].tolist())
        rows["hub_x_m"].append(o.hub[0])
        rows["hub_y_m"].append(o.hub[1])
        rows["pushrim_radius_m"].append(o.pushrim_radius_m)
    return pa.Table.from_pydict(rows, schema=PATH_SCHEMA)


def write_table(result, out_dir) -> dict[str, pathlib.Path]:
    """search.parquet, search.csv and best_paths.parquet in ``out_dir`` (written to temporary names,
    then renamed, so a failure leaves no half table)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = to_table(result)
    paths = {"table": out / "search.parquet", "csv": out / "search.csv", "best_paths": out / "best_paths.parquet"}
    tmp = {k: p.with_name(f".{p.name}.tmp") for k, p in paths.items()}
    try:
        pq.write_table(table, tmp["table"])
        pcsv.write_csv(table, tmp["csv"])
        pq.write_table(best_paths(result), tmp["best_paths"])
        for k in paths:
            tmp[k].replace(paths[k])
    finally:
        for p in tmp.values():
            p.unlink(missing_ok=True)
    return paths


def read_table(path) -> pa.Table:
    """A search table written by :func:`write_table` (Parquet)."""
    import pyarrow.parquet as pq

    return pq.read_table(path)

