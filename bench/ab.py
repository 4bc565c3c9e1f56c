"""A/B driver: one benchmark script from two source trees, run alternately, figures compared.

Runs ``<tree>/<script> [ARGS...]`` from an "old" and a "new" tree ALTERNATELY (old, new, old,
new, ...), ``--repeat`` times each; every run is a fresh subprocess of ``--python`` with
``cwd=<tree>`` and ``PYTHONPATH=<tree>`` (so that tree's ``wheelchair_ros`` is imported, also by
the node processes a bench launches), a private ROS domain held for the whole comparison
(``rosenv.reserve_private_domain_id``), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the tree's
own Fast DDS profile and a temporary ``ROS_LOG_DIR``.

From each run's stdout it takes the lines that match ``--match`` (by default the figures the
known benches print: bench_node_callbacks.py the ``us/frame`` lines; bench_analysis.py the
``us/frame``, ``frames/s`` and ``ratios`` lines; bench_pipeline.py the latency, lost-message and
CPU lines per rate and layout; any line with a number for other scripts). Every number of
such a line is replaced by a placeholder ``{1}``, ``{2}``, ... to give the line's key; the numbers
are collected per key, field and side. The table lists, per field, the median of each side, the
ratio new/old of the medians, the spread ((max - min) / median) of each side and every repeat.
Fields that have the same value in every run (rates, frame counts, "Table 5.1") are hidden
unless ``--all-fields``. A key that occurs more than once in one run is numbered (``#2``...); with
``--section REGEX`` (default for bench_pipeline.py: its ``== <rate> Hz, <mode>`` headers) the
first group of the last matching line is put in front of the keys that follow it.

Examples (from the repository root; the script path is relative to each tree):

    .venv/bin/python bench/ab.py -- bench/bench_node_callbacks.py
    .venv/bin/python bench/ab.py --old /work/wt_old --new . --repeat 5 -- bench/bench_analysis.py --minutes 2
    .venv/bin/python bench/ab.py --only old -- bench/bench_pipeline.py --rates 1000 --modes processes --duration 15

The old tree is usually a frozen worktree: ``git worktree add --detach /work/wt_old HEAD``.
Each run's line says how many CPU cores it kept busy and how many other processes of the host
did meanwhile (/proc/stat): on a shared machine, compare only runs with little of the latter, or
use ``--wait-quiet``.
Exit status: 0 when every run succeeded, 1 otherwise (failed runs are listed, their stderr tail
shown).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import shlex
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE_TREE = Path(__file__).resolve().parents[1]

# script basename -> (line regexes, section regex or None)
KNOWN = {
    "bench_node_callbacks.py": ([r"us/frame"], None),
    "bench_analysis.py": ([r"us/frame", r"frames/s", r"^ratios"], None),
    "bench_pipeline.py": ([r"^\s*latency to energies", r"^\s*baseline one hop", r"^\s*lost ", r"^\s*CPU \(%"],
                          r"^== ([\d.]+ Hz, [^:]+):"),
}
ANY_NUMBER = r"(?<![\w.])\d"

# a number not glued to a word before it ("p50", "e2e", "j7" are names, not figures); thousands
# separators allowed; "1.78x", "3000 frames" are figures
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?|(?<![\w.])nan\b")


def line_key(line: str) -> tuple[str, list[float]]:
    """(the line with its numbers replaced by {1}, {2}, ... and its whitespace collapsed, the numbers)."""
    values: list[float] = []

    def repl(m: re.Match) -> str:
        values.append(float(m.group(0).replace(",", "")))
        return "{%d}" % len(values)

    # whitespace collapsed: a figure printed in a fixed-width field ({:6.1f}) pads differently
    return re.sub(r"\s+", " ", NUMBER.sub(repl, line.strip())), values


def extract(stdout: str, patterns: list[re.Pattern], section: re.Pattern | None) -> dict[str, list[float]]:
    """key -> numbers of one run's output."""
    out: dict[str, list[float]] = {}
    prefix = ""
    for line in stdout.splitlines():
        if section is not None:
            m = section.search(line)
            if m:
                prefix = f"[{m.group(1) if m.groups() else m.group(0)}] "
                continue
        if not any(p.search(line) for p in patterns):
            continue
        key, values = line_key(line)
        if not values:
            continue
        key = prefix + key
        base, n = key, 1
        while key in out:
            n += 1
            key = f"{base} #{n}"
        out[key] = values
    return out


