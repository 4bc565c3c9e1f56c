"""Property-based fuzzing of bag metadata (issue 17): whatever ``metadata.yaml`` holds (binary, YAML-ish
text, or well-formed YAML with arbitrary ``relative_file_paths``), `bag info`'s reader and `bag recover`
either succeed or raise BagReadError, and never open, rename or remove a path outside the bag
directory (watched with an audit hook). Bounded: a few hundred examples, a few seconds."""

from __future__ import annotations

import functools
import os
import shutil
import sys
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, Phase, event, example, given, settings
from hypothesis import strategies as st
from hostile_cases import Case
from nodes_io_fixtures import ROOT, T0_NS, marker_frame

from wheelchair_ros.bags.reading import BagReadError, bag_files, bag_info, iter_messages
from wheelchair_ros.bags.recover import recover

# bounded: no shrinking (a failure is reported as found), no example database
FUZZ = settings(max_examples=60, deadline=None, database=None, phases=(Phase.explicit, Phase.generate),
                suppress_health_check=[HealthCheck.too_slow])
WATCHED = {"open": 0, "os.rename": 0, "os.replace": 0, "os.remove": 0, "os.link": 1, "os.symlink": 1,
           "os.truncate": 0, "os.mkdir": 0, "os.rmdir": 0}  # audit event -> index of its path argument
_touched: list[str] | None = None


def _audit(event: str, args: tuple) -> None:
    if _touched is not None and event in WATCHED:
        path = args[WATCHED[event]]
        if isinstance(path, (str, bytes, os.PathLike)):
            _touched.append(os.path.realpath(os.fsdecode(path)))
        if event in ("os.rename", "os.replace") and isinstance(args[1], (str, bytes, os.PathLike)):
            _touched.append(os.path.realpath(os.fsdecode(args[1])))


sys.addaudithook(_audit)
# what the interpreter may open during a call besides the bag: lazily imported modules
CODE = tuple(os.path.realpath(p) + os.sep for p in {sys.prefix, sys.base_prefix, str(ROOT), sys.exec_prefix})


