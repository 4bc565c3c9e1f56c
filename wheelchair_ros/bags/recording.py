"""A rosbag2 bag directory: split MCAP files plus rosbag2's ``metadata.yaml``.

Layout, as ``ros2 bag record -s mcap`` writes it::

    DIR/metadata.yaml
    DIR/DIR_0.mcap, DIR/DIR_1.mcap, ...

A new file starts when the current one exceeds ``split_size`` bytes or ``split_duration`` seconds.
``metadata.yaml`` is rewritten at every split and at close, so even after a kill the files it lists
are there (the last one may be truncated: see :mod:`wheelchair_ros.bags.recover`).

One writer per bag: a recording holds an exclusive ``flock`` on its directory (:class:`BagLock`),
which the kernel releases when the process ends, however it ends. A recording with
``continue_bag`` continues a bag whose writer died: it lists the files already there and writes
the next one (``DIR_1.mcap`` after ``DIR_0.mcap``). ``custom_data`` of ``metadata.yaml`` holds
``wheelchair_ros.recording``: ``recording`` while a writer is at it, ``closed`` after a clean close,
``disk full`` when the disk stopped it; only a bag left ``recording`` is continued.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import yaml

from wheelchair_ros.bags.definitions import interface_file, normalise
from wheelchair_ros.bags.writer import BagWriter, DiskFull

METADATA = "metadata.yaml"
ROSBAG2_VERSION = 9
STATE_KEY = "wheelchair_ros.recording"
RECORDING, CLOSED, DISK_FULL = "recording", "closed", "disk full"


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash rosidl generated for ``type_name`` ('' when not installed)."""
    f = interface_file(type_name, ".json")
    if f is not None:
        for entry in json.loads(f.read_text()).get("type_hashes", []):
            if entry.get("type_name") == normalise(type_name):
                return entry["hash_string"]
    return ""


@dataclass
class FileSummary:
    """What one MCAP file of a bag holds (for metadata.yaml)."""

    path: str
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    qos: dict[str, str] = field(default_factory=dict)


def write_metadata(directory: Path, files: list[FileSummary], *, state: str = "") -> Path:
    """Write rosbag2's ``metadata.yaml`` (version 9, storage mcap) for ``files`` in ``directory``;
    ``state`` (a recording's, e.g. :data:`RECORDING`) goes into ``custom_data``."""
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    qos: dict[str, str] = {}
    for f in files:
        for topic, n in f.counts.items():
            counts[topic] = counts.get(topic, 0) + n
        types.update(f.types)
        qos.update({t: q for t, q in f.qos.items() if q or t not in qos})
    used = [f for f in files if f.message_count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.end_ns for f in used), default=0)
    info = {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t, "type": types[t], "serialization_format": "cdr",
                                "offered_qos_profiles": yaml.safe_load(qos.get(t) or "[]") or [],
                                "type_description_hash": type_hash(types[t])},
             "message_count": counts[t]}
            for t in sorted(types)],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                   "duration": {"nanoseconds": f.end_ns - f.start_ns}, "message_count": f.message_count}
                  for f in files],
        "custom_data": {STATE_KEY: state} if state else None,
        "ros_distro": "kilted",
    }
    path = directory / METADATA
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    tmp.replace(path)
    return path


def summary_of(writer: BagWriter, relative_path: str) -> FileSummary:
    return FileSummary(path=relative_path, message_count=writer.message_count,
                       start_ns=writer.first_time_ns or 0, end_ns=writer.last_time_ns or 0,
                       counts=dict(writer.counts), types=dict(writer.types), qos=dict(writer.qos))


def fresh_name(path: str | Path) -> Path:
    """``path`` if it does not exist or is an empty directory, else ``path_1``, ``path_2``, ..."""
    base = Path(path)
    candidate, k = base, 0
    while candidate.exists() and (not candidate.is_dir() or any(candidate.iterdir())):
        k += 1
        candidate = base.with_name(f"{base.name}_{k}")
    return candidate


