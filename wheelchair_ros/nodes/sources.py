"""Where marker frames come from: a bag, a trial file, Qualisys QTM (RT protocol), mocap4r2 messages.

Each source turns its input into frames with honest semantics: the stamp is the capture time,
the frame number is the capture system's, occluded markers are invalid (NaN, never zeros).
The node (:mod:`wheelchair_ros.nodes.marker_source`) paces, checks and publishes them.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from wheelchair_ros.nodes.convert import MarkerArrays, NS_PER_S, stamp_to_ns
from wheelchair_ros.nodes.runtime import ConfigError

SOURCE_KINDS = ("bag", "file", "qtm", "mocap4r2")
QTM_PORT = 22223                  # QTM's little-endian RT port
QTM_PROTOCOL_VERSION = "1.25"     # the RT protocol version qtm-rt 3.1 speaks by default (QTM 2023.x and later)


class SourceError(ConfigError):
    """A marker source that cannot start or read its input (bad spec, unreadable file or bag): a
    configuration or input error, so the process ends with exit code 2 and is not restarted. (A
    capture system that cannot be reached or is lost is not one: exit code 1, restartable.)"""


@dataclass(frozen=True)
class SourceSpec:
    kind: str
    target: str

    @classmethod
    def parse(cls, text: str) -> SourceSpec:
        """``bag:PATH``, ``file:PATH``, ``qtm:HOST[:PORT]`` or ``mocap4r2:TOPIC``."""
        kind, sep, target = text.partition(":")
        if not sep or kind not in SOURCE_KINDS or not target:
            raise SourceError(f"source {text!r}: expected KIND:TARGET with KIND one of {', '.join(SOURCE_KINDS)} "
                              f"(bag:FILE, file:TRIAL, qtm:HOST[:PORT], mocap4r2:TOPIC)")
        if kind == "qtm":
            host, _, port = target.partition(":")
            if not host or (port and not (port.isdigit() and 0 < int(port) < 65536)):
                raise SourceError(f"source {text!r}: expected qtm:HOST[:PORT] with PORT a whole number "
                                  f"1-65535, got host {host!r}, port {port!r}")
        return cls(kind, target)

    @property
    def live(self) -> bool:
        return self.kind in ("qtm", "mocap4r2")


# ------------------------------------------------------------------------------------ bag

def bag_marker_frames(path: str, topic: str = "") -> tuple[str, Iterator]:
    """(topic, iterator of deserialized ``MarkerFrame`` messages) from a bag.

    ``topic`` empty: the bag's only MarkerFrame topic (an error if there are several).
    """
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.bags.reading import BagReadError, channel_qos, iter_messages, outdated_topics

    try:
        channels = channel_qos(path)
    except BagReadError as exc:
        raise SourceError(str(exc)) from exc
    frames = sorted(t for t, (type_name, _) in channels.items() if type_name == "wheelchair_msgs/msg/MarkerFrame")
    if topic:
        if topic not in frames:
            raise SourceError(f"{path}: no MarkerFrame topic {topic!r}; MarkerFrame topics: {frames or 'none'}")
    elif len(frames) == 1:
        topic = frames[0]
    else:
        raise SourceError(f"{path}: {len(frames)} MarkerFrame topics ({frames}); set the bag_topic parameter")
    if topic in outdated_topics(path):
        raise SourceError(f"{path}: {topic} was recorded under another definition of MarkerFrame than the installed "
                          f"one, so its bytes would be misread; read it with the version that recorded it")

    def messages():
        for m in iter_messages(path, {topic}):
            yield deserialize_message(m.data, MarkerFrame)

    return topic, messages()


def bag_capture_rate(path: str, topic: str) -> float:
    """The capture rate a recording announced (``.../capture_rate`` beside its MarkerFrame topic,
    std_msgs/Float64), or 0.0 when it has none (the nodes then time the stream by its stamps)."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64

    from wheelchair_ros.bags.reading import channel_qos, iter_messages

    announced = topic.rsplit("/", 1)[0] + "/capture_rate"
    if channel_qos(path).get(announced, ("",))[0] != "std_msgs/msg/Float64":
        return 0.0
    for m in iter_messages(path, {announced}):
        return float(deserialize_message(m.data, Float64).data)
    return 0.0


