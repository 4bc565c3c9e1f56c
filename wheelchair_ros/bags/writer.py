"""Write serialized (CDR) ROS 2 messages to a rosbag2-compatible MCAP file.

The file uses the ``ros2`` profile, ``ros2msg`` schemas with the complete message definition and
``cdr`` message encoding, so the mcap tools, mcap-ros2-support, rosbags, Foxglove and ``ros2 bag``
read it. Chunks are zstd-compressed and close by one of two rules:

* live (``flush_interval`` in seconds, the recorder): the open chunk is closed and the file flushed at
  least that often, which bounds what a killed process loses (ROS2_PIP.md, section 5);
* offline (``flush_interval=None``: sample bags, recovered files, test fixtures): chunks close only when
  they reach ``chunk_size`` and at ``close()``, never by clock, so the same messages give the same
  bytes however long the writing takes (nothing else in the file depends on the clock either).
"""

from __future__ import annotations

import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from wheelchair_ros.bags.definitions import complete_definition, normalise


class BagWriter:
    """An MCAP file being written; use as a context manager or call ``close()``.

    ``flush_interval``: seconds between clock flushes (live), or ``None`` for offline writing, where
    chunks close by ``chunk_size`` (bytes, uncompressed) only.
    """

    def __init__(self, path: str | Path, *, flush_interval: float | None = 0.5, chunk_size: int = 1 << 20):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="wheelchair_ros")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.flush_interval = flush_interval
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
        """Append one serialized message of a registered topic."""
        self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence=self._sequence[topic])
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
        """Close the open chunk and push it to the file."""
        if self._file.closed:
            return
        self._writer.flush()
        self._file.flush()
        self._last_flush = time.monotonic()

    @property
    def size(self) -> int:
        """Bytes in the file so far (after the last flush)."""
        return self._file.tell() if not self._file.closed else self.path.stat().st_size

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def close(self) -> None:
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
