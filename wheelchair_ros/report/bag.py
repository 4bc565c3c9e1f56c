"""Report kind ``bag``: a recorded bag (one MCAP file or a rosbag2 directory).

What the bag holds (topics, types, counts, offered QoS, the drop counters its ``/diagnostics``
carried), the live chain's cycles with their ten parameters and, where the bag has
``cycle_solutions``, each cycle's live cost; then the offline analysis re-run on its
``markers/raw`` (written beside the page, in ``analysis/``), reported as the trial kind
(:mod:`.trial`): the 2D against 3D angles, energies and evidence. The bag is read with the bag
commands' code (:func:`wheelchair_ros.bags.reading.bag_info`, :func:`~wheelchair_ros.nodes.sources.bag_marker_frames`),
so a truncated bag is refused with their message (and ``bag recover``).
"""

from __future__ import annotations

import contextlib
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from wheelchair_ros.report import trial
from wheelchair_ros.report.errors import ReportSourceError
from wheelchair_ros.report.html import Page, Section, Table, para

NAME = "bag"
DESCRIBES = "a recorded bag (an .mcap file, or a rosbag2 directory with metadata.yaml or .mcap files)"
DROP_WORDS = ("drop", "skip", "lost", "gap")
"""A /diagnostics value whose key holds one of these words is a drop counter (frames_dropped, gap_events ...)."""


def recognise(path: Path) -> bool:
    if path.is_file():
        return path.suffix == ".mcap"
    return path.is_dir() and ((path / "metadata.yaml").exists() or any(path.glob("*.mcap")))


def _qos(text: str) -> str:
    try:
        qos = yaml.safe_load(text or "[]")
    except yaml.YAMLError:
        return "unreadable"
    if not isinstance(qos, list) or not qos:
        return "not recorded"
    q = qos[0] if isinstance(qos[0], dict) else {}
    return ", ".join(f"{k} {q[k]}" for k in ("reliability", "durability", "history", "depth") if k in q) or "?"


DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
CYCLES_TYPE = "wheelchair_msgs/msg/CycleSummary"


def _topic_of(topics: dict, type_name: str) -> str | None:
    """The bag's (first) topic of ``type_name``, or None."""
    return next((t for t, i in topics.items() if i.type_name == type_name), None)


def _solutions_topic(topics: dict) -> str | None:
    """The live chain's cycle_solutions topic, or None."""
    return next((t for t in topics if t.endswith("/cycle_solutions")), None)


def report_topics(topics: dict) -> dict[str, str]:
    """The topics the page reads besides the markers (topic -> type name): /diagnostics, the
    live chain's cycles and its cycle_solutions, where the bag has them."""
    found = (_topic_of(topics, DIAGNOSTICS_TYPE), _topic_of(topics, CYCLES_TYPE), _solutions_topic(topics))
    return {t: topics[t].type_name for t in found if t is not None}


def read_report_topics(path: Path, topics: dict) -> dict[str, list | None]:
    """The deserialized messages of :func:`report_topics`, read in one pass over the bag (sparse
    topics such as the 1 Hz /diagnostics sit in most chunks, so a pass per topic would decompress
    the bag once for each). Each topic with the installed class (rclpy) or, when it was recorded
    under another layout of its type (:func:`.bags.reading.definition_differs`: a message gained a
    field since), with rosbags from the definition the bag carries, the same field names; None for
    a type not installed here."""
    from rclpy.serialization import deserialize_message

    from wheelchair_ros.bags.reading import channel_definitions, definition_differs, iter_messages
    from wheelchair_ros.nodes.session import message_class

    wanted = report_topics(topics)
    definitions = channel_definitions(path)
    decode = {}
    for topic, type_name in wanted.items():
        _, encoding, recorded = definitions.get(topic, ("", "", ""))
        if definition_differs(type_name, encoding, recorded):
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(recorded, type_name))
            decode[topic] = lambda data, store=store, type_name=type_name: store.deserialize_cdr(data, type_name)
            continue
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            continue
        decode[topic] = lambda data, cls=cls: deserialize_message(data, cls)
    out: dict[str, list | None] = {t: ([] if t in decode else None) for t in wanted}
    for m in iter_messages(path, set(decode)) if decode else ():
        out[m.topic].append(decode[m.topic](m.data))
    return out


def diagnostics_table(topics: dict, read: dict) -> Table | str:
    """Per status name on /diagnostics: its last level and message and the drop counters it
    carried (``read``: :func:`read_report_topics`)."""
    name = _topic_of(topics, DIAGNOSTICS_TYPE)
    if name is None:
        return para("The bag holds no /diagnostics: no drop counts recorded.")
    last: dict[str, tuple] = {}
    for arr in read[name] or []:
        for st in arr.status:
            last[st.name] = (int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                             st.message, {kv.key: kv.value for kv in st.values})
    rows = []
    for st, (level, message, values) in sorted(last.items()):
        drops = "; ".join(f"{k} = {v}" for k, v in values.items() if any(w in k for w in DROP_WORDS)) or "none"
        rows.append((st, {0: "ok", 1: "warn", 2: "error", 3: "stale"}.get(level, str(level)), message, drops))
    return Table(("status", "last level", "last message", "drop counters (last values)"), tuple(rows),
                 f"{name}: the last status each node published, with its drop counters.")


