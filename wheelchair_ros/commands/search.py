"""`wheelchair-ros search`: the motion-space search of thesis 9.4 over any stroke parameters (issue 15)."""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from wheelchair_ros.commands._options import finite, finite_nonnegative, whole

NAME = "search"
HELP = "search the stroke motion space (thesis 9.4): a grid or a Sobol/LHS sample of strokes, the cheapest under limits"
DESCRIPTION = """\
Solve the three-phase stroke (thesis 9.1-9.2) at every point of a motion-space search (thesis 9.4)
and write a table of every outcome, the best strokes and plots into a new folder.

Each --vary NAME=MIN:MAX:N (N values, ends included) or NAME=V1,V2,... adds an axis; every other
parameter comes from --params. NAME is a clinical parameter (wheel_speed, hub_distance, hub_angle,
cycle_time, recovery_time, wheel_contact_angle, wheel_release_angle, elbow_limit,
upper_arm_end_angle, release1_time) or a model option (lock_time, pushrim_radius,
free_wheel_deceleration), in SI units (rad, s, m, rad/s); NAME_deg (wheel_speed_deg_s,
free_wheel_deceleration_deg_s2) takes degrees. Without --sample the points are the axes' grid;
with --sample sobol:N or lhs:N each axis is NAME=MIN:MAX and N points are drawn in that box.

Example (Table 9.2 and the volume of thesis 9.4, Figure 9.12):
  wheelchair-ros search --params config/piston_cycle_1.yaml \\
      --vary release1_time=0.04:0.22:7 --vary upper_arm_end_angle_deg=-51,-47,-43,-39,-35,-31,-27,-24,-20 \\
      --vary elbow_limit_deg=160:180:5 --out table92
The cheapest stroke under limits (impact loss, minimal elbow angle, maximal shoulder extension):
  wheelchair-ros search --params config/piston_cycle_1.yaml --vary release1_time=0.04:0.22:7 \\
      --vary upper_arm_end_angle_deg=-51:-20:9 --max-impact-loss 2.271 --min-elbow-deg 62.696 \\
      --export-best 3 --out cheapest

The folder (--out, which must not exist yet) receives search.parquet and search.csv (one row per
point: its values, kind solved / unreachable / not_converged / invalid, ledger, characteristics;
schema in docs/search.md), best_paths.parquet (the best strokes' wrist paths), summary.yaml (counts
by kind, the best points, the Pareto front, the command line), plots/*.png, best/NN_params.yaml
(--export-best: files for `wheelchair-ros solve --params`) and cache/. It is written as
OUT.partial and renamed to OUT when complete; an interrupted search (Ctrl-C) leaves OUT.partial,
and the same command continues from its cache. A grid above --max-points is refused before any
stroke is solved (default: max_grid_points of config/pipeline.yaml, the stroke_solver node's).
Points are solved by a local process pool (default), --backend serial, a Dask LocalCluster on
127.0.0.1 (--workers N) or a running Dask scheduler (--scheduler tcp://HOST:PORT); the table is the
same whichever.
"""

