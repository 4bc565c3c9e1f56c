"""marker_source live and file sources over DDS: a trial file (loop), a Qualisys QTM RT peer, a mocap4r2 relay."""

from __future__ import annotations

import asyncio
import hashlib
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from hostile_cases import Case
from nodes_io_fixtures import MARKERS, ROOT, STALLED_SUBSCRIBER, OutputWatcher, node_cmd
from ros_helpers import spawn, spin_until

TOPIC = "/wheelchair/markers/raw"


@pytest.fixture
def node_and_executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ex = SingleThreadedExecutor(context=ros_context)
    n = Node("sources_test", context=ros_context)
    ex.add_node(n)
    yield n, ex
    n.destroy_node()
    ex.shutdown()


def _collect(node):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays

    got = {"frames": [], "diag": []}
    node.create_subscription(MarkerFrame, TOPIC, lambda m: got["frames"].append(marker_frame_to_arrays(m)),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda d: got["diag"].extend({kv.key: kv.value for kv in s.values} for s in d.status), 50)
    return got


# ------------------------------------------------------------------------------------ trial file

@pytest.mark.timeout(60)
def test_file_source_streams_at_capture_rate_and_loops(tmp_path, node_and_executor):
    from wheelchair_ros.analysis.io import write_csv
    from wheelchair_ros.analysis.trial import Trial

    node, ex = node_and_executor
    n, rate = 40, 50.0
    pos = np.stack([np.stack([np.full(n, 0.1 * i), np.linspace(0, 1, n), np.full(n, 1.0)], axis=1)
                    for i in range(len(MARKERS))], axis=1)
    valid = np.ones((n, len(MARKERS)), bool)
    valid[5:8, 2] = False                                        # an occluded wrist, written as empty fields
    write_csv(Trial(labels=MARKERS, rate=rate, positions=pos, valid=valid, first_frame=7), tmp_path / "t.csv")
    got = _collect(node)
    proc = spawn(node_cmd("marker_source", f"source:=file:{tmp_path}/t.csv", "rate:=4.0", "loop:=true",
                          "wait_for_subscribers:=1"))
    out = OutputWatcher(proc)
    try:
        assert spin_until(ex, lambda: len(got["frames"]) >= 2 * n + 5, 30.0), out.text
    finally:
        rc = out.stop()
    assert rc == 0, out.text
    frames = got["frames"]
    assert [f.frame_number for f in frames[:2 * n + 5]] == list(range(7, 7 + 2 * n + 5))   # loops continue numbering
    steps = np.diff([f.stamp_ns for f in frames])
    assert np.all(np.abs(steps - 1e9 / rate) <= 1)              # capture spacing, not the 4x playback spacing
    assert frames[6].valid.tolist() == [True, True, False, True] and np.isnan(frames[6].positions[2]).all()
    assert frames[n + 6].valid.tolist() == [True, True, False, True]
    np.testing.assert_allclose(frames[n + 3].positions, pos[3], atol=1e-6)


