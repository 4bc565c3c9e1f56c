"""`wheelchair-ros report`: the page of each kind holds what issue 16 item 3 asks, checked against
independent numbers (the JSON results, the bag's own counts, the pushrim's radius), and bad input is
refused by name with no index.html written."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import report_fixtures as fx
from hostile_cases import Case

pytestmark = pytest.mark.timeout(600)

NOTHING = "exit 2, one line naming it, no index.html"
HOSTILE_CASES = [
    Case("CLI report", "a search folder without search.parquet", f"{NOTHING}: the missing table and how to write it",
         "test_a_search_folder_without_its_table_is_refused_naming_it"),
    Case("CLI report", "a calibration file that does not parse (truncated, or a field missing)",
         f"{NOTHING}: the file and what is wrong", "test_a_calibration_that_does_not_parse_is_refused"),
    Case("CLI report", "a SOURCE that is no kind: a text file, a JSON object of no result, a missing path",
         f"{NOTHING}: the kinds listed", "test_a_source_of_no_kind_is_refused_listing_the_kinds"),
    Case("CLI report", "a bag truncated to half its bytes", f"{NOTHING}: the file and `bag recover`",
         "test_a_truncated_bag_is_refused_naming_the_file_and_the_repair"),
    Case("CLI report", "an analyze folder without energies.csv", f"{NOTHING}: the missing table and how to write it",
         "test_an_analysis_without_a_table_is_refused_naming_it"),
    Case("CLI report", "a solve --json whose inputs no longer give its muscle energy",
         f"{NOTHING}: an input file changed", "test_a_stroke_json_that_its_inputs_no_longer_give_is_refused"),
    Case("CLI report", "a broken JSON into a folder holding an earlier report", "exit 2; the earlier page untouched",
         "test_a_failed_report_leaves_an_earlier_page_alone"),
]


def page(kind: str) -> str:
    return (fx.report(kind) / "index.html").read_text(encoding="utf-8")


def anim_data(kind: str) -> dict:
    m = re.search(r'<script type="application/json" id="anim-data">(.*?)</script>', page(kind), re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


@pytest.mark.parametrize("kind", ["stroke", "inverse", "trial", "bag", "search", "calibration"])
def test_the_page_is_self_contained(kind):
    """No network, no fetch: every image is inline, nothing is loaded from anywhere; the GIF is beside it."""
    html = page(kind)
    assert not re.search(r"https?://", html), kind
    assert "fetch(" not in html and "XMLHttpRequest" not in html and "import(" not in html
    srcs = re.findall(r'\bsrc="([^"]*)"', html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs), kind
    assert "<link" not in html
    if kind == "calibration":                         # nothing moves: no animation, nothing beside the page
        assert "anim-canvas" not in html and not (fx.report(kind) / "stroke.gif").exists()
    else:
        gif = (fx.report(kind) / "stroke.gif").read_bytes()
        assert gif[:6] == b"GIF89a" and 'href="stroke.gif"' in html
    assert not (fx.report(kind) / ".index.html.partial").exists()


def test_the_gif_plays_the_stroke_at_the_pages_slow_motion():
    """The slides' GIF: GIF_FRAMES frames of the motion the page animates, frames that differ (the arm
    and the wheel move), each shown for the sample spacing over SLOW_MOTION, looping."""
    from PIL import Image, ImageChops

    from wheelchair_ros.report.animation import GIF_FRAMES, GIF_SIZE, SLOW_MOTION

    data = json.loads(re.search(r'<script type="application/json" id="anim-data">(.*?)</script>', page("stroke"),
                                re.S).group(1).replace("<\\/", "</"))
    with Image.open(fx.report("stroke") / "stroke.gif") as im:
        assert im.size == GIF_SIZE and im.n_frames == min(GIF_FRAMES, len(data["t"])) and im.info["loop"] == 0
        t = np.asarray(data["t"])
        shown = t[np.unique(np.linspace(0, len(t) - 1, im.n_frames).round().astype(int))]
        # a GIF stores the delay in hundredths of a second
        assert im.info["duration"] == pytest.approx(1000 * np.median(np.diff(shown)) / SLOW_MOTION, abs=10.0)
        frames = []
        for k in (0, im.n_frames // 2):
            im.seek(k)
            frames.append(im.convert("RGB"))
    moved = ImageChops.difference(*frames).getbbox()
    assert moved is not None and (moved[2] - moved[0]) * (moved[3] - moved[1]) > 0.05 * GIF_SIZE[0] * GIF_SIZE[1]


@pytest.mark.parametrize("kind", ["stroke", "inverse", "trial", "bag", "search", "calibration"])
def test_every_figure_has_a_caption_naming_its_thesis_figure(kind):
    caps = re.findall(r"<figcaption>(.*?)</figcaption>", page(kind))
    assert caps
    thesis = [c for c in caps if re.search(r"thesis (Figures?|Table) \d", c)]
    evidence = [c for c in caps if "thesis 3.3" in c or "thesis 5.3" in c]      # the analysis's own plots
    none = [c for c in caps if "(no thesis figure" in c]                         # pareto, wrist paths, calibration
    assert len(thesis) + len(evidence) + len(none) == len(caps), caps
    if kind == "calibration":
        assert len(none) == len(caps)


def test_stroke_page_shows_figures_9_5_to_9_9_the_ledger_and_table_9_1():
    data = json.loads(fx.stroke_json().read_text())
    html = page("stroke")
    caps = " ".join(re.findall(r"<figcaption>(.*?)</figcaption>", html))
    for n in range(5, 10):
        assert f"Figure 9.{n}" in caps
    for boundary in (e["boundary"] for e in data["ledger"]):
        assert f">{boundary}<" in html.replace("&gt;", ">")
    imp = data["pushrim_impact"]
    row = re.search(r"<td class=\"l\">pre-impact</td>(.*?)</tr>", html).group(1)
    got = [float(x) for x in re.findall(r"<td>([-\d.e+]+)</td>", row)]
    assert np.allclose(got, imp["pre_deg_s"], rtol=5e-4), (got, imp)     # the table prints 4 significant digits
    assert f"{data['muscle_energy_J']:.3f} J muscle energy" in html


def test_stroke_animation_keeps_the_wrist_on_the_pushrim_during_push():
    """Independent of the drawing code: the model's Push keeps the wrist on the pushrim (the hub
    constraint), so the arm composed from the horizon angles must put it at R_p from the hub."""
    d = anim_data("stroke")
    wr, hub, phase = np.array(d["wr"]), np.array(d["hub"]), np.array(d["phase"])
    push = phase == d["names"].index("Push")
    assert push.sum() >= 10
    r = np.linalg.norm(wr[push] - hub[push], axis=1)
    assert np.max(np.abs(r - d["Rp"])) < 3e-5        # the page rounds positions to 0.01 mm (1e-5 m per coordinate)
    assert np.max(np.abs(np.linalg.norm(wr[~push] - hub[~push], axis=1) - d["Rp"])) > 0.01   # it leaves in recovery


def test_inverse_samples_meet_the_ledger_at_every_boundary():
    """The sampled N-phase solution's kinetic energy just before and after each inner boundary is
    the ledger's energy before and after that jump (the ledger is computed by the model, apart)."""
    from wheelchair_ros.model.stroke import build_systems
    from wheelchair_ros.report.inverse import solve_again, sample_inverse

    traj, params, result = solve_again(fx.inverse_json(), json.loads(fx.inverse_json().read_text()))
    t, theta, ke = sample_inverse(result, traj, params, build_systems(params), per_phase=5)
    muscle = [e for e in result.ledger.entries if e.kind == "muscle" and e.boundary.split()[0] in ("boundary", "release")]
    assert len(muscle) == len(result.phases) - 1
    for k, e in enumerate(muscle, start=1):
        assert abs(ke[5 * k - 1] - e.energy_before) < 1e-9 and abs(ke[5 * k] - e.energy_after) < 1e-9, e.boundary


