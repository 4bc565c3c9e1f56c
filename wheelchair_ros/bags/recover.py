"""Recover a damaged MCAP file: rewrite every readable message into a valid, indexed file.

Two kinds of damage are repaired:

* a SIGKILLed writer leaves a file without summary and footer, ending mid-record;
* flipped bytes: a chunk whose CRC (``uncompressed_crc``) or compression does not check out is
  skipped, and so is a record whose framing is broken (the scan resumes at the next chunk, found
  from the summary's chunk indexes or by searching for a chunk header).

A file is *intact* only when its summary reads and every chunk checks out. The readable schemas,
channels and messages of a damaged file are written again with a new writer, which adds the index;
the number of messages lost comes from the summary's statistics, or without a summary from the
message indexes that follow each damaged chunk. The rewrite is offline: chunks close by size only,
never by clock, so a damaged file always recovers to the same bytes.

Input that is not MCAP (no magic, no header record) is refused. The output is written to a
temporary file beside it and renamed into place only when complete, so a failure (a full disk
included) leaves no partial file; an output that is the input itself is refused before anything
is written. For a rosbag2 directory every damaged file is recovered in place (the original kept
as ``<name>.truncated``) and ``metadata.yaml`` is rewritten from the files.
"""

from __future__ import annotations

import errno
import mmap
import os
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, MessageIndex, Schema
from mcap.stream_reader import MAGIC_SIZE, breakup_chunk
from mcap.writer import CompressionType, Writer

from wheelchair_ros.bags.reading import BagReadError, bag_files
from wheelchair_ros.bags.recording import METADATA, FileSummary, write_metadata

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEAD = 9  # opcode (1 byte) + record length (8 bytes)
CHUNK_FIXED = 28  # a chunk's start and end time, uncompressed size (8 bytes each) and CRC (4 bytes)
CHUNK_LIMIT = 4 << 30  # uncompressed bytes of one chunk, as the mcap reader's default record limit
# what the mcap records and the decompressors raise on damaged bytes (lz4.frame raises RuntimeError)
DAMAGE = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError, RuntimeError)
DISK_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)


@dataclass(frozen=True)
class RecoveryResult:
    """Outcome of recovering one file; ``status`` is "intact", "recovered" or "failed".

    ``lost``: messages known to be lost (``None``: some were lost, how many is not recorded)."""

    source: Path
    output: Path | None
    status: str
    message: str
    messages: int = 0
    lost: int | None = 0
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    qos: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "message", " ".join(self.message.split()))

    @property
    def success(self) -> bool:
        return self.status != "failed"

    def summary(self, name: str) -> FileSummary:
        return FileSummary(name, self.messages, self.start_ns, self.end_ns, dict(self.counts),
                           dict(self.types), dict(self.qos))


@dataclass
class _Scan:
    """What one pass over a file found: the messages read and the damage skipped."""

    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    qos: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    damage: list[str] = field(default_factory=list)
    lost_indexed: int = 0      # messages of damaged chunks, from their message indexes
    uncounted: bool = False    # damage whose messages no index counts (a skipped stretch of the file)
    complete: bool = False     # the data section ended with its DataEnd (or Footer) record

    def add(self, channel: Channel, schema: Schema | None, message: Message) -> None:
        if channel.topic not in self.counts:
            self.counts[channel.topic] = 0
            self.types[channel.topic] = schema.name if schema else ""
            self.qos[channel.topic] = channel.metadata.get("offered_qos_profiles", "")
        self.counts[channel.topic] += 1
        self.messages += 1
        t = message.log_time
        self.start_ns = t if self.messages == 1 else min(self.start_ns, t)
        self.end_ns = max(self.end_ns, t)


