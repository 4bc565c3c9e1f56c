"""Small inputs for the report tests, each made once per test process (shared by test_report.py and
test_report_browser.py): a solve --json of the default stroke, a short recorded bag (a 2 s
synthetic trial's raw markers, a /diagnostics status with drop counters, one live cycle), its
analysis (written by the bag report's re-run: an analyze output directory), an inverse --json
of that analysis's first cycle, a 3 x 3 serial search folder and the ktk session's calibration. Everything goes through the real CLI (in-process)."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BAG_SECONDS = 2.0       # four cycles of the synthetic stroke: enough for the animation and the tables
DROPPED = 3             # the frames_dropped the bag's /diagnostics says
_made: dict[str, Path] = {}
_work = Path(tempfile.mkdtemp(prefix="report_tests_"))


def cli(*argv: str) -> tuple[int, str, str]:
    """``wheelchair-ros ARGV`` in this process: (exit code, stdout, stderr)."""
    from wheelchair_ros import cli as wcli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = wcli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def stroke_json() -> Path:
    if "stroke_json" not in _made:
        code, out, err = cli("solve", "--params", str(ROOT / "config" / "piston_cycle_1.yaml"), "--json")
        assert code == 0, err
        path = _work / "stroke.json"
        path.write_text(out)
        _made["stroke_json"] = path
    return _made["stroke_json"]


def write_bag(path: Path) -> dict:
    """The bag: raw MarkerFrames of a short synthetic trial at its capture stamps, two
    /diagnostics arrays (the second with frames_dropped), one cycles message. Returns what it holds."""
    from rclpy.serialization import serialize_message

    sys.path.insert(0, str(ROOT / "tools"))
    from make_sample_bag import RESOLUTION, TOPIC, frame_stamps, sample_trial

    from wheelchair_msgs.msg import CycleSummary
    from wheelchair_ros.bags.writer import BagWriter
    from wheelchair_ros.nodes.cdr import MarkerWriter, header_bytes
    from wheelchair_ros.nodes.guard import diagnostic_array
    from wheelchair_ros.nodes.qos import qos_list_to_yaml, qos_profile

    trial, _ = sample_trial(duration=BAG_SECONDS)
    stamps = frame_stamps(trial.n_frames, trial.rate)
    cdr = MarkerWriter()
    qos = qos_list_to_yaml([qos_profile("reliable", 100)])
    cycle = CycleSummary(cycle_index=0)
    cycle.parameters.wheel_speed = 21.7
    cycle.parameters.hub_distance = 0.49
    with BagWriter(path, flush_interval=None) as bag:
        bag.add_topic(TOPIC, "wheelchair_msgs/msg/MarkerFrame", qos)
        bag.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", qos)
        bag.add_topic("/wheelchair/cycles", "wheelchair_msgs/msg/CycleSummary", qos)
        for k in range(trial.n_frames):
            bag.write(TOPIC, cdr.marker_frame(header_bytes(int(stamps[k]), "lab"), trial.first_frame + k,
                                              tuple(trial.labels), np.round(trial.positions[k], RESOLUTION),
                                              trial.valid[k]), int(stamps[k]))
        for k, dropped in ((10, 0), (trial.n_frames - 1, DROPPED)):
            arr = diagnostic_array(int(stamps[k]), "filter_projection: input", "ok", {"frames_dropped": dropped,
                                                                                      "bad_input_total": 0})
            bag.write("/diagnostics", serialize_message(arr), int(stamps[k]))
        bag.write("/wheelchair/cycles", serialize_message(cycle), int(stamps[-1]))
    return {"frames": trial.n_frames}


def bag_report() -> Path:
    """The bag and its report's folder (index.html, analysis/)."""
    if "bag_report" not in _made:
        bag = _work / "trial.mcap"
        write_bag(bag)
        _made["bag"] = bag
        code, out, err = cli("report", str(bag), "--out", str(_work / "report_bag"))
        assert code == 0, err
        _made["bag_report"] = _work / "report_bag"
    return _made["bag_report"]


def analysis() -> Path:
    return bag_report() / "analysis"


def inverse_json() -> Path:
    if "inverse_json" not in _made:
        a = analysis()
        code, out, err = cli("inverse", str(a / "inverse" / "cycle_000.csv"), "--phases", "8",
                             "--params", str(a / "stroke_parameters.yaml"), "--json")
        assert code == 0, err
        path = _work / "inverse.json"
        path.write_text(out)
        assert json.loads(out)["success"]
        _made["inverse_json"] = path
    return _made["inverse_json"]


def report(kind: str) -> Path:
    """The report folder of one kind (stroke, inverse, trial, bag, search, calibration), made once."""
    key = f"report_{kind}"
    if kind == "bag":
        return bag_report()
    if key not in _made:
        source = {"stroke": stroke_json, "inverse": inverse_json, "trial": analysis, "search": search_dir,
                  "calibration": calibration_file}[kind]()
        code, out, err = cli("report", str(source), "--out", str(_work / key))
        assert code == 0, err
        _made[key] = _work / key
    return _made[key]


SEARCH_VARY = ("upper_arm_end_angle_deg=-45:-25:3", "release1_time=0.08,0.16,0.6")
"""A 3 x 3 grid: two Release 1 times that solve and one (0.6 s) longer than the recovery, so three
points are `invalid` (cheap: refused before solving) and the counts have two kinds."""
KTK = ROOT / "test" / "data" / "ktk"
KTK_PROBING = {"acromion": "acromion_R", "medial_epicondyle": "medial_epicondyle_R", "olecranon": "olecrane_R",
               "radial_styloid": "radial_styloid_R", "ulnar_styloid": "ulnar_styloid_R"}


def search_dir() -> Path:
    """A serial 3 x 3 `wheelchair-ros search --out` folder with the best point exported."""
    if "search" not in _made:
        out = _work / "search"
        argv = ["search", "--params", str(ROOT / "config" / "piston_cycle_1.yaml"), "--backend", "serial",
                "--export-best", "1", "--out", str(out)]
        for v in SEARCH_VARY:
            argv += ["--vary", v]
        code, _, err = cli(*argv)
        assert code == 0, err
        _made["search"] = out
    return _made["search"]


def calibration_file() -> Path:
    """The ktk session's calibration, made by `wheelchair-ros calibrate` as test_cast_cli makes it."""
    if "calibration" not in _made:
        out = _work / "calibration_ktk.yaml"
        argv = ["calibrate", "--static", str(KTK / "kinematics_racing_static.c3d"), "--probe",
                str(KTK / "probe_ktk.yaml"), "--clusters", str(KTK / "clusters_ktk.yaml"), "--no-plot",
                "--out", str(out)]
        for name, stem in KTK_PROBING.items():
            argv += ["--probing", f"{name}={KTK / f'kinematics_racing_probing_{stem}.c3d'}"]
        code, _, err = cli(*argv)
        assert code == 0, err
        _made["calibration"] = out
    return _made["calibration"]
