"""Bags recorded under another definition of a message type (StrokeParameters gained
lock_margin_deg, inside CycleSummary): ``bags.reading.outdated_topics`` finds them by their fields
(comments do not count); the bag report reads them field for field with rosbags from the bag's own
definition instead of misreading them with the installed class; the player does not replay them
(subscribers would misread the bytes), with one warning, or refuses when asked for them by name."""

from __future__ import annotations

import math

import pytest
from hostile_cases import Case
from mcap.writer import Writer

from wheelchair_ros.bags.definitions import complete_definition
from wheelchair_ros.bags.reading import bag_info, outdated_topics
from wheelchair_ros.report.bag import live_cycles, read_report_topics

CYCLE = "wheelchair_msgs/msg/CycleSummary"
SI = {"wheel_speed": math.radians(1244.1), "hub_distance": 0.49, "hub_angle": math.radians(-41.971),
      "cycle_time": 0.483, "recovery_time": 0.45, "wheel_contact_angle": math.radians(37.711),
      "wheel_release_angle": math.radians(47.265), "elbow_limit": math.radians(160.0),
      "upper_arm_end_angle": math.radians(-31.0), "release1_time": 0.175}


def _old_definition() -> str:
    """CycleSummary's complete definition as recorded before StrokeParameters had lock_margin_deg."""
    lines = complete_definition(CYCLE).splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("float64 lock_margin_deg"))
    j = i + 1
    while j < len(lines) and lines[j].startswith(" ") and lines[j].strip().startswith("#"):
        j += 1                                          # the field's comment continues on indented lines
    return "\n".join(lines[:i] + lines[j:]) + "\n"