def check_mcap(path: Path) -> None:
    """BagReadError unless ``path`` starts like an MCAP file (magic, then a Header record)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(MAGIC_SIZE + RECORD_HEAD)
    except OSError as exc:
        raise BagReadError(path, f"cannot read: {exc.strerror}") from exc
    if not head:
        raise BagReadError(path, "empty file, not an MCAP file; nothing to recover")
    if head[:MAGIC_SIZE] != MAGIC:
        raise BagReadError(path, f"not an MCAP file (it starts with {head[:MAGIC_SIZE]!r}, not the MCAP magic); "
                                 f"nothing to recover")
    if len(head) < MAGIC_SIZE + RECORD_HEAD or head[MAGIC_SIZE] != Opcode.HEADER:
        raise BagReadError(path, "MCAP magic without a header record: no data to recover")


def _summary(path: Path):
    """The file's summary, or None when it has none or it cannot be read (a damaged file)."""
    with open(path, "rb") as fh:
        try:
            return make_reader(fh).get_summary()
        except (*DAMAGE, OSError):  # OSError: a file shorter than a footer cannot seek to one
            return None


def _chunk_records(chunk: Chunk) -> list:
    """The records of a chunk whose compression and CRC check out (else a DAMAGE exception)."""
    if chunk.uncompressed_size > CHUNK_LIMIT:
        raise McapError(f"chunk claims {chunk.uncompressed_size} uncompressed bytes")
    if chunk.compression == "zstd":
        declared = zstandard.get_frame_parameters(chunk.data).content_size  # 0: not written
        if declared and declared != chunk.uncompressed_size:
            raise McapError(f"zstd frame holds {declared} bytes, the chunk says {chunk.uncompressed_size}")
    return breakup_chunk(chunk, validate_crc=True)


def _find_chunk(mm: mmap.mmap, start: int, chunks: dict[int, int] | None) -> int | None:
    """Offset of the next chunk record at or after ``start``: from the chunk indexes when the summary
    reads, else the first well-framed zstd or lz4 chunk header found."""
    if chunks is not None:
        return min((o for o in chunks if o >= start), default=None)
    found = []
    for name in (b"zstd", b"lz4"):
        marker = struct.pack("<I", len(name)) + name
        at = RECORD_HEAD + CHUNK_FIXED  # where the compression name sits in a chunk record
        i = mm.find(marker, start + at)
        while i != -1:
            q = i - at
            opcode, length = struct.unpack_from("<BQ", mm, q)
            data_at = i + len(marker)
            if opcode == Opcode.CHUNK and data_at + 8 <= len(mm):
                (data_length,) = struct.unpack_from("<Q", mm, data_at)
                if length == CHUNK_FIXED + len(marker) + 8 + data_length and q + RECORD_HEAD + length <= len(mm):
                    found.append(q)
                    break
            i = mm.find(marker, i + 1)
    return min(found, default=None)


def _scan(path: Path, scan: _Scan, chunks: dict[int, int] | None,
          progress=None) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Every readable message of ``path`` in file order, with its channel and schema; the damage
    skipped goes into ``scan``. ``chunks``: offset -> record length of every chunk, from the chunk
    indexes of a readable summary (they frame a chunk whose own record header is damaged).
    ``progress(bytes read, file size)`` after each record."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        size, pos, after_bad_chunk = len(mm), MAGIC_SIZE, False
        while pos < size:
            try:
                if pos + RECORD_HEAD > size:
                    raise EOFError(f"the file ends inside a record header at byte {pos}")
                opcode, length = struct.unpack_from("<BQ", mm, pos)
                if chunks and pos in chunks and (opcode, length) != (Opcode.CHUNK, chunks[pos] - RECORD_HEAD):
                    scan.damage.append(f"chunk at byte {pos}: record header damaged, framed by the chunk index")
                    opcode, length = Opcode.CHUNK, chunks[pos] - RECORD_HEAD
                if pos + RECORD_HEAD + length > size:
                    raise EOFError(f"the record at byte {pos} declares {length} bytes, "
                                   f"{size - pos - RECORD_HEAD} are left in the file")
                stream = ReadDataStream(BytesIO(mm[pos + RECORD_HEAD:pos + RECORD_HEAD + length]))
                records: list = []
                if opcode == Opcode.CHUNK:
                    chunk = Chunk.read(stream)
                    try:
                        records = _chunk_records(chunk)
                    except DAMAGE as exc:
                        scan.damage.append(f"chunk at byte {pos} skipped ({type(exc).__name__}: {exc})")
                    after_bad_chunk = not records
                elif opcode == Opcode.MESSAGE_INDEX:
                    if after_bad_chunk:
                        scan.lost_indexed += len(MessageIndex.read(stream).records)
                elif opcode == Opcode.SCHEMA:
                    records = [Schema.read(stream)]
                elif opcode == Opcode.CHANNEL:
                    records = [Channel.read(stream)]
                elif opcode == Opcode.MESSAGE:
                    records = [Message.read(stream, length)]
                elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    scan.complete = True
                    return
                if opcode not in (Opcode.CHUNK, Opcode.MESSAGE_INDEX):
                    after_bad_chunk = False
                pos += RECORD_HEAD + length
                if progress is not None:
                    progress(pos, size)
            except DAMAGE as exc:
                nxt = _find_chunk(mm, pos + 1, chunks)
                if nxt is None:
                    scan.damage.append(f"{exc}" if isinstance(exc, EOFError)
                                       else f"unreadable record at byte {pos} ({type(exc).__name__}: {exc})")
                    return
                scan.damage.append(f"bytes {pos}..{nxt} skipped ({type(exc).__name__}: {exc})")
                scan.uncounted = True
                pos, after_bad_chunk = nxt, False
                continue
            for record in records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    ch = channels[record.channel_id]
                    scan.add(ch, schemas.get(ch.schema_id), record)
                    yield ch, schemas.get(ch.schema_id), record


