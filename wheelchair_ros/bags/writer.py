"""Write serialized (CDR) ROS 2 messages to a rosbag2-compatible MCAP file.

The file uses the ``ros2`` profile, ``ros2msg`` schemas with the complete message definition and
``cdr`` message encoding, so the mcap tools, mcap-ros2-support, rosbags, Foxglove and ``ros2 bag``
read it. Chunks are zstd-compressed and close by one of two rules:

* live (``flush_interval`` in seconds, the recorder): the open chunk is closed and the file flushed at
  least that often, which bounds what a killed process loses (ROS2_PIP.md, section 5);
* offline (``flush_interval=None``: sample bags, recovered files, test fixtures): chunks close only when
  they reach ``chunk_size`` and at ``close()``, never by clock, so the same messages give the same
  bytes however long the writing takes (nothing else in the file depends on the clock either).

A full disk never leaves a broken file (live writing): after every flush the file keeps disk
blocks reserved past its end (``fallocate`` with ``FALLOC_FL_KEEP_SIZE``: the file's size and
bytes are unchanged, readers see nothing) and must stay under ``RLIMIT_FSIZE`` with them. When
that reservation fails (ENOSPC, EDQUOT, or the size limit: EFBIG) the file is finished at once
into the space it still holds, with every message written so far, and :class:`DiskFull` is raised.
Closing gives the blocks still reserved back. Should a write fail mid-chunk after all, the file is cut back to its
last complete flush (``wheelchair-ros bag recover`` then restores its index).
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

from wheelchair_ros.bags.definitions import complete_definition, normalise


DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
RESERVE_BASE = 1 << 20      # [bytes] kept allocated past the end of a live file: chunks written between
RESERVE_PER_CHUNK = 256     # two flushes, then the summary (its chunk index grows by ~200 bytes a chunk)
FALLOC_FL_KEEP_SIZE = 1     # linux/falloc.h
_libc = ctypes.CDLL(None, use_errno=True)


def reserve_blocks(fd: int, offset: int, length: int) -> None:
    """Reserve disk blocks for ``[offset, offset + length)`` without changing the file (Linux
    ``fallocate`` KEEP_SIZE; nothing where the file system cannot). OSError ENOSPC/EDQUOT when the
    disk is full, EFBIG when the range passes ``RLIMIT_FSIZE`` (which KEEP_SIZE does not check)."""
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and offset + length > limit:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))
    fallocate = getattr(_libc, "fallocate", None)
    if fallocate is None:
        return
    if fallocate(ctypes.c_int(fd), ctypes.c_int(FALLOC_FL_KEEP_SIZE), ctypes.c_longlong(offset),
                 ctypes.c_longlong(length)) != 0:
        err = ctypes.get_errno()
        if err not in (errno.EOPNOTSUPP, errno.ENOSYS):
            raise OSError(err, os.strerror(err))


class DiskFull(RuntimeError):
    """The disk (or the file size limit) is full: the file was closed with the messages it holds.

    ``finished``: the file is a complete MCAP; if False it ends at its last flush without its
    index (``bag recover`` on a disk with space restores it)."""

    def __init__(self, path: Path, error: OSError, messages: int, finished: bool):
        self.path, self.error, self.messages, self.finished = path, error, messages, finished
        tail = (f"the file is closed with the {messages} messages written before"
                if finished else f"the file ends at its last flush ({messages} messages) without its index: "
                                 f"run `wheelchair-ros bag recover` on it where there is space")
        super().__init__(f"disk full: cannot write {path} ({error.strerror}); {tail}")


class _FileStream:
    """The file an MCAP writer writes into: unbuffered (``os.write`` until all is written), so
    ``pos`` is exactly what reached the file."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.pos = 0
        self.closed = False

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]
            self.pos += n
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if not self.closed:
            os.close(self.fd)
            self.closed = True


@dataclass(frozen=True)
class _Flushed:
    """What the file held at its last complete flush."""

    pos: int = 0
    message_count: int = 0
    counts: dict = field(default_factory=dict)
    first_time_ns: int | None = None
    last_time_ns: int | None = None


