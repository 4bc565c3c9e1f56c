"""The search engine in one process (issue 15): Table 9.2 along today's path, chunks and
continuation, every outcome kept, characteristics against Table 9.3, Pareto front, sampling,
the cache (cancel, resume), the table files, and bad input."""

from __future__ import annotations

import json
import math
import pathlib
import socket

import numpy as np
import pytest

from wheelchair_ros.model.search import (Axis, Limits, Objective, SearchError, evaluate_point, make_space,
                                         pareto_front, run_search, table92_space)
from wheelchair_ros.model.stroke import load_stroke_parameters

HERE = pathlib.Path(__file__).resolve().parent
CONFIG = HERE.parent / "config"
pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


def grid3x3(params):
    """3 elbow limits (3 chunks: the elbow limit rebuilds the systems) x 3 upper-arm end angles."""
    return make_space(params, [Axis("elbow_limit", tuple(np.radians([155.0, 160.0, 165.0]))),
                               Axis("upper_arm_end_angle", tuple(np.radians([-35.0, -31.0, -27.0]))),
                               Axis("release1_time", (0.16,))], max_points=9)


def same_rows(a, b) -> bool:
    """Tables equal value for value (repr: bit for bit, NaN equal to NaN), metadata included."""
    return (a.schema == b.schema and a.schema.metadata == b.schema.metadata
            and all(list(map(repr, a.column(n).to_pylist())) == list(map(repr, b.column(n).to_pylist()))
                    for n in a.column_names))


@pytest.fixture(scope="module")
def serial3x3(params):
    return run_search(grid3x3(params), backend="serial")


def test_table_9_2_path_inside_a_chunk_is_todays_serpentine(params):
    """A Table 9.2-style grid is one chunk per elbow limit; inside it rows (upper-arm angle) in turn,
    odd rows backwards, each cell from its solved neighbour in the row, else the one above -- the
    rule of the grid before the engine (its numbers: test_solver_grid.py, pinned to 1e-9 J)."""
    space = table92_space(params, [0.13, 0.16], [-35.0, -31.0], [155.0, 165.0])
    assert [c.indices for c in space.chunks()] == [(0, 1, 3, 2), (4, 5, 7, 6)]
    result = run_search(table92_space(params, [0.13, 0.16], [-35.0, -31.0], [155.0]), backend="serial")
    order = sorted(result.outcomes, key=lambda o: o.order)
    assert [o.index for o in order] == [0, 1, 3, 2]
    assert [o.guess_from for o in order] == [-1, 0, 1, 3]


def test_a_point_that_fails_with_no_first_guess_is_solved_again_from_its_neighbour(params):
    """The second pass (search.solve_chunk): at elbow 180 deg, upper arm -51 deg, Release 1 0.04 s,
    Release 2 does not converge from straight lines (the first point of its chunk). The next point
    solves with no first guess; the failed one is then solved from it, after the chunk, and equals
    solve_stroke from that neighbour directly; the first failure stays in its message. A point
    that fails with no solved neighbour keeps its failure and is reported once."""
    from dataclasses import replace

    from wheelchair_ros.model.search import solve_chunk
    from wheelchair_ros.model.stroke import solve_stroke

    space = table92_space(params, [0.04, 0.10], [-51.0], [180.0])
    (chunk,) = space.chunks()
    seen = []
    result = solve_chunk(space, chunk, on_point=lambda o, r: seen.append(o.index))
    first, second = result.outcomes
    assert second.kind == "solved" and second.order == 1 and second.guess_from == -1       # the main pass
    assert first.kind == "solved" and first.order == 2 and first.guess_from == 1            # then the retry
    assert "second pass, from point 1" in first.message and "did not converge: release2" in first.message
    assert "relaxation (solve_bvp) not tried yet" in first.message          # left to the second pass
    assert sorted(seen) == [0, 1] and seen[-1] == 0                                        # once each
    at = lambda t1: replace(params, release1_time_s=t1, upper_arm_end_deg=-51.0, elbow_limit_deg=180.0)  # noqa: E731
    assert not solve_stroke(at(0.04)).success                                              # the first failure
    direct = solve_stroke(at(0.04), guess=solve_stroke(at(0.10)))
    assert first.muscle_energy_J == pytest.approx(direct.ledger.muscle_energy, abs=1e-12)
    assert first.impact_loss_J == pytest.approx(direct.ledger.impact_loss, abs=1e-12)
    assert abs(first.balance_residual_J) < 1e-6                                            # a periodic cycle
    stuck_space = make_space(params, [Axis("elbow_limit", (math.radians(60.0),)), Axis("release1_time", (0.13,))],
                             max_points=1)
    seen.clear()
    (stuck,) = solve_chunk(stuck_space, stuck_space.chunks()[0], on_point=lambda o, r: seen.append(o.index)).outcomes
    assert stuck.kind == "not_converged" and stuck.order == 0 and stuck.guess_from == -1 and seen == [0]
    assert "second pass" not in stuck.message


