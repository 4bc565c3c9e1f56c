"""Recover what a killed recorder left: rewrite a truncated MCAP file into a valid, indexed one.

A SIGKILLed writer leaves a file without summary and footer, possibly ending mid-record. The
mcap ``StreamReader`` yields every complete record (it unpacks complete chunks) up to the damage;
those schemas, channels and messages are written again with a new writer, which adds the index.
The rewrite is offline: chunks close by size only, never by clock, so a damaged file always recovers
to the same bytes.
For a rosbag2 directory every damaged file is recovered in place (the original kept as
``<name>.truncated``) and ``metadata.yaml`` is rewritten from the files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from wheelchair_ros.bags.reading import BagReadError, bag_files
from wheelchair_ros.bags.recording import FileSummary, write_metadata


@dataclass
class RecoveryResult:
    """Outcome of recovering one file; ``status`` is "intact", "recovered" or "failed"."""

    source: Path
    output: Path | None
    status: str
    message: str
    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    qos: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0


def is_intact(path: str | Path) -> bool:
    """True when the file has a readable summary (a cleanly closed MCAP)."""
    try:
        with open(path, "rb") as fh:
            return make_reader(fh).get_summary() is not None
    except Exception:  # damaged files raise McapError, struct.error, EOFError, ...
        return False


def recover_file(source: str | Path, output: str | Path | None = None) -> RecoveryResult:
    """Rewrite the complete records of ``source`` into ``output`` (default ``<stem>.recovered.mcap``)."""
    source = Path(source)
    output = Path(output) if output else source.with_name(f"{source.stem}.recovered.mcap")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    result = RecoveryResult(source, output, "recovered", "")
    damage = ""
    with open(source, "rb") as fh, open(output, "wb") as out:
        writer = Writer(out, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="wheelchair_ros recover")
        new_schema: dict[int, int] = {}
        new_channel: dict[int, int] = {}
        try:
            for record in StreamReader(fh, emit_chunks=False, record_size_limit=None).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    ch = channels[record.channel_id]
                    if ch.schema_id not in new_schema:
                        s = schemas[ch.schema_id]
                        new_schema[ch.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
                    if ch.id not in new_channel:
                        new_channel[ch.id] = writer.register_channel(ch.topic, ch.message_encoding,
                                                                     new_schema[ch.schema_id], ch.metadata)
                        result.counts[ch.topic] = 0
                        result.types[ch.topic] = schemas[ch.schema_id].name
                        result.qos[ch.topic] = ch.metadata.get("offered_qos_profiles", "")
                    writer.add_message(new_channel[ch.id], record.log_time, record.data, record.publish_time,
                                       record.sequence)
                    result.counts[ch.topic] += 1
                    result.messages += 1
                    t = record.log_time
                    result.start_ns = t if result.messages == 1 else min(result.start_ns, t)
                    result.end_ns = max(result.end_ns, t)
        except Exception as exc:  # the stream ends mid-record: keep everything before it
            damage = f"{type(exc).__name__}: {exc}"
        writer.finish()
    result.message = (f"{result.messages} messages on {len(result.counts)} topics recovered"
                      + (f"; the file ended inside a record ({damage})" if damage else ""))
    return result


def recover(path: str | Path, output: str | Path | None = None) -> list[RecoveryResult]:
    """Recover an MCAP file (to ``output``) or every damaged file of a rosbag2 directory, in place."""
    p = Path(path)
    if p.is_file():
        if is_intact(p):
            return [RecoveryResult(p, None, "intact", f"{p} is a complete MCAP file; nothing to do")]
        return [recover_file(p, output)]
    if not p.is_dir():
        raise BagReadError(p, "no such file or directory")
    results, summaries = [], []
    for f in bag_files(p):
        if is_intact(f):
            r = RecoveryResult(f, f, "intact", f"{f.name} is complete")
            with open(f, "rb") as fh:
                s = make_reader(fh).get_summary()
            for cid, ch in s.channels.items():
                r.counts[ch.topic] = s.statistics.channel_message_counts.get(cid, 0)
                r.types[ch.topic] = s.schemas[ch.schema_id].name
                r.qos[ch.topic] = ch.metadata.get("offered_qos_profiles", "")
            r.messages, r.start_ns, r.end_ns = (s.statistics.message_count, s.statistics.message_start_time,
                                                s.statistics.message_end_time)
        else:
            tmp = f.with_name(f.name + ".recovering")
            r = recover_file(f, tmp)
            f.replace(f.with_name(f.name + ".truncated"))
            tmp.replace(f)
            r.output = f
        results.append(r)
        summaries.append(FileSummary(f.name, r.messages, r.start_ns, r.end_ns, r.counts, r.types, r.qos))
    write_metadata(p, summaries)
    return results