class BagWriter:
    """An MCAP file being written; use as a context manager or call ``close()``.

    ``flush_interval``: seconds between clock flushes (live), or ``None`` for offline writing, where
    chunks close by ``chunk_size`` (bytes, uncompressed) only.
    """

    def __init__(self, path: str | Path, *, flush_interval: float | None = 0.5, chunk_size: int = 1 << 20):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _FileStream(self.path)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self.flush_interval = flush_interval
        self._chunks = 0
        self._flushed = _Flushed()
        try:
            self._writer.start(profile="ros2", library="wheelchair_ros")
            self._reserve()
        except OSError as exc:
            self._file.close()
            self.path.unlink()
            if exc.errno in DISK_FULL_ERRNOS:
                raise DiskFull(self.path, exc, 0, finished=False) from exc
            raise
        self._flushed = _Flushed(self._file.pos)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._last_flush = time.monotonic()
        self.message_count = 0
        self.counts: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.qos: dict[str, str] = {}
        self.first_time_ns: int | None = None
        self.last_time_ns: int | None = None

    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: str = "") -> None:
        """Register ``topic`` of ``type_name`` (``pkg/msg/Name``) with its QoS as rosbag2 writes it (YAML)."""
        type_name = normalise(type_name)
        if topic in self._channels:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=complete_definition(type_name).encode())
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": offered_qos_profiles})
        self._sequence[topic] = 0
        self.counts[topic] = 0
        self.types[topic] = type_name
        self.qos[topic] = offered_qos_profiles

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized message of a registered topic (:class:`DiskFull` when the disk is)."""
        try:
            self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns, data=data,
                                     publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                     sequence=self._sequence[topic])
        except OSError as exc:
            self._failed(exc)
        self._sequence[topic] += 1
        self.counts[topic] += 1
        self.message_count += 1
        if self.first_time_ns is None or log_time_ns < self.first_time_ns:
            self.first_time_ns = log_time_ns
        if self.last_time_ns is None or log_time_ns > self.last_time_ns:
            self.last_time_ns = log_time_ns
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Live: flush when ``flush_interval`` has passed since the last flush (call it from a timer too).
        Offline (``flush_interval=None``): never."""
        if self.flush_interval is not None and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and push it to the file; live, keep the reserve allocated past it."""
        if self._file.closed:
            return
        try:
            self._writer.flush()
        except OSError as exc:
            self._failed(exc)
        if self._file.pos != self._flushed.pos:
            self._chunks += 1
        self._flushed = _Flushed(self._file.pos, self.message_count, dict(self.counts),
                                 self.first_time_ns, self.last_time_ns)
        self._last_flush = time.monotonic()
        try:
            self._reserve()
        except OSError as exc:
            if exc.errno not in DISK_FULL_ERRNOS:
                raise
            self.close()             # into the reserve of the last flush: a complete file
            raise DiskFull(self.path, exc, self.message_count, finished=True) from exc

    def _reserve(self) -> None:
        if self.flush_interval is not None:
            reserve_blocks(self._file.fd, self._file.pos, RESERVE_BASE + RESERVE_PER_CHUNK * self._chunks)

    def _failed(self, exc: OSError):
        """A write failed: on a full disk cut the file back to its last flush and raise :class:`DiskFull`."""
        if exc.errno not in DISK_FULL_ERRNOS:
            raise exc
        done = self._flushed
        os.ftruncate(self._file.fd, done.pos)
        self._file.close()
        self.message_count, self.counts = done.message_count, dict(done.counts)
        self.first_time_ns, self.last_time_ns = done.first_time_ns, done.last_time_ns
        raise DiskFull(self.path, exc, done.message_count, finished=False) from exc

    @property
    def size(self) -> int:
        """Bytes in the file so far (after the last flush)."""
        return self._file.tell() if not self._file.closed else self.path.stat().st_size

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def close(self) -> None:
        """Finish the file (summary and index); the reserve past its end is given back."""
        if self._file.closed:
            return
        try:
            self._writer.finish()
        except OSError as exc:
            self._failed(exc)
        os.ftruncate(self._file.fd, self._file.pos)
        self._file.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