def test_a_point_only_relaxation_solves_is_solved_in_the_second_pass(params):
    """At elbow 180 deg and upper arm -51 deg neither Release 1 time 0.04 s nor 0.0625 s solves
    Release 2 by shooting from straight lines; relaxation solves the second alone (solve_stroke:
    "seeded by relaxation") and not the first.  The first pass skips relaxation for both; the
    second pass, with no solved neighbour, solves 0.04 s alone with relaxation (failing as
    solve_stroke does), then 0.0625 s alone (solved, equal to solve_stroke to round-off), then
    0.04 s again from it: what the search found before relaxation moved to the second pass."""
    from dataclasses import replace

    from wheelchair_ros.model.search import solve_chunk
    from wheelchair_ros.model.stroke import solve_stroke

    space = table92_space(params, [0.04, 0.0625], [-51.0], [180.0])
    (chunk,) = space.chunks()
    first, second = solve_chunk(space, chunk).outcomes
    assert second.kind == "solved" and second.guess_from == -1 and "alone, with relaxation" in second.message
    assert "relaxation (solve_bvp) not tried yet" in second.message                      # its first attempt
    assert first.kind == "solved" and first.guess_from == 1 and first.order > second.order
    assert "relaxation fallback (solve_bvp) stopped" in first.message                    # its attempt alone
    direct = solve_stroke(replace(params, release1_time_s=0.0625, upper_arm_end_deg=-51.0, elbow_limit_deg=180.0))
    assert "seeded by relaxation" in direct.phases["release2"].method
    assert second.muscle_energy_J == pytest.approx(direct.ledger.muscle_energy, abs=1e-12)


def test_the_front_is_non_dominated_and_best_is_ranked(serial3x3):
    result = serial3x3
    assert result.success and [o.chunk for o in result.outcomes] == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    solved = [o for o in result.outcomes if o.kind == "solved"]
    assert all(0 < o.min_elbow_angle < o.values["elbow_limit"] + 1e-9 for o in solved)   # the limit holds
    assert all(math.isfinite(o.max_shoulder_extension) and o.peak_wrist_height_m < 0 for o in solved)
    # the balance rule: a solved cycle's jumps sum to its dissipation (here within 1e-9 J, the phases'
    # tolerances; the rule's limit is 1e-6 J), and nothing needed a cold restart on this small grid
    assert all(abs(o.balance_residual_J) < 1e-8 and not o.restarted for o in solved)
    assert result.table().column("balance_residual_J").to_pylist() == [o.balance_residual_J for o in result.outcomes]

    def dominated(o):      # brute force: another point <= in both and < in one
        return any(p.muscle_energy_J <= o.muscle_energy_J and p.impact_loss_J <= o.impact_loss_J
                   and (p.muscle_energy_J, p.impact_loss_J) != (o.muscle_energy_J, o.impact_loss_J) for p in solved)
    assert set(result.pareto) == {o.index for o in solved if not dominated(o)}
    assert result.pareto == pareto_front(result.outcomes) and len(result.pareto) >= 2
    costs = sorted((o.cost_J_per_m, o.index) for o in solved)
    assert result.best == tuple(i for _, i in costs[:5])