# ------------------------------------------------------------------------------------ trial file

class TrialFile:
    """A trial file (C3D/TRC/CSV) read once and replayed as one continuous stream.

    A C3D is read in a child process (``read_trial(..., isolate=True)``, as ``analyze`` does), so
    a file that crashes the C library ends in a :class:`SourceError`, not in the node. The trial is
    kept: a looped replay reads nothing again. ``notes`` are the reader's accommodations (one line
    each), for the node to log once.
    """

    def __init__(self, path: str, frame_id: str = "lab"):
        from wheelchair_ros.analysis.io import read_trial

        try:
            self.trial = read_trial(path, isolate=True)
        except Exception as exc:  # the analysis readers raise their own error types with the reason
            detail = str(exc).removeprefix(f"{path}: ")
            raise SourceError(f"cannot read trial {path}: {detail}") from exc
        self.path, self.frame_id = path, frame_id

    @property
    def rate(self) -> float:
        """The capture rate [Hz] as the file declares it (a C3D's 32-bit rate as its shortest decimal)."""
        return self.trial.rate

    @property
    def notes(self) -> tuple[str, ...]:
        return self.trial.notes

    def frames(self, start_ns: int, loop_index: int = 0) -> Iterator[MarkerArrays]:
        """One pass: frame ``i`` of pass ``loop_index`` is stamped ``start_ns + (loop_index*n + i)/rate``
        and numbered ``first_frame + loop_index*n + i``, so a looped file is one continuous stream."""
        trial, n = self.trial, self.trial.n_frames
        for i in range(n):
            k = loop_index * n + i
            yield MarkerArrays(names=trial.labels, positions=trial.positions[i], valid=trial.valid[i],
                               stamp_ns=start_ns + round(k * NS_PER_S / trial.rate),
                               frame_number=trial.first_frame + k, frame_id=self.frame_id)


# ------------------------------------------------------------------------------------ Qualisys QTM

def qtm_labels_and_rate(xml_text: str) -> tuple[list[str], float]:
    """Marker labels (``The_3D/Label/Name``) and capture frequency (``General/Frequency``) from QTM's XML."""
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise SourceError(f"QTM sent parameters that are not XML: {exc}") from exc
    labels = [e.text or "" for e in root.findall("./The_3D/Label/Name")]
    freq = root.findtext("./General/Frequency")
    return labels, float(freq) if freq else math.nan


