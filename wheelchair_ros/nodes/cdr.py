"""Serialized (CDR) marker and kinematics messages <-> numpy, without Python message objects.

At 1 kHz a node spends more time creating and serializing 18 ``geometry_msgs/Point`` objects
per message than filtering. These classes read and write the little-endian CDR (XCDR1, the
``00 01 00 00`` encapsulation rclpy uses) of MarkerFrame, SagittalFrame, JointState and
SegmentEnergies directly. On a stream the labels, frame_id and array lengths repeat, so:

* a reader parses the first message in full and remembers where its numbers are
  (:class:`_Layout`); a later message whose other bytes are equal is read with
  ``numpy.frombuffer`` at those offsets, anything else is parsed in full again;
* a writer builds one message per type, frame_id, label set and length (:class:`_Template`)
  and afterwards only copies the stamp and the numbers into it.

The layouts follow ``msg_schemas/msg/*.msg`` and ``sensor_msgs/JointState``; the tests check
both directions against ``rclpy.serialization``. Malformed bytes raise :class:`CdrError`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """Bytes that are not a well-formed little-endian CDR message of the expected type."""


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) & ~(n - 1)


class _Reader:
    """Walks a CDR buffer; numeric reads given a ``slot`` name record where their values are, so
    the message's fixed parts (strings, counts, padding) can be told apart (:class:`_Layout`)."""

    def __init__(self, data: bytes) -> None:
        if data[:4] != ENCAPSULATION:
            raise CdrError(f"not little-endian CDR (encapsulation {bytes(data[:4]).hex()})")
        self.buf = memoryview(data)[4:]
        self.pos = 0
        self.slots: dict[str, tuple[int, str, int]] = {}   # name -> (offset in data, dtype, count)

    def u32(self) -> int:
        self.pos = _align(self.pos, 4)
        if self.pos + 4 > len(self.buf):
            raise CdrError("message ends inside a length or count")
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return v

    def skip_string(self) -> None:
        n = self.u32()
        self.pos += n
        if self.pos > len(self.buf):
            raise CdrError("message ends inside a string")

    def strings(self) -> tuple[int, int, int]:
        """Skip a string sequence; returns (count, start, end) of its bytes."""
        start = _align(self.pos, 4)
        count = self.u32()
        for _ in range(count):
            self.skip_string()
        return count, start, self.pos

    def f64(self, count: int, slot: str | None = None, dtype: str = "<f8") -> np.ndarray:
        if count == 0:                      # an empty sequence has no alignment padding
            if slot:
                self.slots[slot] = (4 + self.pos, dtype, 0)
            return np.empty(0, dtype)
        self.pos = _align(self.pos, 8)
        end = self.pos + 8 * count
        if end > len(self.buf):
            raise CdrError("message ends inside a float64 array")
        out = np.frombuffer(self.buf[self.pos:end], dtype=dtype)
        if slot:
            self.slots[slot] = (4 + self.pos, dtype, count)
        self.pos = end
        return out

    def f64_seq(self, slot: str | None = None) -> np.ndarray:
        return self.f64(self.u32(), slot)

    def bool_seq(self, slot: str | None = None) -> np.ndarray:
        n = self.u32()
        end = self.pos + n
        if end > len(self.buf):
            raise CdrError("message ends inside a bool array")
        if slot:
            self.slots[slot] = (4 + self.pos, "u1", n)
        out = np.frombuffer(self.buf[self.pos:end], dtype=np.uint8).astype(bool)
        self.pos = end
        return out