@pytest.mark.parametrize("name, t1, end_deg, thesis", [
    ("Piston Cycle 1-like", 0.17, -31.0, (-9.258, 90.965)),
    ("roundest", 0.04, -20.0, (25.211, 70.370)),
])
def test_characteristics_against_table_9_3(params, name, t1, end_deg, thesis):
    """Maximal shoulder extension (the largest upper-arm horizon angle) and minimal elbow angle, in
    the thesis's sense and sign (9.4: 'the maximum upper arm horizon angle (shoulder extension)').
    Achieved (2026-12-17): PC1-like -7.831 / 90.052 deg, roundest 26.340 / 67.112 deg; worst
    3.3 deg off; bound 5 deg (margin 1.5x: our strokes are not the thesis's to the degree, see
    Table 9.2's costs).  The wrist starts and ends Push on the pushrim (independent geometry)."""
    space = make_space(params, [Axis("release1_time", (t1,))], max_points=1)
    o = evaluate_point(space, {"release1_time": t1, "upper_arm_end_angle": math.radians(end_deg)}, keep_result=True)
    assert o.kind == "solved" and o.feasible
    print(f"\n{name}: max shoulder extension {math.degrees(o.max_shoulder_extension):.3f} deg "
          f"(thesis {thesis[0]}), min elbow {math.degrees(o.min_elbow_angle):.3f} deg (thesis {thesis[1]})")
    assert abs(math.degrees(o.max_shoulder_extension) - thesis[0]) <= 5.0
    assert abs(math.degrees(o.min_elbow_angle) - thesis[1]) <= 5.0
    r = o.result
    hub = np.array(o.hub)
    assert hub == pytest.approx([0.49 * math.cos(math.radians(-41.971)), 0.49 * math.sin(math.radians(-41.971))])
    arcs = r.phases["push"].arcs
    n_push = len(arcs) * 41 if r.phases["push"].duration > 0 else 1
    for wrist in (o.wrist_path[0], o.wrist_path[n_push - 1]):        # contact, release
        assert np.linalg.norm(wrist - hub) == pytest.approx(o.pushrim_radius_m, abs=1e-6)  # BVP tolerance 1e-8 rad
    # the extremes are taken on 8 points per integrator step, the drawn path on 41 per arc: the peak is
    # at least the path's, and the path's misses it by O(h^2) (seen 1.6e-4 m; bound 1e-3 m)
    assert o.wrist_path[:, 1].max() <= o.peak_wrist_height_m <= o.wrist_path[:, 1].max() + 1e-3
    from wheelchair_ros.model.characteristics import hermite
    for ph in r.phases.values():              # our vectorised interpolation is SciPy's (Flow.sample)
        for arc in ph.arcs:
            t = np.linspace(arc.t0, arc.t1, 17)
            assert np.abs(hermite(arc.flow.t, arc.flow.y, arc.flow.f, t) - arc.flow.sample(t)).max() <= 1e-13  # seen 2e-15


def test_every_outcome_kind_is_kept_with_its_numbers(params):
    """Unreachable (by how much, against the push-chain geometry), invalid (the parameter named),
    not converged (residual, iterations) -- and limits: violations named, feasible False."""
    space = make_space(params, [Axis("hub_distance", (0.49, 0.95)), Axis("recovery_time", (0.45, 0.50))],
                       max_points=4)
    result = run_search(space, backend="serial", limits=Limits(max_impact_loss_J=0.5))
    kinds = [o.kind for o in result.outcomes]
    assert kinds == ["solved", "invalid", "unreachable", "invalid"]      # timing is checked before reach
    ok, bad, far = result.outcomes[0], result.outcomes[1], result.outcomes[2]
    assert not ok.feasible and ok.violations and "impact loss" in ok.violations[0] and ok.impact_loss_J > 0.5
    assert "recovery_time_s" in bad.message and bad.status == 5
    # the release point is reached first: shoulder -> wrist = D u(th_hub) - R_p u(th_release)
    from wheelchair_ros.model.config import load_config

    cfg = load_config(params.system)
    cfg_rp, l_up, l_fore = cfg.wheel.pushrim_radius, cfg.segments[0].length, cfg.segments[1].length
    th_hub, th_rel = math.radians(params.hub_angle_deg), math.radians(params.release_angle_deg)
    wrist = np.array([0.95 * math.cos(th_hub) - cfg_rp * math.cos(th_rel), 0.95 * math.sin(th_hub) - cfg_rp * math.sin(th_rel)])
    assert far.unreachable_by_m == pytest.approx(np.linalg.norm(wrist) - (l_up + l_fore), abs=1e-9)
    assert result.status == 4 and not result.success and result.best == ()
    limited = make_space(params, [Axis("elbow_limit", (math.radians(60.0),))], max_points=1)
    stuck = evaluate_point(limited, {"elbow_limit": math.radians(60.0), "release1_time": 0.13})
    assert stuck.kind == "not_converged" and "no admissible lock time" in stuck.message
    assert stuck.iterations >= 0 and not math.isnan(stuck.residual)