def test_inverse_page_puts_the_performed_cost_next_to_the_model_stroke():
    data = json.loads(fx.inverse_json().read_text())
    html = page("inverse")
    row = re.search(r'<td class="l">muscle energy \(J\)</td><td>([\d.]+)</td><td>([\d.]+)</td>', html)
    assert row and abs(float(row.group(1)) - data["muscle_energy_J"]) < 5e-4 * data["muscle_energy_J"]
    assert float(row.group(2)) > 0
    assert "Figure 9.10" in html and "Figure 9.11" in html


def test_trial_page_tables_match_the_analysis_files():
    import csv

    a = fx.analysis()
    cycles = list(csv.DictReader(open(a / "cycles.csv")))
    html = page("trial")
    table = html.split("<h2>Clinical parameters per cycle</h2>")[1].split("</table>")[0]
    rows = re.findall(r"<tr><td class=\"l\">(\d+)</td><td>(\d+)</td>", table)
    assert [int(r[1]) for r in rows] == [int(c["contact_frame"]) for c in cycles] and len(rows) >= 3
    for fig in ("Figure 5.5", "Figures 4.11 and 5.9", "Figures 4.12 and 5.10", "Figures 4.13 and 5.11",
                "Figures 4.14 and 5.12", "Figure 4.15", "Figure 4.16"):
        assert fig in html, fig
    assert "Rejected push candidates" in html and "Gap filling" in html and "Accommodations" in html
    import yaml
    fills = yaml.safe_load((a / "report.yaml").read_text())["gaps"]["fills"]
    assert f"Gap filling: {len(fills)} gaps filled" in html


