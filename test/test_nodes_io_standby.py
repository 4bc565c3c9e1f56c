"""The recorder's warm standby names a topic the bag lists that it cannot subscribe to (its
publisher not in its view of the DDS graph), because after a takeover the continued bag would miss
it (a standby process and a publisher in separate processes, over DDS)."""

from __future__ import annotations

import time

import pytest
from nodes_io_fixtures import OutputWatcher, node_cmd
from ros_helpers import spawn, spin_until, stop


@pytest.mark.timeout(60)
def test_standby_names_a_listed_topic_it_cannot_subscribe_to(tmp_path, node, executor):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_msgs.msg import Float64

    from wheelchair_ros.bags.recording import RECORDING, FileSummary, write_metadata

    bag = tmp_path / "bag"
    bag.mkdir()
    float64 = "std_msgs/msg/Float64"
    write_metadata(bag, [FileSummary(path="bag_0.mcap", counts={"/wheelchair/real": 0, "/wheelchair/ghost": 0},
                                     types={"/wheelchair/real": float64, "/wheelchair/ghost": float64})],
                   state=RECORDING)                                # as a recorder lists its topics while recording
    node.create_publisher(Float64, "/wheelchair/real", 10)         # /wheelchair/ghost has no publisher
    warnings: list[DiagnosticStatus] = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: warnings.extend(s for s in m.status if s.level == DiagnosticStatus.WARN), 10)
    proc = spawn(node_cmd("recorder", f"output:={bag}", "standby_warn_after:=1.0") + ["--standby"])
    out = OutputWatcher(proc)
    try:
        assert out.wait_for("standing by for /wheelchair/real", 30.0), "\n".join(out.lines)
        assert out.wait_for("standby not subscribed to /wheelchair/ghost", 30.0), "\n".join(out.lines)
        assert spin_until(executor, lambda: any("/wheelchair/ghost" in s.message for s in warnings), 10.0), \
            "\n".join(out.lines)
        time.sleep(2.0)                                            # further follow rounds: said once
    finally:
        rc, _ = stop(proc)
    text = "\n".join(out.lines)
    assert rc == 0, text
    assert sum("standby not subscribed to" in ln for ln in out.lines) == 1, text     # once, for the ghost only
    (line,) = [ln for ln in out.lines if "standby not subscribed to" in ln]
    assert "[WARN]" in line and "0 publishers visible" in line and "continued bag will miss" in line, line
    assert {kv.key: kv.value for kv in warnings[0].values}["topic"] == "/wheelchair/ghost"