def test_the_model_option_axes_reach_the_solver(params):
    """lock_time fixes the Release 1 lock, pushrim_radius and free_wheel_deceleration rebuild the
    systems with their values; the table row carries them as given."""
    space = make_space(params, [Axis("lock_time", (0.12,)), Axis("pushrim_radius", (0.19,)),
                                Axis("free_wheel_deceleration", (0.5,))], max_points=1)
    result = run_search(space, backend="serial", keep_best=1)
    o = result.outcomes[0]
    assert o.kind == "solved", o.message
    assert o.lock_time_s == pytest.approx(0.12, abs=1e-12) and o.pushrim_radius_m == 0.19
    r = evaluate_point(space, o.values, keep_result=True).result
    assert r.systems.config.wheel.free_deceleration == 0.5 and r.systems.config.wheel.pushrim_radius == 0.19
    row = result.table().to_pylist()[0]
    assert (row["lock_time"], row["pushrim_radius"], row["free_wheel_deceleration"]) == (0.12, 0.19, 0.5)
    assert row["elbow_limit"] == pytest.approx(math.radians(params.elbow_limit_deg), rel=1e-15)


def test_sobol_points_start_from_the_nearest_solved_point_of_their_chunk(params):
    """16 seeded Sobol points in 2-D, chunks of 8 in sample order: the points are scipy's, and each
    first guess is the nearest solved earlier point of the same chunk (recomputed here)."""
    from scipy.stats import qmc

    lo, hi = (math.radians(-40.0), 0.10), (math.radians(-25.0), 0.20)
    space = make_space(params, [Axis("upper_arm_end_angle", (lo[0], hi[0])), Axis("release1_time", (lo[1], hi[1]))],
                       sample="sobol:16", seed=3, chunk_points=8, max_points=16)
    expected = qmc.scale(qmc.Sobol(2, scramble=True, seed=3).random_base2(4), lo, hi)
    assert np.array_equal(space.points(), expected)
    assert np.array_equal(space.rows([9, 10, 12]), expected[[9, 10, 12]])   # a chunk's part, fast-forwarded
    assert [c.indices for c in space.chunks()] == [tuple(range(8)), tuple(range(8, 16))]
    result = run_search(space, backend="serial", objective=Objective("weighted", (1.0, 10.0)))
    assert result.success, result.message
    unit = (expected - np.array(lo)) / (np.array(hi) - np.array(lo))
    for o in result.outcomes:
        assert [o.values[n] for n in space.names] == expected[o.index].tolist()
        earlier = [p.index for p in result.outcomes if p.chunk == o.chunk and p.order < o.order]
        if not earlier:
            assert o.guess_from == -1
            continue
        d = [np.sum((unit[i] - unit[o.index]) ** 2) for i in earlier]
        assert o.guess_from == earlier[int(np.argmin(d))]
        assert o.objective == pytest.approx(o.muscle_energy_J + 10.0 * o.impact_loss_J, rel=1e-15)


