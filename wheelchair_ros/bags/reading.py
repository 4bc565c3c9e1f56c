"""Reading bags: one MCAP file or a rosbag2 directory, in log-time order, plus a summary.

No rclpy import: messages come out as CDR bytes with their topic, type and offered QoS.
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import yaml
from mcap.reader import make_reader

from wheelchair_ros.bags.recording import METADATA
from wheelchair_ros.errors import WheelchairError


class BagReadError(WheelchairError, RuntimeError):
    """A bag that cannot be read or recovered (missing, not MCAP, truncated or damaged: try
    ``wheelchair-ros bag recover``; metadata that is malformed or leads out of the bag)."""

    def __init__(self, path: str | Path, reason: str):
        reason = " ".join(reason.split())  # one line, whatever a library's message held
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = str(path), reason


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass
class TopicInfo:
    type_name: str
    message_count: int = 0
    offered_qos_profiles: str = ""


@dataclass
class BagInfo:
    files: list[Path]
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def describe(self) -> str:
        lines = [f"files: {', '.join(str(f) for f in self.files)}",
                 f"messages: {self.message_count}",
                 f"duration: {self.duration_s:.3f} s (log time {self.start_ns} .. {self.end_ns} ns)",
                 "topics:"]
        width = max((len(t) for t in self.topics), default=0)
        for name, t in sorted(self.topics.items()):
            lines.append(f"  {name:<{width}}  {t.message_count:>8}  {t.type_name}  [{_reliability(t.offered_qos_profiles)}]")
        return "\n".join(lines)


def _reliability(offered_qos_profiles: str) -> str:
    """'reliable', 'best_effort', ... from a channel's QoS YAML; 'qos unknown' when it says none."""
    try:
        qos = yaml.safe_load(offered_qos_profiles or "[]")
    except (yaml.YAMLError, ValueError):
        return "qos unreadable"
    if not isinstance(qos, list):
        return "qos unknown"
    return "/".join(sorted({str(q.get("reliability", "?")) for q in qos if isinstance(q, dict)})) or "qos unknown"


TOP_KEY = "rosbag2_bagfile_information"
METADATA_LIMIT = 16 << 20  # bytes; rosbag2 writes a few kB per file of the bag


def _kind(value) -> str:
    """How a YAML value reads to the user: 'a list', 'a string', 'empty', ..."""
    if value is None:
        return "empty"
    names = {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean", int: "a number",
             float: "a number", bytes: "binary data"}
    return next((n for t, n in names.items() if isinstance(value, t)), f"a {type(value).__name__}")


def _load_metadata(meta: Path) -> object:
    """The parsed YAML of ``metadata.yaml`` (UTF-8); BagReadError naming the file and the fault."""
    if not os.path.isfile(meta):
        raise BagReadError(meta, "not a regular file")
    try:
        with open(meta, "rb") as fh:
            raw = fh.read(METADATA_LIMIT + 1)
    except OSError as exc:
        raise BagReadError(meta, f"cannot read: {exc.strerror}") from exc
    if len(raw) > METADATA_LIMIT:
        raise BagReadError(meta, f"larger than {METADATA_LIMIT >> 20} MiB: not a rosbag2 metadata file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BagReadError(meta, f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start}") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagReadError(meta, "not valid YAML: " + " ".join(str(exc).split())) from exc
    except ValueError as exc:  # a scalar YAML resolves but Python refuses, e.g. the date 2024-13-45
        raise BagReadError(meta, f"not valid YAML: {exc}") from exc
    except RecursionError as exc:  # PyYAML composes nested collections recursively
        raise BagReadError(meta, "not valid YAML: nested too deeply") from exc


