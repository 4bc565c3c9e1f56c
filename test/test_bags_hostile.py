"""`bag info`, `bag recover` and the player on hostile bags (issue 17, items 1-3, 12 and the bag rows
of 14): metadata paths leading out of the bag, recover's output onto its input, non-MCAP input,
flipped bytes inside chunks, malformed metadata.yaml and a full disk. Real MCAP files written by
our writer, the CLI run in-process (the full-disk and player cases as their own processes)."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from hostile_cases import Case
from nodes_io_fixtures import ROOT, T0_NS, marker_frame, node_cmd
from ros_helpers import spawn

from wheelchair_ros import cli

TOPIC = "/wheelchair/markers/raw"


def _frames(n: int) -> list[tuple[int, bytes]]:
    from rclpy.serialization import serialize_message

    return [(T0_NS + k * 1_000_000, serialize_message(marker_frame(k, 1000 + k, T0_NS + k * 1_000_000)))
            for k in range(n)]


def write_bag(path: Path, n: int = 300, chunk_size: int = 4096) -> list[tuple[int, bytes]]:
    """A single-file bag of ``n`` MarkerFrames in small chunks (about 20 messages each)."""
    from wheelchair_ros.bags.writer import BagWriter

    frames = _frames(n)
    with BagWriter(path, flush_interval=None, chunk_size=chunk_size) as w:
        w.add_topic(TOPIC, "wheelchair_msgs/msg/MarkerFrame")
        for t, data in frames:
            w.write(TOPIC, data, t)
    return frames


def write_bag_dir(path: Path, n: int = 300) -> tuple[Path, list[tuple[int, bytes]]]:
    """A rosbag2 directory (metadata.yaml + one MCAP file) as the recorder writes it."""
    from wheelchair_ros.bags.recording import Recording

    frames = _frames(n)
    rec = Recording(path, flush_interval=3600.0, chunk_size=4096)
    rec.add_topic(TOPIC, "wheelchair_msgs/msg/MarkerFrame")
    for t, data in frames:
        rec.write(TOPIC, data, t)
    return rec.close(), frames


def truncate(path: Path) -> None:
    """What a SIGKILLed recorder leaves: the file cut two thirds in (no summary, a partial record)."""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])


def damage(path: Path, how: str, frames: list[tuple[int, bytes]], index: int = 3) -> list[tuple[int, bytes]]:
    """Damage chunk ``index`` of ``path``; returns the frames outside it (what recover can keep).

    ``how``: "data" flips 8 bytes inside the compressed records; "header" overwrites the chunk
    record's length; "+cut" also cuts the summary off (the file then ends after its data section)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        fh.seek(-(20 + 9 + 8), os.SEEK_END)  # the footer record (opcode, length, 20 bytes), then the magic
        summary_start = struct.unpack("<Q", fh.read(9 + 8)[9:])[0]
    ci = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[index]
    data = bytearray(path.read_bytes())
    if how.startswith("data"):
        at = ci.chunk_start_offset + ci.chunk_length // 2
        data[at:at + 8] = bytes(b ^ 0xFF for b in data[at:at + 8])
    else:
        data[ci.chunk_start_offset + 1:ci.chunk_start_offset + 9] = struct.pack("<Q", 1 << 40)
    if how.endswith("+cut"):
        del data[summary_start:]
    path.write_bytes(bytes(data))
    return [f for f in frames if not ci.message_start_time <= f[0] <= ci.message_end_time]


def messages(path: Path) -> list[tuple[int, bytes]]:
    from wheelchair_ros.bags.reading import iter_messages

    return [(m.log_time_ns, m.data) for m in iter_messages(path)]


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``wheelchair-ros ARGV`` in-process: (exit code, stdout, stderr); no traceback reaches stderr."""
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


def refused(capsys, *argv: str) -> str:
    """The CLI's one line for input it refuses before any work (exit 2, nothing on stdout)."""
    rc, out, err = run_cli(capsys, *argv)
    line = one_line(err)
    assert rc == 2 and out == "" and line.startswith(f"wheelchair-ros {argv[0]}: error: "), (rc, out, err)
    return line