def test_cancel_then_resume_from_the_cache_solves_only_the_missing_chunks(params, serial3x3, tmp_path):
    space, whole = grid3x3(params), serial3x3
    seen = []
    first = run_search(space, backend="serial", cache_dir=tmp_path, progress=seen.append,
                       cancel=lambda: len(seen) >= 4)            # stops inside the second chunk
    assert first.cancelled and first.status == 6 and not first.success
    kinds = [o.kind for o in first.outcomes]
    assert kinds.count("solved") == 4 and kinds.count("cancelled") == 5
    folder = tmp_path / first.cache_key
    assert sorted(p.name for p in folder.glob("chunk_*.pkl")) == ["chunk_000000.pkl"]   # only complete chunks
    again = []
    second = run_search(space, backend="serial", cache_dir=tmp_path, progress=again.append)
    assert len(again) == 6 and again[-1].done == 9               # chunks 1 and 2 solved, chunk 0 read
    assert second.success and same_rows(second.table(), whole.table())
    third = []
    run_search(space, backend="serial", cache_dir=tmp_path, progress=third.append)
    assert third == []                                           # everything from the cache
    other = make_space(params, [Axis("elbow_limit", (math.radians(155.0),))], max_points=1)
    assert run_search(other, backend="serial", cache_dir=tmp_path).cache_key != first.cache_key


def test_the_table_files_follow_the_schema(params, tmp_path):
    import pyarrow.csv as pcsv

    from wheelchair_ros.model.search_table import SCHEMA, read_table, write_table

    space = make_space(params, [Axis("upper_arm_end_angle", tuple(np.radians([-31.0, -27.0])))], max_points=2)
    result = run_search(space, backend="serial", limits=Limits(min_elbow_angle=math.radians(60.0)), keep_best=1)
    paths = write_table(result, tmp_path / "out")
    table = read_table(paths["table"])
    assert table.num_rows == 2 and set(table.column_names) == set(SCHEMA.names)
    assert table.column_names[4] == "upper_arm_end_angle"
    assert table.column("elbow_limit").to_pylist() == [math.radians(160.0)] * 2     # not varied, still there
    assert table.column("lock_time").to_pylist()[0] != table.column("lock_time").to_pylist()[0]   # NaN: min_cost
    assert table.column("best_rank").to_pylist().count(0) == 1
    meta = table.schema.metadata
    assert json.loads(meta[b"axes"]) == ["upper_arm_end_angle"] and meta[b"cache_key"].decode() == result.cache_key
    assert json.loads(meta[b"limits"])["min_elbow_angle"] == pytest.approx(math.radians(60.0))
    assert pcsv.read_csv(paths["csv"]).num_rows == 2
    best = read_table(paths["best_paths"])
    assert best.num_rows == 1 and best.column("index").to_pylist() == [result.best[0]]
    x, y = np.array(best.column("x_m")[0].as_py()), np.array(best.column("y_m")[0].as_py())
    hub = np.array([best.column("hub_x_m")[0].as_py(), best.column("hub_y_m")[0].as_py()])
    assert math.hypot(x[0] - hub[0], y[0] - hub[1]) == pytest.approx(best.column("pushrim_radius_m")[0].as_py(),
                                                                      abs=1e-6)      # contact: on the rim
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["best_paths.parquet", "search.csv", "search.parquet"]


def test_bad_input_is_refused_naming_it_and_nothing_is_written(params, tmp_path):
    with pytest.raises(SearchError, match="'elbow_limt': unknown; choose from"):
        make_space(params, [Axis("elbow_limt", (1.0,))], max_points=10)
    with pytest.raises(SearchError, match="'release1_time': empty range"):
        make_space(params, [Axis("release1_time", ())], max_points=10)
    with pytest.raises(SearchError, match="1000000 points exceeds the limit max_points = 2000"):
        make_space(params, [Axis("release1_time", tuple(np.linspace(0.05, 0.2, 1000))),
                            Axis("wheel_speed", tuple(np.linspace(18, 24, 1000)))], max_points=2000)
    with pytest.raises(SearchError, match="low < high"):
        make_space(params, [Axis("release1_time", (0.2, 0.1))], sample="sobol:8", max_points=10)
    with socket.socket() as s:                     # a loopback port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    space = make_space(params, [Axis("release1_time", (0.13,))], max_points=1)
    with pytest.raises(SearchError, match=f"scheduler = 'tcp://127.0.0.1:{port}': no Dask scheduler reachable"):
        run_search(space, scheduler=f"tcp://127.0.0.1:{port}", cache_dir=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()
