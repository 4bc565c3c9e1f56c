"""Table 9.2 (elbow 160 deg): the 7 x 9 grid of three-phase strokes against the thesis."""

import pathlib

import numpy as np
import pytest

from wheelchair_ros.model.search import axis, grid_search
from wheelchair_ros.model.stroke import load_stroke_parameters

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"
TIMES = [0.04, 0.07, 0.10, 0.13, 0.16, 0.19, 0.22]
ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]
# Table 9.2, muscle energy cost (J), rows = upper-arm angle at the end of Release 1; the last cell
# of the -51 row is missing from the table's text and taken from Table 9.3 (0.22, -51, 160).
TABLE_9_2 = np.array([
    [79.629, 51.467, 46.435, 44.965, 43.275, 42.257, 41.505],
    [68.834, 47.242, 45.149, 43.711, 42.276, 41.149, 40.266],
    [59.776, 45.966, 44.345, 42.776, 41.275, 40.054, 39.052],
    [51.763, 45.129, 43.403, 41.782, 40.301, 38.991, 37.881],
    [46.262, 44.434, 42.634, 40.942, 39.386, 37.993, 36.783],
    [45.614, 43.707, 41.839, 40.083, 38.460, 36.986, 35.690],
    [44.978, 42.997, 41.059, 39.237, 37.565, 36.030, 34.655],
    [44.360, 42.288, 40.292, 38.423, 36.703, 35.122, 33.676],
    [43.759, 41.613, 39.565, 37.645, 35.877, 34.241, 32.740],
])


@pytest.fixture(scope="module")
def grid():
    params = load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")
    seen = []
    result = grid_search(params, TIMES, ANGLES, [160.0], progress=lambda d, n, c: seen.append((d, n)))
    assert seen[-1] == (63, 63)
    return result


@pytest.mark.timeout(600)
def test_table_9_2_costs(grid):
    """Every cell solved and near the thesis.  Achieved (2026-12-17, admissible lock rule, margin 0.5 deg;
    the edge rule gives the same figures, its cells are at most 0.013 J cheaper): worst 19.1 % (0.04 s, -27 deg);
    the five 0.04 s cells from -20 to -35 deg are 11.7-19.1 % off, the other 58 within 5.4 %; with
    Release 1 >= 0.07 s the worst is 5.3 % (0.07 s, -20 deg)."""
    failed = grid.failed()
    assert not failed, [(c.release1_time_s, c.upper_arm_end_deg, c.message) for c in failed]
    ours = np.array([[grid.cell(t, a).muscle_energy_J for t in TIMES] for a in ANGLES])
    rel = np.abs(ours - TABLE_9_2) / TABLE_9_2
    print(f"\nTable 9.2: {int(np.sum(rel <= 0.20))}/63 cells within 20 % ({int(np.sum(rel <= 0.10))} within "
          f"10 %); worst {rel.max():.1%}, worst with Release 1 >= 0.07 s {rel[:, 1:].max():.1%}")
    print(grid.table())
    assert rel.max() <= 0.20                # achieved 19.1 %: margin 1.05x
    assert np.sum(rel <= 0.10) >= 58        # achieved 58 of 63: no slack, any cell leaving 10 % fails
    assert rel[:, 1:].max() <= 0.08         # Release 1 >= 0.07 s: achieved 5.3 %, margin 1.5x


def test_table_9_2_trends(grid):
    """Cost falls with longer Release 1 (along each row) and with a lower end angle (down each column)."""
    ours = np.array([[grid.cell(t, a).muscle_energy_J for t in TIMES] for a in ANGLES])
    assert np.all(np.diff(ours, axis=1) < 0)
    assert np.all(np.diff(ours, axis=0) < 0)
    assert np.all(np.array([[grid.cell(t, a).impact_loss_J for t in TIMES] for a in ANGLES]) > 0)


def test_cancel_stops_and_reports_the_rest():
    params = load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")
    calls = []
    result = grid_search(params, {"start": 0.10, "stop": 0.16, "step": 0.03}, [-31.0],
                         cancel=lambda: len(calls) >= 1, progress=lambda d, n, c: calls.append(c))
    assert result.cancelled and len(result.cells) == 3
    assert sum(c.success for c in result.cells) == 1
    assert all("cancelled" in c.message for c in result.cells if not c.success)


def test_axis_specs():
    assert np.allclose(axis({"start": 0.04, "stop": 0.22, "num": 7}), TIMES)
    assert np.allclose(axis({"start": 0.04, "stop": 0.22, "step": 0.03}), TIMES)
    assert np.allclose(axis([-20, -51]), [-20, -51])
    with pytest.raises(ValueError, match="num"):
        axis({"start": 0, "stop": 1})


def test_grid_dict_is_strict_json():
    import json

    params = load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")
    result = grid_search(params, [0.13], [-31.0], [160.0, 60.0])
    cells = json.loads(json.dumps(result.as_dict(), allow_nan=False))["cells"]
    assert [c["success"] for c in cells] == [True, False]
    assert cells[1]["muscle_energy_J"] is None and "no admissible lock time" in cells[1]["message"]


def test_table_9_2_equals_the_grid_before_the_search_engine():
    """grid_search now runs through the search engine (issue 15); under the lock rule of that time
    (lock_margin_deg = None: the family's edge admissible) every cell equals the grid before it
    (main c9bbc2f, test/data/search/table92_before_engine.json) to 1e-9 J (the axis values pass
    through radians and back: a rounding of 1e-14 deg), along the same serpentine path."""
    import json

    baseline = json.loads((pathlib.Path(__file__).parent / "data" / "search" / "table92_before_engine.json").read_text())
    params = load_stroke_parameters(CONFIG / "piston_cycle_1.yaml").with_values(lock_margin_deg=None)
    grid = grid_search(params, baseline["times"], baseline["angles"], [160.0])
    for old in baseline["cells"]:
        new = grid.cell(old["release1_time_s"], old["upper_arm_end_deg"])
        assert abs(new.muscle_energy_J - old["muscle_energy_J"]) <= 1e-9
        assert abs(new.impact_loss_J - old["impact_loss_J"]) <= 1e-9