# item 1: paths from metadata.yaml stay inside the bag directory

@pytest.fixture
def outside(tmp_path) -> Path:
    """A truncated MCAP file beside the bag directory: the target the hostile metadata points at."""
    target = tmp_path / "precious.mcap"
    write_bag(target, n=60)
    truncate(target)
    return target


def _hostile_bag(tmp_path: Path, outside: Path, kind: str) -> tuple[Path, str]:
    bag = tmp_path / "bag"
    bag.mkdir()
    entry = {"absolute": str(outside), "dotdot": "../precious.mcap", "symlink": "link.mcap"}[kind]
    if kind == "symlink":
        (bag / "link.mcap").symlink_to(outside)
    (bag / "metadata.yaml").write_text(
        f"rosbag2_bagfile_information:\n  version: 9\n  relative_file_paths:\n  - {entry}\n")
    return bag, entry


OUTSIDE_KINDS = {"absolute": "an absolute path", "dotdot": "'../precious.mcap'",
                 "symlink": "a symlink in the bag to a file outside it"}


@pytest.mark.parametrize("command", ["info", "recover"])
@pytest.mark.parametrize("kind", list(OUTSIDE_KINDS))
def test_metadata_paths_leading_out_of_the_bag_are_refused(tmp_path, capsys, outside, kind, command):
    """On main `bag recover` renamed the outside file to *.truncated and replaced it (exit 0), and
    `bag info` read it."""
    from wheelchair_ros.bags.reading import BagReadError, iter_messages

    before = outside.read_bytes()
    bag, entry = _hostile_bag(tmp_path, outside, kind)
    line = refused(capsys, "bag", command, str(bag))
    assert "metadata.yaml" in line and repr(entry) in line and "outside the bag directory" in line, line
    with pytest.raises(BagReadError, match="outside the bag directory"):
        list(iter_messages(bag))
    assert outside.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "precious.mcap"]


# item 2: recover never writes over its own input

@pytest.mark.parametrize("alias", ["same path", "hardlink", "symlink"])
def test_recover_refuses_to_write_over_its_input(tmp_path, capsys, alias):
    """On main `bag recover F -o F` truncated F before reading it: 0 messages, "recovered", exit 0."""
    src = tmp_path / "cut.mcap"
    write_bag(src)
    truncate(src)
    before = src.read_bytes()
    out = {"same path": src, "hardlink": tmp_path / "hard.mcap", "symlink": tmp_path / "soft.mcap"}[alias]
    if alias == "hardlink":
        os.link(src, out)
    elif alias == "symlink":
        out.symlink_to(src)
    line = refused(capsys, "bag", "recover", str(src), "-o", str(out))
    assert "same file" in line and "never writes over its input" in line, line
    assert src.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if "recover" in p.name]


OUTPUTS = {"missing-dir": ("missing/out.mcap", "does not exist"), "onto-dir": (".", "is a directory")}


@pytest.mark.parametrize("target, expected", list(OUTPUTS.values()), ids=list(OUTPUTS))
def test_recover_output_into_a_missing_directory_or_onto_a_directory(tmp_path, capsys, target, expected):
    src = tmp_path / "cut.mcap"
    write_bag(src)
    truncate(src)
    line = refused(capsys, "bag", "recover", str(src), "-o", str(tmp_path / target))
    assert expected in line and str(tmp_path / target) in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap"]


# item 3: non-MCAP input is refused; damaged chunks are not "intact"

NOT_MCAP = {
    "empty": (b"", "empty file"),
    "text": (b"time,x,y\n0,1,2\n" * 40, "not an MCAP file"),
    "garbage": (bytes(range(256)) * 8, "not an MCAP file"),
    "wrong-magic": (b"\x89MCAP1\r\n" + bytes(100), "not an MCAP file"),
    "magic-only": (b"\x89MCAP0\r\n", "without a header record"),
}


