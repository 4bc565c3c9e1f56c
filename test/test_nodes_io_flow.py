"""Flow control of a replay (``_flow/progress``): the window rule, the end of the stream and the gaps
(the ledger alone), then the launched pipeline with a consumer slowed on purpose and with a
consumer killed mid-replay."""

from __future__ import annotations

import os
import re
import signal
import time

import pytest
import yaml
from nodes_io_fixtures import launch_pipeline, run_pipeline
from ros_helpers import ROOT

from wheelchair_ros.nodes.flow import FlowLedger, Report, Tally

RAW, SAG, ANG = "/w/markers/raw", "/w/sagittal", "/w/angles"
MS = 1_000_000


def stamps(n: int) -> list[int]:
    return [(k + 1) * 10 * MS for k in range(n)]      # 100 Hz capture stamps


def report(node, session, at, received=None, published=None) -> Report:
    def tallies(d):
        return {t: Tally(c, first, last) for t, (c, first, last) in (d or {}).items()}
    return Report(node, session, tallies(received), tallies(published), at=at)


def ledger_with(sent: int, window: int = 4) -> FlowLedger:
    led = FlowLedger(["filter", "kin"], RAW, window=window, stall_timeout=3.0)
    for s in stamps(sent):
        led.sent(s)
    return led


def test_a_sparse_message_lost_while_a_restarted_producer_matched_holds_the_window_only_until_stall():
    """The recorder missed kinematics' event at frame 5 (its new publisher not matched yet): the
    source is held while that could still arrive, then goes on; the end names the gap."""
    st = stamps(12)
    led = FlowLedger(["kin", "recorder"], RAW, window=4, stall_timeout=3.0)
    for s in st[:10]:
        led.sent(s)
    led.update(report("kin", "k1", 0.0, {RAW: (10, st[0], st[9])}, {"/w/events": (2, st[1], st[5])}))
    led.update(report("recorder", "r1", 0.0, {RAW: (10, st[0], st[9]), "/w/events": (1, st[1], st[1])}))
    assert led.holding(1.0) == ["recorder /w/events"]
    assert led.may_send(3.0)                          # nothing more of it for 3 s: a loss, not a lag
    assert led.complete(3.0)
    (gap,) = led.gaps()
    assert (gap.topic, gap.node, gap.missing) == ("/w/events", "recorder", 1)


def test_window_holds_the_source_until_the_slowest_consumer_has_frame_i_minus_window():
    st = stamps(10)
    led = ledger_with(8)
    led.update(report("filter", "f1", 0.0, {RAW: (5, st[0], st[4])}, {SAG: (5, st[0], st[4])}))
    led.update(report("kin", "k1", 0.0, {SAG: (3, st[0], st[2])}))
    # next frame is index 8: both must have frame 4 (stamp st[4]); kin has only frame 2 of what filter published
    assert led.holding(1.0) == ["kin /w/sagittal"]
    led.update(report("kin", "k1", 1.0, {SAG: (5, st[0], st[4])}))
    assert led.may_send(1.0)


def test_a_sparse_topic_needs_only_what_was_published():
    st = stamps(10)
    led = ledger_with(8)
    led.update(report("filter", "f1", 0.0, {RAW: (8, st[0], st[7])}))
    led.update(report("kin", "k1", 0.0, {SAG: (0, 0, 0)}, {"/w/events": (1, st[1], st[1])}))
    rec = FlowLedger(["filter", "kin", "recorder"], RAW, window=4)
    for s in st[:8]:
        rec.sent(s)
    for r in (report("filter", "f1", 0.0, {RAW: (8, st[0], st[7])}, {SAG: (8, st[0], st[7])}),
              report("kin", "k1", 0.0, {SAG: (8, st[0], st[7])}, {"/w/events": (1, st[1], st[1])}),
              report("recorder", "r1", 0.0, {RAW: (8, st[0], st[7]), "/w/events": (1, st[1], st[1]),
                                             "/diagnostics": (2, 0, 0)})):
        rec.update(r)
    assert rec.may_send(0.5)          # events: one published, one written; /diagnostics has no producer