def _bag(path, definition: str, cycles: int = 3):
    """An MCAP file with ``cycles`` CycleSummary messages serialized under ``definition`` (rosbags)
    on /wheelchair/cycles, and as many std_msgs/String on /wheelchair/note (the installed definition)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(definition, CYCLE))
    T = store.types
    fields = set(T["wheelchair_msgs/msg/StrokeParameters"].__dataclass_fields__)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(CYCLE, "ros2msg", definition.encode())
        cid = w.register_channel("/wheelchair/cycles", "cdr", sid)
        note = w.register_channel("/wheelchair/note", "cdr",
                                  w.register_schema("std_msgs/msg/String", "ros2msg",
                                                    complete_definition("std_msgs/msg/String").encode()))
        for k in range(cycles):
            stamp = T["builtin_interfaces/msg/Time"](sec=k, nanosec=0)
            values = {**{n: 0.0 for n in fields}, "lock_rule": "", "limit_policy": "", "config_name": "",
                      "config_yaml": "", **SI, "release1_time": 0.17 + 0.001 * k}
            params = T["wheelchair_msgs/msg/StrokeParameters"](**{n: values[n] for n in fields})
            msg = T[CYCLE](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"), cycle_index=k,
                           contact_stamp=stamp, release_stamp=stamp, next_contact_stamp=stamp,
                           parameters=params, notes=[f"cycle {k}"])
            w.add_message(cid, log_time=k * 10 ** 9, data=store.serialize_cdr(msg, CYCLE), publish_time=k * 10 ** 9)
            w.add_message(note, log_time=k * 10 ** 9 + 1, data=_string(f"note {k}"), publish_time=k * 10 ** 9 + 1)
        w.finish()
    return path


def _string(text: str) -> bytes:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    return serialize_message(String(data=text))


def test_outdated_topics_go_by_the_fields_not_the_text(tmp_path):
    old = _bag(tmp_path / "old.mcap", _old_definition(), cycles=1)
    assert outdated_topics(old) == {"/wheelchair/cycles": CYCLE}          # the String topic is current
    assert outdated_topics(_bag(tmp_path / "now.mcap", complete_definition(CYCLE), cycles=1)) == {}
    recommented = complete_definition(CYCLE).replace("# 0-based", "# counted from zero").replace("\n\n", "\n")
    path = _bag(tmp_path / "recommented.mcap", recommented, cycles=1)
    assert outdated_topics(path) == {}                                   # the same fields: read as installed
    cycles = read_report_topics(path, bag_info(path).topics)["/wheelchair/cycles"]
    assert hasattr(cycles[0], "get_fields_and_field_types")


@pytest.mark.parametrize("definition", ["old", "installed"])
def test_cycles_are_read_by_the_definition_the_bag_carries(tmp_path, definition):
    text = _old_definition() if definition == "old" else complete_definition(CYCLE)
    assert ("lock_margin_deg" in text) == (definition == "installed")
    path = _bag(tmp_path / f"{definition}.mcap", text)
    read = read_report_topics(path, bag_info(path).topics)
    cycles = read["/wheelchair/cycles"]
    assert [int(c.cycle_index) for c in cycles] == [0, 1, 2] and [list(c.notes) for c in cycles][2] == ["cycle 2"]
    assert [c.parameters.release1_time for c in cycles] == [0.17 + 0.001 * k for k in range(3)]
    assert all(c.parameters.hub_distance == 0.49 for c in cycles)
    # the installed class is used for the installed definition only (rclpy objects have get_fields_and_field_types)
    assert hasattr(cycles[0], "get_fields_and_field_types") == (definition == "installed")
    table, notes = live_cycles(bag_info(path).topics, read)
    assert [row[0] for row in table.rows] == [0, 1, 2] and [row[10] for row in table.rows] == [0.17 + 0.001 * k for k in range(3)]
    assert math.degrees(SI["elbow_limit"]) == pytest.approx(table.rows[0][8])


def test_the_installed_class_would_misread_the_old_bytes(tmp_path):
    """Why the report goes by the bag's definition: today's class cannot decode the old bytes (the
    inserted float64 shifts every field after it; rclpy stops at a string length past the end)."""
    from rclpy.serialization import deserialize_message

    from wheelchair_ros.bags.reading import iter_messages
    from wheelchair_ros.nodes.session import message_class

    path = _bag(tmp_path / "old.mcap", _old_definition(), cycles=1)
    data = next(iter(iter_messages(path, {"/wheelchair/cycles"}))).data
    with pytest.raises(Exception, match="failed to deserialize"):
        deserialize_message(data, message_class(CYCLE))


@pytest.mark.timeout(120)
def test_the_player_does_not_replay_a_topic_recorded_under_another_definition(tmp_path):
    """All topics: the outdated one is left out with one warning naming it, the others play (exit 0).
    Asked for by name: one line naming it and exit 2, nothing published."""
    import subprocess

    from nodes_io_fixtures import node_cmd
    from ros_helpers import spawn

    path = _bag(tmp_path / "old.mcap", _old_definition(), cycles=2)
    proc = spawn(node_cmd("player", f"bag:={path}", "rate:=50.0"))
    out, _ = proc.communicate(timeout=90)
    assert proc.returncode == 0, out
    assert out.count("not replayed: /wheelchair/cycles (wheelchair_msgs/msg/CycleSummary) was recorded under "
                     "another definition") == 1, out
    assert "playing 1 topics" in out, out
    proc = spawn(node_cmd("player", f"bag:={path}", "topics:=[/wheelchair/cycles]"), stderr=subprocess.PIPE)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 2 and "Traceback" not in err, err
    assert "player: /wheelchair/cycles (wheelchair_msgs/msg/CycleSummary) was recorded under another" in err, err


def test_a_marker_source_refuses_frames_recorded_under_another_definition(tmp_path):
    """bag_marker_frames (the bag source, the bag report's re-analysis) names the topic instead of
    decoding frames whose recorded MarkerFrame has another field."""
    from rosbags.typesys import get_types_from_msg

    from wheelchair_ros.nodes.sources import SourceError, bag_marker_frames

    frame = "wheelchair_msgs/msg/MarkerFrame"
    text = complete_definition(frame)
    assert outdated_topics(_frames_bag(tmp_path / "now.mcap", text)) == {}
    changed = text.replace("\n", "\nfloat64 exposure_time\n", 1)            # a field added at the top
    assert frame in get_types_from_msg(changed, frame)                   # a valid definition, one field more
    path = _frames_bag(tmp_path / "changed.mcap", changed)
    assert outdated_topics(path) == {"/wheelchair/markers/raw": frame}
    with pytest.raises(SourceError, match="markers/raw was recorded under another definition of MarkerFrame"):
        bag_marker_frames(str(path))


def _frames_bag(path, definition: str):
    """One MarkerFrame-typed channel under ``definition`` (no messages: the check reads the summary)."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("wheelchair_msgs/msg/MarkerFrame", "ros2msg", definition.encode())
        w.register_channel("/wheelchair/markers/raw", "cdr", sid)
        w.finish()
    return path


# the registry of what this file tries, for docs/reliability.md (tools/reliability_table.py)
HOSTILE_CASES = [
    Case("player", "a topic recorded under an older definition of its type", "not replayed, one warning naming it; "
         "the other topics play; asked for by name: exit 2, one line",
         "test_the_player_does_not_replay_a_topic_recorded_under_another_definition"),
    Case("bag source", "MarkerFrames recorded under another definition", "SourceError naming the topic",
         "test_a_marker_source_refuses_frames_recorded_under_another_definition"),
    *[Case("report bag", f"cycles recorded under the {d} definition", "read field for field by the bag's own definition",
           f"test_cycles_are_read_by_the_definition_the_bag_carries[{d}]") for d in ("old", "installed")],
]


def test_the_report_reads_cycles_solutions_and_diagnostics_in_one_pass(tmp_path, monkeypatch):
    """A session bag's cycles, cycle_solutions and /diagnostics come out of one pass over the bag
    (a pass per sparse topic would decompress nearly every chunk again for each); a cycle without a
    solution says so, and each status keeps its last drop counters."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    from wheelchair_msgs.msg import CycleSolution, CycleSummary
    from wheelchair_ros.bags import reading
    from wheelchair_ros.bags.writer import BagWriter
    from wheelchair_ros.report.bag import diagnostics_table

    path = tmp_path / "session.mcap"
    with BagWriter(path, flush_interval=None) as w:
        w.add_topic("/wheelchair/cycles", CYCLE)
        w.add_topic("/wheelchair/cycle_solutions", "wheelchair_msgs/msg/CycleSolution")
        w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for k in range(3):
            t = (k + 1) * 10 ** 9
            cycle = CycleSummary(cycle_index=k)
            cycle.parameters.release1_time = 0.17 + 0.001 * k
            w.write("/wheelchair/cycles", serialize_message(cycle), t)
            if k != 1:
                w.write("/wheelchair/cycle_solutions", serialize_message(
                    CycleSolution(cycle_index=k, converged=True, muscle_energy=20.0 + k, cost_per_metre=5.0 + k,
                                  impact_loss=2.0)), t + 1)
            status = DiagnosticStatus(name="kinematics", message=f"report {k}",
                                      values=[KeyValue(key="frames_dropped", value=str(k))])
            w.write("/diagnostics", serialize_message(DiagnosticArray(status=[status])), t + 2)
    passes = []
    real = reading.iter_messages
    monkeypatch.setattr(reading, "iter_messages", lambda p, topics=None: (passes.append(topics), real(p, topics))[1])
    topics = bag_info(path).topics
    read = read_report_topics(path, topics)
    assert passes == [{"/wheelchair/cycles", "/wheelchair/cycle_solutions", "/diagnostics"}]
    table, notes = live_cycles(topics, read)
    assert notes == []
    assert [row[0] for row in table.rows] == [0, 1, 2]
    assert [row[-4:] for row in table.rows][::2] == [(20.0, 5.0, 2.0, "converged"), (22.0, 7.0, 2.0, "converged")]
    assert table.rows[1][-1] == "none received" and math.isnan(table.rows[1][-4])
    (diag,) = diagnostics_table(topics, read).rows
    assert diag == ("kinematics", "ok", "report 2", "frames_dropped = 2")