OBJECTIVE_HELP = "cost_per_metre|muscle_energy|impact_loss|weighted:WM,WI"
DEGREE_FORMS = {"wheel_speed_deg_s": "wheel_speed", "free_wheel_deceleration_deg_s2": "free_wheel_deceleration"}
"""CLI names in degrees that do not end in ``_deg`` (the rest are ``NAME_deg`` of a radian axis)."""
EXIT_INTERRUPTED = 130
"""Exit code of a search stopped by Ctrl-C (its OUT.partial folder holds the cache to continue from)."""
PARTIAL_SUFFIX = ".partial"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", required=True, metavar="FILE",
                        help="stroke parameter file (YAML) with the parameters not varied, e.g. config/piston_cycle_1.yaml")
    parser.add_argument("--vary", action="append", required=True, metavar="NAME=MIN:MAX:N|NAME=V1,V2,...",
                        help="one axis (repeatable): N values from MIN to MAX, or a list; NAME in SI units or NAME_deg "
                             "in degrees (see above); with --sample: NAME=MIN:MAX")
    parser.add_argument("--sample", metavar="sobol:N|lhs:N",
                        help="draw N points (scipy.stats.qmc Sobol or Latin hypercube, seeded) in the axes' box "
                             "instead of the grid, e.g. for more than three axes")
    parser.add_argument("--seed", type=whole(0), default=0, metavar="S", help="seed of --sample (default 0)")
    parser.add_argument("--objective", default="cost_per_metre", metavar=OBJECTIVE_HELP,
                        help="what 'best' minimises: muscle energy per metre (default), muscle energy, impact loss, "
                             "or WM * muscle energy + WI * impact loss [J]")
    parser.add_argument("--max-impact-loss", type=finite_nonnegative, metavar="J",
                        help="limit: a stroke losing more energy in impacts is infeasible")
    parser.add_argument("--min-elbow-deg", type=finite, metavar="D",
                        help="limit: a stroke whose elbow closes below D degrees is infeasible (Table 9.3 sense)")
    parser.add_argument("--max-shoulder-extension-deg", type=finite, metavar="D",
                        help="limit: a stroke extending the shoulder beyond D degrees is infeasible (Table 9.3 sense)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--backend", choices=("pool", "serial"), default=None,
                       help="local process pool over all cores (default) or one process")
    where.add_argument("--workers", type=whole(1), metavar="N",
                       help="start a Dask LocalCluster of N worker processes on 127.0.0.1")
    where.add_argument("--scheduler", metavar="ADDR", help="use a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--max-points", type=whole(1), metavar="N",
                        help="refuse a search of more points (default: max_grid_points of config/pipeline.yaml)")
    parser.add_argument("--export-best", type=whole(0), default=0, metavar="N",
                        help="write the N best feasible strokes as best/NN_params.yaml for `wheelchair-ros solve --params`")
    parser.add_argument("--optimise", action="store_true",
                        help="after the search, run the optimiser (differential evolution with the limits, then a "
                             "local polish) over the axes' ranges, warm-started from the best points; writes optimise.yaml")
    parser.add_argument("--optimise-maxiter", type=whole(0), default=30, metavar="N",
                        help="--optimise: differential evolution's generations at most (default 30)")
    parser.add_argument("--optimise-popsize", type=whole(1), default=10, metavar="N",
                        help="--optimise: population per axis (default 10; at least 5 members in all)")
    parser.add_argument("--cache", metavar="DIR", help="cache of solved chunks (default OUT/cache): a rerun of an "
                                                       "interrupted search continues from it")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (must not exist yet)")
    parser.add_argument("--json", action="store_true",
                        help="no progress bar; print one JSON object (success, status, message, out, counts, best, pareto)")


@dataclass(frozen=True)
class AxisRequest:
    """One parsed ``--vary``: the SI axis name, and either a range (count None with --sample) or values."""

    item: str                       # as typed, for messages
    name: str                       # SI axis name (AXIS_NAMES)
    scale: float                    # typed value * scale = SI value
    low: float = math.nan
    high: float = math.nan
    count: int | None = None        # a range MIN:MAX:N
    values: tuple[float, ...] = ()  # a list V1,V2,...

    @property
    def size(self) -> int:
        return self.count if self.count is not None else len(self.values)


def si_name(option: str, item: str, name: str) -> tuple[str, float]:
    """``NAME`` or its degree form -> (SI axis name, factor to SI); unknown names raise OptionError."""
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.model.search import AXIS_NAMES, AXIS_UNITS

    if name in AXIS_NAMES:
        return name, 1.0
    base = DEGREE_FORMS.get(name) or (name[:-4] if name.endswith("_deg") else "")
    if base in AXIS_NAMES and AXIS_UNITS[base].startswith("rad"):
        return base, math.pi / 180.0
    raise OptionError(option, item, f"unknown axis name {name!r}; choose one of {', '.join(AXIS_NAMES)} "
                                    f"(or NAME_deg for an angle, wheel_speed_deg_s, free_wheel_deceleration_deg_s2)")


