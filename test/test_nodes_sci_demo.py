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