def _listed_names(meta: Path) -> list[str]:
    """``relative_file_paths`` of ``metadata.yaml``: a non-empty list of strings, else BagReadError."""
    doc = _load_metadata(meta)
    if not isinstance(doc, dict):
        raise BagReadError(meta, f"the top level is {_kind(doc)}, not a mapping with the key {TOP_KEY}")
    if TOP_KEY not in doc:
        raise BagReadError(meta, f"no top-level key {TOP_KEY}")
    info = doc[TOP_KEY]
    if not isinstance(info, dict):
        raise BagReadError(meta, f"{TOP_KEY} is {_kind(info)}, not a mapping")
    names = info.get("relative_file_paths")
    if not isinstance(names, list):
        raise BagReadError(meta, f"{TOP_KEY}.relative_file_paths is {_kind(names)}, not a list of file names")
    if not names:
        raise BagReadError(meta, f"{TOP_KEY}.relative_file_paths lists no file")
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise BagReadError(meta, f"relative_file_paths[{i}] is {_kind(name)}, not a file name")
    return names


def confined(directory: Path, name: str) -> Path | None:
    """``directory / name`` if that names a regular file inside ``directory``, else None.

    Refused: absolute names, ``..`` components, NUL bytes, and names whose real path (symlinks
    resolved) leaves the directory."""
    pure = PurePosixPath(name)
    if not name or "\0" in name or pure.is_absolute() or ".." in pure.parts:
        return None
    path = directory / name
    base = os.path.realpath(directory)
    if os.path.commonpath([base, os.path.realpath(path)]) != base:
        return None
    return path


def _confine(directory: Path, meta: Path, names: list[str]) -> list[Path]:
    files, seen = [], set()
    for i, name in enumerate(names):
        path = confined(directory, name)
        if path is None:
            raise BagReadError(meta, f"relative_file_paths[{i}] {name!r} is outside the bag directory "
                                     f"(absolute, '..', or a symlink leading out): a bag's files must be inside it")
        real = os.path.realpath(path)
        if real in seen:
            raise BagReadError(meta, f"relative_file_paths[{i}] {name!r} names a file listed before it")
        seen.add(real)
        files.append(path)
    missing = [str(f) for f in files if not os.path.exists(f)]
    if missing:
        raise BagReadError(directory, f"metadata.yaml lists missing files: {', '.join(missing)}")
    odd = [str(f) for f in files if not os.path.isfile(f)]
    if odd:
        raise BagReadError(directory, f"metadata.yaml lists entries that are not regular files: {', '.join(odd)}")
    return files


def bag_files(path: str | Path) -> list[Path]:
    """The MCAP files of a bag: the file itself, or a rosbag2 directory's files in order.

    A directory's files are those ``metadata.yaml`` lists (else its ``*.mcap`` files), each inside
    the directory: an entry that leads out of it is refused (BagReadError)."""
    p = Path(path)
    if os.path.isfile(p):
        return [p]
    if os.path.isdir(p):
        meta = p / METADATA
        if os.path.lexists(meta):
            return _confine(p, meta, _listed_names(meta))
        files = sorted(f for f in p.glob("*.mcap") if confined(p, f.name) and os.path.isfile(f))
        if files:
            return files
        raise BagReadError(p, "directory holds no metadata.yaml and no .mcap file")
    if os.path.lexists(p):
        raise BagReadError(p, "not a regular file or a directory")
    raise BagReadError(p, "no such file or directory")


def _open(path: Path):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise BagReadError(path, f"cannot open: {exc.strerror}") from exc


def _file_messages(path: Path, topics: set[str] | None = None) -> Iterator[BagMessage]:
    with _open(path) as fh:
        try:
            reader = make_reader(fh, validate_crcs=True)
            # the topic filter goes to the reader: it builds no message objects for the other channels
            for schema, channel, message in reader.iter_messages(topics=None if topics is None else sorted(topics),
                                                                 log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else "", message.data,
                                 message.log_time, message.publish_time)
        except BagReadError:
            raise
        except Exception as exc:  # the mcap reader raises several types on damaged files
            raise BagReadError(path, f"not a readable MCAP file ({type(exc).__name__}: {exc}); "
                                     f"if a recorder was killed, run `wheelchair-ros bag recover {path}`") from exc