class _Layout:
    """Where the numbers are in one message of a stream whose strings and array lengths repeat.

    Built from a fully parsed message: every byte outside the stamp and the recorded slots is
    fixed (labels, frame_id, counts, padding). A later message of the same length whose fixed
    bytes are equal has its numbers at the same offsets, so it is read with ``numpy.frombuffer``
    alone; anything else is parsed in full again.
    """

    def __init__(self, data: bytes, header_end: int, slots: dict[str, tuple[int, str, int]]) -> None:
        self.size = len(data)
        self.header_end = header_end
        self.slots = slots
        variable = sorted([(4, 12)] + [(off, off + np.dtype(dt).itemsize * n) for off, dt, n in slots.values()])
        fixed, pos = [], 0
        for a, b in variable:
            if a > pos:
                fixed.append((pos, a, bytes(data[pos:a])))
            pos = max(pos, b)
        fixed.append((pos, self.size, bytes(data[pos:])))
        self.fixed = tuple(f for f in fixed if f[1] > f[0])

    def matches(self, data: bytes) -> bool:
        return len(data) == self.size and all(data[a:b] == v for a, b, v in self.fixed)

    def read(self, data: bytes, name: str) -> np.ndarray:
        off, dt, n = self.slots[name]
        return np.frombuffer(data, dtype=dt, count=n, offset=off)


def _decode_strings(raw: bytes) -> tuple[str, ...]:
    """The strings of an encoded ``string[]`` (starting at an offset aligned to 4)."""
    count, = _U32.unpack_from(raw, 0)
    pos, out = 4, []
    for _ in range(count):
        pos = _align(pos, 4)
        n, = _U32.unpack_from(raw, pos)
        out.append(bytes(raw[pos + 4:pos + 3 + n]).decode())
        pos += 4 + n
    return tuple(out)


def _encode_strings(names: tuple[str, ...], start: int) -> bytes:
    """``string[]`` encoded for a stream position ``start`` (which must be aligned to 4)."""
    out = bytearray(_U32.pack(len(names)))
    for name in names:
        pad = _align(start + len(out), 4) - (start + len(out))
        b = name.encode() + b"\x00"
        out += b"\x00" * pad + _U32.pack(len(b)) + b
    return bytes(out)


def header_bytes(stamp_ns: int, frame_id: str) -> bytes:
    """A serialized std_msgs/Header (stamp, frame_id) as the writers take it."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    name = frame_id.encode() + b"\x00"
    return _STAMP.pack(sec, nsec) + _U32.pack(len(name)) + name


def header_fields(header: bytes) -> tuple[int, str]:
    """(stamp ns, frame_id) of a header kept by the readers below."""
    sec, nsec, n = struct.unpack_from("<iII", header, 0)
    return sec * 1_000_000_000 + nsec, bytes(header[12:11 + n]).decode()


def stamp_and_frame_number(data: bytes) -> tuple[int, int]:
    """(stamp ns, frame_number) of a serialized message that starts with a Header and a uint64
    frame_number (MarkerFrame, SagittalFrame, SegmentEnergies)."""
    r = _Reader(data)
    sec, nsec = struct.unpack_from("<iI", r.buf, 0)
    r.pos = 8
    r.skip_string()
    return sec * 1_000_000_000 + nsec, int(r.f64(1).view("<u8")[0])


@dataclass
class RawMarkerFrame:
    """A parsed MarkerFrame: the header's bytes are kept to be copied into derived messages."""

    header: bytes            # stamp + frame_id, exactly as serialized (starts at offset 0)
    stamp_ns: int
    frame_number: int
    names: tuple[str, ...]
    positions: np.ndarray    # (n_positions, 3), read-only view
    valid: np.ndarray        # (n_valid,)


def _read_header_and_frame_number(r: "_Reader") -> tuple[int, int, bytes, int]:
    """The std_msgs/Header (stamp and its raw bytes) and the uint64 frame_number that open
    MarkerFrame and SagittalFrame."""
    try:
        sec, nsec = struct.unpack_from("<iI", r.buf, 0)
    except struct.error:
        raise CdrError("message shorter than its header") from None
    r.pos = 8
    r.skip_string()
    header = bytes(r.buf[:r.pos])
    return sec, nsec, header, int(r.f64(1, "frame_number", "<u8")[0])


_STAMP = struct.Struct("<iI")