def parse_vary(item: str, *, sampled: bool) -> AxisRequest:
    """One ``--vary`` item; its size is known before any value is built (a count of 10**12 costs nothing)."""
    from wheelchair_ros.errors import OptionError

    name, sep, spec = (s.strip() for s in item.partition("="))
    if not sep or not name:
        raise OptionError("--vary", item, "expects NAME=MIN:MAX:N or NAME=V1,V2,...")
    name_si, scale = si_name("--vary", item, name)

    def number(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise OptionError("--vary", item, f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise OptionError("--vary", item, f"{text!r} is not a finite number")
        return value

    if ":" in spec:
        parts = spec.split(":")
        if sampled:
            if len(parts) != 2:
                raise OptionError("--vary", item, "with --sample an axis is a range MIN:MAX (the sample sets the points)")
            low, high = number(parts[0]), number(parts[1])
            if not low < high:
                raise OptionError("--vary", item, f"empty range: MIN must be below MAX for --sample, got {low:g}:{high:g}")
            return AxisRequest(item, name_si, scale, low, high)
        if len(parts) != 3:
            raise OptionError("--vary", item, "a range is MIN:MAX:N (N values, ends included)")
        low, high = number(parts[0]), number(parts[1])
        try:
            count = int(parts[2])
        except ValueError:
            raise OptionError("--vary", item, f"N = {parts[2]!r} is not a whole number") from None
        if count < 1:
            raise OptionError("--vary", item, f"empty range: N = {count}; give N >= 1 values")
        if count > 1 and low == high:
            raise OptionError("--vary", item, f"MIN = MAX = {low:g} gives one value, not {count}; give N = 1 or a wider range")
        return AxisRequest(item, name_si, scale, low, high, count=count)
    if sampled:
        raise OptionError("--vary", item, "with --sample an axis is a range MIN:MAX, not a list of values")
    values = tuple(number(v) for v in spec.split(",") if v.strip())
    if not values:
        raise OptionError("--vary", item, "empty list: give at least one value (NAME=V1,V2,...) or a range MIN:MAX:N")
    if len(set(values)) != len(values):
        raise OptionError("--vary", item, "a value is listed twice")
    return AxisRequest(item, name_si, scale, values=values)


def parse_sample(text: str | None) -> tuple[str | None, int]:
    """``sobol:N`` / ``lhs:N`` -> (the text, N); None -> (None, 0)."""
    from wheelchair_ros.errors import OptionError

    if text is None:
        return None, 0
    kind, sep, n = text.partition(":")
    if kind not in ("sobol", "lhs") or not sep:
        raise OptionError("--sample", text, "expects sobol:N or lhs:N")
    try:
        count = int(n)
    except ValueError:
        raise OptionError("--sample", text, f"N = {n!r} is not a whole number") from None
    if count < 1:
        raise OptionError("--sample", text, f"empty sample: N = {count}; give N >= 1")
    return f"{kind}:{count}", count


def parse_objective(text: str):
    """``--objective`` -> the engine's Objective."""
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.model.search import OBJECTIVES, Objective

    kind, sep, weights = text.partition(":")
    if kind == "weighted":
        try:
            wm, wi = (float(w) for w in weights.split(","))
        except ValueError:
            raise OptionError("--objective", text, "weighted needs two weights, weighted:WM,WI (e.g. weighted:1,5)") from None
        if not (math.isfinite(wm) and math.isfinite(wi)) or wm < 0 or wi < 0 or wm + wi == 0:
            raise OptionError("--objective", text, "weights must be finite, not negative and not both zero")
        return Objective("weighted", (wm, wi))
    if kind not in OBJECTIVES or sep:
        raise OptionError("--objective", text, f"choose one of {OBJECTIVE_HELP} (engine objectives: {', '.join(OBJECTIVES)})")
    return Objective(kind)


def default_max_points() -> tuple[int, str]:
    """The grid-size limit of ``config/pipeline.yaml`` (the stroke_solver node's ``max_grid_points``,
    so the action and the command refuse the same searches) and where it came from."""
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.launch import default_params_file
    from wheelchair_ros.yamlsafe import read_yaml

    path = default_params_file()
    if path is None:
        raise OptionError("--max-points", None, "no config/pipeline.yaml installed to take the default from; give --max-points N")
    doc = read_yaml(path) or {}
    value = ((doc.get("/**/stroke_solver") or {}).get("ros__parameters") or {}).get("max_grid_points")
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise OptionError("--max-points", value, f"{path}: /**/stroke_solver max_grid_points must be a whole number >= 1; "
                                                 f"fix it or give --max-points N")
    return value, f"{path} (/**/stroke_solver max_grid_points)"


def build_axes(requests: list[AxisRequest]):
    """The engine's axes (SI) from parsed ``--vary`` items (sizes checked by the caller first)."""
    import numpy as np

    from wheelchair_ros.model.search import Axis

    axes = []
    for r in requests:
        if r.count is None and not r.values:
            values = (r.low * r.scale, r.high * r.scale)
        elif r.count is not None:
            values = tuple(float(v) * r.scale for v in np.linspace(r.low, r.high, r.count))
        else:
            values = tuple(v * r.scale for v in r.values)
        axes.append(Axis(r.name, values))
    return tuple(axes)


def limits_of(args: argparse.Namespace):
    from wheelchair_ros.model.search import Limits

    return Limits(max_impact_loss_J=args.max_impact_loss,
                  min_elbow_angle=None if args.min_elbow_deg is None else math.radians(args.min_elbow_deg),
                  max_shoulder_extension=(None if args.max_shoulder_extension_deg is None
                                          else math.radians(args.max_shoulder_extension_deg)))


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.commands.solve import json_failures

    return json_failures(_run, args) if args.json else _run(args)


@dataclass(frozen=True)
class Plan:
    """Everything checked before anything is written: the space and how to run it."""

    space: object
    objective: object
    limits: object
    out: Path
    partial: Path
    cache: Path
    max_points: int
    max_points_from: str
    backend: str
    workers: int | None
    scheduler: str | None


def plan(args: argparse.Namespace) -> Plan:
    """Parse and check every option; raise (OptionError, SearchError, ConfigError) before any write."""
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.model.search import make_space
    from wheelchair_ros.model.stroke import load_stroke_parameters

    out = Path(args.out)
    if out.exists():
        raise OptionError("--out", args.out, "exists already; give a new folder (a search never overwrites one)")
    if not out.absolute().parent.is_dir():
        raise OptionError("--out", args.out, f"no directory {out.absolute().parent} to create it in")
    sample, n_sample = parse_sample(args.sample)
    requests = [parse_vary(item, sampled=sample is not None) for item in args.vary]
    seen: dict[str, str] = {}
    for r in requests:
        if r.name in seen:
            raise OptionError("--vary", r.item, f"axis {r.name} is already varied by {seen[r.name]!r}")
        seen[r.name] = r.item
    if args.max_points is not None:
        max_points, source = args.max_points, "--max-points"
    else:
        max_points, source = default_max_points()
    size = n_sample if sample else math.prod(r.size for r in requests)
    if size > max_points:
        what = f"a sample of {size}" if sample else "a grid of " + " x ".join(str(r.size) for r in requests) + f" = {size}"
        raise OptionError("--vary" if not sample else "--sample", args.sample or " ".join(args.vary),
                          f"{what} points is above the limit of {max_points} ({source}); "
                          f"use fewer points or raise --max-points")
    objective = parse_objective(args.objective)
    params = load_stroke_parameters(args.params)
    space = make_space(params, build_axes(requests), sample=sample, seed=args.seed, max_points=max_points)
    partial = out.with_name(out.name + PARTIAL_SUFFIX)
    cache = Path(args.cache) if args.cache else partial / "cache"
    if args.scheduler:
        from wheelchair_ros.model.search_backends import check_scheduler

        check_scheduler(args.scheduler)               # a closed port: refused here, nothing written
        backend = "dask"
    elif args.workers:
        backend = "dask"
    else:
        backend = args.backend or "pool"
    if args.optimise:
        optimiser()                                   # imported now, not after the search
        optimiser_space(space)                        # refused here, before the search: nothing to optimise
    return Plan(space, objective, limits_of(args), out, partial, cache, max_points, source, backend, args.workers,
                args.scheduler)


def optimiser():
    """The optimiser's entry point (wheelchair_ros.model.optimise.optimise)."""
    from wheelchair_ros.model.optimise import optimise

    return optimise


class ProgressBar:
    """tqdm on stderr (done/total, strokes/s, ETA; failures and the best objective in the postfix);
    quiet when stderr is not a terminal (tqdm's disable=None) or with --json."""

    def __init__(self, total: int, *, quiet: bool, label: str, desc: str = "search") -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="stroke", file=sys.stderr, disable=True if quiet else None,
                        desc=desc, dynamic_ncols=True)
        self.label = label
        self.last = None

    def __call__(self, p) -> None:
        self.last = p
        if p.total != self.bar.total:                 # the optimiser's budget estimate can grow
            self.bar.total = p.total
        self.bar.update(p.done - self.bar.n)
        best = f"{p.best_objective:.4g} (#{p.best_index})" if math.isfinite(p.best_objective) else "-"
        self.bar.set_postfix_str(f"failures {p.failures}, best {self.label} {best}", refresh=False)

    def close(self) -> None:
        self.bar.close()


class Interrupt:
    """Ctrl-C asks the search to stop between points (cooperative cancel); a second Ctrl-C is the
    usual KeyboardInterrupt."""

    def __init__(self) -> None:
        self.flag = threading.Event()
        self.previous = None

    def __enter__(self) -> Interrupt:
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        if self.flag.is_set():
            raise KeyboardInterrupt
        self.flag.set()
        print("\nwheelchair-ros search: stopping after the points under way (Ctrl-C again to abort)", file=sys.stderr)

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _run(args: argparse.Namespace) -> int:
    from wheelchair_ros.cli import input_errors
    from wheelchair_ros.results import Status

    p = plan(args)
    created = not p.partial.exists()
    label = p.objective.kind
    started = time.monotonic()
    with Interrupt() as interrupt:
        bar = ProgressBar(p.space.size(), quiet=args.json, label=label)
        try:
            result = run_engine(p, bar, interrupt.flag.is_set, keep_best=max(args.export_best, 5))
        except input_errors():                       # e.g. a scheduler gone since plan(): nothing is left behind
            if created and p.partial.exists():
                shutil.rmtree(p.partial)
            raise
        except Exception as exc:                     # noqa: BLE001 - only as the consequence of a Ctrl-C
            if not interrupt.flag.is_set():
                raise
            result = None                            # the terminal's Ctrl-C also reached the local workers
            broken = f"{type(exc).__name__}: {one_line_of(exc)}"
        finally:
            bar.close()
        elapsed = time.monotonic() - started
        p.partial.mkdir(exist_ok=True)
        if result is None:
            summary = {"complete": False, "command": shlex.join(["wheelchair-ros", *sys.argv[1:]]),
                       "status": int(Status.CANCELLED), "message": f"interrupted; the workers stopped too ({broken})",
                       "total": p.space.size(), "done": None, "counts": {}, "best": [], "pareto": [],
                       "cache": str(p.cache), "resume": "run the same command again: solved chunks are read from the cache"}
            write_yaml(p.partial / "summary.yaml", summary)
            return report(args, summary, f"interrupted; run the same command to continue from the cache in {p.cache}",
                          EXIT_INTERRUPTED)
        if result.cancelled:
            summary = summary_of(p, result, elapsed, complete=False)
            write_yaml(p.partial / "summary.yaml", summary)
            return report(args, summary, f"interrupted: {summary['done']} of {summary['total']} points solved; run the "
                                         f"same command to continue from the cache in {p.cache}", EXIT_INTERRUPTED)
        from wheelchair_ros.model.search_plots import draw_all
        from wheelchair_ros.model.search_table import write_table

        write_table(result, p.partial)
        plots = draw_all(p.partial, p.partial / "plots")
        exported = export_best(result, p, args.export_best)
        optimised = (run_optimiser(p, result, args.seed, quiet=args.json, cancel=interrupt.flag.is_set,
                                   maxiter=args.optimise_maxiter, popsize=args.optimise_popsize)
                     if args.optimise else None)
    summary = summary_of(p, result, elapsed, complete=True, plots=plots, exported=exported, optimised=optimised)
    write_yaml(p.partial / "summary.yaml", summary)          # last: a folder with summary.yaml complete: true is whole
    os.replace(p.partial, p.out)
    code = 0 if result.best else 1
    message = (f"{summary['feasible']} feasible of {summary['total']} points; best {label} "
               f"{summary['best'][0][label_key(label)]:.6g} at point {result.best[0]}" if result.best else
               f"no feasible point among {summary['total']} ({format_counts(summary['counts'])})")
    if optimised is not None:
        message += f"; optimiser: {optimised['message']}"
    return report(args, summary, message, code)


def one_line_of(exc: BaseException) -> str:
    from wheelchair_ros.cli import one_line

    return one_line(exc)


def run_engine(p: Plan, progress, cancel, *, keep_best: int):
    from wheelchair_ros.model.search import run_search

    return run_search(p.space, objective=p.objective, limits=p.limits, backend=p.backend, workers=p.workers,
                      scheduler=p.scheduler, cache_dir=p.cache, progress=progress, cancel=cancel, keep_best=keep_best)


def label_key(kind: str) -> str:
    """The summary key of an objective's value."""
    return {"cost_per_metre": "cost_J_per_m", "muscle_energy": "muscle_energy_J", "impact_loss": "impact_loss_J"}.get(
        kind, "objective")


def format_counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def point_summary(o, rank: int | None = None) -> dict:
    """One point for summary.yaml: its axis values (SI and degrees) and its outcome."""
    from wheelchair_ros.model.search import AXIS_UNITS

    values = {}
    for name, v in o.values.items():
        values[name] = float(v)
        if AXIS_UNITS.get(name, "").startswith("rad"):
            values[display_name(name)] = math.degrees(v)
    out = {"index": int(o.index), "values": values, "kind": o.kind, "feasible": bool(o.feasible)}
    if rank is not None:
        out = {"rank": rank, **out}
    for key in ("muscle_energy_J", "impact_loss_J", "cost_J_per_m", "objective", "lock_time_s"):
        out[key] = finite_or_none(getattr(o, key))
    out["max_shoulder_extension_deg"] = finite_or_none(math.degrees(o.max_shoulder_extension))
    out["min_elbow_angle_deg"] = finite_or_none(math.degrees(o.min_elbow_angle))
    if o.violations:
        out["violations"] = list(o.violations)
    return out


def display_name(name: str) -> str:
    """The degree form of an SI axis name (``wheel_speed`` -> ``wheel_speed_deg_s``)."""
    inverse = {v: k for k, v in DEGREE_FORMS.items()}
    return inverse.get(name, f"{name}_deg")


def finite_or_none(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def summary_of(p: Plan, result, elapsed: float, *, complete: bool, plots=None, exported=None, optimised=None) -> dict:
    """summary.yaml: counts by kind, the best points, the Pareto front, how it was run."""
    counts = Counter(o.kind for o in result.outcomes)
    done = sum(n for k, n in counts.items() if k != "cancelled")
    out = {
        "complete": complete,
        "command": shlex.join(["wheelchair-ros", *sys.argv[1:]]),
        "success": bool(result.success), "status": int(result.status), "message": result.message,
        "total": len(result.outcomes), "done": done, "elapsed_s": round(elapsed, 3),
        "counts": dict(sorted(counts.items())),
        "axes": {a.name: list(a.values) for a in p.space.axes},
        "sample": p.space.sample, "seed": p.space.seed,
        "objective": {"kind": p.objective.kind, "weights": list(p.objective.weights)},
        "limits": {k: v for k, v in vars_of(p.limits).items()},
        "backend": p.backend, "workers": p.workers, "scheduler": p.scheduler,
        "max_points": p.max_points, "max_points_from": p.max_points_from,
        "cache": str(p.out / p.cache.relative_to(p.partial) if complete and p.cache.is_relative_to(p.partial) else p.cache),
        "feasible": sum(bool(o.feasible) for o in result.outcomes),
        "best": [point_summary(result.outcomes[i], rank + 1) for rank, i in enumerate(result.best[:10])],
        "pareto": [int(i) for i in result.pareto],
    }
    if not complete:
        out["resume"] = "run the same command again: solved chunks are read from the cache"
    if plots is not None:
        out["plots"] = plots
    if exported is not None:
        out["exported"] = exported
    if optimised is not None:
        out["optimise"] = optimised
    return out


def vars_of(obj) -> dict:
    from dataclasses import asdict

    return asdict(obj)


def write_yaml(path: Path, data: dict) -> None:
    import yaml

    path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110))


