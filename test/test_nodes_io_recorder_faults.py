"""Recorder and launcher faults (issue 17, items 12-14): a full disk, a bad params file, an
unwritable --record place, a node parameter error raised while the node is built."""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from hostile_cases import Case
from nodes_io_fixtures import OutputWatcher, node_cmd, run_pipeline
from ros_helpers import ROOT, spawn, spin_until

TOPIC = "/wheelchair/markers/raw"
FSIZE_LIMIT = 2 << 20        # [bytes] RLIMIT_FSIZE of the recorder when no tmpfs can be mounted
TMPFS_SIZE = "2m"


def _mount_tmpfs(path) -> bool:
    """A small tmpfs at ``path`` (root only); False where that is not possible."""
    if os.geteuid() != 0:
        return False
    path.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def _frame(k: int, rng):
    """A MarkerFrame of 200 random markers (zstd cannot shrink it much: the disk fills fast)."""
    from wheelchair_ros.nodes.convert import MarkerArrays, arrays_to_marker_frame

    names = tuple(f"M{i:03d}" for i in range(200))
    return arrays_to_marker_frame(MarkerArrays(names, rng.random((200, 3)), np.ones(200, bool), time.time_ns(), k))


@pytest.mark.timeout(90)
def test_full_disk_closes_the_bag_and_stops_for_good(tmp_path, node, executor):
    """ENOSPC (a 2 MB tmpfs, as root) or else EFBIG (RLIMIT_FSIZE): the recorder closes a readable
    bag holding every frame before the fault, says "disk full" with the path in one error line and
    on /diagnostics (ERROR), and exits with EXIT_CONFIG (a launcher does not restart it)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from mcap.reader import make_reader
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame
    import yaml

    from wheelchair_ros.bags.reading import bag_info
    from wheelchair_ros.nodes.runtime import EXIT_CONFIG

    mnt = tmp_path / "small_disk"
    tmpfs = _mount_tmpfs(mnt)
    print("disk full made with " + (f"ENOSPC: a {TMPFS_SIZE} tmpfs" if tmpfs else
                                    f"EFBIG: RLIMIT_FSIZE {FSIZE_LIMIT} bytes (no tmpfs: not root or mount refused)"))
    out_dir = mnt if tmpfs else tmp_path
    limit = None if tmpfs else (lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (FSIZE_LIMIT, FSIZE_LIMIT)))
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    pub = node.create_publisher(MarkerFrame, TOPIC, QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    rec = spawn(node_cmd("recorder", f"output:={out_dir}/bag", "flush_interval:=0.1"), preexec_fn=limit)
    watch = OutputWatcher(rec)
    try:
        assert watch.wait_for(f"recording {TOPIC}", 30.0), watch.text
        rng, k = np.random.default_rng(7), 0
        deadline = time.monotonic() + 40.0
        while rec.poll() is None and time.monotonic() < deadline:
            pub.publish(_frame(k, rng))
            k += 1
            spin_until(executor, lambda: False, 0.004)
        assert spin_until(executor, lambda: any("disk full" in s.message for d in diags for s in d.status), 10.0), \
            watch.text
        rc = watch.wait(30.0)
    finally:
        watch.stop()
        if tmpfs:
            shutil.copytree(mnt, tmp_path / "copy")   # what the small disk holds, read after the umount
            subprocess.run(["umount", str(mnt)], check=True)
    text = watch.text
    bag = (tmp_path / "copy" / "bag") if tmpfs else out_dir / "bag"
    frames, summary = [], None
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            frames += [deserialize_message(m.data, MarkerFrame).frame_number
                       for _, ch, m in reader.iter_messages() if ch.topic == TOPIC]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    state = (meta.get("custom_data") or {}).get("wheelchair_ros.recording")
    info, files = bag_info(bag), sorted(p.name for p in bag.iterdir())
    bag = out_dir / "bag"                            # the path the recorder names
    assert rc == EXIT_CONFIG, text
    assert "Traceback" not in text and "[FATAL]" not in text, text
    errors = [ln for ln in text.splitlines() if "disk full" in ln]
    assert len(errors) == 1 and "[ERROR]" in errors[0] and str(bag / "bag_0.mcap") in errors[0], text
    assert ("No space left on device" if tmpfs else "File too large") in errors[0], text
    (status,) = [s for d in diags for s in d.status if "disk full" in s.message]
    assert status.level == DiagnosticStatus.ERROR and str(bag / "bag_0.mcap") in status.message
    assert files == ["bag_0.mcap", "metadata.yaml"], files                 # no second file, no leftovers
    assert summary is not None and summary.statistics.message_count == info.message_count   # a finished MCAP
    assert len(frames) > 20 and frames == list(range(frames[0], frames[0] + len(frames))), frames[:5]
    assert info.topics[TOPIC].message_count == len(frames)
    assert state == "disk full"
    print(f"{k} frames sent; the closed bag holds {len(frames)} ({frames[0]}..{frames[-1]})")


def test_writer_closes_a_complete_file_at_the_file_size_limit(tmp_path):
    """The bag writer alone (in a child process under RLIMIT_FSIZE): DiskFull, and a complete MCAP
    with every message written before it."""
    script = f"""
import os, resource, signal, time
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
from wheelchair_ros.bags.recording import Recording
r = Recording({str(tmp_path / 'bag')!r}, flush_interval=0.01)
r.add_topic("/x", "std_msgs/msg/String")
resource.setrlimit(resource.RLIMIT_FSIZE, ({FSIZE_LIMIT}, {FSIZE_LIMIT}))
n = 0
try:
    while n < 100000:
        r.write("/x", os.urandom(3000), time.time_ns()); n += 1
        if n % 20 == 0: time.sleep(0.011); r.tick()