def test_a_silent_consumer_is_not_waited_for_and_a_restarted_one_rejoins():
    st = stamps(40)
    led = ledger_with(30)
    led.update(report("filter", "f1", 0.0, {RAW: (30, st[0], st[29])}, {SAG: (30, st[0], st[29])}))
    led.update(report("kin", "k1", 0.0, {SAG: (10, st[0], st[9])}))
    assert not led.may_send(1.0)
    led.update(report("filter", "f1", 3.5, {RAW: (30, st[0], st[29])}, {SAG: (30, st[0], st[29])}))
    assert led.may_send(3.5)                         # kin silent for 3.5 s > stall_timeout: killed
    led.update(report("kin", "k2", 4.0, {SAG: (0, 0, 0)}))
    assert led.may_send(4.0)                         # the new session has nothing to catch up on
    for s in st[30:40]:
        led.sent(s)
    led.update(report("filter", "f1", 4.1, {RAW: (40, st[0], st[39])}, {SAG: (40, st[0], st[39])}))
    led.update(report("kin", "k2", 4.1, {SAG: (5, st[30], st[34])}, {ANG: (4, st[30], st[33])}))
    assert led.holding(4.1) == ["kin /w/sagittal"]   # rejoined the window: needs frame 36 (index 35)


def test_end_is_complete_when_everyone_has_the_last_message_and_gaps_are_counted_over_sessions():
    st = stamps(40)
    led = ledger_with(40)
    led.update(report("filter", "f1", 0.0, {RAW: (40, st[0], st[39])}, {SAG: (40, st[0], st[39])}))
    led.update(report("kin", "k1", 0.0, {SAG: (10, st[0], st[9])}, {ANG: (9, st[0], st[8])}))
    led.update(report("kin", "k2", 5.0, {SAG: (20, st[19], st[38])}, {ANG: (19, st[19], st[37])}))
    assert led.pending(5.5) == ["kin /w/sagittal"]   # the last frame is still on its way
    led.update(report("kin", "k2", 5.6, {SAG: (21, st[19], st[39])}, {ANG: (20, st[19], st[38])}))
    assert led.complete(5.6)
    (gap,) = led.gaps()
    assert (gap.topic, gap.node, gap.missing, gap.of) == (SAG, "kin", 9, 40)
    assert gap.frames == "11-19" and gap.affects == (ANG,)
    assert "restarted" in gap.line() and ANG in gap.line()


def test_a_consumer_restarted_after_the_end_is_complete_with_its_gap_and_one_never_heard_of_is_pending():
    st = stamps(20)
    led = ledger_with(20)
    led.update(report("filter", "f1", 0.0, {RAW: (20, st[0], st[19])}, {SAG: (20, st[0], st[19])}))
    assert led.pending(0.0) == ["kin (never reported)"]
    led.update(report("kin", "k1", 0.0, {SAG: (12, st[0], st[11])}))
    led.update(report("kin", "k2", 6.0, {SAG: (0, 0, 0)}))
    assert led.complete(6.0)
    (gap,) = led.gaps()
    assert (gap.missing, gap.frames) == (8, "13-20")


def test_a_stage_that_refused_every_frame_is_named_although_the_stream_is_complete():
    st = stamps(5)
    led = ledger_with(5)
    led.update(report("filter", "f1", 0.0, {RAW: (5, st[0], st[4])}))          # took all, published nothing
    led.update(report("kin", "k1", 0.0, {SAG: (0, 0, 0)}))
    assert led.complete(0.0) and not led.gaps()
    assert led.idle_stages() == [f"filter took in 5 of {RAW} and published nothing (its bad-input warnings say why)"]


# ------------------------------------------------------------------------- the launched pipeline

def first_frames_bag(path, n: int) -> None:
    """The first ``n`` frames of the sample trial, as a bag (real markers: every output is produced)."""
    from wheelchair_ros.bags.reading import iter_messages
    from wheelchair_ros.bags.writer import BagWriter

    topic = "/wheelchair/markers/raw"
    with BagWriter(path, flush_interval=None) as w:       # offline: chunks by size, never by clock
        w.add_topic(topic, "wheelchair_msgs/msg/MarkerFrame")
        for k, m in enumerate(iter_messages(ROOT / "bags" / "sample_trial.mcap", {topic})):
            if k == n:
                break
            w.write(topic, m.data, m.log_time_ns)


def params_with(tmp_path, node: str, **values):
    """config/pipeline.yaml with ``values`` set for ``node``."""
    cfg = yaml.safe_load((ROOT / "config" / "pipeline.yaml").read_text())
    cfg[f"/**/{node}"]["ros__parameters"].update(values)
    out = tmp_path / "pipeline.yaml"
    out.write_text(yaml.safe_dump(cfg))
    return out


def counts_of(bag_dir) -> dict[str, int]:
    from wheelchair_ros.bags.reading import bag_info

    (bag,) = bag_dir.iterdir()
    return {t.rsplit("/wheelchair/", 1)[-1]: i.message_count for t, i in bag_info(bag).topics.items()}


def seconds_between(text: str, first: str, second: str) -> float:
    """Seconds between two ROS log lines (their [wall time] fields)."""
    def at(marker):
        return float(re.search(r"\[(\d+\.\d+)\] \[[^]]+\]: " + re.escape(marker), text).group(1))
    return at(second) - at(first)