class _StreamReader:
    """Parses one message type; while the fixed bytes repeat (:class:`_Layout`), only reads numbers."""

    def __init__(self) -> None:
        self._layout: _Layout | None = None
        self._names: tuple[str, ...] = ()

    def read(self, data: bytes):
        lay = self._layout
        if lay is not None and lay.matches(data):
            sec, nsec = _STAMP.unpack_from(data, 4)
            return self._from_layout(data, lay, sec * 1_000_000_000 + nsec, bytes(data[4:lay.header_end]))
        r = _Reader(data)
        sec, nsec, header, number = _read_header_and_frame_number(r)
        self._names, out = self._parse(r, header, sec * 1_000_000_000 + nsec, number)
        self._layout = _Layout(data, 4 + len(header), r.slots)
        return out


class MarkerFrameReader(_StreamReader):
    """Parses serialized MarkerFrames (labels decoded once per distinct layout)."""

    def _parse(self, r: _Reader, header: bytes, stamp: int, number: int):
        _, start, end = r.strings()
        names = _decode_strings(bytes(r.buf[start:end]))
        positions = r.f64(3 * r.u32(), "positions").reshape(-1, 3)
        valid = r.bool_seq("valid")
        return names, RawMarkerFrame(header, stamp, number, names, positions, valid)

    def _from_layout(self, data: bytes, lay: _Layout, stamp: int, header: bytes) -> RawMarkerFrame:
        return RawMarkerFrame(header, stamp, int(lay.read(data, "frame_number")[0]), self._names,
                              lay.read(data, "positions").reshape(-1, 3), lay.read(data, "valid").astype(bool))


class _Writer:
    """Appends CDR fields; numeric fields given a ``slot`` name are remembered for :class:`_Template`."""

    def __init__(self, header: bytes) -> None:
        self.out = bytearray(ENCAPSULATION)
        self.out += header
        self.slots: dict[str, tuple[int, str, tuple[int, ...]]] = {}

    @property
    def pos(self) -> int:
        return len(self.out) - 4

    def pad(self, n: int) -> None:
        self.out += b"\x00" * (_align(self.pos, n) - self.pos)

    def f64(self, a, slot: str | None = None, dtype: str = "<f8") -> None:
        a = np.ascontiguousarray(a, dtype=dtype)
        if a.size:
            self.pad(8)
        if slot:
            self.slots[slot] = (len(self.out), dtype, a.shape)
        self.out += a.tobytes()

    def f64_seq(self, a: np.ndarray, slot: str | None = None) -> None:
        self.pad(4)
        self.out += _U32.pack(len(a))
        self.f64(a, slot)

    def bool_seq(self, a: np.ndarray, slot: str | None = None) -> None:
        self.pad(4)
        self.out += _U32.pack(len(a))
        if slot:
            self.slots[slot] = (len(self.out), "u1", (len(a),))
        self.out += np.asarray(a, dtype=np.uint8).tobytes()

    def strings(self, names: tuple[str, ...]) -> None:
        self.pad(4)
        self.out += _encode_strings(names, self.pos)


class _Template:
    """A serialized message of fixed strings and array lengths whose numbers are rewritten in
    place: one :class:`_Writer` pass builds it, then each message costs a few numpy copies."""

    def __init__(self, w: _Writer) -> None:
        self.buf = w.out
        self.views = {name: np.ndarray(shape, dtype, buffer=self.buf, offset=off)
                      for name, (off, dtype, shape) in w.slots.items()}

    def fill(self, stamp: bytes, values: dict) -> bytes:
        self.buf[4:12] = stamp
        views = self.views
        for name, v in values.items():
            views[name][...] = v
        return bytes(self.buf)