@pytest.mark.timeout(60)
def test_unreadable_source_exits_2_with_one_line(tmp_path, node_and_executor):
    """A source that cannot be read is a configuration/input error (exit code 2, not restartable):
    a bag that is not MCAP, with one line and no traceback; a C3D that makes the C reader fail,
    read in a child process (a crash there cannot take the node down), its one error line naming
    the child, and the error counted on /diagnostics before the process ends."""
    from wheelchair_ros.analysis import io, synth

    (tmp_path / "junk.mcap").write_bytes(b"not a bag at all")
    proc = subprocess.run([sys.executable, *node_cmd("marker_source", f"source:=bag:{tmp_path}/junk.mcap")],
                          capture_output=True, text=True, timeout=40)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().startswith(f"marker_source: {tmp_path}/junk.mcap: not a readable MCAP file"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stdout + proc.stderr

    io.write_c3d(synth.generate(synth.SynthConfig(duration=0.5, seed=4))[0], tmp_path / "good.c3d")
    garbled = bytearray((tmp_path / "good.c3d").read_bytes())
    garbled[516:1024] = np.random.default_rng(0).integers(0, 256, 508, dtype=np.uint8).tobytes()
    (tmp_path / "corrupt.c3d").write_bytes(bytes(garbled))          # the header passes, the parameters do not
    node, ex = node_and_executor
    got = _collect(node)
    proc = spawn(node_cmd("marker_source", f"source:=file:{tmp_path}/corrupt.c3d", "match_grace:=10.0"),
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert spin_until(ex, lambda: proc.poll() is not None and got["diag"], 40.0)
    err = proc.stderr.read()
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"marker_source: cannot read trial {tmp_path}/corrupt.c3d: "
                                                   "the C3D reader failed in its child process"), err
    assert "Traceback" not in err + proc.stdout.read()
    (status,) = got["diag"]
    assert status["source_errors"] == "1" and status["source"] == f"file:{tmp_path}/corrupt.c3d"


@pytest.mark.timeout(90)
def test_a_source_on_its_own_never_ends_0_with_frames_unacknowledged(tmp_path, node_and_executor):
    """Without the launcher's flow gate, the end of a replay waits for every reliable subscriber to
    acknowledge every frame. A subscriber frozen mid-stream (SIGSTOP: a process starved on a busy
    machine) never does: after ``ack_timeout`` the source names it as possibly missing, on
    /diagnostics and in the log, and exits 3, not 0 (it used to ignore wait_for_all_acked's answer)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from wheelchair_ros.analysis.io import write_csv
    from wheelchair_ros.analysis.trial import Trial

    node, ex = node_and_executor
    diag = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda d: diag.extend({kv.key: kv.value for kv in s.values} for s in d.status), 50)
    n, rate = 300, 100.0                                          # 3 s: the subscriber is frozen well before the end
    pos = np.stack([np.stack([np.full(n, 0.1 * i), np.linspace(0, 1, n), np.full(n, 1.0)], axis=1)
                    for i in range(len(MARKERS))], axis=1)
    write_csv(Trial(labels=MARKERS, rate=rate, positions=pos, valid=np.ones((n, len(MARKERS)), bool)),
              tmp_path / "t.csv")
    sub = spawn(["-c", STALLED_SUBSCRIBER])
    sub_out = OutputWatcher(sub)
    source = spawn(node_cmd("marker_source", f"source:=file:{tmp_path}/t.csv", "wait_for_subscribers:=1",
                            "ack_timeout:=2.0"))
    out = OutputWatcher(source)
    try:
        assert sub_out.wait_for("frame", 40.0), out.text + "\n".join(sub_out.lines)
        os.killpg(sub.pid, signal.SIGSTOP)                        # frozen after its first frame
        rc = out.wait(40.0)
        assert spin_until(ex, lambda: any("missing.0" in d for d in diag), 10.0), out.text
    finally:
        os.killpg(sub.pid, signal.SIGCONT)
        sub_out.stop()
        out.stop()
    assert rc == 3, out.text
    assert "data missing: markers/raw: not every subscriber acknowledged every frame within 2 s" in out.text, out.text
    (final,) = [d for d in diag if "missing.0" in d]
    assert "acknowledged" in final["missing.0"]


@pytest.mark.timeout(60)
def test_file_source_reads_a_c3d_once_keeps_its_rate_and_logs_its_notes(tmp_path, node_and_executor):
    """A looped C3D is read once (in a child process) and kept: deleted after the first frame, it
    still streams its second pass. Its 69.992615 Hz rate (the ktk rate, stored as a 32-bit float)
    is announced exactly on markers/capture_rate (what the nodes and a bag take) and spaces the
    stamps; the reader's note (a marker without any sample) is logged once."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from wheelchair_ros.analysis.io import write_c3d
    from wheelchair_ros.analysis.trial import Trial

    node, ex = node_and_executor
    n, rate = 20, 69.992615
    pos = np.stack([np.stack([np.full(n, 0.1 * i), np.linspace(0, 1, n), np.full(n, 1.0)], axis=1)
                    for i in range(len(MARKERS))], axis=1)
    valid = np.ones((n, len(MARKERS)), bool)
    valid[:, 3] = False                                          # HUB never seen
    write_c3d(Trial(labels=MARKERS, rate=rate, positions=pos, valid=valid, first_frame=7), tmp_path / "t.c3d")
    got = _collect(node)
    rates = []
    node.create_subscription(Float64, "/wheelchair/markers/capture_rate", lambda m: rates.append(m.data),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    proc = spawn(node_cmd("marker_source", f"source:=file:{tmp_path}/t.c3d", "rate:=4.0", "loop:=true",
                          "wait_for_subscribers:=1"))
    out = OutputWatcher(proc)
    try:
        assert spin_until(ex, lambda: len(got["frames"]) >= 1, 30.0), out.text
        (tmp_path / "t.c3d").unlink()                            # read once: the loop does not need it
        assert spin_until(ex, lambda: len(got["frames"]) >= 2 * n + 5 and rates, 30.0), out.text
    finally:
        rc = out.stop()
    assert rc == 0, out.text
    assert rates == [rate]
    frames = got["frames"]
    assert [f.frame_number for f in frames[:2 * n + 5]] == list(range(7, 7 + 2 * n + 5))
    steps = np.diff([f.stamp_ns for f in frames])
    assert np.all(np.abs(steps - 1e9 / rate) <= 1)
    assert out.text.count(f"note: {tmp_path}/t.c3d: 1 marker has no valid sample: HUB") == 1, out.text


# ------------------------------------------------------------------------------------ Qualisys QTM

QTM_LABELS = ("SHO", "ELB", "WRI")
QTM_FRAMES = [k for k in range(1, 81) if k not in (20, 21, 22)]     # QTM dropped 20-22
QTM_PERIOD_US = 10_000                                               # 100 Hz


def _qtm_packet(kind: int, body: bytes) -> bytes:
    return struct.pack("<II", 8 + len(body), kind) + body


def _qtm_3d_frame(number: int) -> bytes:
    """A data packet (type 3) with one 3D component (type 1): positions in mm, NaN = not seen."""
    markers = b""
    for i in range(len(QTM_LABELS)):
        x, y, z = 100.0 * i + number, 200.0, 1000.0
        if i == 1 and 30 <= number <= 34:
            x = y = z = math.nan
        markers += struct.pack("<3f", x, y, z)
    component = struct.pack("<IHH", len(QTM_LABELS), 0, 0) + markers
    body = struct.pack("<qII", 5_000_000 + number * QTM_PERIOD_US, number, 1)
    body += struct.pack("<II", 8 + len(component), 1) + component
    return _qtm_packet(3, body)


class QtmPeer:
    """A TCP peer on 127.0.0.1 speaking the QTM RT protocol 1.25 (little endian): the greeting,
    ``version``, ``getparameters`` (XML), ``streamframes`` (data packets), then it closes."""

    XML = ("<QTM_Parameters_Ver_1.25><General><Frequency>100</Frequency></General><The_3D>"
           "<AxisUpwards>+Z</AxisUpwards><Labels>3</Labels>"
           + "".join(f"<Label><Name>{n}</Name><RGBColor>255</RGBColor></Label>" for n in QTM_LABELS)
           + "</The_3D></QTM_Parameters_Ver_1.25>")

    def __init__(self):
        self.commands: list[str] = []
        self.port = 0
        self.go = threading.Event()        # streaming starts when the test's subscriber is matched
        self._ready = threading.Event()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        self._ready.wait(10)

    def _run(self):
        asyncio.set_event_loop(self._loop)
        server = self._loop.run_until_complete(asyncio.start_server(self._client, "127.0.0.1", 0))
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        self._loop.run_forever()

    async def _client(self, reader, writer):
        writer.write(_qtm_packet(1, b"QTM RT Interface connected\0"))
        while True:
            try:
                size, kind = struct.unpack("<II", await reader.readexactly(8))
                command = (await reader.readexactly(size - 8)).rstrip(b"\0").decode()
            except asyncio.IncompleteReadError:
                return
            self.commands.append(command)
            if command.startswith("version"):
                writer.write(_qtm_packet(1, f"Version set to {command.split()[1]}\0".encode()))
            elif command.startswith("getparameters"):
                writer.write(_qtm_packet(2, self.XML.encode() + b"\0"))
            elif command.startswith("streamframes") and "stop" not in command:
                while not self.go.is_set():
                    await asyncio.sleep(0.01)
                for number in QTM_FRAMES:
                    writer.write(_qtm_3d_frame(number))
                    await writer.drain()
                    await asyncio.sleep(0.005)
                await asyncio.sleep(0.3)
                writer.close()
                return

    def close(self):
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)


@pytest.mark.timeout(60)
def test_qtm_source_against_a_local_rt_peer(node_and_executor):
    node, ex = node_and_executor
    peer = QtmPeer()
    got = _collect(node)
    proc = spawn(node_cmd("marker_source", f"source:=qtm:127.0.0.1:{peer.port}", "qos.markers_raw.profile:=reliable",
                          "diagnostics_period:=0.2"))
    out = OutputWatcher(proc)
    try:
        assert spin_until(ex, lambda: node.count_publishers(TOPIC) >= 1, 20.0), out.text
        spin_until(ex, lambda: False, 1.0)   # the source's publisher may match us ~1 s after the graph shows it
        peer.go.set()
        assert spin_until(ex, lambda: proc.poll() is not None, 30.0), out.text
        spin_until(ex, lambda: False, 0.3)
    finally:
        peer.go.set()
        out.stop()
        peer.close()
    assert proc.returncode == 1 and "closed the connection" in out.text, out.text   # lost capture system: restartable
    assert peer.commands[:3] == ["version 1.25", "getparameters general 3d", "streamframes allframes 3d"]
    frames = got["frames"]
    assert [f.frame_number for f in frames] == QTM_FRAMES
    assert frames[0].names == QTM_LABELS
    stamps = np.array([f.stamp_ns for f in frames])
    np.testing.assert_array_equal(np.diff(stamps), np.diff(QTM_FRAMES) * QTM_PERIOD_US * 1000)  # capture clock
    f30 = frames[QTM_FRAMES.index(30)]
    assert f30.valid.tolist() == [True, False, True] and np.isnan(f30.positions[1]).all()
    np.testing.assert_allclose(f30.positions[2], [0.230, 0.2, 1.0], atol=1e-6)                # mm -> m
    final = got["diag"][-1]
    assert final["frames_dropped"] == "3" and final["gap_events"] == "1"


# ------------------------------------------------------------------------------------ mocap4r2 relay

MOCAP4R2_MSGS = {
    "Marker.msg": "int8 id_type\nint32 marker_index\nstring marker_name\ngeometry_msgs/Point translation\n",
    "Markers.msg": "std_msgs/Header header\nuint32 frame_number\nMarker[] markers\n",
}
MOCAP4R2_CMAKE = """cmake_minimum_required(VERSION 3.16)
project(mocap4r2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/Marker.msg" "msg/Markers.msg" DEPENDENCIES std_msgs geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
"""
MOCAP4R2_XML = """<?xml version="1.0"?>
<package format="3">
  <name>mocap4r2_msgs</name><version>0.0.1</version>
  <description>Test copy of the MOCAP4ROS2 marker interfaces (layout only)</description>
  <maintainer email="test@example.com">test</maintainer><license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend><depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
"""


def _build_root() -> Path:
    """build/ for .venv, build/<venv name>/ for another venv (e.g. .venv-3.12), as tools/setup_env.py
    lays them out, so that the test suites of two Pythons never rebuild or share each other's build."""
    prefix = Path(sys.prefix)
    return ROOT / "build" if prefix == ROOT / ".venv" else ROOT / "build" / prefix.name.lstrip(".")


def _build_mocap4r2(base: Path) -> Path:
    """Build the interface package with CMake into ``base/install`` (kept between runs by a stamp)."""
    key = hashlib.sha256((MOCAP4R2_CMAKE + MOCAP4R2_XML + repr(sorted(MOCAP4R2_MSGS.items()))
                          + sys.prefix + sys.version).encode()).hexdigest()
    install, stamp = base / "install", base / "stamp"
    if stamp.exists() and stamp.read_text() == key:
        return install
    if shutil.which("cmake") is None:
        pytest.skip("cmake is needed to build the mocap4r2_msgs test package")
    shutil.rmtree(base, ignore_errors=True)
    src = base / "src"
    (src / "msg").mkdir(parents=True)
    (src / "CMakeLists.txt").write_text(MOCAP4R2_CMAKE)
    (src / "package.xml").write_text(MOCAP4R2_XML)
    for name, text in MOCAP4R2_MSGS.items():
        (src / "msg" / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "PYTHONHOME")}
    py = Path(sys.prefix) / "bin" / "python"
    for cmd in (["cmake", "-S", str(src), "-B", str(base / "build"), "-Wno-dev", f"-DCMAKE_INSTALL_PREFIX={install}",
                 f"-DCMAKE_PREFIX_PATH={sys.prefix}", f"-DPython3_EXECUTABLE={py}", "-DBUILD_TESTING=OFF"],
                ["cmake", "--build", str(base / "build"), f"-j{os.cpu_count() or 2}"],
                ["cmake", "--install", str(base / "build")]):
        res = subprocess.run(cmd, env=env, capture_output=True, text=True)
        assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    stamp.write_text(key)
    return install


