"""The launcher: a killed node is restarted and reported while the others keep running; Ctrl-C and
the end of a bag source shut the pipeline down cleanly (separate processes and one process)."""

from __future__ import annotations

import os
import re
import signal
import time

import pytest
from hostile_cases import Case
from nodes_io_fixtures import launch_pipeline, run_pipeline, write_marker_bag
from ros_helpers import ROOT, spin_until

TOPIC = "/wheelchair/markers/raw"
UNDER_LOAD = os.environ.get("WHEELCHAIR_UNDER_LOAD") == "1"   # tools/under_load.py: make test-under-load adds the
#                                                              1x replays (the 3x ones run in make test too)


def recorded_so_far(bag_dir, topic: str, files: str = "") -> int:
    """Messages of ``topic`` in the flushed part of a bag directory that is still being written
    (only the files whose stem ends with ``files``, e.g. "_0": the bag's first file; a substring
    test would also match the bag name's time of day, "..._001818_1")."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    count = 0
    for path in (p for p in bag_dir.glob("*.mcap") if p.stem.endswith(files)):
        channels = set()
        with open(path, "rb") as fh:
            try:
                for record in StreamReader(fh, emit_chunks=False, record_size_limit=None).records:
                    if isinstance(record, Channel) and record.topic == topic:
                        channels.add(record.id)
                    elif isinstance(record, Message) and record.channel_id in channels:
                        count += 1
            except Exception:      # the unflushed end of a file being written
                pass
    return count


@pytest.fixture
def node_and_executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ex = SingleThreadedExecutor(context=ros_context)
    n = Node("launch_test", context=ros_context)
    ex.add_node(n)
    yield n, ex
    n.destroy_node()
    ex.shutdown()


@pytest.mark.timeout(90)
def test_killed_node_is_restarted_and_others_keep_running(tmp_path, node_and_executor):
    """SIGKILL the recorder mid-stream: its warm standby continues the SAME bag with the next file
    (``_1.mcap`` after ``_0.mcap``), metadata.yaml lists both, no second bag directory, no file lost;
    the launcher starts a new standby and names the restart at the end (exit code 3)."""
    import yaml
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.bags.reading import bag_info
    from wheelchair_ros.bags.recover import recover

    node, ex = node_and_executor
    write_marker_bag(tmp_path / "in.mcap", n=240)
    frames: list[float] = []
    node.create_subscription(MarkerFrame, TOPIC, lambda m: frames.append(time.monotonic()),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    out = launch_pipeline("--source", f"bag:{tmp_path}/in.mcap", "--loop", "--record", str(tmp_path / "out"))
    try:
        assert out.wait_for("recording /wheelchair/markers/raw", 30.0), out.text
        assert "started recorder standby" in out.text, out.text      # started right after the other nodes
        assert out.wait_for("standing by for /wheelchair/markers/raw", 30.0), out.text
        assert spin_until(ex, lambda: len(frames) > 60, 30.0), out.text
        pid = int(re.search(r"started recorder \(pid (\d+)\)", out.text).group(1))
        os.killpg(pid, signal.SIGKILL)
        assert out.wait_for("recorder died (signal SIGKILL); its warm standby", 10.0), out.text
        assert out.wait_for("took over", 10.0), out.text
        (bag,) = (tmp_path / "out").iterdir()                                   # the same bag directory
        continued = bag / f"{bag.name}_1.mcap"
        assert continued.exists(), sorted(p.name for p in bag.iterdir())
        assert spin_until(ex, lambda: recorded_so_far(bag, TOPIC) > 60 + recorded_so_far(bag, TOPIC, "_0"), 30.0), \
            out.text
        assert out.wait_for("started recorder standby", 10.0, count=2), out.text   # a new standby
    finally:
        rc = out.stop(timeout=30.0)
    text = out.text
    assert rc == 3, text                            # completed, with the recorder's restart named
    assert "completed with data missing (exit code 3)" in text, text
    assert "started marker_source" in text and text.count("started marker_source") == 1   # never restarted
    assert text.index("marker_source stopped") < text.index("recorder stopped")          # source first
    assert "restarted during the run: recorder (1x)" in text                            # said at the end
    assert [p.name for p in (tmp_path / "out").iterdir()] == [bag.name]                 # still one directory
    files = sorted(p.name for p in bag.glob("*.mcap"))
    assert files == [f"{bag.name}_0.mcap", f"{bag.name}_1.mcap"], files                  # no file lost
    listed = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert listed["relative_file_paths"] == files, listed
    assert [r.status for r in recover(bag)] == ["recovered", "intact"]                   # the killed one, then
    assert bag_info(continued).topics[TOPIC].message_count > 60                           # closed cleanly


@pytest.mark.timeout(150)
@pytest.mark.parametrize("mode,rate", [("processes", "3"), ("one-process", "3"), ("one-process-events", "3")]
                         + ([("processes", "1"), ("one-process", "1")] if UNDER_LOAD else []))
def test_pipeline_records_every_output_of_the_sample_bag(tmp_path, mode, rate):
    """The source waits until the recorder and the downstream nodes are subscribed and then never
    leads the slowest of them by more than the flow window, so the bag holds every frame of every
    topic at the rate a user replays (1x) and faster, and the pipeline ends when the recorder has
    written everything (exit code 0)."""
    import json

    from wheelchair_ros.bags.reading import bag_info

    golden = json.loads((ROOT / "test" / "golden" / "sample_trial.json").read_text())
    extra = {"processes": [], "one-process": ["--one-process"],
             "one-process-events": ["--one-process", "--executor", "events"]}[mode]
    rc, text = run_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--rate", rate, "--record",
                            str(tmp_path / "out"), *extra, timeout=130)
    assert rc == 0, text
    assert "pipeline ready after" in text, text
    assert "complete: every stage took in every frame (recorder, filter_projection, kinematics)" in text
    (bag,) = (tmp_path / "out").iterdir()
    counts = {t: i.message_count for t, i in bag_info(bag).topics.items()}
    n = 1200
    want = {"markers/raw": n, "markers/filtered": n, "sagittal": n, "angles": n - 2, "energies": n - 2,
            "events": len(golden["events"]), "cycles": len(golden["cycles"]), "stick_figure": n // 4}
    assert {t: counts.get(f"/wheelchair/{t}") for t in want} == want, text
    assert counts["/diagnostics"] >= 1


@pytest.mark.timeout(90)
def test_ctrl_c_midway_leaves_a_consistent_bag(tmp_path):
    """SIGINT to the launcher mid-stream: it says so, the source stops first, and the bag holds every
    output of every frame that was streamed (the recorder closes last)."""
    from wheelchair_ros.bags.reading import bag_info

    out = launch_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--record", str(tmp_path / "out"))
    try:
        assert out.wait_for("pipeline ready after", 60.0), out.text
        time.sleep(1.5)
        rc = out.stop(signal.SIGINT, timeout=40.0)
    finally:
        out.stop()
    text = out.text
    assert rc == 0, text
    assert "[launch] SIGINT: stopping the pipeline" in text and "stopped after" in text, text
    assert "[launch] failed" not in text, text
    (bag,) = (tmp_path / "out").iterdir()
    counts = {t.rsplit("/wheelchair/", 1)[-1]: i.message_count for t, i in bag_info(bag).topics.items()}
    n = counts["markers/raw"]
    assert 0 < n < 1200, counts
    assert counts["markers/filtered"] == counts["sagittal"] == n, counts
    assert counts["angles"] == counts["energies"] == n - 2, counts


@pytest.mark.timeout(90)
def test_unreadable_source_fails_the_launch_once_within_seconds():
    """A trial that cannot be read is a deterministic input error: the source exits with code 2, is
    not restarted, its one error line is shown once, the pipeline is shut down and the launch ends
    with exit code 1, naming the node and why."""
    t0 = time.monotonic()
    rc, text = run_pipeline("--source", "file:/nonexistent.c3d", timeout=60)
    elapsed = time.monotonic() - t0
    print(f"launch with an unreadable source ended after {elapsed:.1f} s (exit code {rc})")
    assert rc == 1, text
    assert elapsed < 30, text                          # seconds; generous for a busy CI machine
    lines = [ln for ln in text.splitlines() if "/nonexistent.c3d" in ln]
    assert lines == ["[marker_source] marker_source: cannot read trial /nonexistent.c3d: no such file"], text
    assert text.count("no such file") == 1 and text.count("started marker_source") == 1, text
    assert "marker_source stopped with a configuration or input error (exit code 2" in text, text
    assert "not restarted: retrying cannot help; shutting the pipeline down" in text, text
    assert text.splitlines()[-1] == ("[launch] failed (exit code 1): marker_source configuration or input "
                                     "error (exit code 2), not restarted"), text
    assert "Traceback" not in text, text


@pytest.mark.timeout(90)
def test_source_that_fails_for_good_ends_the_launch_within_seconds():
    """A live source whose capture system cannot be reached dies with exit code 1 (restartable); when
    its restarts are used up the pipeline cannot go on: it is shut down and the launch ends with exit
    code 1 and the source's last error, instead of the other nodes waiting forever."""
    import socket

    with socket.socket() as s:            # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    rc, text = run_pipeline("--source", f"qtm:127.0.0.1:{port}", "--nodes", "filter_projection,marker_source",
                            "--max-restarts", "1", timeout=60)
    elapsed = time.monotonic() - t0
    print(f"launch with an unreachable QTM ended after {elapsed:.1f} s (exit code {rc})")
    assert rc == 1, text
    assert elapsed < 30, text
    assert text.count("started marker_source") == 2, text
    assert "marker_source died (exit code 1); restarting (1 of 1)" in text, text
    assert ("marker_source died (exit code 1) and is not restarted (1 restart used); the pipeline cannot go on "
            "without it: shutting the pipeline down") in text, text
    assert "filter_projection stopped" in text, text
    assert text.splitlines()[-1] == (
        "[launch] failed (exit code 1): marker_source died (exit code 1) and was not restarted (1 restart used); "
        f"its last error: source ended: could not connect to QTM at 127.0.0.1:{port} (RT protocol 1.25)"), text


HOSTILE_CASES = [
    Case("node kill", "SIGKILL of the recorder (and of another node) mid-replay",
         "the same bag continued by the warm standby in its next file; the others keep running; exit 3",
         "test_killed_node_is_restarted_and_others_keep_running"),
    Case("node kill", "SIGINT to the launcher mid-stream", "exit 0; the bag holds every output of every frame streamed",
         "test_ctrl_c_midway_leaves_a_consistent_bag"),
    Case("launch input", "file:/nonexistent.c3d", "one line, not restarted, launch ends within seconds, exit 1",
         "test_unreadable_source_fails_the_launch_once_within_seconds"),
    Case("launch input", "qtm source nobody listens on", "restarts used up, pipeline shut down, exit 1",
         "test_source_that_fails_for_good_ends_the_launch_within_seconds"),
]
