"""Every command against a table of bad input, in-process: one line on stderr naming the file,
field or option and what is wrong, a non-zero exit code, no traceback (issue 17, items 11 and 14).
The error is the last stderr line; only progress notes may precede it (no usage block, no warning).

Each row of :data:`ROWS` is ``(id, argv, exit code, expected text)``; ``{d}`` in argv is the
directory of the bad files of :data:`FILES`, ``{root}`` the checkout. The rows are exported as
``HOSTILE_CASES`` for ``tools/reliability_table.py`` (docs/reliability.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from hostile_cases import Case
from wheelchair_ros import cli

ROOT = Path(__file__).resolve().parents[1]
MARKERS = (ROOT / "config" / "markers_thesis.yaml").read_text()
ATHLETE = (ROOT / "config" / "athlete_piston.yaml").read_text()
CYCLE_HEAD = "# release_time_s: 0.03\nt_s,upper_arm_deg,forearm_deg,wheel_deg\n"
TRIAL_HEAD = "# rate: 120\nframe,time,C7_x,C7_y,C7_z\n"

FILES: dict[str, str | bytes] = {
    # YAML that is no stroke parameter file (item 14)
    "invalid.yaml": "parameters: [\n",
    "tabs.yaml": "parameters:\n\twheel_speed_deg_s: 1244.1\n",
    "deep.yaml": "parameters: " + "[" * 500 + "]" * 500 + "\n",
    "list.yaml": "- parameters\n- solver\n",
    "string.yaml": "piston cycle 1\n",
    "pyobject.yaml": "parameters: !!python/object/apply:os.system ['echo pwned']\n",
    "section_list.yaml": "parameters: [1, 2]\n",
    "not_utf8.yaml": b"parameters:\n  wheel_speed_deg_s: \xa2\xff\n",
    # trials and recorded cycles
    "header_only.csv": TRIAL_HEAD,
    "short.csv": TRIAL_HEAD + "1,0,1,2,3\n2,0.008333,1,2,3\n",
    "rate.csv": "# rate: fast\nframe,time,A_x,A_y,A_z\n1,0,1,2,3\n",
    "cut.csv": "# rate: 120\nframe,time,C7_x,C7_y,C7_z,L5_x,L5_y\n1,0,1,2,3,4,5\n",
    "not_utf8.csv": b"# rate: 120\nframe,time,C7_x,C7_y,C7_z\n1,0,\xa2,2,3\n",
    "notes.c3d": "a text file, not a C3D\n" * 40,
    "truth.yaml": "not: a trial\n",
    "cycle_header_only.csv": CYCLE_HEAD,
    "cycle_ok.csv": CYCLE_HEAD + "0,-40,-80,30\n0.05,-41,-81,31\n0.1,-42,-82,32\n",
    "cycle_nan.csv": CYCLE_HEAD + "0,-40,-80,30\nnan,-41,-81,31\n0.1,-42,-82,32\n",
    "cycle_words.csv": CYCLE_HEAD + "0,-40,-80,30\n0.05,up,down,31\n",
    "cycle_bad_release.csv": "# release_time_s: soon\nt_s,upper_arm_deg,forearm_deg,wheel_deg\n0,1,2,3\n1,1,2,3\n",
    # marker sets and athletes
    "markers_labels7.yaml": MARKERS.replace("LMEP:  {labels: [LMEP]}", "LMEP:  {labels: 7}"),
    "markers_role5.yaml": MARKERS.replace("LMEP:  {labels: [LMEP]}", "LMEP: 5"),
    "markers_no_l5.yaml": MARKERS.replace("  L5:    {labels: [L5, T8]}              # T8 may serve when L5 is not taped\n", ""),
    "markers_nan_ref.yaml": MARKERS.replace("horizon_reference: [-1.0, 0.0, 0.0]", "horizon_reference: [.nan, 0.0, 0.0]"),
    "markers_inf_ref.yaml": MARKERS.replace("horizon_reference: [-1.0, 0.0, 0.0]", "horizon_reference: [-.inf, 0, 0]"),
    "markers_word_ref.yaml": MARKERS.replace("horizon_reference: [-1.0, 0.0, 0.0]", "horizon_reference: [a, b, c]"),
    "markers_scalar_ref.yaml": MARKERS.replace("horizon_reference: [-1.0, 0.0, 0.0]", "horizon_reference: 3"),
    "markers_maybe.yaml": MARKERS.replace("optional: true}   #", "optional: maybe}   #"),
    "markers_syntax.yaml": MARKERS + "roles: [\n",
    "markers_not_utf8.yaml": MARKERS.encode() + b"# \xa2\xff\n",
    "athlete_negative.yaml": ATHLETE.replace("mass: 2.077", "mass: -2.077"),
    # bags
    "garbage.mcap": b"garbage" * 100,
    "text.mcap": "a text file\n" * 20,
    "meta_syntax/metadata.yaml": "rosbag2_bagfile_information: [\n",
    "meta_no_key/metadata.yaml": "something_else: {version: 5}\n",
    "meta_list/metadata.yaml": "- rosbag2_bagfile_information\n",
    "meta_relative/metadata.yaml": ("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n"
                                    "  relative_file_paths: [../victim.mcap]\n"),
    # something to write under
    "a_file": "",
}

BAG = "--source bag:{d}/garbage.mcap --one-process --nodes marker_source"
IMPACT = "--angles-deg -43.575 -85.825 37.711 --velocities-deg -509.160 686.557 1211.613 --hub chain"
SOLVE = "solve --params {root}/config/piston_cycle_1.yaml"
CYCLE = "inverse {d}/cycle_nan.csv --phases 4 --params"
MSET = "analyze {d}/short.csv --no-plots --out {d}/o --markers {d}"

# (id, argv, exit code, expected text in the one line)
ROWS: list[tuple] = [
    # ---- item 14: solve/inverse --params given invalid, tab-indented, deeply nested YAML, a list, a string, a tag
    ("solve-params-invalid", "solve --params {d}/invalid.yaml", 2, "invalid.yaml:2:1: not valid YAML"),
    ("solve-params-tabs", "solve --params {d}/tabs.yaml", 2, "tabs.yaml:2:1: not valid YAML: while scanning"),
    ("solve-params-deep", "solve --params {d}/deep.yaml", 2, "deep.yaml"),
    ("solve-params-list", "solve --params {d}/list.yaml", 2, "list.yaml: the top level must be a mapping"),
    ("solve-params-string", "solve --params {d}/string.yaml", 2, "string.yaml: the top level must be a mapping"),
    ("solve-params-pyobject", "solve --params {d}/pyobject.yaml", 2,
     "pyobject.yaml:1:13: not valid YAML: could not determine a constructor for the tag"),
    ("solve-params-section-list", "solve --params {d}/section_list.yaml", 2, "'parameters' must be a mapping"),
    ("solve-params-not-utf8", "solve --params {d}/not_utf8.yaml", 2, "not_utf8.yaml: not readable as YAML text: invalid start byte at byte 33"),
    ("solve-params-missing", "solve --params {d}/nothing.yaml", 2, "no configuration file"),
    ("solve-params-directory", "solve --params {d}", 2, "(a directory)"),
    ("inverse-params-invalid", CYCLE + " {d}/invalid.yaml", 2, "invalid.yaml:2:1: not valid YAML"),
    ("inverse-params-tabs", CYCLE + " {d}/tabs.yaml", 2, "tabs.yaml:2:1: not valid YAML"),
    ("inverse-params-deep", CYCLE + " {d}/deep.yaml", 2, "deep.yaml"),
    ("inverse-params-list", CYCLE + " {d}/list.yaml", 2, "list.yaml: the top level must be a mapping"),
    ("inverse-params-string", CYCLE + " {d}/string.yaml", 2, "string.yaml: the top level must be a mapping"),
    ("inverse-params-pyobject", CYCLE + " {d}/pyobject.yaml", 2, "could not determine a constructor"),
    # ---- item 14: --plot into a missing directory (refused before the work)
    ("solve-plot-missing-dir", SOLVE + " --plot {d}/missing/stroke.png", 2,
     "argument --plot: '{d}/missing/stroke.png': no directory {d}/missing"),
    ("solve-plot-onto-dir", SOLVE + " --plot {d}", 2, "argument --plot: '{d}': is a directory"),
    ("synth-plot-missing-dir", "synth --out {d}/s --duration 1 --plot {d}/missing/t.png", 2,
     "argument --plot: '{d}/missing/t.png': no directory"),
    # ---- item 14: a CSV with a header and no rows
    ("analyze-csv-header-only", "analyze {d}/header_only.csv --no-plots --out {d}/o", 2,
     "header_only.csv: a header but no data rows"),
    ("inverse-csv-header-only", "inverse {d}/cycle_header_only.csv --phases 4", 2,
     "cycle_header_only.csv': 0 data rows after the header"),
    # ---- item 14: labels: 7 in a marker set
    ("analyze-markers-labels-7", MSET + "/markers_labels7.yaml", 2,
     "markers_labels7.yaml: role 'LMEP' needs a non-empty list of labels, got 7"),
    ("launch-markers-labels-7", "launch pipeline " + BAG + " --markers {d}/markers_labels7.yaml", 2,
     "role 'LMEP' needs a non-empty list of labels, got 7"),
    # ---- item 14: malformed metadata.yaml for bag info / bag recover; recover -o into a missing dir or a dir
    ("bag-info-meta-syntax", "bag info {d}/meta_syntax", 2, "meta_syntax"),
    ("bag-info-meta-no-key", "bag info {d}/meta_no_key", 2, "rosbag2_bagfile_information"),
    ("bag-info-meta-list", "bag info {d}/meta_list", 2, "meta_list"),
    ("bag-recover-meta-syntax", "bag recover {d}/meta_syntax", 2, "meta_syntax"),
    ("bag-recover-meta-no-key", "bag recover {d}/meta_no_key", 2, "rosbag2_bagfile_information"),
    ("bag-recover-meta-list", "bag recover {d}/meta_list", 2, "meta_list"),
    ("bag-info-meta-outside", "bag info {d}/meta_relative", 2, "../victim.mcap"),
    ("bag-recover-out-missing-dir", "bag recover {d}/garbage.mcap -o {d}/missing/x.mcap", 2, "missing"),
    ("bag-recover-out-onto-dir", "bag recover {d}/garbage.mcap -o {d}", 2, "directory"),
    ("bag-info-garbage", "bag info {d}/garbage.mcap", 2, "garbage.mcap: not a readable MCAP file"),
    # ---- item 14: dds-check --count 0 and -5
    ("dds-check-count-0", "dds-check --count 0", 2, "argument --count: '0' must be at least 1"),
    ("dds-check-count-neg", "dds-check --count -5", 2, "argument --count: '-5' must be at least 1"),
    ("dds-check-markers-0", "dds-check --markers 0", 2, "argument --markers: '0' must be at least 1"),
    ("dds-check-timeout-nan", "dds-check --timeout nan", 2, "argument --timeout: 'nan' is not a finite number"),
    # ---- item 14: launch --record into an unwritable place (recorder branch: refused before the nodes start)
    ("launch-record-proc", "launch pipeline " + BAG + ",recorder --record /proc/wheelchair", 2, "/proc/wheelchair"),
    # ---- item 14: synth --duration 1e9 (894 GiB); qtm:host:notaport; a bad or missing --params-file
    ("synth-duration-1e9", "synth --out {d}/s --duration 1e9", 2,
     "argument --duration: '1e+09': 1.2e+11 frames at 120 Hz; at most 360000"),
    ("launch-qtm-notaport", "launch pipeline --source qtm:host:notaport --one-process", 2,
     "source 'qtm:host:notaport': expected qtm:HOST[:PORT] with PORT a whole number 1-65535"),
    ("launch-qtm-port-0", "launch pipeline --source qtm:host:0", 2, "PORT a whole number 1-65535"),
    ("launch-qtm-no-host", "launch pipeline --source qtm::22223", 2, "got host ''"),
    ("launch-params-file-missing", "launch pipeline " + BAG + " --params-file {d}/nothing.yaml", 2,
     "argument --params-file: '{d}/nothing.yaml': no such file"),
    ("launch-params-file-dir", "launch pipeline " + BAG + " --params-file {d}", 2, "is a directory"),
    ("launch-params-file-invalid", "launch pipeline " + BAG + " --params-file {d}/invalid.yaml", 2,
     "invalid.yaml:2:1: not valid YAML"),
    ("launch-params-file-list", "launch pipeline " + BAG + " --params-file {d}/list.yaml", 2,
     "must be a mapping of node names to ros__parameters, got a list"),
    ("launch-params-file-not-utf8", "launch pipeline " + BAG + " --params-file {d}/not_utf8.yaml", 2,
     "not_utf8.yaml: not readable as YAML text: invalid start byte at byte 33"),
    # ---- item 14: decode errors name the file
    ("analyze-csv-not-utf8", "analyze {d}/not_utf8.csv --no-plots --out {d}/o", 2,
     "not_utf8.csv: not UTF-8 text: invalid start byte at byte"),
    ("analyze-markers-not-utf8", MSET + "/markers_not_utf8.yaml", 2,
     "markers_not_utf8.yaml: not readable as YAML text: invalid start byte at byte"),
    ("analyze-athlete-not-utf8", "analyze {d}/short.csv --no-plots --out {d}/o --athlete {d}/not_utf8.yaml", 2,
     "not_utf8.yaml: not readable as YAML text: invalid start byte at byte 33"),
    ("impact-config-not-utf8", "impact " + IMPACT + " --config {d}/not_utf8.yaml", 2,
     "not_utf8.yaml: not readable as YAML text: invalid start byte at byte 33"),
    ("inverse-trajectory-not-utf8", "inverse {d}/not_utf8.csv --phases 4", 2, "not_utf8.csv': not UTF-8 text"),
    # ---- item 11: non-finite and zero values
    ("launch-rate-nan", "launch pipeline " + BAG + " --rate nan", 2, "argument --rate: 'nan' is not a finite number"),
    ("launch-rate-0", "launch pipeline " + BAG + " --rate 0", 2, "argument --rate: '0' must be a positive number"),
    ("launch-rate-inf", "launch pipeline " + BAG + " --rate inf", 2, "argument --rate: 'inf' is not a finite number"),
    ("analyze-horizon-reference-nan", MSET + "/markers_nan_ref.yaml", 2,
     "markers_nan_ref.yaml: horizon_reference must be a finite, non-zero 3-vector, got (nan, 0.0, 0.0)"),
    ("analyze-horizon-reference-inf", MSET + "/markers_inf_ref.yaml", 2, "must be a finite, non-zero 3-vector"),
    ("launch-horizon-reference-nan", "launch pipeline " + BAG + " --markers {d}/markers_nan_ref.yaml", 2,
     "horizon_reference must be a finite, non-zero 3-vector"),
    ("impact-velocity-1e308", "impact --angles-deg -43.575 -85.825 37.711 --velocities-deg 1e308 686.557 1211.613"
     " --hub chain", 2, "argument --velocities-deg: '1e308' is out of range: |value| <= 100000"),
    ("impact-velocity-nan", "impact --angles-deg -43.575 -85.825 37.711 --velocities-deg 1 nan 3", 2,
     "argument --velocities-deg: 'nan' is not a finite number"),
    ("impact-angle-1e308", "impact --angles-deg 1e308 -85.825 37.711 --velocities-deg 1 2 3", 2,
     "argument --angles-deg: '1e308' is out of range: |value| <= 3600"),
    ("impact-hub-nan", "impact --angles-deg -43.575 -85.825 37.711 --velocities-deg 1 2 3 --hub nan,0", 2,
     "'--hub' = 'nan,0': must be configured, chain, none or X,Y (two finite numbers, m)"),
    ("demo-rate-0", "demo --rate 0 --bag {d}/nothing.mcap", 2, "argument --rate: '0' must be a positive number"),
    ("demo-rate-nan", "demo --rate nan --bag {d}/nothing.mcap", 2, "argument --rate: 'nan' is not a finite number"),
    ("demo-bag-garbage", "demo --bag {d}/garbage.mcap", 2, "garbage.mcap: not a readable MCAP file"),
    ("demo-bag-text", "demo --bag {d}/text.mcap", 2, "text.mcap: not a readable MCAP file"),
    ("demo-bag-missing", "demo --bag {d}/nothing.mcap", 2, "argument --bag: '{d}/nothing.mcap': no such file"),
    ("synth-duration-nan", "synth --out {d}/s --duration nan", 2, "argument --duration: 'nan' is not a finite number"),
    ("synth-rate-inf", "synth --out {d}/s --rate inf", 2, "argument --rate: 'inf' is not a finite number"),
    ("synth-rate-0", "synth --out {d}/s --rate 0", 2, "argument --rate: '0' must be a positive number"),
    ("synth-duration-short", "synth --out {d}/s --duration 0.2", 2, "too few to place occlusions"),
    ("synth-duration-neg", "synth --out {d}/s --duration -1", 2, "argument --duration: '-1' must be a positive number"),
    ("synth-noise-neg", "synth --out {d}/s --noise-mm -1", 2, "argument --noise-mm: '-1' must not be negative"),
    ("synth-gaps-neg", "synth --out {d}/s --gaps -1", 2, "argument --gaps: '-1' must be at least 0"),
    ("synth-tilt-inf", "synth --out {d}/s --tilt-deg inf 0", 2, "argument --tilt-deg: 'inf' is not a finite number"),
    ("inverse-release-time-nan", "inverse {d}/cycle_nan.csv --phases 4 --release-time nan", 2,
     "argument --release-time: 'nan' is not a finite number"),
    ("inverse-trajectory-nan", "inverse {d}/cycle_nan.csv --phases 4", 2,
     "cycle_nan.csv': data row 2 is not finite: 'nan,-41,-81,31'"),
    ("inverse-boundaries-nan", "inverse {d}/cycle_nan.csv --boundaries 0,nan,0.1", 2,
     "argument --boundaries: 'nan' is not a finite number"),
    ("analyze-expected-rate-nan", "analyze {d}/short.csv --expected-rate nan", 2,
     "argument --expected-rate: 'nan' is not a finite number"),
    ("analyze-push-distance-0", "analyze {d}/short.csv --push-distance 0", 2,
     "argument --push-distance: '0' must be a positive number"),
    ("analyze-cutoff-inf", "analyze {d}/short.csv --cutoff inf", 2, "'inf' is neither a positive number"),
    # ---- a few more per command
    ("top-unknown-command", "nosuch", 2, "argument COMMAND: invalid choice: 'nosuch'"),
    ("top-discovery-bogus", "--dds-discovery everywhere synth --out {d}/s", 2, "argument --dds-discovery"),
    ("analyze-text-c3d", "analyze {d}/notes.c3d --no-plots --out {d}/o", 2, "not a C3D file"),
    ("analyze-missing-trial", "analyze {d}/nothing.c3d --no-plots --out {d}/o", 2, "no such file"),
    ("analyze-directory-trial", "analyze {d} --no-plots --out {d}/o", 2, "is a directory"),
    ("analyze-unknown-format", "analyze {d}/truth.yaml --no-plots --out {d}/o", 2, "unknown trial format '.yaml'"),
    ("analyze-csv-missing-axis", "analyze {d}/cut.csv --no-plots --out {d}/o", 2, "L5 has x/y"),
    ("analyze-csv-bad-rate", "analyze {d}/rate.csv --no-plots --out {d}/o", 2, "'# rate: fast' is not a number"),
    ("analyze-expected-rate-mismatch", "analyze {d}/short.csv --expected-rate 100 --no-plots --out {d}/o", 2,
     "100 Hz expected but 120 Hz in the trial"),
    ("analyze-cutoff-word", "analyze {d}/short.csv --cutoff abc", 2, "argument --cutoff: 'abc' is neither a positive"),
    ("analyze-cutoff-neg", "analyze {d}/short.csv --cutoff -3", 2, "argument --cutoff: '-3' is neither a positive"),
    ("analyze-max-gap-neg", "analyze {d}/short.csv --max-gap -1", 2, "argument --max-gap: '-1' must be at least 0"),
    ("analyze-expected-rate-word", "analyze {d}/short.csv --expected-rate x", 2,
     "argument --expected-rate: 'x' is not a number"),
    ("analyze-params-file-without-causal", "analyze {d}/short.csv --params-file {d}/list.yaml", 2,
     "argument --params-file: '{d}/list.yaml': goes with --causal"),
    ("analyze-causal-params-list", "analyze {d}/short.csv --causal --params-file {d}/list.yaml --out {d}/o", 2,
     "list.yaml"),
    ("analyze-causal-params-deep", "analyze {d}/short.csv --causal --params-file {d}/deep.yaml --out {d}/o", 2,
     "deep.yaml"),
    ("analyze-athlete-negative-mass", "analyze {d}/short.csv --no-plots --out {d}/o --athlete {d}/athlete_negative.yaml",
     2, "'segments.upper_arm.mass' = -2.077: must be positive"),
    ("synth-out-under-file", "synth --out {d}/a_file/x --duration 1", 2, "a_file/x"),
    ("analyze-markers-role-5", MSET + "/markers_role5.yaml", 2, "role 'LMEP': expected a label"),
    ("analyze-markers-no-l5", MSET + "/markers_no_l5.yaml", 2, "role 'L5' is needed by the trunk plane"),
    ("analyze-markers-word-ref", MSET + "/markers_word_ref.yaml", 2, "horizon_reference must be three numbers"),
    ("analyze-markers-scalar-ref", MSET + "/markers_scalar_ref.yaml", 2, "horizon_reference must be three numbers"),
    ("analyze-markers-optional-maybe", MSET + "/markers_maybe.yaml", 2, "optional must be true or false"),
    ("analyze-markers-syntax", MSET + "/markers_syntax.yaml", 2, "not valid YAML"),
    ("analyze-markers-deep", MSET + "/deep.yaml", 2, "deep.yaml"),
    ("solve-set-no-equals", SOLVE + " --set release1_time_s", 2, "argument --set: 'release1_time_s': expects NAME=VALUE"),
    ("solve-set-unknown", SOLVE + " --set colour=red", 2, "colour = 'red': unknown parameter"),
    ("solve-set-nan", SOLVE + " --set release1_time_s=nan", 2, "release1_time_s = 'nan': must be finite"),
    ("solve-family-samples-1", SOLVE + " --lock-family --family-samples 1", 2,
     "argument --family-samples: '1' must be at least 2"),
    ("solve-no-params", "solve", 2, "the following arguments are required: --params"),
    ("inverse-no-phases", "inverse {d}/cycle_ok.csv", 2, "one of the arguments --phases --boundaries is required"),
    ("inverse-phases-1", "inverse {d}/cycle_nan.csv --phases 1", 2, "argument --phases: '1' must be at least 2"),
    ("inverse-boundaries-words", "inverse {d}/cycle_nan.csv --boundaries 0,x", 2,
     "argument --boundaries: 'x' is not a number"),
    ("inverse-trajectory-words", "inverse {d}/cycle_words.csv --phases 4", 2, "cycle_words.csv': not a table of numbers"),
    ("inverse-release-line-word", "inverse {d}/cycle_bad_release.csv --phases 4", 2,
     "release_time = '# release_time_s: soon': {d}/cycle_bad_release.csv: not a number"),
    ("inverse-trajectory-missing", "inverse {d}/nothing.csv --phases 4", 2, "{d}/nothing.csv: No such file or directory"),
    ("impact-wrong-count", "impact --angles-deg -43.575 -85.825 --velocities-deg 1 2 3", 2,
     "'--angles-deg' = [-43.575, -85.825]: needs 3 values"),
    ("impact-config-missing", "impact " + IMPACT + " --config no_such", 2, "no configuration"),
    ("impact-config-list", "impact " + IMPACT + " --config {d}/list.yaml", 2, "top level must be a mapping, got list"),
    ("impact-config-deep", "impact " + IMPACT + " --config {d}/deep.yaml", 2, "deep.yaml"),
    ("impact-lock-bad", "impact " + IMPACT + " --lock upper_arm", 2, "'--lock' = 'upper_arm': must be PROX:DIST"),
    ("launch-source-kind", "launch pipeline --source tape:x", 2, "source 'tape:x': expected KIND:TARGET"),
    ("launch-unknown-node", "launch pipeline --source bag:x.mcap --nodes bogus", 2, "unknown node(s) bogus"),
    ("launch-max-restarts-neg", "launch pipeline " + BAG + " --max-restarts -1", 2,
     "argument --max-restarts: '-1' must be at least 0"),
    ("launch-recorder-without-record", "launch pipeline " + BAG + ",recorder", 2, "the recorder needs --record DIR"),
    ("bag-no-action", "bag", 2, "the following arguments are required: ACTION"),
]

IDS = [row[0] for row in ROWS]
assert len(IDS) == len(set(IDS)), "row ids must be unique"


def _commands() -> list[str]:
    return [m.NAME for m in cli._command_modules()]


def _command(argv: list[str]) -> str:
    """The subcommand an argv runs, or "" when argparse stops before one (top-level errors)."""
    return argv[0] if argv[0] in _commands() else ""


HOSTILE_CASES = [Case(kind=f"CLI {_command(row[1].split()) or 'wheelchair-ros'}",
              what=row[1].replace("{root}/", "").replace("{d}/", "").replace("{d}", "DIR"),
              expected=f"exit {row[2]}, one line: {row[3]}".replace("{d}/", "").replace("{d}", "DIR"),
              test_id=f"test_bad_input_is_one_line[{row[0]}]")
         for row in ROWS]


def _params():
    for row in ROWS:
        yield pytest.param(*row[1:4], id=row[0])


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad_input")
    for name, content in FILES.items():
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return d


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    """``cli.main(argv)`` in this process: (exit code, stderr); argparse's exit becomes a code."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.mark.timeout(120)
@pytest.mark.parametrize("argv, code, expected", list(_params()))
def test_bad_input_is_one_line(argv, code, expected, bad_files, capsys):
    fill = {"{d}": str(bad_files), "{root}": str(ROOT)}
    for key, value in fill.items():
        expected = expected.replace(key, value)
    args = argv.split()
    for key, value in fill.items():
        args = [a.replace(key, value) for a in args]
    rc, err = run_cli(args, capsys)
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert lines, f"exit {rc} and nothing on stderr"
    command = _command(args)
    prefix = f"wheelchair-ros {command}: error: " if command else "wheelchair-ros: error: "
    assert lines[-1].startswith(prefix), err
    assert expected in lines[-1], err
    others = lines[:-1]           # progress notes a command printed before it failed (analyze: "reading T")
    assert not [line for line in others if "error" in line.lower() or "warning" in line.lower()
                or line.startswith(("usage:", " "))], err
    assert rc == code != 0, err