def load_rosenv(trees: list[Path]):
    """The ``rosenv`` module of the first tree that has one (loaded from its file alone, without
    importing the package), or None."""
    for tree in trees:
        path = tree / "wheelchair_ros" / "rosenv.py"
        if not path.exists():
            continue
        spec = importlib.util.spec_from_file_location(f"_ab_rosenv_{abs(hash(str(tree)))}", path)
        mod = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(mod)
        except Exception:
            continue
        if hasattr(mod, "reserve_private_domain_id"):
            return mod
    return None


def reserve_domain(trees: list[Path]) -> tuple[int, object]:
    """A private ROS domain id and the lock holding it: rosenv.reserve_private_domain_id of the old
    tree (frozen), else of the new one."""
    mod = load_rosenv(trees)
    if mod is None:
        raise SystemExit("ab.py: neither tree has wheelchair_ros/rosenv.py (reserve_private_domain_id)")
    return mod.reserve_private_domain_id()


def run_env(tree: Path, domain: int, log_dir: str) -> dict[str, str]:
    env = dict(os.environ)
    inherited = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([str(tree), *inherited])
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = log_dir
    env["PYTHONUNBUFFERED"] = "1"
    profile = tree / "wheelchair_ros" / "data" / "fastdds_profile.xml"
    if profile.exists():
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)     # each tree its own profile
    else:
        env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    return env