class QtmStream:
    """Streams labelled 3D markers from QTM over the RT protocol (``qtm-rt``, protocol 1.25).

    Runs an asyncio loop in its own thread: connect, ``getparameters general 3d`` for the labels
    and rate, ``streamframes allframes 3d``. QTM sends positions in millimetres and NaN for a
    marker it cannot see; its timestamp is microseconds of capture time. The first packet anchors
    capture time to this machine's clock (``stamp = t_first_receipt + (t_qtm - t_qtm_first)``), so
    stamps keep the capture spacing without network jitter.
    ``on_frame(MarkerArrays)`` is called for each packet; ``on_end(code, reason)`` once at the end.
    """

    def __init__(self, host: str, port: int, on_frame: Callable[[MarkerArrays], None],
                 on_end: Callable[[int, str], None], frame_id: str = "lab",
                 version: str = QTM_PROTOCOL_VERSION, log: Callable[[str], None] = print):
        self.host, self.port, self.version, self.frame_id = host, port, version, frame_id
        self.on_frame, self.on_end, self.log = on_frame, on_end, log
        self.labels: list[str] = []
        self.rate = math.nan
        self._anchor: tuple[int, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="qtm-rt", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def _run(self) -> None:
        code, reason = 0, "stopped"
        try:
            code, reason = asyncio.run(self._session())
        except Exception as exc:
            code, reason = 1, f"QTM session failed: {type(exc).__name__}: {exc}"
        self.on_end(code, reason)

    async def _session(self) -> tuple[int, str]:
        import qtm_rt

        lost = asyncio.Event()
        conn = await qtm_rt.connect(self.host, port=self.port, version=self.version, timeout=5,
                                    on_disconnect=lambda *_: lost.set())
        if conn is None:
            return 1, f"could not connect to QTM at {self.host}:{self.port} (RT protocol {self.version})"
        xml = await conn.get_parameters(parameters=["general", "3d"])
        self.labels, self.rate = qtm_labels_and_rate(xml.decode() if isinstance(xml, bytes) else xml)
        self.log(f"QTM {self.host}:{self.port}: {len(self.labels)} labelled markers at {self.rate:g} Hz "
                 f"(RT protocol {self.version})")
        await conn.stream_frames(frames="allframes", components=["3d"], on_packet=self._packet)
        while not self._stop.is_set():
            if lost.is_set() or not conn.has_transport():
                return 1, f"QTM at {self.host}:{self.port} closed the connection"
            await asyncio.sleep(0.05)
        await conn.stream_frames_stop()
        conn.disconnect()
        return 0, "stopped"

    def _packet(self, packet) -> None:
        got = packet.get_3d_markers()
        if got is None:
            return
        _, markers = got
        received = time.time_ns()
        if self._anchor is None:
            self._anchor = (received, packet.timestamp)
        stamp = self._anchor[0] + (packet.timestamp - self._anchor[1]) * 1000
        pos = np.array([(m.x, m.y, m.z) for m in markers], dtype=np.float64).reshape(-1, 3) / 1000.0
        names = self.labels if len(self.labels) == len(pos) else [f"marker_{i}" for i in range(len(pos))]
        self.on_frame(MarkerArrays(names=tuple(names), positions=pos, valid=np.isfinite(pos).all(axis=1),
                                   stamp_ns=stamp, frame_number=packet.framenumber, frame_id=self.frame_id))


# ------------------------------------------------------------------------------------ mocap4r2

def mocap4r2_available() -> bool:
    try:
        import mocap4r2_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


class Mocap4r2Relay:
    """``mocap4r2_msgs/Markers`` -> :class:`MarkerArrays`.

    The MOCAP4ROS2 drivers publish an occluded marker as (0, 0, 0) and stamp the header with the
    time they received the frame. The relay flags exact (0, 0, 0) markers invalid (a real marker
    exactly at the lab origin is indistinguishable and is lost too) and, when ``capture_rate`` is
    given, restamps each frame from its frame number: ``stamp = stamp_first + (n - n_first)/rate``,
    the capture clock anchored at the first frame's receipt. Without a rate the driver's receipt
    stamp is kept (and said so on diagnostics). Unnamed markers are named ``marker_<index>``.
    """

    def __init__(self, capture_rate: float = 0.0, frame_id: str = ""):
        self.capture_rate = capture_rate
        self.frame_id = frame_id
        self._anchor: tuple[int, int] | None = None

    @property
    def stamp_rule(self) -> str:
        return (f"frame number at {self.capture_rate:g} Hz" if self.capture_rate > 0
                else "driver receipt time (set capture_rate to restamp from frame numbers)")

    def names_and_positions(self, msg) -> tuple[list[str], np.ndarray]:
        names = [m.marker_name or f"marker_{m.marker_index}" for m in msg.markers]
        pos = np.array([(m.translation.x, m.translation.y, m.translation.z) for m in msg.markers],
                       dtype=np.float64).reshape(-1, 3)
        return names, pos

    def stamp(self, msg) -> int:
        received = stamp_to_ns(msg.header.stamp)
        if self.capture_rate <= 0:
            return received
        if self._anchor is None:
            self._anchor = (received, int(msg.frame_number))
        return self._anchor[0] + round((int(msg.frame_number) - self._anchor[1]) * NS_PER_S / self.capture_rate)

    def convert(self, names: list[str], pos: np.ndarray, stamp_ns: int, msg) -> MarkerArrays:
        valid = np.isfinite(pos).all(axis=1) & ~(pos == 0.0).all(axis=1)
        return MarkerArrays(names=tuple(names), positions=pos, valid=valid, stamp_ns=stamp_ns,
                            frame_number=int(msg.frame_number), frame_id=self.frame_id or msg.header.frame_id)