def _write_messages(messages: Iterator[tuple[Channel, Schema | None, Message]], out) -> None:
    writer = Writer(out, chunk_size=1 << 20, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library="wheelchair_ros recover")
    new_schema: dict[int, int] = {0: 0}
    new_channel: dict[int, int] = {}
    for ch, schema, record in messages:
        if ch.schema_id not in new_schema:
            new_schema[ch.schema_id] = writer.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
        if ch.id not in new_channel:
            new_channel[ch.id] = writer.register_channel(ch.topic, ch.message_encoding, new_schema[ch.schema_id],
                                                         ch.metadata)
        writer.add_message(new_channel[ch.id], record.log_time, record.data, record.publish_time, record.sequence)
    writer.finish()


def _write_atomically(target: Path, messages: Iterator) -> None:
    """Write ``messages`` to a temporary file beside ``target``, then rename it to ``target``
    (on any failure the temporary file is removed and ``target`` is not touched). No fsync: the
    source is never changed (in place it is kept as ``.truncated``), so a crash cannot lose it."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".recovering")
    try:
        with os.fdopen(fd, "wb") as out:
            _write_messages(messages, out)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise


def _check_output(source: Path, output: Path) -> None:
    """BagReadError if ``output`` is a directory, in a missing directory, or the input itself."""
    if os.path.isdir(output):
        raise BagReadError(output, "is a directory: -o needs a file name")
    if not os.path.isdir(output.parent):
        raise BagReadError(output, f"directory {output.parent} does not exist")
    if os.path.exists(output) and os.path.samefile(source, output):
        raise BagReadError(output, f"is the input {source} itself (same file): recover never writes over its input")


def _why(exc: OSError) -> str:
    """'disk full (ENOSPC)', 'Permission denied (EACCES)', ...: an OSError in a few words."""
    name = errno.errorcode.get(exc.errno, str(exc.errno))
    return f"disk full ({name})" if exc.errno in DISK_FULL else f"{exc.strerror or exc} ({name})"


def _lost(scan: _Scan, summary) -> int | None:
    if summary is not None and summary.statistics is not None:
        return max(summary.statistics.message_count - scan.messages, 0)
    return None if scan.uncounted else scan.lost_indexed


def recover_file(source: str | Path, output: str | Path | None = None, *, progress=None) -> RecoveryResult:
    """Rewrite the readable messages of ``source`` into ``output`` (default ``<stem>.recovered.mcap``),
    or report it intact (nothing written). BagReadError for input that is not MCAP and for an output
    that is a directory, in a missing directory or the input itself; a full disk or an unwritable
    output gives a "failed" result (nothing written, the input untouched). ``progress(file, pass,
    bytes read, file size)`` follows the check and the rewrite ("checking", "recovering")."""
    source = Path(source)
    output = Path(output) if output else source.with_name(f"{source.stem}.recovered.mcap")
    _check_output(source, output)
    check_mcap(source)
    summary = _summary(source)
    chunks = {c.chunk_start_offset: c.chunk_length for c in summary.chunk_indexes} if summary else None
    def follow(what: str):
        return None if progress is None else lambda done, total: progress(source, what, done, total)

    probe = _Scan()
    for _ in _scan(source, probe, chunks, follow("checking")):
        pass
    counted = summary is not None and (summary.statistics is None
                                       or summary.statistics.message_count == probe.messages)
    if counted and probe.complete and not probe.damage:
        return _result(source, None, "intact", "a complete MCAP file, every chunk checks out; nothing to do",
                       probe, 0)
    lost = _lost(probe, summary)
    if probe.messages == 0 and lost != 0:
        return _result(source, None, "failed", f"no message could be read ({'; '.join(probe.damage)}); "
                                               f"nothing written", probe, lost)
    scan = _Scan()
    try:
        _write_atomically(output, _scan(source, scan, chunks, follow("recovering")))
    except OSError as exc:
        return _result(source, None, "failed", f"cannot write {output}: {_why(exc)}; nothing written, "
                                               f"{source} untouched", probe, lost)
    told = "" if lost == 0 else ", an unknown number lost" if lost is None else f", {lost} lost"
    return _result(source, output, "recovered",
                   f"{scan.messages} messages on {len(scan.counts)} topics recovered{told}"
                   + "".join(f"; {d}" for d in scan.damage), scan, lost)


def _result(source: Path, output: Path | None, status: str, message: str, scan: _Scan,
            lost: int | None) -> RecoveryResult:
    return RecoveryResult(source, output, status, message, scan.messages, lost, scan.counts, scan.types,
                          scan.qos, scan.start_ns, scan.end_ns)


def _kept_name(f: Path) -> Path:
    """``<name>.truncated`` (``.truncated.1``, ... when taken): where the damaged original is kept."""
    candidate, k = f.with_name(f.name + ".truncated"), 0
    while os.path.lexists(candidate):
        k += 1
        candidate = f.with_name(f"{f.name}.truncated.{k}")
    return candidate


def _recover_in_place(f: Path, progress=None) -> RecoveryResult:
    """Recover ``f`` of a bag directory in place (the original kept beside it), or report it intact."""
    try:
        r = recover_file(f, f.with_name(f".{f.name}.recovered"), progress=progress)
    except BagReadError as exc:
        return RecoveryResult(f, None, "failed", exc.reason)
    if r.status != "recovered":
        return r
    kept = _kept_name(f)
    os.replace(f, kept)
    os.replace(r.output, f)
    return RecoveryResult(f, f, r.status, f"{r.message} (the original kept as {kept.name})", r.messages,
                          r.lost, r.counts, r.types, r.qos, r.start_ns, r.end_ns)


def recover(path: str | Path, output: str | Path | None = None, *, progress=None) -> list[RecoveryResult]:
    """Recover an MCAP file (to ``output``) or every damaged file of a rosbag2 directory, in place.

    A directory's ``metadata.yaml`` is rewritten when every file is intact or recovered; else it is
    left as it was (a "failed" result for it says so). ``progress``: as :func:`recover_file`'s."""
    p = Path(path)
    if os.path.isfile(p):
        return [recover_file(p, output, progress=progress)]
    if not os.path.isdir(p):
        raise BagReadError(p, "no such file or directory")
    if output is not None:
        raise BagReadError(p, "-o is for a single MCAP file: the files of a bag directory are recovered in place")
    files = bag_files(p)
    results = [_recover_in_place(f, progress) for f in files]
    meta = p / METADATA
    if not all(r.success for r in results):
        return results + [RecoveryResult(meta, None, "failed", "left as it was: a file of the bag was not recovered")]
    try:
        write_metadata(p, [r.summary(f.name) for f, r in zip(files, results)])
    except OSError as exc:
        return results + [RecoveryResult(meta, None, "failed", f"cannot rewrite it: {_why(exc)}")]
    return results