def iter_messages(path: str | Path, topics: set[str] | None = None) -> Iterator[BagMessage]:
    """Every message of the bag (optionally only ``topics``) in log-time order across its files."""
    streams = [_file_messages(f, topics) for f in bag_files(path)]
    yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)


def _summaries(path: str | Path) -> Iterator:
    """The MCAP summary of every file of the bag."""
    for f in bag_files(path):
        with _open(f) as fh:
            try:
                summary = make_reader(fh).get_summary()
            except Exception as exc:
                raise BagReadError(f, f"not a readable MCAP file ({exc})") from exc
            if summary is None:
                raise BagReadError(f, "MCAP file without a summary section")
            yield summary


def channel_qos(path: str | Path) -> dict[str, tuple[str, str]]:
    """topic -> (type name, offered_qos_profiles YAML) from the channels of every file."""
    out: dict[str, tuple[str, str]] = {}
    for summary in _summaries(path):
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            out.setdefault(ch.topic, (schema.name if schema else "", ch.metadata.get("offered_qos_profiles", "")))
    return out


def channel_definitions(path: str | Path) -> dict[str, tuple[str, str, str]]:
    """topic -> (type name, schema encoding, the message definition the bag carries for it: for
    ``ros2msg`` the complete text, :func:`.definitions.complete_definition`'s format)."""
    out: dict[str, tuple[str, str, str]] = {}
    for summary in _summaries(path):
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            if schema is not None:
                out.setdefault(ch.topic, (schema.name, schema.encoding, schema.data.decode("utf-8", "replace")))
    return out


def outdated_topics(path: str | Path) -> dict[str, str]:
    """topic -> type name, for the topics whose recorded definition :func:`definition_differs` from
    the installed one."""
    return {topic: type_name for topic, (type_name, encoding, text) in channel_definitions(path).items()
            if definition_differs(type_name, encoding, text)}


def definition_differs(type_name: str, encoding: str, text: str) -> bool:
    """Whether a recorded ``ros2msg`` definition of ``type_name`` lays the message out otherwise than
    the installed one (a field added, removed or retyped since it was recorded, so its bytes follow
    the recorded definition only).  Fields are compared as rosbags parses them, so comments and blank
    lines do not count.  False for other encodings, an empty definition and types not installed here."""
    from rosbags.typesys import get_types_from_msg

    from wheelchair_ros.bags.definitions import DefinitionNotFound, complete_definition

    if encoding != "ros2msg" or not text.strip():
        return False
    try:
        installed = complete_definition(type_name)
    except DefinitionNotFound:
        return False
    try:
        return text != installed and get_types_from_msg(text, type_name) != get_types_from_msg(installed, type_name)
    except Exception:        # rosbags refuses a definition it cannot parse: not the installed one
        return True


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts, QoS and time range of a bag (from the MCAP summaries)."""
    files = bag_files(path)
    info = BagInfo(files=files)
    starts, ends = [], []
    for f in files:
        with _open(f) as fh:
            try:
                summary = make_reader(fh).get_summary()
            except Exception as exc:
                raise BagReadError(f, f"not a readable MCAP file ({type(exc).__name__}: {exc}); "
                                      f"try `wheelchair-ros bag recover {f}`") from exc
        if summary is None or summary.statistics is None:
            raise BagReadError(f, "MCAP file without summary statistics")
        stats = summary.statistics
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            t = info.topics.setdefault(ch.topic, TopicInfo(schema.name if schema else "",
                                                           offered_qos_profiles=ch.metadata.get(
                                                               "offered_qos_profiles", "")))
            t.message_count += stats.channel_message_counts.get(cid, 0)
        if stats.message_count:
            starts.append(stats.message_start_time)
            ends.append(stats.message_end_time)
    info.start_ns, info.end_ns = min(starts, default=0), max(ends, default=0)
    return info