def test_bag_page_says_what_the_bag_holds():
    from wheelchair_ros.bags.reading import bag_info

    fx.bag_report()
    info = bag_info(fx._made["bag"])
    html = page("bag")
    for topic, t in info.topics.items():
        assert re.search(rf"<td class=\"l\">{re.escape(topic)}</td><td class=\"l\">[^<]+</td><td>{t.message_count}</td>",
                         html), topic
    assert f"frames_dropped = {fx.DROPPED}" in html
    assert "reliability reliable" in html
    live = html.split("<h2>Live cycles</h2>")[1].split("</table>")[0]
    assert re.search(r"<td class=\"l\">0</td><td>1243</td><td>0.49</td>", live), live     # 21.7 rad/s = 1243 deg/s
    assert "no cycle_solutions" in html
    assert (fx.analysis() / "report.yaml").is_file()     # the offline re-run, beside the page
    # it draws only the evidence (analyze --plots evidence); the page draws the angles and energies itself
    assert sorted(p.name for p in fx.analysis().glob("*.png")) == ["cutoff.png", "pushes.png"]
    assert "evidence: Winter's residual analysis".replace("'", "&#x27;") in html and "Push detection: the wrist-hub distance" in html


def _refused(tmp_path, source, *words):
    out = tmp_path / "out"
    code, _, err = fx.cli("report", str(source), "--out", str(out))
    assert code == 2, err
    assert err.startswith("wheelchair-ros report: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
    assert not (out / "index.html").exists()
    return err


def test_a_source_of_no_kind_is_refused_listing_the_kinds(tmp_path):
    src = tmp_path / "notes.txt"
    src.write_text("hello")
    _refused(tmp_path, src, str(src), "none of the report kinds", "solve --json", "inverse --json", "analyze",
             "bag")
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"success": True}))
    _refused(tmp_path, other, "none of the report kinds")
    _refused(tmp_path, tmp_path / "missing", "no such file or directory")