except Exception as fault:    # DiskFull (a plain OSError before)
    print("FAULT", n, type(fault).__name__, fault)
"""
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "FAULT" in done.stdout, done.stdout + done.stderr
    assert done.stdout.split()[2] == "DiskFull", done.stdout
    from wheelchair_ros.bags.reading import bag_info, iter_messages

    n = int(done.stdout.split()[1])
    assert "disk full" in done.stdout and "File too large" in done.stdout, done.stdout
    assert bag_info(tmp_path / "bag").message_count == sum(1 for _ in iter_messages(tmp_path / "bag")) == n


PARAMS_CASES = {     # pytest id: (params file, rcl's reason)
    "value-before-ros__parameters": ("recorder: 5\n", "Cannot have a value before ros__parameters at line 1"),
    "mixed-sequence": ("/**:\n  ros__parameters:\n    names: [1, x]\n",
                       "Sequence should be of same type. Value type 'string' do not belong at line_num 3"),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("content,why", PARAMS_CASES.values(), ids=PARAMS_CASES.keys())
def test_params_file_rcl_cannot_parse_fails_the_launch_once_before_any_node_starts(tmp_path, content, why):
    """A params file that is a YAML mapping but not one rcl reads (each node start would fail
    with an RCLError traceback, and be restarted): the launcher says so in one line naming the
    file and rcl's reason, starts nothing, exit code 2."""
    f = tmp_path / "params.yaml"
    f.write_text(content)
    rc, text = run_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--nodes", "marker_source",
                            "--params-file", str(f), timeout=40)
    assert rc == 2, text
    lines = [ln for ln in text.splitlines() if not ln.startswith("[launch] nodes:")]
    assert lines == [f"launch: --params-file {f}: cannot be read as ROS parameters ({why})"], text
    assert "started" not in text and "Traceback" not in text and "RCLError" not in text, text


@pytest.mark.timeout(60)
def test_record_into_an_unwritable_place_fails_before_any_node_starts(tmp_path):
    """``launch --record /proc/x``: one line naming the place and why, nothing started, exit 2."""
    rc, text = run_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--record", "/proc/x", timeout=20)
    (line,) = text.strip().splitlines()         # the CLI's prefix ("launch: ", ...) is the CLI's
    assert rc == 2 and line.endswith("--record /proc/x: cannot create a directory in /proc "
                                     "(No such file or directory)"), text
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc, text = run_pipeline("--source", f"bag:{ROOT}/bags/sample_trial.mcap", "--record", f"{blocker}/out", timeout=40)
    (line,) = text.strip().splitlines()
    assert rc == 2 and line.endswith(f"--record {blocker}/out: {blocker} is not a directory"), text


HALF_BUILT = """
import sys
from rclpy.node import Node
from wheelchair_ros.nodes.runtime import ConfigError, run_nodes

NODE_NAME = "half_built"


def make_node(stop):
    class HalfBuilt(Node):
        def __init__(self):
            super().__init__(NODE_NAME)
            raise ConfigError("parameter x 'bogus': choose one of a, b")    # before self.guard exists

        def destroy_node(self):
            self.guard.log_summary()
            return super().destroy_node()

    return HalfBuilt()


sys.exit(run_nodes([make_node], sys.argv))
"""


@pytest.mark.timeout(60)
@pytest.mark.parametrize("args,line", [
    (("-m", "wheelchair_ros.nodes.recorder", "--ros-args", "--params-file", "MISSING"),
     "recorder: --params-file MISSING: cannot be read as ROS parameters (Error opening YAML file)"),
    (("-c", HALF_BUILT), "half_built: parameter x 'bogus': choose one of a, b"),
])
def test_node_configuration_error_is_one_line_and_exit_config(tmp_path, args, line):
    """A node started alone with a missing params file (rcl refuses its arguments), or one whose
    __init__ raises ConfigError before it is fully built (rclpy's shutdown would call its
    destroy_node on parts it never built): one line, no traceback, EXIT_CONFIG."""
    from wheelchair_ros.nodes.runtime import EXIT_CONFIG

    missing = str(tmp_path / "missing.yaml")
    args = tuple(missing if a == "MISSING" else a for a in args)
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=50)
    assert done.returncode == EXIT_CONFIG, done.stdout + done.stderr
    assert done.stderr.strip().splitlines() == [line.replace("MISSING", missing)], done.stderr


HOSTILE_CASES = [
    Case("recorder fault", "the disk fills while recording (tmpfs ENOSPC as root, else RLIMIT_FSIZE)",
         "bag closed readable with every message before the fault; 'disk full' on /diagnostics; exit 2, no restart",
         "test_full_disk_closes_the_bag_and_stops_for_good"),
    Case("recorder fault", "the writer reaches RLIMIT_FSIZE", "DiskFull; a complete MCAP file",
         "test_writer_closes_a_complete_file_at_the_file_size_limit"),
    *[Case("launch input", f"--params-file holding {content!r}", f"exit 2, one line: {why}",
           f"test_params_file_rcl_cannot_parse_fails_the_launch_once_before_any_node_starts[{key}]")
      for key, (content, why) in PARAMS_CASES.items()],
    Case("launch input", "--record /proc/x and --record FILE/out", "exit 2, one line naming the place; nothing started",
         "test_record_into_an_unwritable_place_fails_before_any_node_starts"),
]