def report(args: argparse.Namespace, summary: dict, message: str, code: int) -> int:
    where = str(args.out) if summary["complete"] else str(Path(args.out).with_name(Path(args.out).name + PARTIAL_SUFFIX))
    if args.json:
        print(json.dumps({"success": code == 0, "status": summary["status"], "message": message, "out": where,
                          "complete": summary["complete"], "total": summary["total"], "counts": summary["counts"],
                          "best": summary["best"], "pareto": summary["pareto"],
                          "plots": summary.get("plots", {}), "exported": summary.get("exported", []),
                          "optimise": summary.get("optimise")}, indent=2))
    else:
        if summary["done"] is not None:
            print(f"{summary['done']} of {summary['total']} points in {summary['elapsed_s']:.1f} s: "
                  f"{format_counts(summary['counts'])}; {summary['feasible']} feasible")
        for b in summary["best"][:5]:
            vals = ", ".join(f"{k} {v:.6g}" for k, v in b["values"].items() if display_name(k) not in b["values"])
            print(f"  #{b['rank']} point {b['index']}: {vals}: muscle {b['muscle_energy_J']:.4f} J, impact "
                  f"{b['impact_loss_J']:.4f} J, {b['cost_J_per_m']:.4f} J/m")
        print(f"written to {where}" + ("" if summary["complete"] else " (incomplete)"))
        if not code:
            print(message)
    if code:
        print(f"wheelchair-ros search: {'error: ' if code == 1 else ''}{message}", file=sys.stderr)
    return code