def fresh_directory(path: str | Path) -> Path:
    """:func:`fresh_name` of ``path``, created (never overwrite)."""
    candidate = fresh_name(path)
    candidate.mkdir(parents=True, exist_ok=True)
    return candidate


class BagLock:
    """An exclusive ``flock`` on a bag directory: the one recording that writes it."""

    def __init__(self, fd: int, directory: Path):
        self.fd, self.directory = fd, directory

    @classmethod
    def take(cls, directory: str | Path) -> BagLock | None:
        """The lock, or None while another process holds it (never blocks)."""
        directory = Path(directory)
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        return cls(fd, directory)

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def recording_state(directory: str | Path) -> str:
    """The ``wheelchair_ros.recording`` state of a bag directory ('' when it has none)."""
    try:
        info = yaml.safe_load((Path(directory) / METADATA).read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return ""
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return str(custom.get(STATE_KEY, "")) if isinstance(custom, dict) else ""


def _files_so_far(directory: Path) -> list[FileSummary]:
    """The files a previous writer of ``directory`` left: as its ``metadata.yaml`` lists them (its
    topic totals carried by the first), then any ``DIR_<k>.mcap`` it did not list yet."""
    try:
        info = yaml.safe_load((directory / METADATA).read_text())["rosbag2_bagfile_information"]
        entries = [e for e in info.get("files") or [] if isinstance(e, dict) and "/" not in str(e.get("path", "/"))]
        topics = info.get("topics_with_message_count") or []
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        entries, topics = [], []
    files = [FileSummary(str(e["path"]), int(e.get("message_count") or 0),
                         int((e.get("starting_time") or {}).get("nanoseconds_since_epoch") or 0))
             for e in entries]
    for f, e in zip(files, entries):
        f.end_ns = f.start_ns + int((e.get("duration") or {}).get("nanoseconds") or 0)
    if files:
        for t in topics:
            meta = t.get("topic_metadata") or {}
            if meta.get("name") and meta.get("type"):
                files[0].counts[meta["name"]] = int(t.get("message_count") or 0)
                files[0].types[meta["name"]] = meta["type"]
                files[0].qos[meta["name"]] = yaml.safe_dump(meta.get("offered_qos_profiles") or [])
    listed = {f.path for f in files}
    files += [FileSummary(p.name) for p in sorted(directory.glob("*.mcap"), key=lambda p: _index(directory, p.name))
              if p.name not in listed and _index(directory, p.name) >= 0]
    return files


def _index(directory: Path, name: str) -> int:
    """k of ``DIR_<k>.mcap`` (-1 for another name)."""
    m = re.fullmatch(re.escape(directory.name) + r"_(\d+)\.mcap", name)
    return int(m.group(1)) if m else -1


class Recording:
    """Writes serialized messages into a rosbag2 directory, splitting files by size or duration.

    ``split_size`` in bytes and ``split_duration`` in seconds (0: no split by that criterion).
    ``continue_bag``: ``directory`` is a bag whose writer died; write its next file (``lock``: the
    :class:`BagLock` already taken on it). A full disk raises :class:`DiskFull` from
    :meth:`write`/:meth:`tick` after the recording is closed (``fault`` holds it).
    """

    def __init__(self, directory: str | Path, *, split_size: int = 0, split_duration: float = 0.0,
                 flush_interval: float = 0.5, chunk_size: int = 256 * 1024, continue_bag: bool = False,
                 lock: BagLock | None = None):
        if continue_bag:
            self.directory = Path(directory)
            self.directory.mkdir(parents=True, exist_ok=True)
        else:
            self.directory = fresh_directory(directory)
        self._lock = lock or BagLock.take(self.directory)
        if self._lock is None:
            raise RuntimeError(f"{self.directory}: another recorder is writing this bag")
        self.fault: DiskFull | None = None
        self.split_size = split_size
        self.split_duration = split_duration
        self.flush_interval = flush_interval
        self.chunk_size = chunk_size
        self._topics: dict[str, tuple[str, str]] = {}
        self._done: list[FileSummary] = _files_so_far(self.directory) if continue_bag else []
        self.continued_from = [f.path for f in self._done]
        self._next = 1 + max((_index(self.directory, f.path) for f in self._done), default=-1)
        self._writer: BagWriter | None = None
        self._opened_at = 0.0
        self._guarded(self._open_next)

    @property
    def files(self) -> list[Path]:
        return [self.directory / f.path for f in self._done] + ([self._writer.path] if self._writer else [])

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self._done) + (self._writer.message_count if self._writer else 0)

    def _relative(self, index: int) -> str:
        return f"{self.directory.name}_{index}.mcap"

    def _guarded(self, step, *args, **kwargs) -> None:
        """Run ``step``; on a full disk close the recording (state ``disk full``) and raise."""
        try:
            step(*args, **kwargs)
        except DiskFull as fault:
            self.fault = fault
            w, self._writer = self._writer, None
            if w is not None and w.path.exists():
                self._done.append(summary_of(w, w.path.name))
            try:
                write_metadata(self.directory, self._done, state=DISK_FULL)
            except OSError:
                pass                 # the previous metadata.yaml stays, listing every file
            self._lock.release()
            raise

    def _open_next(self) -> None:
        name = self._relative(self._next)
        self._next += 1
        self._writer = BagWriter(self.directory / name, flush_interval=self.flush_interval,
                                 chunk_size=self.chunk_size)
        for topic, (type_name, qos) in self._topics.items():
            self._writer.add_topic(topic, type_name, qos)
        self._opened_at = time.monotonic()
        write_metadata(self.directory, self._summaries(), state=RECORDING)

    def _summaries(self) -> list[FileSummary]:
        current = [summary_of(self._writer, self._writer.path.name)] if self._writer else []
        return self._done + current

    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: str = "") -> None:
        """Register a topic (its definition goes into every file from now on)."""
        if topic in self._topics:
            return
        self._topics[topic] = (normalise(type_name), offered_qos_profiles)
        if self._writer is not None:
            self._writer.add_topic(topic, type_name, offered_qos_profiles)
            self._guarded(write_metadata, self.directory, self._summaries(), state=RECORDING)

    @property
    def topics(self) -> list[str]:
        return list(self._topics)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        if self._writer is not None:
            self._guarded(self._write, topic, data, log_time_ns, publish_time_ns)

    def _write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None) -> None:
        self._writer.write(topic, data, log_time_ns, publish_time_ns)
        self.maybe_split()

    def maybe_split(self) -> None:
        """Start the next file when the current one is over its size or duration limit."""
        w = self._writer
        if not w.message_count:
            return
        too_big = self.split_size and w.size >= self.split_size
        too_long = self.split_duration and time.monotonic() - self._opened_at >= self.split_duration
        if too_big or too_long:
            w.close()
            self._done.append(summary_of(w, w.path.name))
            self._writer = None
            self._open_next()

    def tick(self) -> None:
        """Call periodically: flushes when due and splits by duration even while idle."""
        if self._writer is not None:
            self._guarded(self._tick)

    def _tick(self) -> None:
        self._writer.flush_if_due()
        self.maybe_split()

    def close(self, *, final: bool = True) -> Path:
        """Finish the open file and write the final metadata.yaml; returns the directory.
        ``final=False``: the state stays ``recording``, so a standby continues the bag."""
        if self._writer is not None:
            self._guarded(self._writer.close)
            if self._writer.message_count or not self._done:
                self._done.append(summary_of(self._writer, self._writer.path.name))
            else:
                self._writer.path.unlink()  # an empty file opened by the last split
            self._writer = None
            self._guarded(write_metadata, self.directory, self._done, state=CLOSED if final else RECORDING)
            self._lock.release()
        return self.directory