def test_a_truncated_bag_is_refused_naming_the_file_and_the_repair(tmp_path):
    fx.bag_report()
    data = fx._made["bag"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    _refused(tmp_path, cut, str(cut), "bag recover")


def test_an_analysis_without_a_table_is_refused_naming_it(tmp_path):
    folder = tmp_path / "analysis"
    shutil.copytree(fx.analysis(), folder)
    (folder / "energies.csv").unlink()
    _refused(tmp_path, folder, str(folder), "without energies.csv", "analyze")


def test_a_stroke_json_that_its_inputs_no_longer_give_is_refused(tmp_path):
    data = json.loads(fx.stroke_json().read_text())
    data["muscle_energy_J"] += 0.01
    src = tmp_path / "changed.json"
    src.write_text(json.dumps(data))
    _refused(tmp_path, src, str(src), "an input file changed")


def test_a_failed_report_leaves_an_earlier_page_alone(tmp_path):
    """A refused SOURCE writes nothing: the page of an earlier run stays as it was, whole."""
    out = tmp_path / "out"
    shutil.copytree(fx.report("stroke"), out)
    before = (out / "index.html").read_bytes()
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    code, _, err = fx.cli("report", str(bad), "--out", str(out))
    assert code == 2 and "not a JSON file" in err
    assert (out / "index.html").read_bytes() == before and not (out / ".index.html.partial").exists()


def test_recorded_inputs_are_read_as_the_command_read_them(tmp_path):
    """A bare config name stays a config name (never the working directory's file, as solve reads
    it); a relative path is the recorded working directory's; an absolute path is itself."""
    from wheelchair_ros.report.inputs import resolved

    (tmp_path / "piston_cycle_1.yaml").write_text("not the config")
    inputs = {"cwd": str(tmp_path), "params": "piston_cycle_1.yaml", "athlete": "sub/athlete.yaml",
              "trajectory": "cycle.csv", "set": [], "other": "/abs/file.yaml"}
    assert resolved(inputs, "params") == "piston_cycle_1.yaml"
    assert resolved(inputs, "athlete") == str(tmp_path / "sub" / "athlete.yaml")
    assert resolved(inputs, "trajectory") == str(tmp_path / "cycle.csv")
    assert resolved(inputs, "other") == "/abs/file.yaml"
    assert resolved(inputs, "missing") is None


def test_a_set_system_path_is_read_from_the_recorded_directory(tmp_path, monkeypatch):
    """``solve --set system=conf/a.yaml`` read conf/ in its working directory; the report, run from
    elsewhere, solves with that same file (the JSON's ``inputs`` hold the directory)."""
    from wheelchair_ros.report.inputs import stroke_parameters

    inputs = {"cwd": str(tmp_path), "params": "piston_cycle_1.yaml", "set": ["system=conf/a.yaml",
                                                                              "elbow_limit_deg=165"]}
    monkeypatch.chdir(tmp_path.parent)
    p = stroke_parameters(tmp_path / "r.json", {"inputs": inputs})
    assert p.system == str(tmp_path / "conf" / "a.yaml") and p.elbow_limit_deg == 165.0
    inputs["set"] = ["system=athlete_trunk.yaml"]           # a bare name stays the installed config's
    assert stroke_parameters(tmp_path / "r.json", {"inputs": inputs}).system == "athlete_trunk.yaml"


def test_inverse_page_warns_at_every_boundary_where_the_arm_is_not_continuous():
    """Each boundary where a phase ends at another arm configuration than the next starts at (read
    from the solved phases here, by index) is named in the page's warnings, and no other."""
    from wheelchair_ros.report.inverse import solve_again

    traj, params, result = solve_again(fx.inverse_json(), json.loads(fx.inverse_json().read_text()))
    broken = [k + 1 for k in range(len(result.phases) - 1)
              if np.max(np.abs(result.phases[k].y_end[:2] - result.phases[k + 1].q0[:2])) > 1e-6]
    warns = re.search(r'<div class="warn">(.*?)</div>', page("inverse"), re.S)
    named = [int(n) for n in re.findall(r"<li>phase (\d+) \(\w+\) ends at", warns.group(1) if warns else "")]
    assert named == broken


def test_search_page_counts_figures_and_best_strokes_match_the_table():
    """Counted from the table itself (pyarrow, apart from the report) and from summary.yaml."""
    import pyarrow.parquet as pq
    import yaml

    folder = fx.search_dir()
    table = pq.read_table(folder / "search.parquet").to_pydict()
    summary = yaml.safe_load((folder / "summary.yaml").read_text())
    html = page("search")
    counts = html.split("<h2>Points by kind</h2>")[1].split("</table>")[0]
    for kind in ("solved", "unreachable", "not converged", "invalid", "cancelled"):
        n = sum(k.replace("_", " ") == kind for k in table["kind"])
        assert f'<td class="l">{kind}</td><td>{n}</td>' in counts, kind
    assert summary["counts"] == {"solved": 6, "invalid": 3}          # the grid's design (report_fixtures)
    caps = " ".join(re.findall(r"<figcaption>(.*?)</figcaption>", html))
    for fig in ("Figure 9.13", "Figure 9.14", "Figure 9.15", "Table 9.2", "Pareto front"):
        assert fig in caps, fig
    best = html.split("<h2>Best strokes</h2>")[1].split("</table>")[0]
    points = [int(p) for p in re.findall(r'<tr><td class="l">#\d+</td><td>(\d+)</td>', best)]
    assert points == [b["index"] for b in summary["best"]] and points
    muscle = [float(m) for m in re.findall(r'<tr><td class="l">#\d+</td><td>\d+</td><td>[-\d.e+]+</td><td>[-\d.e+]+'
                                           r'</td><td>([-\d.e+]+)</td>', best)]
    assert np.allclose(muscle, [b["muscle_energy_J"] for b in summary["best"]], rtol=5e-4)   # 4 significant digits
    assert "PARTIAL" not in html and '<div class="warn"' not in html   # solved again, it gives the table's energy


def test_search_animation_is_the_best_stroke_with_the_wrist_on_the_pushrim_during_push():
    """The animated arm is the exported best stroke's: during Push the wrist is on the pushrim
    (R_p from the hub, the model's constraint), composed from the horizon angles."""
    d = anim_data("search")
    wr, hub, phase = np.array(d["wr"]), np.array(d["hub"]), np.array(d["phase"])
    push = phase == d["names"].index("Push")
    assert push.sum() >= 10
    assert np.max(np.abs(np.linalg.norm(wr[push] - hub[push], axis=1) - d["Rp"])) < 3e-5   # 0.01 mm rounding
    assert "best/01_params.yaml" in page("search")


def test_a_partial_search_says_so_in_a_banner(tmp_path):
    folder = tmp_path / "partial"
    shutil.copytree(fx.search_dir(), folder)
    text = (folder / "summary.yaml").read_text()
    (folder / "summary.yaml").write_text(text.replace("complete: true", "complete: false"))
    code, _, err = fx.cli("report", str(folder), "--out", str(tmp_path / "out"))
    assert code == 0, err
    html = (tmp_path / "out" / "index.html").read_text()
    assert '<div class="warn" id="partial"><b>This search is partial</b>' in html
    assert "PARTIAL SEARCH: summary.yaml says complete: False" in html and "(PARTIAL)</h1>" in html


def test_a_search_folder_without_its_table_is_refused_naming_it(tmp_path):
    folder = tmp_path / "search"
    shutil.copytree(fx.search_dir(), folder)
    (folder / "search.parquet").unlink()
    _refused(tmp_path, folder, str(folder), "without search.parquet", "wheelchair-ros search")


def test_calibration_page_holds_the_files_spreads_and_landmarks():
    """The tables against the calibration file (read with plain yaml) and the per-marker misses
    against the cluster's RMS residual (two computations: sqrt(mean(miss^2)) == fit residual)."""
    import yaml

    from wheelchair_ros.analysis import cast, io
    from wheelchair_ros.report.calibration import marker_misses

    cal_path = fx.calibration_file()
    data = yaml.safe_load(cal_path.read_text())
    html = page("calibration")
    spreads = html.split("<h2>Probe-tip spreads per landmark</h2>")[1].split("</section>")[0]
    for label, lm in data["landmarks"].items():
        row = re.search(rf'<td class="l">{label}</td><td class="l">{lm["cluster"]}</td><td>([\d.]+)</td>', spreads)
        assert row and abs(float(row.group(1)) - 1000 * lm["tip_spread"]) <= 5e-4 * 1000 * lm["tip_spread"], label
    where = html.split("<h2>Landmarks in their cluster frames</h2>")[1]
    for label, lm in data["landmarks"].items():
        row = re.search(rf'<td class="l">{label}</td><td class="l">{lm["cluster"]}</td><td>([-\d.]+)</td>'
                        rf'<td>([-\d.]+)</td><td>([-\d.]+)</td>', where)
        assert row and np.allclose([float(x) for x in row.groups()], 1000 * np.array(lm["position"]),
                                   rtol=5e-4, atol=0.05), label     # 4 significant digits
    assert html.count("(no thesis figure") >= 5 and '<div class="warn"' not in html    # the ktk is within its limits
    cal = cast.read_calibration(cal_path)
    static = io.read_trial(cal.provenance["static"], isolate=True)
    for c in cal.clusters:
        miss = marker_misses(c, static)
        rms = np.sqrt(np.mean(miss ** 2, axis=1))
        res = cast.track_cluster(c, static.labels, static.positions, static.valid).residual
        ok = np.isfinite(rms)
        assert ok.sum() > 100 and np.allclose(rms[ok], res[ok], atol=1e-12), c.name


def test_a_calibration_without_its_trials_shows_the_file_and_warns(tmp_path):
    import yaml

    data = yaml.safe_load(fx.calibration_file().read_text())
    data["provenance"]["static"] = str(tmp_path / "gone.c3d")
    src = tmp_path / "moved.yaml"
    src.write_text("# wheelchair-ros calibration (CAST)\n" + yaml.safe_dump(data, sort_keys=False))
    code, _, err = fx.cli("report", str(src), "--out", str(tmp_path / "out"))
    assert code == 0, err
    html = (tmp_path / "out" / "index.html").read_text()
    assert "the trials the calibration was made from are not found (static (" in html and "gone.c3d" in html
    assert "Probe-tip spreads per landmark" in html and "Cluster fit residuals" not in html


def test_a_calibration_that_does_not_parse_is_refused(tmp_path):
    text = fx.calibration_file().read_text()
    cut = tmp_path / "cut.yaml"
    cut.write_text(text[: len(text) // 2] + "\n  - [unclosed\n")
    _refused(tmp_path, cut, str(cut), "the calibration file does not parse", "wheelchair-ros calibrate")
    import yaml

    data = yaml.safe_load(text)
    del data["landmarks"]
    bare = tmp_path / "nolandmarks.yaml"
    bare.write_text("# wheelchair-ros calibration (CAST)\n" + yaml.safe_dump(data))
    _refused(tmp_path, bare, str(bare), "landmarks")