@pytest.mark.parametrize("content, expected", list(NOT_MCAP.values()), ids=list(NOT_MCAP))
def test_recover_refuses_input_that_is_not_mcap(tmp_path, capsys, content, expected):
    """On main: "recovered" with exit 0 and an empty MCAP written."""
    src = tmp_path / "input.mcap"
    src.write_bytes(content)
    line = refused(capsys, "bag", "recover", str(src))
    assert expected in line and str(src) in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["input.mcap"]
    assert src.read_bytes() == content


DAMAGE = {
    "data": "{lost} lost",                     # the summary's statistics count the loss
    "data+cut": "{lost} lost",                 # the damaged chunk's message index counts it
    "header": "framed by the chunk index",     # the chunk index frames the chunk: nothing lost
    "header+cut": "an unknown number lost",    # the next chunk found by its header; nothing counts
}


@pytest.mark.parametrize("how, told", list(DAMAGE.items()), ids=list(DAMAGE))
def test_recover_rewrites_a_bag_with_a_damaged_chunk(tmp_path, capsys, how, told):
    """8 flipped bytes inside a chunk ("data") or a broken chunk record length ("header"), with the
    summary kept or cut off: every readable message is recovered and what was lost is said. On main
    the file with a summary was "intact; nothing to do", and without one recovery stopped at the damage."""
    from wheelchair_ros.bags.reading import BagReadError

    src = tmp_path / "damaged.mcap"
    frames = write_bag(src)
    kept = damage(src, how, frames)
    if how == "header":
        kept = frames
    else:
        with pytest.raises(BagReadError, match="bag recover"):   # the advice the readers give ...
            messages(src)
    lost = len(frames) - len(kept)
    assert lost < 40
    rc, out, err = run_cli(capsys, "bag", "recover", str(src), "-o", str(tmp_path / "fixed.mcap"))
    line = one_line(out)
    assert rc == 0 and err == "" and ": recovered -> " in line, line
    assert f"{len(kept)} messages on 1 topics recovered" in line and told.format(lost=lost) in line, line
    assert messages(tmp_path / "fixed.mcap") == kept                # ... is true
    rc, out, _ = run_cli(capsys, "bag", "recover", str(tmp_path / "fixed.mcap"))
    assert rc == 0 and "intact" in out


def test_recover_rewrites_a_bag_directory_with_a_damaged_chunk_in_place(tmp_path, capsys):
    import yaml

    bag, frames = write_bag_dir(tmp_path / "trial")
    (f,) = sorted(bag.glob("*.mcap"))
    original = f.read_bytes()
    kept = damage(f, "data", frames, index=5)
    damaged = f.read_bytes()
    assert damaged != original
    rc, out, err = run_cli(capsys, "bag", "recover", str(bag))
    line = one_line(out)
    assert rc == 0 and f"{len(kept)} messages" in line and f"{len(frames) - len(kept)} lost" in line, line
    assert messages(bag) == kept
    assert (bag / f"{f.name}.truncated").read_bytes() == damaged
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(kept)


def test_an_intact_bag_stays_intact(tmp_path, capsys):
    src = tmp_path / "good.mcap"
    frames = write_bag(src)
    before = src.read_bytes()
    rc, out, _ = run_cli(capsys, "bag", "recover", str(src))
    assert rc == 0 and "intact" in one_line(out) and src.read_bytes() == before
    assert messages(src) == frames and sorted(p.name for p in tmp_path.iterdir()) == ["good.mcap"]


# item 4 / 14: malformed metadata.yaml