def _subparsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(argv prefix, parser) of every command and sub-command."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield path + (name,), sub
                yield from _subparsers(sub, path + (name,))


@pytest.mark.parametrize("argv", [p for p, _ in _subparsers(cli.build_parser())], ids=" ".join)
def test_every_command_has_help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    assert out.startswith(f"usage: wheelchair-ros {' '.join(argv)}") and "options:" in out


def test_a_bug_keeps_its_traceback(monkeypatch, tmp_path):
    """No catch-all: an exception that is no input error reaches the caller with its traceback."""
    from wheelchair_ros.commands import synth

    def broken(args):
        return {}["a bug"]

    monkeypatch.setattr(synth, "run", broken)
    with pytest.raises(KeyError, match="a bug"):
        cli.main(["synth", "--out", str(tmp_path)])


def test_project_errors_share_one_base():
    from wheelchair_ros.analysis.errors import AnalysisError
    from wheelchair_ros.errors import OptionError, WheelchairError
    from wheelchair_ros.model import ModelError
    from wheelchair_ros.model.clinical import StrokeParameterError

    for cls in (AnalysisError, ModelError, StrokeParameterError, OptionError):
        assert issubclass(cls, WheelchairError) and issubclass(cls, ValueError)
    assert set(cli.input_errors()) >= {WheelchairError, OSError}

