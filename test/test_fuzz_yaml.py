"""Property-based fuzzing (hypothesis) of every YAML loader and of the stroke solver's request
handling (issue 17): whatever the text or the request, the answer is a value or the project's own
error, never another exception (no TypeError, RecursionError, MemoryError, ...).

The YAML comes three ways: arbitrary text, the shipped files with parts of their structure
replaced, removed or added, and hostile shapes (deep nesting, alias fans, tags) at random sizes.
The requests are the fields of ``wheelchair_msgs/StrokeParameters`` and ``SearchAxis`` fed to the
node's functions (to_request, grid_size, grid_axes) directly, without ROS.
"""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hostile_cases import Case

from wheelchair_ros.analysis.clinical import FIELDS, ClinicalParameters
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.model import ModelError
from wheelchair_ros.model.clinical import StrokeParameterError
from wheelchair_ros.nodes.stroke_solver import RequestError, grid_axes, grid_size, to_request
from wheelchair_ros.yamlsafe import YamlError, load_yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
FUZZ = settings(max_examples=120, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

scalars = (st.none() | st.booleans() | st.integers(-10 ** 30, 10 ** 30) | st.sampled_from([10 ** 400, -(2 ** 1024)])
           | st.floats() | st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


@st.composite
def mutated(draw, document):
    """``document`` (a parsed shipped file) with 1-3 entries replaced, removed or added, anywhere."""
    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        node = doc
        while True:                                   # walk down to some container
            items = list(node.items()) if isinstance(node, dict) else list(enumerate(node))
            inner = [v for _, v in items if isinstance(v, (dict, list)) and v]
            if not inner or draw(st.booleans()):
                break
            node = draw(st.sampled_from(inner))
        keys = list(node.keys()) if isinstance(node, dict) else list(range(len(node)))
        action = draw(st.sampled_from(["replace", "remove", "add"])) if keys else "add"
        if action == "add":
            if isinstance(node, dict):
                node[draw(st.text(max_size=8) | st.sampled_from(keys or ["x"]))] = draw(values)
            else:
                node.append(draw(values))
        elif action == "remove":
            del node[draw(st.sampled_from(keys))]
        else:
            node[draw(st.sampled_from(keys))] = draw(values)
    return doc


@st.composite
def hostile(draw):
    """Deep nesting, alias fans (billion laughs of random size), tags and plain junk."""
    kind = draw(st.sampled_from(["deep", "bomb", "tag", "text"]))
    if kind == "deep":
        n = draw(st.integers(1, 400))
        return draw(st.sampled_from(["[" * n + "]" * n, "{a: " * n + "1" + "}" * n,
                                     "".join(" " * i + "- \n" for i in range(n))]))
    if kind == "bomb":
        levels, fan = draw(st.integers(1, 12)), draw(st.integers(1, 12))
        lines = ["l0: &l0 x"] + [f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * fan) + "]" for k in range(1, levels)]
        return "\n".join(lines + [f"segments: *l{levels - 1}", f"roles: *l{levels - 1}",
                                  f"parameters: *l{levels - 1}"]) + "\n"
    if kind == "tag":
        return draw(st.sampled_from(["!!python/object/apply:os.system ['true']", "!!python/name:os.system",
                                     "a: !!binary abc$", "a: !!timestamp 2024-13-45", "!!set {a, b}", "a: !!int x",
                                     "a: &a [*a]", "a: *nowhere", "a: 1\n---\nb: 2", "\t- 1", "a: \x00"]))
    return draw(st.text(max_size=200))


def texts(shipped: str):
    """YAML text for a loader: hostile shapes, junk spliced into the shipped file, or the shipped
    file's structure mutated and dumped again."""
    original = (CONFIG / shipped).read_text()
    document = yaml.safe_load(original)
    spliced = st.tuples(st.integers(0, len(original)), st.text(max_size=30)).map(
        lambda cut: original[:cut[0]] + cut[1] + original[cut[0]:])
    return hostile() | spliced | mutated(document).map(lambda d: yaml.dump(d, Dumper=yaml.CSafeDumper, allow_unicode=True))


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory(prefix="fuzz_yaml_") as d:
        yield Path(d)


def _write(workdir: Path, text: str) -> Path:
    path = workdir / "fuzzed.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return path


@FUZZ
@given(text=hostile() | st.text(max_size=300) | st.binary(max_size=200))
def test_the_guard_answers_a_value_or_yaml_error(text):
    try:
        load_yaml(text, source="fuzz")
    except YamlError as exc:
        assert str(exc).startswith("fuzz:") and "\n" not in str(exc)


@FUZZ
@given(text=texts("athlete_piston.yaml"))
def test_athlete_config_file(workdir, text):
    from wheelchair_ros.model import load_config

    try:
        load_config(_write(workdir, text))
    except ModelError:
        pass


@FUZZ
@given(text=texts("athlete_piston.yaml"))
def test_request_config_yaml(text):
    clinical = ClinicalParameters.from_si({name: 1.0 for name in FIELDS})
    try:
        request = to_request(clinical, "", 0.0, "", "", text, "athlete_piston.yaml", lock_margin_deg=0.5)
    except RequestError:
        return
    assert request.config.source == "config_yaml" if text.strip() else request.config == "athlete_piston.yaml"


@FUZZ
@given(text=texts("markers_thesis.yaml"))
def test_marker_set_file(workdir, text):
    from wheelchair_ros.analysis.markerset import load_marker_set

    try:
        load_marker_set(_write(workdir, text))
    except AnalysisError:
        pass


@FUZZ
@given(text=texts("piston_cycle_1.yaml"))
def test_stroke_parameter_file(workdir, text):
    from wheelchair_ros.model.stroke import load_stroke_parameters

    try:
        p = load_stroke_parameters(_write(workdir, text))
    except (ModelError, StrokeParameterError):
        return
    assert all(math.isfinite(getattr(p, name)) for name in p.CLINICAL)


@FUZZ
@given(text=texts("pipeline.yaml"))
def test_pipeline_parameter_file(workdir, text):
    from wheelchair_ros.analysis.streaming import StreamOptions

    try:
        StreamOptions.from_params_file(_write(workdir, text))
    except AnalysisError:
        pass


strings = st.text(max_size=40) | st.sampled_from(["", "min_cost", "lock_time", "strict", "arm_from_inside",
                                                   "athlete_piston", "athlete_trunk.yaml", "../config/x.yaml",
                                                   "a" * 251, "a" * 100_000])
numbers = st.floats() | st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324])