def export_best(result, p: Plan, n: int) -> list[str]:
    """best/NN_params.yaml for the N best feasible points (rank order), each solvable with
    ``wheelchair-ros solve --params``."""
    return [write_params(p, p.space, result.outcomes[i], f"{rank:02d}", f"rank {rank} by {p.objective.kind}")
            for rank, i in enumerate(result.best[:n], start=1)]


def write_params(p: Plan, space, o, stem: str, what: str) -> str:
    """best/STEM_params.yaml of one point (and STEM_athlete.yaml when the free-wheel deceleration
    is an axis: it lives in the athlete/chair file, named by the final folder's absolute path)."""
    from wheelchair_ros.model.config import FREE_DECELERATION_KEY, read_mapping
    from wheelchair_ros.share import is_bare_name

    folder = p.partial / "best"
    folder.mkdir(exist_ok=True)
    params, _ = space.parameters(o.values)          # the engine's own conversion (SI -> the file's units)
    system = params.system if is_bare_name(params.system) else str(Path(params.system).absolute())
    if "free_wheel_deceleration" in o.values:
        doc, _ = read_mapping(params.system)
        doc["wheel"] = {**doc["wheel"], FREE_DECELERATION_KEY: math.degrees(o.values["free_wheel_deceleration"])}
        write_yaml(folder / f"{stem}_athlete.yaml", doc)
        system = str((p.out / "best" / f"{stem}_athlete.yaml").absolute())
    doc = {"system": system, "pushrim_radius_m": params.pushrim_radius_m,
           "parameters": {k: getattr(params, k) for k in params.CLINICAL},
           "solver": {"lock_time_s": params.lock_time_s, "limit_policy": params.limit_policy}}
    if params.pushrim_radius_m is None:
        del doc["pushrim_radius_m"]
    head = (f"# {what} of the search in {p.out}: muscle energy {o.muscle_energy_J!r} J, impact loss "
            f"{o.impact_loss_J!r} J, {o.cost_J_per_m!r} J/m.\n"
            f"# Solve it alone: wheelchair-ros solve --params {p.out / 'best' / f'{stem}_params.yaml'}\n")
    (folder / f"{stem}_params.yaml").write_text(head + yaml_dump(doc))
    return f"best/{stem}_params.yaml"