def live_cycles(topics: dict, read: dict) -> tuple[Table | str, list[str]]:
    """The live chain's cycles topic (ten parameters) with each cycle's live cost from
    cycle_solutions (``read``: :func:`read_report_topics`)."""
    notes = []
    cyc = _topic_of(topics, CYCLES_TYPE)
    if cyc is None:
        return para("The bag holds no cycles topic (a raw capture): the cycles below are the offline re-run's."), notes
    cycles = read[cyc] or []
    sol_topic = _solutions_topic(topics)
    live = None
    if sol_topic is not None:
        sols = read[sol_topic]
        if sols is None:
            notes.append(f"{sol_topic}: its type {topics[sol_topic].type_name} is not installed here: live costs "
                         "not shown")
        else:
            live = {int(s.cycle_index): s for s in sols}
    deg = math.degrees
    head = ["cycle", "wheel speed (deg/s)", "D (m)", "hub angle (deg)", "cycle (s)", "recovery (s)", "contact (deg)",
            "release (deg)", "elbow limit (deg)", "R1 upper arm (deg)", "R1 time (s)"]
    if live is not None:
        head += ["live muscle energy (J)", "live cost (J/m)", "live impact loss (J)", "live solve"]
    rows = []
    for c in cycles:
        p = c.parameters
        row = [int(c.cycle_index), deg(p.wheel_speed), p.hub_distance, deg(p.hub_angle), p.cycle_time,
               p.recovery_time, deg(p.wheel_contact_angle), deg(p.wheel_release_angle), deg(p.elbow_limit),
               deg(p.upper_arm_end_angle), p.release1_time]
        if live is not None:
            s = live.get(int(c.cycle_index))
            row += ([s.muscle_energy, s.cost_per_metre, s.impact_loss, "converged" if s.converged else s.message]
                    if s is not None else [math.nan, math.nan, math.nan, "none received"])
        rows.append(tuple(row))
    if sol_topic is None:
        notes.append("the bag holds no cycle_solutions (stroke_solver's solve_each_cycle was off): no live costs")
    return Table(tuple(head), tuple(rows), f"{cyc}: the live chain's cycles and their ten clinical parameters "
                                           "(thesis 9.1)" + (", with each cycle's live cost" if live else "") + "."), notes


def markers_trial(path: Path):
    """The bag's raw MarkerFrame topic (``.../markers/raw``, else its only MarkerFrame topic) as a
    Trial, at the capture rate the recording announced, else its stamps'."""
    from wheelchair_ros.analysis.trial import Trial
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays
    from wheelchair_ros.nodes.sources import SourceError, bag_capture_rate, bag_marker_frames

    from wheelchair_ros.bags.reading import channel_qos

    frame_topics = [t for t, (type_name, _) in channel_qos(path).items()
                    if type_name == "wheelchair_msgs/msg/MarkerFrame"]
    raw = [t for t in frame_topics if t.endswith("/markers/raw")]   # a pipeline's recording also holds markers/filtered
    try:
        topic, msgs = bag_marker_frames(str(path), raw[0] if len(raw) == 1 else "")
        frames = [marker_frame_to_arrays(m) for m in msgs]
    except SourceError as exc:
        raise ReportSourceError(str(path), f"no markers to analyse again: {exc}") from None
    raw = [f for f in frames if f.names == frames[0].names] if frames else []
    if len(raw) < 2:
        raise ReportSourceError(str(path), f"{topic}: {len(frames)} frames: too few to analyse")
    rate = bag_capture_rate(str(path), topic)
    if not rate > 0:
        rate = 1e9 / float(np.median(np.diff([f.stamp_ns for f in raw])))
    return topic, Trial(labels=raw[0].names, rate=rate, positions=np.stack([f.positions for f in raw]),
                        valid=np.stack([f.valid for f in raw]), first_frame=raw[0].frame_number,
                        source=f"{path} {topic}")


def analyse_again(path: Path, out: Path, markers: str | None) -> tuple[str, Path]:
    """``wheelchair-ros analyze`` on the bag's markers (written as a CSV trial into ``out/analysis``)."""
    from wheelchair_ros import cli
    from wheelchair_ros.analysis.io import write_csv

    topic, tr = markers_trial(path)
    folder = out / "analysis"
    folder.mkdir(parents=True, exist_ok=True)
    csv_path = folder / "markers_raw.csv"
    write_csv(tr, csv_path)
    # the evidence plots only: the page draws the angles and energies itself
    argv = ["analyze", str(csv_path), "--out", str(folder), "--plots", "evidence",
            *(["--markers", markers] if markers else [])]
    print(f"report: analysing {topic} again: wheelchair-ros {' '.join(argv)}", file=sys.stderr)
    with contextlib.redirect_stdout(sys.stderr):
        code = cli.main(argv)
    if code != 0:
        raise ReportSourceError(str(path), f"the analysis of {topic} failed (exit {code}; its message is above)")
    return topic, folder


def build(path: Path, out: Path, *, markers: str | None = None, **_) -> Page:
    from wheelchair_ros.bags.reading import bag_info

    info = bag_info(path)           # a truncated or damaged bag: BagReadError with `bag recover`
    topics = Table(("topic", "type", "messages", "offered QoS"),
                   tuple((t, i.type_name, i.message_count, _qos(i.offered_qos_profiles))
                         for t, i in sorted(info.topics.items())),
                   f"{info.message_count} messages over {info.duration_s:.3f} s in {len(info.files)} file(s).")
    read = read_report_topics(path, info.topics)
    live, notes = live_cycles(info.topics, read)
    topic, folder = analyse_again(path, out, markers)
    a = trial.Analysis(folder)
    secs, warnings, beside = trial.sections(a)
    return Page(title=f"Recorded bag: {path.name}",
                meta=(f"source: {path} (bag)", *(f"file: {f}" for f in info.files),
                      f"offline analysis of {topic} again: {folder}"),
                warnings=tuple(warnings) + tuple(notes) + tuple(a.report.get("messages") or ()),
                sections=(Section("What the bag holds", (topics, diagnostics_table(info.topics, read))),
                          Section("Live cycles", (live,)),
                          *(Section(f"Offline re-run: {s.heading}", s.parts) for s in secs)),
                beside=beside)
