"""Issue 13's lab quirks live: each synthetic case (:mod:`quirk_cases`) replayed through the launched
pipeline in one process (``launch pipeline --one-process``, 4x faster than real time, real DDS)
publishes on every topic what ``analyze --causal`` computes from the same file: the same pushes,
the same cycles, the same angles (1e-9; :func:`chain_compare.compare_with_causal`).

One case runs in ``make test`` (the chair plane without trunk markers: the definition the live
chain most depends on); all of them run in ``make test-under-load`` (``WHEELCHAIR_LONG_REPLAYS=1``),
about 25 s each on an idle 2-core machine.
"""

from __future__ import annotations

import os

import pytest
from chain_compare import causal_files, compare_with_causal
from nodes_io_fixtures import run_pipeline
from quirk_cases import CASES, build

pytestmark = pytest.mark.timeout(300)
IN_MAKE_TEST = ("chair_plane_no_trunk",)


@pytest.mark.parametrize("case", CASES)
def test_the_live_chain_equals_the_causal_twin_on_the_quirk(case, tmp_path):
    if case not in IN_MAKE_TEST and not os.environ.get("WHEELCHAIR_LONG_REPLAYS"):
        pytest.skip("runs in make test-under-load (WHEELCHAIR_LONG_REPLAYS=1)")
    trial, markers = build(case, tmp_path)
    causal = tmp_path / "causal"
    causal_files(trial, markers, causal)
    rc, text = run_pipeline("--source", f"file:{trial}", "--markers", str(markers), "--rate", "4", "--one-process",
                            "--record", str(tmp_path / "rec"),
                            "--nodes", "marker_source,filter_projection,kinematics,recorder", timeout=200)
    assert rc == 0, text
    (bag,) = (tmp_path / "rec").iterdir()
    print(case, "largest differences, topic vs analyze --causal:",
          compare_with_causal(bag, causal, min_events=12, min_cycles=4))