def host_busy_seconds() -> float:
    """CPU seconds all cores of the host have spent busy since boot (/proc/stat; 0 where missing)."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except OSError:
        return 0.0
    idle = f[3] + (f[4] if len(f) > 4 else 0)     # idle + iowait
    return (sum(f[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def children_cpu_seconds() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def wait_for_quiet(max_busy: float, max_wait: float) -> float:
    """Wait until the host's busy cores (sampled over 1 s) are at most ``max_busy``, at most
    ``max_wait`` seconds; returns the seconds waited."""
    t0 = time.monotonic()
    while True:
        b0, w0 = host_busy_seconds(), time.monotonic()
        time.sleep(1.0)
        busy = (host_busy_seconds() - b0) / (time.monotonic() - w0)
        if busy <= max_busy or time.monotonic() - t0 >= max_wait:
            return time.monotonic() - t0


def run_once(python: str, tree: Path, script: str, args: list[str], env: dict, timeout: float) -> dict:
    cmd = [python, str(tree / script), *args]
    load = os.getloadavg()[0]
    busy0, cpu0 = host_busy_seconds(), children_cpu_seconds()
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)     # its own process group: the nodes it launches go with it
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
        rc = proc.returncode
    except BaseException as exc:    # timeout or Ctrl-C: the whole group goes
        try:
            os.killpg(proc.pid, signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=20)
        except Exception:
            os.killpg(proc.pid, signal.SIGKILL)
            stdout, stderr = proc.communicate()
        if not isinstance(exc, subprocess.TimeoutExpired):
            raise
        rc = "timeout"
    wall = time.monotonic() - t0
    own = children_cpu_seconds() - cpu0         # the run and every process of it that was waited for
    others = max(0.0, (host_busy_seconds() - busy0 - own) / wall)
    return {"rc": rc, "stdout": stdout, "stderr": stderr, "wall_s": wall, "load_start": load,
            "own_cores": own / wall, "other_cores": others}


def fmt(v: float) -> str:
    if v != v:
        return "nan"
    a = abs(v)
    if v == int(v) and a < 1e15:
        return f"{int(v):,}"
    if a >= 1000:
        return f"{v:,.0f}"
    if a >= 100:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def median(xs: list[float]) -> float:
    xs = [x for x in xs if x == x]
    return statistics.median(xs) if xs else float("nan")


def spread(xs: list[float]) -> str:
    xs = [x for x in xs if x == x]
    if len(xs) < 2:
        return "-"
    m = statistics.median(xs)
    return f"{100 * (max(xs) - min(xs)) / abs(m):.0f}%" if m else "-"


def table(results: dict[str, list[dict]], sides: list[str], all_fields: bool) -> tuple[list[str], int]:
    """Lines of the comparison table and the number of constant fields hidden."""
    keys: list[str] = []
    for side in sides:
        for r in results[side]:
            for k in r.get("figures", {}):
                if k not in keys:
                    keys.append(k)
    lines, hidden = [], 0
    two = len(sides) == 2
    head = (f"  {'field':>6} {'old med':>10} {'new med':>10} {'new/old':>8} {'old spr':>8} {'new spr':>8}   repeats old | new"
            if two else f"  {'field':>6} {sides[0] + ' med':>10} {'spread':>8}   repeats")
    for key in keys:
        per_side = {s: [r["figures"].get(key) for r in results[s] if r.get("figures") is not None] for s in sides}
        n_fields = max((len(v) for s in sides for v in per_side[s] if v), default=0)
        rows = []
        for i in range(n_fields):
            vals = {s: [v[i] for v in per_side[s] if v and len(v) > i] for s in sides}
            flat = [x for s in sides for x in vals[s]]
            if not all_fields and len(set(flat)) <= 1:
                hidden += 1
                continue
            if two:
                mo, mn = median(vals[sides[0]]), median(vals[sides[1]])
                ratio = f"{mn / mo:.3f}" if mo and mo == mo and mn == mn else "-"
                rows.append(f"  {'{%d}' % (i + 1):>6} {fmt(mo):>10} {fmt(mn):>10} {ratio:>8} "
                            f"{spread(vals[sides[0]]):>8} {spread(vals[sides[1]]):>8}   "
                            f"{' '.join(fmt(x) for x in vals[sides[0]])} | {' '.join(fmt(x) for x in vals[sides[1]])}")
            else:
                s = sides[0]
                rows.append(f"  {'{%d}' % (i + 1):>6} {fmt(median(vals[s])):>10} {spread(vals[s]):>8}   "
                            f"{' '.join(fmt(x) for x in vals[s])}")
        if rows:
            lines += ["", key, head, *rows]
    return lines, hidden


def parse_args(argv: list[str]) -> argparse.Namespace:
    if "--" in argv:
        cut = argv.index("--")
        own, bench = argv[:cut], argv[cut + 1:]
    else:
        own, bench = argv, []
    ap = argparse.ArgumentParser(
        prog="bench/ab.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="%(prog)s [options] -- SCRIPT [SCRIPT_ARGS...]   (SCRIPT relative to each tree, e.g. bench/bench_node_callbacks.py)")
    ap.add_argument("--old", type=Path, default=Path("/work/wt_old"), help="the old tree (default /work/wt_old)")
    ap.add_argument("--new", type=Path, default=HERE_TREE, help=f"the new tree (default the repo of this script, {HERE_TREE})")
    ap.add_argument("--repeat", type=int, default=3, help="runs per side (default 3)")
    ap.add_argument("--python", default=sys.executable, help=f"interpreter of every run (default this one, {sys.executable})")
    ap.add_argument("--only", choices=["old", "new"], help="run one side alone (its medians and spread, no ratio)")
    ap.add_argument("--match", action="append", metavar="REGEX",
                    help="take the numbers of stdout lines matching REGEX (repeatable; default: the known "
                         f"benches' figures ({', '.join(KNOWN)}), else every line with a number)")
    ap.add_argument("--section", metavar="REGEX",
                    help="lines matching REGEX start a section; its first group prefixes the keys after it")
    ap.add_argument("--all-fields", action="store_true", help="also list fields with the same value in every run")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per run before its process group is stopped (default 900)")
    ap.add_argument("--wait-quiet", type=float, metavar="CORES",
                    help="before each run, wait until the host's busy cores (sampled over 1 s) are at most CORES")
    ap.add_argument("--wait-max", type=float, default=60.0, help="longest wait of --wait-quiet per run (default 60 s)")
    ap.add_argument("--show-output", action="store_true", help="print each run's stdout as it finishes")
    ap.add_argument("--save", type=Path, metavar="FILE", help="write every run (command, stdout, figures) to FILE as JSON")
    args = ap.parse_args(own)
    if not bench:
        ap.error("name the bench script after --, e.g.  -- bench/bench_node_callbacks.py")
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    args.script, args.script_args = bench[0], bench[1:]
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    trees = {"old": args.old.resolve(), "new": args.new.resolve()}
    sides = [args.only] if args.only else ["old", "new"]
    for s in sides:
        if not (trees[s] / args.script).is_file():
            print(f"ab.py: {trees[s] / args.script} does not exist ({s} tree)", file=sys.stderr)
            return 2
    name = Path(args.script).name
    if args.match:
        patterns, section = args.match, args.section
    elif name in KNOWN:
        patterns, section = KNOWN[name]
        section = args.section or section
    else:
        patterns, section = [ANY_NUMBER], args.section
    patterns = [re.compile(p) for p in patterns]
    section_re = re.compile(section) if section else None

    domain, lock = reserve_domain([trees["old"], trees["new"]])
    logs = tempfile.mkdtemp(prefix="ab_ros_logs_")
    order = [s for _ in range(args.repeat) for s in sides]

    print("command: " + shlex.join([sys.executable, *(sys.argv if argv is None else ["bench/ab.py", *argv])]))
    for s in sides:
        print(f"{s}: {trees[s]}  ({git_describe(trees[s])})")
    print(f"bench: {shlex.join([args.python, args.script, *args.script_args])}  (cwd and PYTHONPATH = the tree)")
    print(f"host: nproc {len(os.sched_getaffinity(0))} (of {os.cpu_count()}), load average at start "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"ROS: ROS_DOMAIN_ID {domain} (private, held for the whole comparison), ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST, "
          f"ROS_LOG_DIR under {logs}")
    print(f"match: {', '.join(p.pattern for p in patterns)}" + (f"; sections: {section}" if section else ""))
    print("run order: " + ", ".join(f"{s}{k // len(sides) + 1}" for k, s in enumerate(order)))
    sys.stdout.flush()

    results: dict[str, list[dict]] = {s: [] for s in sides}
    failed = []
    try:
        for k, side in enumerate(order):
            tree = trees[side]
            run_logs = os.path.join(logs, f"{k + 1:02d}_{side}")
            if args.wait_quiet is not None:
                waited = wait_for_quiet(args.wait_quiet, args.wait_max)
                if waited > 1.5:
                    print(f"  (waited {waited:.0f} s for the host to quiet down)", flush=True)
            r = run_once(args.python, tree, args.script, args.script_args, run_env(tree, domain, run_logs), args.timeout)
            r["side"], r["index"] = side, k + 1
            if r["rc"] == 0:
                r["figures"] = extract(r["stdout"], patterns, section_re)
            else:
                r["figures"] = None
                failed.append(r)
            results[side].append(r)
            n = len(r["figures"]) if r["figures"] is not None else 0
            print(f"  run {k + 1}/{len(order)} {side}{k // len(sides) + 1}: rc {r['rc']}, {r['wall_s']:.1f} s, "
                  f"1-min load at start {r['load_start']:.2f}, CPU cores busy: this run {r['own_cores']:.2f}, "
                  f"other processes {r['other_cores']:.2f}; {n} matching lines", flush=True)
            if args.show_output:
                print("    | " + "\n    | ".join(r["stdout"].rstrip().splitlines()), flush=True)
            if r["rc"] != 0:
                tail = (r["stderr"] or r["stdout"]).rstrip().splitlines()[-15:]
                print("    stderr tail:\n      " + "\n      ".join(tail), flush=True)
    finally:
        clean_fastdds_shm(args.python)
        lock.close()

    lines, hidden = table(results, sides, args.all_fields)
    print("\n".join(lines) if lines else "\n(no figures: no stdout line matched)")
    if hidden:
        print(f"\n({hidden} fields with the same value in every run not shown; --all-fields lists them)")
    print("\nhost: load average at end " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    if args.save:
        args.save.write_text(json.dumps({"argv": sys.argv, "trees": {s: str(trees[s]) for s in sides},
                                         "domain_id": domain, "order": order,
                                         "runs": [r for s in sides for r in results[s]]}, indent=1, default=str))
        print(f"runs saved to {args.save}")
    if failed:
        print(f"{len(failed)} run(s) failed: " + ", ".join(f"#{r['index']} {r['side']} (rc {r['rc']})" for r in failed))
        return 1
    return 0


def git_describe(tree: Path) -> str:
    try:
        rev = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return f"git {rev}{' + uncommitted changes' if dirty else ''}" if rev else "not a git tree"
    except Exception:
        return "git unavailable"


def clean_fastdds_shm(python: str) -> None:
    """``fastdds shm clean``: removes only the shared-memory files whose owners are gone."""
    tool = Path(python).parent / "fastdds"
    if tool.exists():
        env = dict(os.environ, PATH=f"{tool.parent}{os.pathsep}{os.environ.get('PATH', '')}")
        try:
            subprocess.run([str(tool), "shm", "clean"], env=env, capture_output=True, timeout=60)
        except Exception:
            pass


if __name__ == "__main__":
    sys.exit(main())