class MarkerWriter:
    """Serializes MarkerFrame, SagittalFrame, JointState and SegmentEnergies from numpy arrays.

    ``header`` is the serialized std_msgs/Header as the readers keep it (stamp, then frame_id).
    A template per message type, frame_id, label set and array length is built on first use.
    """

    def __init__(self) -> None:
        self._templates: dict[tuple, _Template] = {}

    def _fill(self, key: tuple, header: bytes, build, values: dict) -> bytes:
        t = self._templates.get(key)
        if t is None:
            w = _Writer(header)
            build(w)
            t = self._templates[key] = _Template(w)
        return t.fill(header[:8], values)

    def marker_frame(self, header: bytes, frame_number: int, names: tuple[str, ...], positions: np.ndarray,
                     valid: np.ndarray) -> bytes:
        n = len(positions)

        def build(w: _Writer) -> None:
            w.f64([frame_number], "frame_number", "<u8")
            w.strings(names)
            w.pad(4)
            w.out += _U32.pack(n)
            w.f64(np.zeros((n, 3)), "positions")
            w.bool_seq(np.zeros(len(valid)), "valid")

        return self._fill(("marker_frame", header[8:], names, n, len(valid)), header, build,
                          {"frame_number": frame_number, "positions": positions, "valid": valid})

    def sagittal_frame(self, header: bytes, frame_number: int, origin, normal, e_x, e_y, names: tuple[str, ...],
                       xy: np.ndarray, out_of_plane: np.ndarray, valid: np.ndarray) -> bytes:
        n = len(xy)

        def build(w: _Writer) -> None:
            w.f64([frame_number], "frame_number", "<u8")
            w.f64(np.zeros((4, 3)), "plane")
            w.strings(names)
            for slot in ("x", "y", "out_of_plane"):
                w.f64_seq(np.zeros(n), slot)
            w.bool_seq(np.zeros(len(valid)), "valid")

        return self._fill(("sagittal_frame", header[8:], names, n, len(valid)), header, build,
                          {"frame_number": frame_number, "plane": (origin, normal, e_x, e_y), "x": xy[:, 0],
                           "y": xy[:, 1], "out_of_plane": out_of_plane, "valid": valid})

    def joint_state(self, header: bytes, names: tuple[str, ...], position, velocity) -> bytes:
        """``sensor_msgs/JointState`` (no efforts)."""
        n = len(position)

        def build(w: _Writer) -> None:
            w.strings(names)
            w.f64_seq(np.zeros(n), "position")
            w.f64_seq(np.zeros(len(velocity)), "velocity")
            w.f64_seq(np.empty(0))

        return self._fill(("joint_state", header[8:], names, n, len(velocity)), header, build,
                          {"position": position, "velocity": velocity})

    def segment_energies(self, header: bytes, frame_number: int, names: tuple[str, ...], potential, translational,
                         rotational, valid, total: float) -> bytes:
        """``wheelchair_msgs/SegmentEnergies``."""
        n = len(potential)

        def build(w: _Writer) -> None:
            w.f64([frame_number], "frame_number", "<u8")
            w.strings(names)
            for slot in ("potential", "translational", "rotational"):
                w.f64_seq(np.zeros(n), slot)
            w.bool_seq(np.zeros(len(valid)), "valid")
            w.f64([total], "total")

        return self._fill(("segment_energies", header[8:], names, n, len(valid)), header, build,
                          {"frame_number": frame_number, "potential": potential, "translational": translational,
                           "rotational": rotational, "valid": valid, "total": total})


@dataclass
class RawSagittalFrame:
    header: bytes
    stamp_ns: int
    frame_number: int
    plane: np.ndarray        # (4, 3): origin, normal, x axis, y axis
    names: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    out_of_plane: np.ndarray
    valid: np.ndarray


class SagittalFrameReader(_StreamReader):
    """Parses serialized SagittalFrames (labels decoded once per distinct layout)."""

    def _parse(self, r: _Reader, header: bytes, stamp: int, number: int):
        plane = r.f64(12, "plane")
        _, start, end = r.strings()
        names = _decode_strings(bytes(r.buf[start:end]))
        x, y, oop = r.f64_seq("x"), r.f64_seq("y"), r.f64_seq("out_of_plane")
        valid = r.bool_seq("valid")
        return names, RawSagittalFrame(header, stamp, number, plane.reshape(4, 3), names, x, y, oop, valid)

    def _from_layout(self, data: bytes, lay: _Layout, stamp: int, header: bytes) -> RawSagittalFrame:
        plane = lay.read(data, "plane")
        return RawSagittalFrame(header, stamp, int(lay.read(data, "frame_number")[0]), plane.reshape(4, 3), self._names,
                                lay.read(data, "x"), lay.read(data, "y"), lay.read(data, "out_of_plane"),
                                lay.read(data, "valid").astype(bool))