@pytest.fixture(scope="module")
def mocap4r2_env():
    """The environment in which ``mocap4r2_msgs`` (built here from its published layout) imports."""
    install = _build_mocap4r2(_build_root() / "test_mocap4r2_msgs")
    site = next(install.glob("lib/python3*/site-packages"))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["LD_LIBRARY_PATH"] = os.pathsep.join([str(install / "lib"), env.get("LD_LIBRARY_PATH", "")])
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(install), env.get("AMENT_PREFIX_PATH", "")])
    return env


@pytest.mark.timeout(180)
def test_mocap4r2_relay(node_and_executor, mocap4r2_env):
    """Zeros become invalid (NaN), stamps come from frame numbers at the capture rate, the gap is
    counted, bad input (NaN, unknown marker, frame number going back) is skipped and counted."""
    sys.path.insert(0, str(ROOT / "test"))
    from mocap4r2_peer import script

    node, ex = node_and_executor
    got = _collect(node)
    names = ",".join(MARKERS)
    relay = spawn(node_cmd("marker_source", "source:=mocap4r2:/mocap/markers", "capture_rate:=100.0",
                           f"marker_names:=[{names}]", "qos.mocap4r2.profile:=reliable",
                           "qos.markers_raw.profile:=reliable", "diagnostics_period:=0.2"), env=mocap4r2_env)
    relay_out = OutputWatcher(relay)
    driver = spawn(["test/mocap4r2_peer.py", "/mocap/markers"], env=mocap4r2_env)
    driver_out = OutputWatcher(driver)
    good = [(n, pos) for n, pos, note in script() if note == "good"]
    try:
        assert driver_out.wait_for("done", 40.0), driver_out.text + relay_out.text
        assert spin_until(ex, lambda: len(got["frames"]) >= len(good), 10.0), relay_out.text
        spin_until(ex, lambda: False, 0.5)
    finally:
        driver_out.stop()
        rc = relay_out.stop()
    assert rc == 0, relay_out.text
    frames = got["frames"]
    assert [f.frame_number for f in frames] == [n for n, _ in good]
    stamps = np.array([f.stamp_ns for f in frames])
    np.testing.assert_array_equal(stamps - stamps[0], [round((n - 1) * 1e7) for n, _ in good])
    f31 = frames[[n for n, _ in good].index(31)]
    assert f31.valid.tolist() == [True, True, False, True] and np.isnan(f31.positions[2]).all()
    assert f31.frame_id == "mocap"
    for kind in ("nan_position", "unknown_marker_name", "time_backwards"):
        assert relay_out.text.count(f"({kind}):") == 1, relay_out.text
    final = got["diag"][-1]
    assert final["frames_dropped"] == "3" and final["bad_input_total"] == "3"
    assert "frame number at 100 Hz" in final["stamp"]


HOSTILE_CASES = [
    Case("slow subscriber", "marker_source on its own: a subscriber frozen (SIGSTOP) mid-replay",
         "exit 3, named as possibly missing on /diagnostics and in the log; never a silent 0",
         "test_a_source_on_its_own_never_ends_0_with_frames_unacknowledged"),
]
