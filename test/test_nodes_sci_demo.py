"""`wheelchair-ros demo` end to end: the sample bag through the multi-process pipeline, recorded and solved."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(300)
def test_demo_replays_records_solves_and_summarises(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "demo", "--quiet", "--rate", "2",
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=290)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "complete cycles: 20" in out
    assert "solve_stroke with the last cycle's parameters: success=True" in out
    assert "muscle energy" in out and "cost" in out
    bags = list(tmp_path.glob("sample_trial_*"))
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").exists()
    assert f"recorded bag: {bags[0]}" in out
    assert f"report: open {(bags[0] / 'report' / 'index.html').resolve().as_uri()}" in out    # its last line
    assert (bags[0] / "report" / "index.html").is_file()
    for topic, n in (("markers/raw", 1200), ("markers/filtered", 1200), ("sagittal", 1200), ("angles", 1198),
                     ("energies", 1198), ("events", 62), ("cycles", 20)):
        assert any(line.split() == [f"/wheelchair/{topic}", str(n), "messages"] for line in out.splitlines()), (topic, out)


def test_a_cycle_left_unsolved_says_why_not_that_no_cycle_completed(capsys):
    """Under heavy load solve_stroke once did not answer within the demo's wait, and the summary said
    "no cycle completed: nothing to solve" beside a table of 20 cycles. It now prints the reason
    it was given, and the demo fails (exit 1): its last step did not happen."""
    from wheelchair_msgs.msg import CycleSummary
    from wheelchair_ros.commands import demo
    from wheelchair_ros.nodes.session import Capture

    capture = Capture(messages={"cycles": [CycleSummary(cycle_index=k) for k in range(2)], "events": []})
    why = f"solve_stroke did not answer within {demo.SOLVE_WAIT:g} s (a busy machine?): the last cycle is not solved"
    code = demo._summary(capture, None, why, ROOT / "bags" / "sample_trial.mcap", 1.0, [], False)
    out = capsys.readouterr().out
    assert code == 1 and f"\n{why}\n" in out and "nothing to solve" not in out
    assert "complete cycles: 2" in out
