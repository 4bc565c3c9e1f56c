"""`wheelchair-ros search` (issue 15, item 3): the folder it writes, limits and objective wired to the
engine, --export-best files that `solve` reproduces, the plots (and what is not drawn), the progress
bar on a terminal, and bad input refused in one line with nothing written."""

import fcntl
import json
import math
import os
import pathlib
import pty
import socket
import struct
import subprocess
import sys
import termios

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from wheelchair_ros.cli import EXIT_INPUT, main

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "piston_cycle_1.yaml")
# Table 9.2's three axes, 3 x 3 x 1 points around Piston Cycle 1 (elbow limit 160 deg)
GRID = ["--vary", "release1_time=0.10:0.16:3", "--vary", "upper_arm_end_angle_deg=-35,-31,-27",
        "--vary", "elbow_limit_deg=160"]
IMPACT_LIMIT_J = 1.9          # between the grid's impact losses (1.1-2.0 J): some points break it


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """One search through the command line, as a user runs it (a subprocess, serial backend)."""
    out = tmp_path_factory.mktemp("search") / "grid"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "search", "--params", PARAMS, *GRID,
                           "--backend", "serial", "--max-impact-loss", str(IMPACT_LIMIT_J), "--export-best", "2",
                           "--out", str(out), "--json"], cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    summary = yaml.safe_load((out / "summary.yaml").read_text())
    return out, json.loads(proc.stdout), summary, proc.stderr


def test_folder_summary_and_limits(searched):
    out, data, summary, stderr = searched
    for name in ("search.parquet", "search.csv", "best_paths.parquet", "summary.yaml", "best/01_params.yaml",
                 "best/02_params.yaml"):
        assert (out / name).is_file(), name
    assert not out.with_name(out.name + ".partial").exists()          # renamed when complete
    assert summary["complete"] and summary["total"] == 9 and sum(summary["counts"].values()) == 9
    assert data["success"] and data["out"] == str(out) and data["counts"] == summary["counts"]
    assert "stroke/s" not in stderr                                    # no bar: --json and not a terminal
    assert summary["command"].startswith("wheelchair-ros search --params")
    # the limit and the objective, checked against the table by hand: feasible = solved and
    # impact loss <= the limit; best = the cheapest feasible cost per metre
    rows = pq.read_table(out / "search.parquet").to_pylist()
    feasible = [r for r in rows if r["kind"] == "solved" and r["impact_loss_J"] <= IMPACT_LIMIT_J]
    assert 0 < len(feasible) < 9                                       # the limit binds on this grid
    assert {r["index"] for r in rows if r["feasible"]} == {r["index"] for r in feasible}
    assert summary["feasible"] == len(feasible)
    ranked = sorted(feasible, key=lambda r: r["cost_J_per_m"])
    assert [b["index"] for b in summary["best"]] == [r["index"] for r in ranked][:len(summary["best"])]
    assert summary["best"][0]["values"]["upper_arm_end_angle_deg"] == pytest.approx(
        math.degrees(ranked[0]["upper_arm_end_angle"]), abs=1e-12)
    assert set(summary["pareto"]) == {r["index"] for r in rows if r["pareto"]}
    assert summary["limits"]["max_impact_loss_J"] == IMPACT_LIMIT_J