@pytest.mark.timeout(150)
def test_a_consumer_ten_times_slower_than_the_replay_still_gets_every_frame(tmp_path):
    """kinematics sleeps 10x a frame interval of a 3x replay: the source waits, nothing is lost."""
    first_frames_bag(tmp_path / "in.mcap", 200)
    delay = 10 / (120.0 * 3)
    params = params_with(tmp_path, "kinematics", test_delay_per_frame=delay)
    rc, text = run_pipeline("--source", f"bag:{tmp_path}/in.mcap", "--rate", "3", "--record", str(tmp_path / "out"),
                            "--params-file", str(params), timeout=130)
    assert rc == 0, text
    assert "complete: every stage took in every frame" in text, text
    counts = counts_of(tmp_path / "out")
    assert {t: counts.get(t) for t in ("markers/raw", "markers/filtered", "sagittal", "angles", "energies")} == \
        {"markers/raw": 200, "markers/filtered": 200, "sagittal": 200, "angles": 198, "energies": 198}, text
    # unthrottled, 200 frames at 3x take 0.56 s; the slow consumer needs 200 x 27.8 ms = 5.6 s, and
    # the source may lead it by at most the window (64 frames): at least (200 - 64) x 27.8 ms
    took = seconds_between(text, "pipeline ready after", "source ended after")
    assert took >= (200 - 64) * delay, (took, text)


@pytest.mark.timeout(180)
def test_killed_kinematics_is_restarted_and_its_gap_is_named(tmp_path):
    """kinematics is SIGKILLed mid-replay: the launcher restarts it, the source does not stall for it,
    launch exits 3, and the summary names the gap in angles and energies. markers/raw is whole."""
    out = launch_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--record", str(tmp_path / "out"))
    try:
        assert out.wait_for("pipeline ready after", 90.0), out.text
        assert out.wait_for("[kinematics]", 30.0), out.text
        time.sleep(2.0)
        pid = int(re.search(r"started kinematics \(pid (\d+)\)", out.text).group(1))
        os.killpg(pid, signal.SIGKILL)
        assert out.wait_for("kinematics died (signal SIGKILL); restarting (1 of 3)", 10.0), out.text
        rc = out.wait(120)
    finally:
        out.stop()
    text = out.text
    assert rc == 3, text
    assert "completed with data missing (exit code 3)" in text, text
    (gap,) = [line for line in text.splitlines() if "data missing: /wheelchair/sagittal -> kinematics" in line]
    assert "/wheelchair/angles" in gap and "/wheelchair/energies" in gap and "restarted" in gap, gap
    counts = counts_of(tmp_path / "out")
    assert counts["markers/raw"] == counts["markers/filtered"] == counts["sagittal"] == 1200, counts
    assert counts["angles"] < 1198 and counts["energies"] < 1198, counts


@pytest.mark.timeout(180)
def test_a_real_recording_replays_completely_and_equals_the_causal_twin(tmp_path):
    """The Kinetics Toolkit propulsion trial (real C3D, 69.99 Hz, Y up, real occlusions, no trunk,
    hub or rim marker) streamed from the file with its live marker set (the chair's plane, the hub
    fixed in the chair frame where the offline analysis fitted it, the glove's centre for the wrist)
    and its parameters (the glove's push distance and band): every frame reaches the recorder, every
    stage took in every frame, and every topic equals ``analyze --causal`` on the same file; the live
    pushes are the 18 of the offline analysis (test_ktk_propulsion.py)."""
    from chain_compare import causal_files, compare_with_causal

    ktk = ROOT / "test" / "data" / "ktk"
    trial, markers, params = (ktk / "kinematics_racing_propulsion.c3d", ktk / "markers_ktk_live.yaml",
                              ktk / "pipeline_ktk.yaml")
    causal_files(trial, markers, tmp_path / "causal", params)
    rc, text = run_pipeline("--source", f"file:{trial}", "--markers", str(markers), "--params-file", str(params),
                            "--rate", "5", "--record", str(tmp_path / "out"),
                            "--nodes", "marker_source,filter_projection,kinematics,recorder", timeout=120)
    assert rc == 0, text
    assert "complete: every stage took in every frame" in text, text
    assert "sampling rate 69.9926 Hz, announced by the source" in text, text
    counts = counts_of(tmp_path / "out")
    assert counts["markers/raw"] == counts["sagittal"] == 700, counts
    (bag,) = (tmp_path / "out").iterdir()
    compare_with_causal(bag, tmp_path / "causal", min_events=3 * 17, min_cycles=16)