BAD_METADATA = [
    ("bad syntax", b"rosbag2_bagfile_information:\n  relative_file_paths: [a.mcap\n", "not valid YAML"),
    ("tab indent", b"rosbag2_bagfile_information:\n\trelative_file_paths: []\n", "not valid YAML"),
    ("missing top key", b"version: 9\nrelative_file_paths: [bag_0.mcap]\n", "no top-level key rosbag2_bagfile_information"),
    ("top-level list", b"- rosbag2_bagfile_information\n", "the top level is a list"),
    ("top-level string", b"just text\n", "the top level is a string"),
    ("empty", b"", "the top level is empty"),
    ("info a list", b"rosbag2_bagfile_information: [1, 2]\n", "rosbag2_bagfile_information is a list"),
    ("paths a string", b"rosbag2_bagfile_information:\n  relative_file_paths: bag_0.mcap\n",
     "relative_file_paths is a string, not a list"),
    ("paths missing", b"rosbag2_bagfile_information:\n  version: 9\n", "relative_file_paths is empty, not a list"),
    ("entry a number", b"rosbag2_bagfile_information:\n  relative_file_paths: [7]\n",
     "relative_file_paths[0] is a number, not a file name"),
    ("entry a mapping", b"rosbag2_bagfile_information:\n  relative_file_paths: [{a: 1}]\n",
     "relative_file_paths[0] is a mapping"),
    ("undecodable", b"rosbag2_bagfile_information:\n  relative_file_paths: [\xa2.mcap]\n",
     "not UTF-8 text: byte 0xa2 at offset 53"),
    ("bad date", b"rosbag2_bagfile_information:\n  starting_time: 2024-13-45\n", "not valid YAML"),
]


@pytest.mark.parametrize("command", ["info", "recover"])
@pytest.mark.parametrize("content, expected", [c[1:] for c in BAD_METADATA], ids=[c[0] for c in BAD_METADATA])
def test_malformed_metadata_is_named(tmp_path, capsys, content, expected, command):
    """On main: a KeyError, TypeError, yaml or decode traceback (the decode error naming no file)."""
    bag, _ = write_bag_dir(tmp_path / "trial", n=20)
    (bag / "metadata.yaml").write_bytes(content)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    line = refused(capsys, "bag", command, str(bag))
    assert f"{bag / 'metadata.yaml'}:" in line and expected in line, line
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_player_names_a_malformed_metadata_file(tmp_path):
    """The player exits with one line (exit 2) instead of a traceback."""
    bag, _ = write_bag_dir(tmp_path / "trial", n=20)
    (bag / "metadata.yaml").write_bytes(b"- just\n- a list\n")
    proc = spawn(node_cmd("player", f"bag:={bag}"), stderr=subprocess.PIPE)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    assert f"player: {bag / 'metadata.yaml'}: the top level is a list" in err, err


# item 12 (recover half): a full disk

def _tmpfs(where: Path) -> str:
    """'' when a 1 MiB tmpfs is mounted on ``where``, else why not (not root, mount refused)."""
    if os.geteuid() != 0:
        return "not root"
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(where)],
                          capture_output=True, text=True)
    return "" if done.returncode == 0 else f"mount failed: {done.stderr.strip()}"


def _fill(directory: Path) -> None:
    """Fill the file system of ``directory`` to the last byte."""
    with open(directory / "filler", "wb", buffering=0) as fh:
        for block in (1 << 16, 1):
            try:
                while True:
                    fh.write(bytes(block))
            except OSError:
                pass


def _file_size_limit(limit: int):
    def preexec():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write past the limit then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


@pytest.fixture
def full_disk(tmp_path, record_property):
    """(method, directory on a full disk, preexec_fn): a small full tmpfs when running as root and
    mount works (ENOSPC), else RLIMIT_FSIZE of 4 kB on the recover process (EFBIG)."""
    disk = tmp_path / "disk"
    why_not = _tmpfs(disk)
    method = "tmpfs ENOSPC" if not why_not else f"RLIMIT_FSIZE EFBIG ({why_not})"
    record_property("enospc_method", method)
    print(f"full disk made with: {method}")
    try:
        if why_not:
            disk.mkdir(exist_ok=True)
        yield method, disk, (None if not why_not else _file_size_limit(4096))
    finally:
        if not why_not:
            subprocess.run(["umount", str(disk)], check=True)