def test_export_best_solves_to_the_same_energy(searched, capsys):
    out, _, summary, _ = searched
    assert main(["solve", "--params", str(out / "best" / "01_params.yaml"), "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)
    # the search started this stroke from its neighbour's solution, solve from scratch: both converge
    # to the solver's tolerance (measured 2e-10 J apart); the bound is 1e-9 J
    assert solved["muscle_energy_J"] == pytest.approx(summary["best"][0]["muscle_energy_J"], abs=1e-9)
    assert solved["impact_loss_J"] == pytest.approx(summary["best"][0]["impact_loss_J"], abs=1e-9)


def test_optimise_starts_from_the_search_and_keeps_the_limit(tmp_path, capsys):
    """--optimise (a tiny run: one generation of five members, the polish and the local check):
    its optimum lies in the search's box, keeps the limit, costs no more than the best grid point it
    started from, and its path and parameter file are written."""
    out = tmp_path / "opt"
    code = main(["search", "--params", PARAMS, "--vary", "release1_time=0.13:0.16:2", "--vary",
                 "upper_arm_end_angle_deg=-35,-31", "--backend", "serial", "--max-impact-loss", str(IMPACT_LIMIT_J),
                 "--optimise", "--optimise-maxiter", "1", "--optimise-popsize", "2", "--out", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0, data["message"]
    opt = data["optimise"]
    assert opt["success"] and opt["outcome"]["feasible"] and opt["outcome"]["impact_loss_J"] <= IMPACT_LIMIT_J
    assert 0.13 <= opt["x"]["release1_time"] <= 0.16
    assert math.radians(-35) <= opt["x"]["upper_arm_end_angle"] <= math.radians(-31)
    assert opt["outcome"]["cost_J_per_m"] <= data["best"][0]["cost_J_per_m"]
    assert opt["exported"] == "best/optimum_params.yaml" and (out / opt["exported"]).is_file()
    path = yaml.safe_load((out / "optimise.yaml").read_text())["path"]
    best = data["best"][0]["values"]                                  # warm start: the search's best point first
    assert path[0]["stage"] == "init" and path[0]["x"] == {k: best[k] for k in ("release1_time", "upper_arm_end_angle")}


def test_plots_are_drawn(searched):
    out, _, summary, _ = searched
    plots = summary["plots"]
    files = [plots["cloud"], *plots["trends"], plots["heatmaps"], plots["pareto"], plots["best_paths"]]
    assert [pathlib.Path(f).name for f in plots["trends"]] == ["fig9_13_muscle_trends.png", "fig9_14_impact_trends.png",
                                                             "fig9_15_trends.png"]
    assert pathlib.Path(plots["cloud"]).name == "fig9_12_cloud.png"
    assert pathlib.Path(plots["heatmaps"]).name == "heatmap_elbow_limit_160deg.png"
    for f in files:
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / f).stat().st_size > 10_000, f


def test_plots_of_other_axes_say_what_is_not_drawn(searched, tmp_path):
    """A table over two axes has no cloud; a sampled one no heatmaps or trends (a note each)."""
    from wheelchair_ros.model import search_plots

    out = searched[0]
    table = pq.read_table(out / "search.parquet")
    meta = dict(table.schema.metadata)
    tables = {}
    for name, axes, sample in (("two", ["release1_time", "upper_arm_end_angle"], b"grid"),
                               ("sampled", ["release1_time", "upper_arm_end_angle", "elbow_limit"], b"sobol:9")):
        folder = tmp_path / name
        folder.mkdir()
        pq.write_table(table.replace_schema_metadata({**meta, b"axes": json.dumps(axes).encode(), b"sample": sample}),
                       folder / "search.parquet")
        tables[name] = search_plots.Table(folder)
    two, sampled = tables["two"], tables["sampled"]
    assert search_plots.cloud(two, tmp_path) == ("not drawn: needs three axes (the table has 2: release1_time, "
                                                 "upper_arm_end_angle)")
    assert search_plots.heatmaps(two, tmp_path) == ["heatmap.png"]       # over the first two axes instead
    note = "not drawn: needs a grid of at least two axes (this space is sampled)"
    assert search_plots.heatmaps(sampled, tmp_path) == search_plots.trends(sampled, tmp_path) == note
    assert search_plots.best_paths(two, tmp_path) == ("not drawn: needs a feasible solved stroke "
                                                      "(best_paths.parquet is empty)")
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["heatmap.png"]


def test_progress_bar_on_a_terminal(monkeypatch):
    """On a terminal: done/total, strokes/s and the postfix (failures, best so far)."""
    from wheelchair_ros.commands.search import ProgressBar
    from wheelchair_ros.model.search import Progress

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))   # a 120-column terminal
    with os.fdopen(slave, "w") as tty:
        monkeypatch.setattr(sys, "stderr", tty)
        bar = ProgressBar(9, quiet=False, label="cost_per_metre")
        bar(Progress(done=3, total=9, failures=1, best_objective=12.5, best_index=4, elapsed_s=1.0))
        bar.bar.refresh()
        bar.close()
    chunks = []
    while True:                         # everything the bar wrote (EIO once the terminal is closed and read)
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(master)
    text = b"".join(chunks).decode()
    for part in ("3/9", "stroke/s", "failures 1", "best cost_per_metre 12.5 (#4)"):
        assert part in text, (part, text)


def test_ctrl_c_leaves_a_marked_partial_folder_and_the_rerun_continues(tmp_path, capsys, monkeypatch):
    """Ctrl-C (SIGINT to the process after the second point): exit 130, OUT.partial with
    summary.yaml complete: false and the cache; the same command then solves only the rest and
    renames the folder."""
    import signal

    from wheelchair_ros.commands import search

    out = tmp_path / "grid"
    argv = ["search", "--params", PARAMS, "--vary", "release1_time=0.13,0.16", "--vary", "elbow_limit_deg=160,170",
            "--backend", "serial", "--out", str(out), "--json"]
    solved = []
    original = search.ProgressBar.__call__

    def interrupt_after_two(self, p):
        original(self, p)
        solved.append(p.done)
        if p.done == 2:
            os.kill(os.getpid(), signal.SIGINT)       # the handler only sets the flag (cooperative cancel)

    monkeypatch.setattr(search.ProgressBar, "__call__", interrupt_after_two)
    assert main(argv) == search.EXIT_INTERRUPTED
    partial = out.with_name("grid.partial")
    first = yaml.safe_load((partial / "summary.yaml").read_text())
    assert not out.exists() and not first["complete"] and first["done"] == 2 and first["counts"]["cancelled"] == 2
    assert json.loads(capsys.readouterr().out)["complete"] is False
    solved.clear()
    assert main(argv) == 0
    second = yaml.safe_load((out / "summary.yaml").read_text())
    assert second["complete"] and second["counts"] == {"solved": 4} and not partial.exists()
    assert solved == [3, 4]                   # the first chunk (elbow 160) came from the cache


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("options, named", [
    (["--vary", "elbow_angle=1:2:3"], "unknown axis name 'elbow_angle'"),
    (["--vary", "release1_time=0.1:0.2:0"], "empty range: N = 0"),
    (["--vary", "release1_time="], "empty list"),
    (["--vary", "release1_time=0.04:0.22:1000", "--vary", "upper_arm_end_angle_deg=-51:-20:1000", "--max-points", "500"],
     "a grid of 1000 x 1000 = 1000000 points is above the limit of 500 (--max-points)"),
    (["--vary", "release1_time=0.04:0.22:100", "--vary", "upper_arm_end_angle_deg=-51:-20:100"],
     "a grid of 100 x 100 = 10000 points is above the limit of 2000"),
    (["--vary", "release1_time=0.1:0.2:2", "--scheduler", "tcp://127.0.0.1:{port}"], "tcp://127.0.0.1:{port}"),
])
def test_bad_input_one_line_nothing_written(tmp_path, capsys, options, named):
    port = _closed_port()
    options = [o.format(port=port) for o in options]
    named = named.format(port=port)
    code = main(["search", "--params", PARAMS, *options, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT
    assert err.count("\n") == 1 and err.startswith("wheelchair-ros search: error: ") and named in err, err
    assert list(tmp_path.iterdir()) == []                               # neither out nor out.partial
    if "2000" in named:
        assert "config/pipeline.yaml" in err                            # the default limit names its source


def test_existing_out_is_refused(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("data")
    assert main(["search", "--params", PARAMS, "--vary", "release1_time=0.1:0.2:2", "--out", str(tmp_path / "out"),
                 "--json"]) == EXIT_INPUT
    data = json.loads(capsys.readouterr().out)
    assert not data["success"] and "--out" in data["message"] and "exists already" in data["message"]
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["keep.txt"]


@pytest.mark.timeout(120)
def test_ctrl_c_on_a_terminal_stops_a_pool_search_without_worker_tracebacks(tmp_path):
    """A terminal's Ctrl-C goes to the whole process group: the command, the fork server and the pool
    workers. Only the command acts on it (its cancel flag stops the workers between points): it
    exits 130 with its one-line message, and neither the server nor a worker prints a traceback."""
    import signal
    import time

    out = tmp_path / "grid"
    proc = subprocess.Popen([sys.executable, "-m", "wheelchair_ros.cli", "search", "--params", PARAMS,
                             "--vary", "release1_time=0.04:0.22:8", "--vary", "elbow_limit_deg=165,170,175,180",
                             "--backend", "pool", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)       # its own process group, as a terminal's job
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and proc.poll() is None and not out.with_name("grid.partial").exists():
        time.sleep(0.05)
    # early, while the fork server still imports the model for the workers: it died there with a
    # KeyboardInterrupt traceback before it was started with SIGINT ignored
    time.sleep(0.5)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert out.with_name("grid.partial").is_dir() and not out.exists()


def test_heatmap_labels_are_black_on_light_cells_and_white_on_dark_ones():
    """viridis_r runs from yellow (the cheapest strokes) to dark purple: white labels were unreadable
    on the yellow cells, where the interesting strokes are."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wheelchair_ros.model.search_plots import _ink

    fig, ax = plt.subplots()
    im = ax.imshow(np.array([[30.0, 90.0]]), cmap="viridis_r")
    assert (_ink(im, 30.0), _ink(im, 90.0), _ink(im, math.nan)) == ("k", "w", "k")
    plt.close(fig)