@FUZZ
@given(si=st.fixed_dictionaries({name: numbers for name in FIELDS}), lock_rule=strings, lock_time=numbers,
       limit_policy=strings, config_name=strings, config_yaml=st.sampled_from(["", "segments: 7", "[[["]) | hostile(),
       lock_margin_deg=numbers)
def test_stroke_parameters_requests(si, lock_rule, lock_time, limit_policy, config_name, config_yaml, lock_margin_deg):
    try:
        request = to_request(ClinicalParameters.from_si(si), lock_rule, lock_time, limit_policy, config_name,
                             config_yaml, "athlete_piston.yaml", lock_margin_deg=lock_margin_deg)
    except RequestError:
        return
    assert all(math.isfinite(v) for v in si.values())
    assert request.parameters.limit_policy in ("arm_from_inside", "strict")
    margin = request.parameters.lock_margin_deg
    assert (margin is None) == math.isnan(lock_margin_deg) and (margin is None or math.isfinite(margin))


axis_names = st.sampled_from(FIELDS) | st.text(max_size=20) | st.just("x" * 1000)
axes = st.lists(st.tuples(axis_names, st.lists(numbers, max_size=5), numbers, numbers,
                          st.integers(0, 2 ** 32 - 1) | st.integers(0, 40)), max_size=10)


@FUZZ
@given(axes=axes, max_points=st.integers(1, 5000))
def test_search_axis_requests(axes, max_points):
    total = grid_size(axes)
    assert isinstance(total, int) and total >= 0
    try:
        built = grid_axes(axes, max_points=max_points)
    except RequestError:
        return
    assert math.prod(len(a.values) for a in built) == total <= max_points


HOSTILE_CASES = [Case("fuzz (hypothesis)", what, "a value or the project's own error, never another exception", test)
                 for what, test in [
                     ("YAML guard: hostile shapes, arbitrary text and bytes", "test_the_guard_answers_a_value_or_yaml_error"),
                     ("athlete/chair configuration file", "test_athlete_config_file"),
                     ("request config_yaml", "test_request_config_yaml"),
                     ("marker set file", "test_marker_set_file"),
                     ("stroke parameter file", "test_stroke_parameter_file"),
                     ("pipeline parameter file", "test_pipeline_parameter_file"),
                     ("StrokeParameters request fields (to_request)", "test_stroke_parameters_requests"),
                     ("SearchAxis request fields (grid_size, grid_axes)", "test_search_axis_requests")]]