@pytest.mark.parametrize("mode", ["-o", "in place"])
def test_recover_on_a_full_disk_stops_cleanly(tmp_path, full_disk, mode):
    """On main: an OSError traceback and a 0-byte (or partial) .recovering file left behind."""
    method, disk, preexec = full_disk
    if mode == "-o":
        src = tmp_path / "cut.mcap"
        write_bag(src)
        args, target = [str(src), "-o", str(disk / "fixed.mcap")], disk
    else:
        made, _ = write_bag_dir(tmp_path / "trial")   # written where there is room (a live writer
        bag = Path(shutil.copytree(made, disk / "trial"))  # reserves 1 MiB ahead), then put on the small disk
        src = next(bag.glob("*.mcap"))
        args, target = [str(bag)], bag
    truncate(src)
    if preexec is None:
        _fill(disk)
    before = src.read_bytes()
    listing = sorted(p.name for p in target.iterdir())
    done = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "bag", "recover", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, preexec_fn=preexec)
    line = done.stderr.strip().splitlines()[0]
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    expected = "disk full (ENOSPC)" if preexec is None else "disk full (EFBIG)"
    assert f"{src}: failed: cannot write" in line and expected in line and "untouched" in line, (method, line)
    if mode == "in place":  # metadata.yaml is left as it was, and the stderr line says so
        assert done.stderr.strip().splitlines()[1:] == [f"{target / 'metadata.yaml'}: failed: left as it was: "
                                                        "a file of the bag was not recovered"]
    else:
        one_line(done.stderr)
    assert src.read_bytes() == before
    assert sorted(p.name for p in target.iterdir()) == listing, method


# the registry of what this file tries, for docs/reliability.md (tools/reliability_table.py)
HOSTILE_CASES = [
    *[Case(f"bag {c}", f"metadata.yaml lists {what}", "exit 2, one line: outside the bag directory; the file untouched",
           f"test_metadata_paths_leading_out_of_the_bag_are_refused[{k}-{c}]")
      for k, what in OUTSIDE_KINDS.items() for c in ("info", "recover")],
    *[Case("bag recover", f"-o onto its own input ({a})", "exit 2, one line: same file; the input untouched",
           f"test_recover_refuses_to_write_over_its_input[{a}]") for a in ("same path", "hardlink", "symlink")],
    *[Case("bag recover", f"-o {k.replace('-', ' ')}", f"exit 2, one line: {e}; nothing written",
           f"test_recover_output_into_a_missing_directory_or_onto_a_directory[{k}]") for k, (_, e) in OUTPUTS.items()],
    *[Case("bag recover", f"{k.replace('-', ' ')} input", f"exit 2, one line: {e}; nothing written",
           f"test_recover_refuses_input_that_is_not_mcap[{k}]") for k, (_, e) in NOT_MCAP.items()],
    *[Case("bag recover", f"a damaged chunk ({k})", f"exit 0, recovered, every readable message kept; {t.format(lost='N')}",
           f"test_recover_rewrites_a_bag_with_a_damaged_chunk[{k}]") for k, t in DAMAGE.items()],
    Case("bag recover", "a bag directory with a damaged chunk", "exit 0, recovered in place, the original kept",
         "test_recover_rewrites_a_bag_directory_with_a_damaged_chunk_in_place"),
    *[Case(f"bag {c}", f"metadata.yaml: {name}", f"exit 2, one line naming metadata.yaml: {e}",
           f"test_malformed_metadata_is_named[{name}-{c}]") for name, _, e in BAD_METADATA for c in ("info", "recover")],
    Case("player", "metadata.yaml a top-level list", "exit 2, one line naming metadata.yaml",
         "test_player_names_a_malformed_metadata_file"),
    *[Case("bag recover", f"a full disk ({m})", "exit 1, one line: disk full; no partial file, the input untouched",
           f"test_recover_on_a_full_disk_stops_cleanly[{m}]") for m in ("-o", "in place")],
]