@functools.lru_cache(maxsize=1)
def templates() -> dict[str, bytes]:
    """The bytes of an intact and of a truncated one-chunk MCAP file."""
    from rclpy.serialization import serialize_message

    from wheelchair_ros.bags.writer import BagWriter

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "a.mcap"
        with BagWriter(path, flush_interval=None) as w:
            w.add_topic("/wheelchair/markers/raw", "wheelchair_msgs/msg/MarkerFrame")
            for k in range(5):
                w.write("/wheelchair/markers/raw", serialize_message(marker_frame(k, k, T0_NS + k)), T0_NS + k)
        intact = path.read_bytes()
    return {"intact": intact, "truncated": intact[: len(intact) * 2 // 3]}


NAMES = ["a.mcap", "b.mcap", "link_in.mcap", "link_out.mcap", "../outside.mcap", "{outside}", "/etc/passwd",
         "sub", "sub/../a.mcap", "./a.mcap", "", ".", "..", "missing.mcap", "a.mcap\0x", "metadata.yaml",
         "fifo", "../bag/a.mcap", "a.mcap/", "//a.mcap", "~/a.mcap", "x" * 300]
entry = st.one_of(st.sampled_from(NAMES), st.text(max_size=12), st.integers(), st.none(), st.booleans(),
                  st.floats(allow_nan=True), st.lists(st.sampled_from(NAMES), max_size=2),
                  st.dictionaries(st.text(max_size=3), st.text(max_size=3), max_size=2))
file_lists = st.lists(st.one_of(st.sampled_from(NAMES[:3]), st.sampled_from(NAMES), entry), max_size=4)
metadata_doc = st.one_of(
    st.fixed_dictionaries({"rosbag2_bagfile_information": st.fixed_dictionaries(
        {"version": st.just(9), "relative_file_paths": st.one_of(file_lists, entry)})}),
    st.fixed_dictionaries({"rosbag2_bagfile_information": entry}),
    st.dictionaries(st.text(max_size=8), entry, max_size=3),
    st.lists(entry, max_size=3), entry)
yamlish = st.text(alphabet=":-[]{}!&*#|>'\"\n\t %@`,?.\\/ab09\x00\x85\ufeff", max_size=120)


def _world(tmp: Path) -> tuple[Path, dict[str, bytes]]:
    """A bag directory (an intact and a truncated file, symlinks in and out, a subdirectory, a FIFO)
    and the files beside it that the metadata must never reach; returns (bag, outside path -> bytes)."""
    bag, files = tmp / "bag", templates()
    (bag / "sub").mkdir(parents=True)
    (bag / "a.mcap").write_bytes(files["intact"])
    (bag / "b.mcap").write_bytes(files["truncated"])
    (tmp / "outside.mcap").write_bytes(files["truncated"])
    (bag / "link_in.mcap").symlink_to("a.mcap")
    (bag / "link_out.mcap").symlink_to(tmp / "outside.mcap")
    os.mkfifo(bag / "fifo")
    return bag, {str(tmp / "outside.mcap"): files["truncated"]}


def all_messages(bag: Path) -> list:
    return list(iter_messages(bag))


def _check(bag: Path, outside: dict[str, bytes]) -> None:
    """Every bag call succeeds or raises BagReadError, touching nothing outside ``bag``."""
    global _touched
    base = os.path.realpath(bag) + os.sep
    _touched = []
    try:
        for call in (bag_files, bag_info, all_messages, recover):
            try:
                result = call(bag)
            except BagReadError as exc:
                assert str(exc).strip() and "\n" not in str(exc)
                event(f"{call.__name__}: BagReadError")
                continue
            event(f"{call.__name__}: success")
            if call is bag_files:
                assert all(os.path.realpath(f).startswith(base) for f in result), result
    finally:
        touched, _touched = _touched, None
    strays = [p for p in touched if not p.startswith(base) and not p.startswith(CODE)]
    assert not strays, strays
    for path, data in outside.items():
        assert Path(path).read_bytes() == data
    assert sorted(os.listdir(bag.parent)) == ["bag", "outside.mcap"]


def _run(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bag, outside = _world(Path(tmp))
        (bag / "metadata.yaml").write_bytes(content.replace(b"{outside}", next(iter(outside)).encode()))
        _check(bag, outside)
        shutil.rmtree(bag)


def _listing(*names):
    return {"rosbag2_bagfile_information": {"version": 9, "relative_file_paths": list(names)}}


def _dump(doc) -> bytes:
    return yaml.safe_dump(doc, allow_unicode=True).encode("utf-8", "surrogatepass")


@FUZZ
@given(names=file_lists)
@example(names=["a.mcap", "b.mcap"])            # b.mcap recovered in place
@example(names=["a.mcap", "../outside.mcap"])   # the inputs
@example(names=["{outside}"])
@example(names=["link_out.mcap"])
def test_fuzz_arbitrary_relative_file_paths(names):
    _run(_dump(_listing(*names)))


@FUZZ
@given(doc=metadata_doc)
def test_fuzz_well_formed_yaml_of_any_shape(doc):
    _run(_dump(doc))


@FUZZ
@given(content=st.one_of(st.binary(max_size=200), yamlish.map(lambda s: s.encode("utf-8", "surrogatepass")),
                         yamlish.map(lambda s: b"rosbag2_bagfile_information:\n  relative_file_paths: "
                                     + s.encode("utf-8", "surrogatepass"))))
@example(content=b"rosbag2_bagfile_information: [a.mcap\n")   # the malformed variants
@example(content=b"- rosbag2_bagfile_information\n")
@example(content=b"relative_file_paths: [a.mcap]\n")
@example(content=b"rosbag2_bagfile_information:\n  relative_file_paths: [\xa2]\n")
def test_fuzz_arbitrary_metadata_bytes(content):
    _run(content)


HOSTILE_CASES = [
    Case("bag metadata (fuzz)", f"{FUZZ.max_examples} generated relative_file_paths lists (+4 explicit)",
         "BagReadError or success; nothing outside the bag opened, renamed or removed",
         "test_fuzz_arbitrary_relative_file_paths"),
    Case("bag metadata (fuzz)", f"{FUZZ.max_examples} generated YAML documents of any shape",
         "BagReadError or success; nothing outside the bag touched", "test_fuzz_well_formed_yaml_of_any_shape"),
    Case("bag metadata (fuzz)", f"{FUZZ.max_examples} generated byte strings and YAML-ish texts (+4 explicit)",
         "BagReadError or success; nothing outside the bag touched", "test_fuzz_arbitrary_metadata_bytes"),
]
