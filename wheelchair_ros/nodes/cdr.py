"""Serialized (CDR) MarkerFrame and SagittalFrame <-> numpy, without building Python message objects.

At 1 kHz a node spends more time creating and serializing 18 ``geometry_msgs/Point`` objects
per message than filtering. These functions read and write the little-endian CDR (XCDR1, the
``00 01 00 00`` encapsulation rclpy uses) of the two marker messages directly: positions and
coordinate arrays go through ``numpy.frombuffer``/``tobytes``, the label list is parsed and
encoded once per distinct label set. The layouts follow ``msg_schemas/msg/MarkerFrame.msg`` and
``SagittalFrame.msg``; the tests check both directions against ``rclpy.serialization``.
Malformed bytes raise :class:`CdrError`.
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
    def __init__(self, data: bytes) -> None:
        if data[:4] != ENCAPSULATION:
            raise CdrError(f"not little-endian CDR (encapsulation {bytes(data[:4]).hex()})")
        self.buf = memoryview(data)[4:]
        self.pos = 0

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

    def f64(self, count: int) -> np.ndarray:
        if count == 0:                      # an empty sequence has no alignment padding
            return np.empty(0)
        self.pos = _align(self.pos, 8)
        end = self.pos + 8 * count
        if end > len(self.buf):
            raise CdrError("message ends inside a float64 array")
        out = np.frombuffer(self.buf[self.pos:end], dtype="<f8")
        self.pos = end
        return out

    def f64_seq(self) -> np.ndarray:
        return self.f64(self.u32())

    def bool_seq(self) -> np.ndarray:
        n = self.u32()
        end = self.pos + n
        if end > len(self.buf):
            raise CdrError("message ends inside a bool array")
        out = np.frombuffer(self.buf[self.pos:end], dtype=np.uint8).astype(bool)
        self.pos = end
        return out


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


class _LabelCache:
    """Decodes a ``string[]`` of labels; when the bytes equal the previous message's (the usual
    case on a stream) they are neither walked nor decoded again."""

    def __init__(self) -> None:
        self._last = b""
        self._names: tuple[str, ...] = ()

    def read(self, r: "_Reader") -> tuple[str, ...]:
        start = _align(r.pos, 4)
        n = len(self._last)
        if n and r.buf[start:start + n] == self._last:
            r.pos = start + n
            return self._names
        _, start, end = r.strings()
        self._last = bytes(r.buf[start:end])
        self._names = _decode_strings(self._last)
        return self._names


def _encode_strings(names: tuple[str, ...], start: int) -> bytes:
    """``string[]`` encoded for a stream position ``start`` (which must be aligned to 4)."""
    out = bytearray(_U32.pack(len(names)))
    for name in names:
        pad = _align(start + len(out), 4) - (start + len(out))
        b = name.encode() + b"\x00"
        out += b"\x00" * pad + _U32.pack(len(b)) + b
    return bytes(out)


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
    return sec, nsec, header, int(r.f64(1).view("<u8")[0])


class MarkerFrameReader:
    """Parses serialized MarkerFrames; the label tuple is decoded once per distinct label bytes."""

    def __init__(self) -> None:
        self._labels = _LabelCache()

    def read(self, data: bytes) -> RawMarkerFrame:
        r = _Reader(data)
        sec, nsec, header, number = _read_header_and_frame_number(r)
        names = self._labels.read(r)
        positions = r.f64(3 * r.u32()).reshape(-1, 3)
        valid = r.bool_seq()
        return RawMarkerFrame(header, sec * 1_000_000_000 + nsec, number, names, positions, valid)


class _Writer:
    def __init__(self, header: bytes) -> None:
        self.out = bytearray(ENCAPSULATION)
        self.out += header

    @property
    def pos(self) -> int:
        return len(self.out) - 4

    def pad(self, n: int) -> None:
        self.out += b"\x00" * (_align(self.pos, n) - self.pos)

    def u64(self, v: int) -> None:
        self.pad(8)
        self.out += struct.pack("<Q", v)

    def f64(self, a) -> None:
        self.pad(8)
        self.out += np.ascontiguousarray(a, dtype="<f8").tobytes()

    def f64_seq(self, a: np.ndarray) -> None:
        self.pad(4)
        self.out += _U32.pack(len(a))
        if len(a):
            self.f64(a)

    def bool_seq(self, a: np.ndarray) -> None:
        self.pad(4)
        self.out += _U32.pack(len(a)) + np.asarray(a, dtype=np.uint8).tobytes()

    def strings(self, names: tuple[str, ...], cache: dict) -> None:
        self.pad(4)
        key = (names, self.pos % 4)
        enc = cache.get(key)
        if enc is None:
            enc = cache[key] = _encode_strings(names, self.pos)
        self.out += enc


class MarkerWriter:
    """Serializes MarkerFrame and SagittalFrame from numpy arrays (label encodings cached)."""

    def __init__(self) -> None:
        self._names: dict = {}

    def marker_frame(self, header: bytes, frame_number: int, names: tuple[str, ...], positions: np.ndarray,
                     valid: np.ndarray) -> bytes:
        w = _Writer(header)
        w.u64(frame_number)
        w.strings(names, self._names)
        w.pad(4)
        w.out += _U32.pack(len(positions))
        if len(positions):
            w.f64(positions)
        w.bool_seq(valid)
        return bytes(w.out)

    def sagittal_frame(self, header: bytes, frame_number: int, origin, normal, e_x, e_y, names: tuple[str, ...],
                       xy: np.ndarray, out_of_plane: np.ndarray, valid: np.ndarray) -> bytes:
        w = _Writer(header)
        w.u64(frame_number)
        w.f64(np.concatenate([origin, normal, e_x, e_y]))
        w.strings(names, self._names)
        w.f64_seq(np.ascontiguousarray(xy[:, 0]))
        w.f64_seq(np.ascontiguousarray(xy[:, 1]))
        w.f64_seq(out_of_plane)
        w.bool_seq(valid)
        return bytes(w.out)


    def joint_state(self, header: bytes, names: tuple[str, ...], position, velocity) -> bytes:
        """``sensor_msgs/JointState`` (no efforts)."""
        w = _Writer(header)
        w.strings(names, self._names)
        w.f64_seq(np.asarray(position, float))
        w.f64_seq(np.asarray(velocity, float))
        w.f64_seq(np.empty(0))
        return bytes(w.out)

    def segment_energies(self, header: bytes, frame_number: int, names: tuple[str, ...], potential, translational,
                         rotational, valid, total: float) -> bytes:
        """``wheelchair_msgs/SegmentEnergies``."""
        w = _Writer(header)
        w.u64(frame_number)
        w.strings(names, self._names)
        for a in (potential, translational, rotational):
            w.f64_seq(np.asarray(a, float))
        w.bool_seq(np.asarray(valid, bool))
        w.f64(np.array([total]))
        return bytes(w.out)


@dataclass
class RawSagittalFrame:
    header: bytes
    stamp_ns: int
    frame_number: int
    origin: np.ndarray
    normal: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray
    names: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    out_of_plane: np.ndarray
    valid: np.ndarray


class SagittalFrameReader:
    """Parses serialized SagittalFrames (label tuple decoded once per distinct label bytes)."""

    def __init__(self) -> None:
        self._labels = _LabelCache()

    def read(self, data: bytes) -> RawSagittalFrame:
        r = _Reader(data)
        sec, nsec, header, number = _read_header_and_frame_number(r)
        plane = r.f64(12)
        names = self._labels.read(r)
        x, y, oop = r.f64_seq(), r.f64_seq(), r.f64_seq()
        valid = r.bool_seq()
        return RawSagittalFrame(header, sec * 1_000_000_000 + nsec, number, plane[0:3], plane[3:6], plane[6:9],
                                plane[9:12], names, x, y, oop, valid)
