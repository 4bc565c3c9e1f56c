"""The Release 1 family made visible (docs/modelling-choices.md#lock-rule): lock_family and `solve --lock-family`."""

import json
import pathlib

import numpy as np
import pytest

from wheelchair_ros.cli import main
from wheelchair_ros.model.stroke import load_stroke_parameters, lock_family, solve_stroke

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(PARAMS)


@pytest.fixture(scope="module")
def family(params):
    return lock_family(params, samples=12)


@pytest.mark.timeout(300)
def test_family_along_the_lock_time(family):
    ok = family.admissible
    assert len(ok) >= 9
    t = np.array([m.lock_time for m in ok])
    loss = np.array([m.lock_loss for m in ok])
    muscle = np.array([m.muscle_energy for m in ok])
    assert np.all(np.diff(t) > 0) and np.all(loss >= 0.0)
    assert np.all(np.diff(loss) > 0) and np.all(np.diff(muscle) > 0)
    # the family's invariant (docs/modelling-choices.md#lock-rule): release jump minus lock loss, R1 -> R2 and braking stay put, so the
    # muscle total minus the lock loss is the same for every member
    assert np.ptp(muscle - loss) < 1e-4
    assert loss[0] < 0.05 and loss[-1] > 0.5
    # members before the family's edge are reported, with the reason, not dropped
    early = [m for m in family.members if not m.success]
    assert early and all(m.lock_time < t[0] and "inadmissible" in m.message for m in early)


def test_chosen_member_is_the_cheapest(family):
    chosen = family.chosen
    assert chosen.success and "min_cost (admissible, margin 0.5 deg)" in chosen.phases["release1"].rule
    assert chosen.ledger.muscle_energy <= min(m.muscle_energy for m in family.admissible) + 1e-9
    # regression baseline: 0.0079 J, the member returning 0.5 deg inside the limit (2026-12-17; the edge rule: 2e-10 J)
    assert 0.004 < family.chosen_lock_loss < 0.012


def test_the_edge_is_a_refused_row(family):
    """The edge rule's member (lock 0.01717 s) is a row of the table, refused with the margin's reason."""
    edge = [m for m in family.members if abs(m.lock_time - 0.01717) < 1e-5]
    assert len(edge) == 1 and not edge[0].success
    assert "lock_margin_deg" in edge[0].message and edge[0].lock_time < family.chosen.lock_time


def test_thesis_lock_loss_needs_a_late_lock(family):
    """Section 9.2's 0.374 J is the member locking about 0.12 s after release (not 0.033 s)."""
    t = family.lock_time_for_loss(0.374)
    # regression baseline: 0.12250 s from lock_family(piston_cycle_1.yaml, samples=12), 2026-12-17
    assert t == pytest.approx(0.1225, abs=2e-3)
    assert family.lock_time_for_loss(5.0) is None


def test_member_matches_an_unseeded_solve(params, family):
    m = family.admissible[len(family.admissible) // 2]
    r = solve_stroke(params.with_values(lock_time_s=m.lock_time))
    assert r.success
    assert r.ledger.muscle_energy == pytest.approx(m.muscle_energy, abs=1e-6)
    assert -r.ledger.entry("elbow lock (release 1)").delta == pytest.approx(m.lock_loss, abs=1e-6)


def test_explicit_lock_times_and_json(params):
    fam = lock_family(params, [0.1, 0.05])
    assert [m.lock_time for m in fam.members] == [0.05, 0.1]
    json.dumps(fam.as_dict(), allow_nan=False)


def test_cli_lock_family_table_json_and_plot(tmp_path, capsys):
    png = tmp_path / "family.png"
    assert main(["solve", "--params", PARAMS, "--lock-family", "--family-samples", "8", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "Release 1 family" in out and "lock loss (J)" in out and "inadmissible" in out
    assert "see --lock-family" in out
    assert "0.374 J lock loss (section 9.2) occurs at a lock 0.12" in out
    assert png.stat().st_size > 10000
    assert main(["solve", "--params", PARAMS, "--lock-family", "--family-samples", "6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    # six samples and the family's edge, reported as an inadmissible row
    assert data["success"] and len(data["lock_family"]["members"]) == 7
    # regression baseline: 0.1225 s, as in test_thesis_lock_loss_needs_a_late_lock (6 samples here, so looser)
    assert data["lock_family"]["thesis_lock_time_s"] == pytest.approx(0.1225, abs=5e-3)
    with pytest.raises(SystemExit) as stop:          # an argparse error: one line, exit 2
        main(["solve", "--params", PARAMS, "--lock-family", "--family-samples", "1"])
    assert stop.value.code == 2
    assert "--family-samples" in capsys.readouterr().err