_SENTINEL = 1.0e300     # point coordinates no real message carries: they mark where the points go
_SENTINEL_STAMP = (1_234_567_891, 987_654_321)


class PointListsWriter:
    """Serializes a message made of Python objects in which only the stamps and some lists of
    ``geometry_msgs/Point`` change from one message to the next (a MarkerArray stick figure).

    ``make(frame_id, stamp_ns, lists)`` builds the Python message from ``lists``, one (k, 3) array per
    point list. Per frame_id and list lengths it is called once with marker coordinates and a
    marker stamp and serialized by rclpy; the offsets of those markers give the template, and each
    later message only copies its stamp and points into it (:class:`_Template`).
    """

    def __init__(self, make) -> None:
        self.make = make
        self._templates: dict[tuple, tuple[bytearray, list[int], list[np.ndarray]]] = {}

    def _build(self, frame_id: str, lengths: tuple[int, ...]):
        from rclpy.serialization import serialize_message

        lists = [np.zeros((k, 3)) for k in lengths]
        for i, pts in enumerate(lists):
            if len(pts):
                pts[0] = (_SENTINEL * (1 + i), _SENTINEL * (1.25 + i), _SENTINEL * (1.5 + i))
        sec, nsec = _SENTINEL_STAMP
        buf = bytearray(serialize_message(self.make(frame_id, sec * 1_000_000_000 + nsec, lists)))
        stamp = _STAMP.pack(sec, nsec)
        stamps, pos = [], buf.find(stamp)
        while pos >= 0:
            stamps.append(pos)
            pos = buf.find(stamp, pos + 1)
        views = []
        for pts in lists:
            if not len(pts):
                views.append(np.empty((0, 3)))
                continue
            pos = buf.find(pts[0].astype("<f8").tobytes())
            if pos < 0 or buf.find(pts[0].astype("<f8").tobytes(), pos + 1) >= 0:
                raise CdrError("point list not found exactly once in the serialized template")
            views.append(np.ndarray((len(pts), 3), "<f8", buffer=buf, offset=pos))
        return buf, stamps, views

    def serialize(self, frame_id: str, stamp_ns: int, lists: list[np.ndarray]) -> bytes:
        key = (frame_id, tuple(len(p) for p in lists))
        t = self._templates.get(key)
        if t is None:
            t = self._templates[key] = self._build(frame_id, key[1])
        buf, stamps, views = t
        stamp = _STAMP.pack(*divmod(stamp_ns, 1_000_000_000))
        for pos in stamps:
            buf[pos:pos + 8] = stamp
        for view, pts in zip(views, lists):
            view[...] = pts
        return bytes(buf)


def capture_stamp_reader(message_class):
    """A function: serialized message of ``message_class`` -> the capture stamp it carries [ns].

    A message whose first field is a ``std_msgs/Header`` has it there; a ``MarkerArray`` in its
    first marker's header. Anything else (or bytes too short) gives 0: counted, but without a stamp.
    """
    fields = list(message_class.get_fields_and_field_types().values())
    first = fields[0] if fields else ""
    offset = 4 if first == "std_msgs/Header" else 8 if first == "sequence<visualization_msgs/Marker>" else None

    def stamp(data: bytes) -> int:
        if offset is None or len(data) < offset + 8 or (offset == 8 and not _U32.unpack_from(data, 4)[0]):
            return 0
        sec, nsec = _STAMP.unpack_from(data, offset)
        return sec * 1_000_000_000 + nsec

    return stamp