def yaml_dump(doc: dict) -> str:
    import yaml

    return yaml.safe_dump(doc, sort_keys=False)


def optimiser_space(space):
    """The optimiser's box: each varied axis from its lowest to its highest value (grid or sample);
    an axis of one value is fixed in the base parameters instead."""
    from dataclasses import replace

    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.model.search import Axis

    fixed = {a.name: a.values[0] for a in space.axes if len(set(a.values)) == 1}
    axes = tuple(Axis(a.name, (min(a.values), max(a.values))) for a in space.axes if a.name not in fixed)
    if not axes:
        raise OptionError("--optimise", None, "needs an axis with a range to search (every --vary has one value)")
    base, config = space.parameters(fixed) if fixed else (space.base, space.system_config)
    return replace(space, base=base, axes=axes, sample=None, system_config=config)


def run_optimiser(p: Plan, result, seed: int, *, quiet: bool, cancel, maxiter: int, popsize: int) -> dict:
    """The optimiser (wheelchair_ros.model.optimise) over the search's box, warm-started from its
    best points; its summary for summary.yaml, optimise.yaml with its path, and
    best/optimum_params.yaml when it found a feasible optimum."""
    optimise = optimiser()
    space = optimiser_space(p.space)
    bar = ProgressBar(1, quiet=quiet, label=p.objective.kind, desc="optimise")
    try:
        res = optimise(space, objective=p.objective, limits=p.limits, seed=seed, warm_start=result, progress=bar,
                       cancel=cancel, maxiter=maxiter, popsize=popsize)
    finally:
        bar.close()
    data = {"success": bool(res.success), "status": int(res.status), "message": res.message,
            "x": {k: float(v) for k, v in res.x.items()},
            "x_display": {display_name(k) if unit_of_axis(k).startswith("rad") else k:
                          (math.degrees(v) if unit_of_axis(k).startswith("rad") else float(v)) for k, v in res.x.items()},
            "outcome": point_summary(res.outcome) if res.outcome is not None else None,
            "active": [a.name for a in res.active if a.active],
            "limits_and_bounds": [{"name": a.name, "value": finite_or_none(a.value), "limit": finite_or_none(a.limit),
                                   "margin": finite_or_none(a.margin), "active": bool(a.active)} for a in res.active],
            "local_check": None if res.local_check is None else {
                "success": bool(res.local_check.success), "message": res.local_check.message,
                "perturbations": len(res.local_check.perturbations), "not_worse": len(res.local_check.not_worse)},
            "nit": int(res.nit), "nfev": int(res.nfev), "strokes": int(res.strokes), "stages": list(res.stages)}
    path = [{"order": int(q.order), "stage": q.stage, "x": {k: float(v) for k, v in q.x.items()},
             "objective": finite_or_none(q.objective), "feasible": bool(q.feasible), "kind": q.kind,
             "violations": list(q.violations), "guess_from": int(q.guess_from)} for q in res.path]
    write_yaml(p.partial / "optimise.yaml", {**data, "path": path})
    if res.success and res.outcome is not None:
        data["exported"] = write_params(p, space, res.outcome, "optimum", f"the optimiser's optimum ({p.objective.kind})")
    return data


def unit_of_axis(name: str) -> str:
    from wheelchair_ros.model.search import AXIS_UNITS

    return AXIS_UNITS.get(name, "")
