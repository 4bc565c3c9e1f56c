"""Reading bags: one MCAP file or a rosbag2 directory, in log-time order, plus a summary.

No rclpy import: messages come out as CDR bytes with their topic, type and offered QoS.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader

from wheelchair_ros.bags.recording import METADATA


class BagReadError(RuntimeError):
    """A bag that cannot be read (missing, not MCAP, truncated: try ``wheelchair-ros bag recover``)."""

    def __init__(self, path: str | Path, reason: str):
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
            qos = yaml.safe_load(t.offered_qos_profiles or "[]") or []
            rel = "/".join(sorted({q.get("reliability", "?") for q in qos})) or "qos unknown"
            lines.append(f"  {name:<{width}}  {t.message_count:>8}  {t.type_name}  [{rel}]")
        return "\n".join(lines)


def bag_files(path: str | Path) -> list[Path]:
    """The MCAP files of a bag: the file itself, or a rosbag2 directory's files in order."""
    p = Path(path)
    if p.is_file():
        return [p]
    if p.is_dir():
        meta = p / METADATA
        if meta.exists():
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [p / f for f in info.get("relative_file_paths", [])]
            missing = [str(f) for f in files if not f.exists()]
            if missing:
                raise BagReadError(p, f"metadata.yaml lists missing files: {', '.join(missing)}")
            return files
        files = sorted(p.glob("*.mcap"))
        if files:
            return files
        raise BagReadError(p, "directory holds no metadata.yaml and no .mcap file")
    raise BagReadError(p, "no such file or directory")


def _file_messages(path: Path) -> Iterator[BagMessage]:
    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else "", message.data,
                                 message.log_time, message.publish_time)
        except BagReadError:
            raise
        except Exception as exc:  # the mcap reader raises several types on damaged files
            raise BagReadError(path, f"not a readable MCAP file ({type(exc).__name__}: {exc}); "
                                     f"if a recorder was killed, run `wheelchair-ros bag recover {path}`") from exc


def iter_messages(path: str | Path, topics: set[str] | None = None) -> Iterator[BagMessage]:
    """Every message of the bag (optionally only ``topics``) in log-time order across its files."""
    streams = [_file_messages(f) for f in bag_files(path)]
    merged = heapq.merge(*streams, key=lambda m: m.log_time_ns)
    for m in merged:
        if topics is None or m.topic in topics:
            yield m


def channel_qos(path: str | Path) -> dict[str, tuple[str, str]]:
    """topic -> (type name, offered_qos_profiles YAML) from the channels of every file."""
    out: dict[str, tuple[str, str]] = {}
    for f in bag_files(path):
        with open(f, "rb") as fh:
            try:
                summary = make_reader(fh).get_summary()
            except Exception as exc:
                raise BagReadError(f, f"not a readable MCAP file ({exc})") from exc
            if summary is None:
                raise BagReadError(f, "MCAP file without a summary section")
            for ch in summary.channels.values():
                schema = summary.schemas.get(ch.schema_id)
                out.setdefault(ch.topic, (schema.name if schema else "", ch.metadata.get("offered_qos_profiles", "")))
    return out


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts, QoS and time range of a bag (from the MCAP summaries)."""
    files = bag_files(path)
    info = BagInfo(files=files)
    starts, ends = [], []
    for f in files:
        with open(f, "rb") as fh:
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
