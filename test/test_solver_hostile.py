"""Issue 17, items 4-8 and 10: hostile requests to the stroke solver and hostile parameter files.

The request-handling functions are called directly (no ROS) with the issue's inputs; then the
node, in its own process, takes a burst of 20 hostile requests (a killed client's goal among
them) and must still be the same process and answer a good request as the library does.
"""

from __future__ import annotations

import json
import math
import os
import resource
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hostile_cases import Case
from ros_helpers import spawn, stop

from wheelchair_ros.analysis.clinical import ClinicalParameters
from wheelchair_ros.cli import main
from wheelchair_ros.model import ConfigError
from wheelchair_ros.nodes.stroke_solver import RequestError, grid_axes, to_request

ROOT = Path(__file__).resolve().parents[1]
PISTON = ROOT / "config" / "piston_cycle_1.yaml"
ATHLETE = ROOT / "config" / "athlete_piston.yaml"
DEFAULT = "athlete_piston.yaml"
MAX_NAME_CHARS = 128                   # the node's limits, as its messages state them
MAX_CONFIG_YAML_BYTES = 64 * 1024
THESIS_SI = dict(wheel_speed=math.radians(1244.1), hub_distance=0.490, hub_angle=math.radians(-41.971),
                 cycle_time=0.483, recovery_time=0.450, wheel_contact_angle=math.radians(37.711),
                 wheel_release_angle=math.radians(47.265), elbow_limit=math.radians(160.0),
                 upper_arm_end_angle=math.radians(-31.0), release1_time=0.175)


def deep_yaml(levels: int = 500) -> str:
    """The issue's 1 kB document nested 500 levels deep."""
    return "[" * levels + "]" * levels


def alias_bomb(levels: int = 9, fan: int = 9) -> str:
    """A "billion laughs" athlete configuration (about 2 kB): 9**9 segments once its aliases are
    expanded, in a place the configuration reader quotes (so it would be walked and printed)."""
    lines = ["l0: &l0 [" + ", ".join(['"lol"'] * fan) + "]"]
    for k in range(1, levels):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * fan) + "]")
    lines += ["body_mass: 70", f"segments: *l{levels - 1}"]
    return "\n".join(lines) + "\n"


def request(**options):
    """to_request with the thesis parameters and the given request fields."""
    clinical = ClinicalParameters.from_si({**THESIS_SI, **{k: v for k, v in options.items() if k in THESIS_SI}})
    fields = {"lock_rule": "", "lock_time": 0.0, "limit_policy": "", "config_name": "", "config_yaml": "",
              "lock_margin_deg": 0.5}
    fields.update({k: v for k, v in options.items() if k not in THESIS_SI})
    return to_request(clinical, fields["lock_rule"], fields["lock_time"], fields["limit_policy"],
                      fields["config_name"], fields["config_yaml"], DEFAULT, lock_margin_deg=fields["lock_margin_deg"])


# ------------------------------------------------------------------ items 4-6: request strings and YAML


@pytest.mark.parametrize("length", [251, 255, 300, 5000])
def test_a_long_config_name_is_refused_with_the_limit(length):
    """Item 4: 251+ characters made Path.is_file() raise ENAMETOOLONG, which killed the node."""
    with pytest.raises(RequestError, match=f"config_name: {length} characters, longer than the limit of {MAX_NAME_CHARS}"):
        request(config_name="a" * length)


@pytest.mark.parametrize("field", ["lock_rule", "limit_policy"])
def test_long_option_strings_are_refused_with_the_limit(field):
    with pytest.raises(RequestError, match=f"{field}: 100000 characters, longer than the limit"):
        request(**{field: "x" * 100_000})


@pytest.mark.parametrize("margin", [float("inf"), float("-inf")])
def test_an_infinite_lock_margin_is_a_request_error(margin):
    with pytest.raises(RequestError, match="lock_margin_deg = -?inf: give the margin in degrees, or NaN"):
        request(lock_margin_deg=margin)


def test_a_nan_lock_margin_is_the_rule_without_one():
    assert request(lock_margin_deg=float("nan")).parameters.lock_margin_deg is None
    assert request(lock_margin_deg=1.0).parameters.lock_margin_deg == 1.0


def test_a_config_name_with_a_nul_byte_is_a_request_error():
    with pytest.raises(RequestError, match="config_name = 'athlete\\\\x00piston.yaml': no such file"):
        request(config_name="athlete\x00piston")


def test_deeply_nested_config_yaml_is_refused_not_a_recursion_error():
    """Item 5: 500 levels (1 kB) raised RecursionError, which killed the node."""
    with pytest.raises(RequestError, match="config_yaml: nested deeper than 64 levels"):
        request(config_yaml=deep_yaml())


def test_the_guard_refuses_an_alias_bomb():
    """Item 6, the guard itself: refused while composing, naming the source and the limit."""
    from wheelchair_ros.yamlsafe import YamlError, load_yaml

    bomb = alias_bomb()
    assert len(bomb) < 2100
    with pytest.raises(YamlError, match="config_yaml: expands to more than 100000 nodes through its aliases") as info:
        load_yaml(bomb, source="config_yaml")
    assert info.value.source == "config_yaml"


def test_a_key_given_twice_is_refused_not_silently_replaced(tmp_path):
    """PyYAML keeps the last of two equal keys without a word: a parameter file stating
    release1_time_s twice would be solved with the second. The guard refuses it with both lines;
    YAML merge keys (``<<``) stay allowed."""
    from wheelchair_ros.model.stroke import load_stroke_parameters
    from wheelchair_ros.yamlsafe import YamlError, load_yaml

    with pytest.raises(YamlError, match=r"^x.yaml:3:3: key 'b' given twice \(first at line 2\); keep one$"):
        load_yaml("a:\n  b: 1\n  b: 2\n", source="x.yaml")
    assert load_yaml("d: &d {x: 1}\ne:\n  <<: *d\n  y: 2\n", source="m")["e"] == {"x": 1, "y": 2}
    text = PISTON.read_text()
    twice = tmp_path / "twice.yaml"
    twice.write_text(text.replace("\n  release1_time_s:", "\n  release1_time_s: 0.17\n  release1_time_s:", 1))
    with pytest.raises(ValueError, match="key 'release1_time_s' given twice"):
        load_stroke_parameters(twice)


def test_an_alias_bomb_request_is_refused_under_a_memory_cap():
    """Item 6 through the node's request function: 120 s and 7.9 GB on main. Run under a 512 MiB
    address-space cap and a timeout so that the old behaviour fails quickly instead of taking the host."""
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(ROOT)!r}, {str(ROOT / 'test')!r}]
        from test_solver_hostile import alias_bomb, request
        from wheelchair_ros.nodes.stroke_solver import RequestError
        try:
            request(config_yaml=alias_bomb())
        except RequestError as exc:
            print("refused:", exc)
    """)

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (512 << 20, 512 << 20))

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    try:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30,
                              preexec_fn=cap, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("the alias bomb was still being expanded after 30 s")
    assert done.returncode == 0, done.stderr[-300:]
    assert "refused: config_yaml: expands to more than 100000 nodes" in done.stdout, done.stdout[-300:]


BAD_CONFIG_YAML = [
    ("too-large", "x: " + "a" * (MAX_CONFIG_YAML_BYTES + 1), f"config_yaml: larger than {MAX_CONFIG_YAML_BYTES} bytes"),
    ("python-tag", "!!python/object/apply:os.system ['true']",
     "config_yaml:1:1: not valid YAML: could not determine a constructor"),
    ("tab-indented", "segments:\n\t- a", "config_yaml:2:1: not valid YAML: while scanning"),
    ("top-level-list", "- 1\n- 2", "config_yaml: expected a mapping, got list"),
    ("segments-7", "body_mass: 70\nsegments: 7", "config_yaml: configuration needs a non-empty 'segments' list"),
]


@pytest.mark.parametrize("text, named", [pytest.param(*row[1:], id=row[0]) for row in BAD_CONFIG_YAML])
def test_bad_config_yaml_is_refused_with_the_reason(text, named):
    with pytest.raises(RequestError, match=named):
        request(config_yaml=text)


def test_inline_config_yaml_is_named_as_the_source():
    req = request(config_yaml=ATHLETE.read_text())
    assert req.config.source == "config_yaml"


# ------------------------------------------------------------------ item 7: grid sizes


HUGE_GRIDS = [
    ("nine-axes-of-128", [(name, [], 0.0, 1.0, 128) for name in list(THESIS_SI)[:9]], 128 ** 9),
    ("count-200000000", [("release1_time", [], 0.05, 0.2, 200_000_000)], 200_000_000),
    ("count-2^32-1", [("release1_time", [], 0.05, 0.2, 2 ** 32 - 1), ("elbow_limit", [2.7, 2.8], 0.0, 0.0, 0)],
     2 * (2 ** 32 - 1)),
]


@pytest.mark.parametrize("axes, total", [pytest.param(*row[1:], id=row[0]) for row in HUGE_GRIDS])
def test_huge_grids_are_sized_exactly_and_refused_before_values_are_built(axes, total):
    """Item 7: nine axes of 128 wrapped int64 np.prod to a negative size; count 200000000 built
    1.9 GB before the refusal, 2**32-1 tried 32 GiB. The size is a Python int from the counts."""
    from wheelchair_ros.nodes.stroke_solver import grid_size

    assert grid_size(axes) == total and isinstance(grid_size(axes), int)
    with pytest.raises(RequestError, match=f"grid of {total} points exceeds the limit max_grid_points = 2000"):
        grid_axes(axes, max_points=2000)


def test_a_grid_within_the_limit_is_built_row_major():
    axes = grid_axes([("release1_time", [0.1, 0.2], 0.0, 0.0, 0), ("upper_arm_end_angle", [], -0.6, -0.5, 3)],
                     max_points=6)
    assert [a.name for a in axes] == ["release1_time", "upper_arm_end_angle"]
    assert [len(a.values) for a in axes] == [2, 3]


# ------------------------------------------------------------------ item 10: stroke parameter files


def _write(tmp_path, text: str) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def _piston_without(*names: str) -> str:
    return "".join(line + "\n" for line in PISTON.read_text().splitlines()
                   if not any(line.strip().startswith(f"{n}:") for n in names))


BAD_PARAMETER_FILES = [
    ("empty", "", "empty; a stroke parameter file states the ten parameters"),
    ("only-a-comment", "# nothing but a comment\n", "empty; a stroke parameter file states the ten parameters"),
    ("lacks-9-of-10", "parameters:\n  release1_time_s: 0.17\n",
     "missing 9 of the ten stroke parameters: wheel_speed_deg_s, hub_distance_m, hub_angle_deg, cycle_time_s, "
     "recovery_time_s, contact_angle_deg, release_angle_deg, elbow_limit_deg, upper_arm_end_deg"),
    ("misspelt-section", PISTON.read_text().replace("parameters:", "parameter:"),
     "unknown key\\(s\\) 'parameter'; known keys: base"),
    ("lacks-1-of-10", _piston_without("elbow_limit_deg"), "missing 1 of the ten stroke parameters: elbow_limit_deg"),
    ("section-a-list", "parameters: [1, 2]\n", "'parameters' must be a mapping"),
    ("top-level-list", "- 1\n",
     "the top level must be a mapping \\(base, system, pushrim_radius_m, parameters, solver\\), got a list"),
    ("nested-500-deep", deep_yaml(), "nested deeper than 64 levels"),
]


@pytest.mark.parametrize("text, named", [pytest.param(*row[1:], id=row[0]) for row in BAD_PARAMETER_FILES])
def test_incomplete_parameter_files_are_refused(tmp_path, text, named):
    """Item 10: an empty file, one lacking 9 of the 10 parameters and a misspelt section were
    solved as Piston Cycle 1."""
    from wheelchair_ros.model.stroke import load_stroke_parameters

    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=named) as info:
        load_stroke_parameters(path)
    assert str(path) in str(info.value)


def test_a_file_naming_its_base_takes_the_rest_from_it(tmp_path):
    from wheelchair_ros.model.stroke import load_stroke_parameters

    path = _write(tmp_path, "base: piston_cycle_1.yaml\nparameters:\n  release1_time_s: 0.17\n")
    p = load_stroke_parameters(path)
    base = load_stroke_parameters(PISTON)
    assert p.release1_time_s == 0.17 and p.hub_angle_deg == base.hub_angle_deg == -41.971
    assert p.pushrim_radius_m == base.pushrim_radius_m == 0.186
    assert p.files == (str(path), str(PISTON))
    loop = tmp_path / "loop.yaml"
    loop.write_text(f"base: {loop}\n")
    with pytest.raises(ConfigError, match="names itself as a base"):
        load_stroke_parameters(loop)


@pytest.mark.parametrize("command", [pytest.param(["solve"], id="solve"),
                                     pytest.param(["inverse", str(ROOT / "test" / "data" / "missing.csv"), "--phases", "3"],
                                                  id="inverse")])
def test_the_cli_reads_parameter_files_through_the_same_loader(tmp_path, capsys, command):
    path = _write(tmp_path, "parameter:\n  release1_time_s: 0.17\n")
    assert main([*command, "--params", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: unknown key(s) 'parameter'" in err and "Traceback" not in err


# ------------------------------------------------------------------ every result names its files


@pytest.fixture(scope="module")
def piston_solution():
    """The in-process solution of Piston Cycle 1 (the reference for the node's answer)."""
    from wheelchair_ros.nodes.stroke_solver import solve

    return solve(request())


def test_a_stroke_result_names_its_parameter_and_configuration_files(capsys):
    assert main(["solve", "--params", str(PISTON), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["files"] == [str(PISTON), str(ATHLETE)]
    assert f"read from: parameters {PISTON}, configuration {ATHLETE}" in data["notes"]


def test_a_node_request_names_its_configuration(piston_solution):
    assert piston_solution.success and piston_solution.files == (str(ATHLETE),)


# ------------------------------------------------------------------ items 4-8 against the running node


BURST_CALLS = [       # (what, StrokeParameters fields changed, a word of the answer)
    ("config_name of 251 characters", {"config_name": "a" * 251}, "limit of 128"),
    ("config_name of 300 characters", {"config_name": "b" * 300}, "limit of 128"),
    ("config_name a path out of config/", {"config_name": "../../etc/passwd"}, "not a path"),
    ("config_yaml nested 500 deep", {"config_yaml": deep_yaml()}, "nested deeper"),
    ("config_yaml alias bomb (2 kB)", {"config_yaml": alias_bomb()}, "expands to more than"),
    ("config_yaml above 64 kB", {"config_yaml": "a: " + "x" * (MAX_CONFIG_YAML_BYTES + 10)}, "larger than"),
    ("config_yaml with a python tag", {"config_yaml": "!!python/object/apply:os.system ['true']"},
     "could not determine a constructor"),
    ("release1_time NaN", {"release1_time": float("nan")}, "release1_time"),
    ("hub_distance infinite", {"hub_distance": float("inf")}, "hub_distance"),
    ("lock_rule of 10000 characters", {"lock_rule": "r" * 10_000}, "limit of 128"),
]
BURST_GOALS = [       # (what, axes as (name, values, start, stop, count), base fields changed, a word of the message)
    ("nine axes of 128 values", [(n, (), 0.0, 1.0, 128) for n in list(THESIS_SI)[:9]], {},
     f"grid of {128 ** 9} points exceeds"),
    ("an axis of count 200000000", [("release1_time", (), 0.05, 0.2, 200_000_000)], {}, "grid of 200000000 points"),
    ("an axis of count 2^32-1", [("release1_time", (), 0.05, 0.2, 2 ** 32 - 1)], {}, f"grid of {2 ** 32 - 1} points"),
    ("a NaN axis value", [("release1_time", (0.1, float("nan")))], {}, "must be finite"),
    ("an axis range from -inf", [("release1_time", (), float("-inf"), 0.2, 3)], {}, "must be finite"),
    ("an axis name of 10000 characters", [("r" * 10_000, (0.1,))], {}, "limit of 128"),
    ("an axis given twice", [("release1_time", (0.1,)), ("release1_time", (0.2,))], {}, "given twice"),
    ("no axes", [], {}, "at least one axis"),
    ("a base with an alias-bomb config_yaml", [("release1_time", (0.1,))], {"config_yaml": alias_bomb()},
     "expands to more than"),
]
BURST_TEST = "test_a_burst_of_hostile_requests_leaves_the_same_node_answering"
BURST_NS = "/burst"
"""The burst's solver runs in a namespace of its own: action clients other tests leave in this test
session's domain would otherwise count as live clients of its search."""

DOOMED_CLIENT = """
import math, sys
import rclpy
from rclpy.action import ActionClient
from wheelchair_msgs.action import SearchMotionSpace
from wheelchair_msgs.msg import SearchAxis, StrokeParameters
rclpy.init()
node = rclpy.create_node("doomed_search_client")
client = ActionClient(node, SearchMotionSpace, "{ns}/search_motion_space")
assert client.wait_for_server(timeout_sec=60.0)
base = StrokeParameters(**{si!r})
goal = SearchMotionSpace.Goal(base=base, axes=[SearchAxis(name="release1_time", start=0.05, stop=0.2, count=1000)])
fut = client.send_goal_async(goal, feedback_callback=lambda fb: print("feedback", fb.feedback.done, flush=True))
rclpy.spin_until_future_complete(node, fut, timeout_sec=60.0)
print("accepted" if fut.result().accepted else "refused", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
"""

SHORT_LEASE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com"><profiles>
  <participant profile_name="short_lease" is_default_profile="true"><rtps><builtin><discovery_config>
    <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
    <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
    <initialAnnouncements><count>30</count><period><sec>0</sec><nanosec>100000000</nanosec></period></initialAnnouncements>
  </discovery_config></builtin></rtps></participant>
</profiles></dds>
"""


def _first_answer(executor, client, request, proc, timeout: float = 90.0, every: float = 5.0):
    """Call ``client`` until one answer comes back, the request sent again every ``every`` s.
    ``service_is_ready`` only says that the server's request reader has matched this client; a reply
    the server sends before it has discovered this client's reply reader can be dropped (Fast DDS),
    most often on a busy machine. Replies sent after one has arrived cannot be lost that way."""
    from ros_helpers import spin_until

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        fut = client.call_async(request)
        spin_until(executor, lambda: fut.done() or proc.poll() is not None, every)
        if fut.done():
            return fut.result()
    raise AssertionError(f"no answer to a probe request in {timeout:g} s (the server "
                         f"{'died' if proc.poll() is not None else 'still runs'})")


def _wait_line(proc, word: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)
        if ready:
            line = proc.stdout.readline()
            if word in line:
                return True
            if not line and proc.poll() is not None:
                return False
    return False


@pytest.mark.timeout(240)
def test_a_burst_of_hostile_requests_leaves_the_same_node_answering(node, executor, tmp_path, piston_solution):
    """Item 4-8 burst: 10 hostile service calls and 9 hostile goals at once (once a probe call has
    been answered: the reply path is matched), then a client that is killed while its long search runs. The node is the same process, stops the abandoned
    search, accepts the next goal, and answers a good request exactly as the library does."""
    from action_msgs.msg import GoalStatus
    from diagnostic_msgs.msg import DiagnosticArray
    from nodes_sci_fixtures import node_args
    from rclpy.action import ActionClient
    from rclpy.qos import QoSProfile

    from wheelchair_msgs.action import SearchMotionSpace
    from wheelchair_msgs.msg import SearchAxis, StrokeParameters
    from wheelchair_msgs.srv import SolveStroke
    from ros_helpers import spin_until

    def params(**change):
        p = StrokeParameters(**THESIS_SI)
        for k, v in change.items():
            setattr(p, k, v)
        return p

    solver = spawn([*node_args("stroke_solver", "max_grid_points:=3000"), "-r", f"__ns:={BURST_NS}"])
    doomed = None

    def until(predicate, timeout: float, what: str) -> None:
        """Spin until ``predicate``; fail at once (not after the timeout) if the solver died."""
        spin_until(executor, lambda: predicate() or solver.poll() is not None, timeout)
        assert solver.poll() is None, f"the stroke solver died while waiting for {what}"
        assert predicate(), f"no {what} after {timeout} s"

    try:
        diagnostics = []
        node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 50)
        # the client holds the whole burst too (rclpy's default depth of 10 loses calls, docs/nodes_science.md)
        service = node.create_client(SolveStroke, f"{BURST_NS}/solve_stroke", qos_profile=QoSProfile(depth=1000))
        until(service.service_is_ready, 90.0, "solve_stroke service")
        probe = _first_answer(executor, service, SolveStroke.Request(parameters=params(release1_time=float("nan"))), solver)
        assert not probe.success and "release1_time" in probe.message, probe.message
        futures = [service.call_async(SolveStroke.Request(parameters=params(**change))) for _, change, _ in BURST_CALLS]
        until(lambda: all(f.done() for f in futures), 120.0, "answers to the hostile calls")
        for (what, _, word), f in zip(BURST_CALLS, futures):
            assert not f.result().success and word in f.result().message, (what, f.result().message)

        search = ActionClient(node, SearchMotionSpace, f"{BURST_NS}/search_motion_space")
        until(search.server_is_ready, 30.0, "search action server")

        def axis(name, values=(), start=0.0, stop=0.0, count=0):
            return SearchAxis(name=name, values=list(values), start=start, stop=stop, count=count)

        goals = [SearchMotionSpace.Goal(base=params(**base), axes=[axis(*a) for a in axes]) for _, axes, base, _ in BURST_GOALS]
        sent = [search.send_goal_async(g) for g in goals]
        until(lambda: all(f.done() for f in sent), 60.0, "goal responses")
        results = [h.result().get_result_async() for h in sent]
        until(lambda: all(f.done() for f in results), 60.0, "results of the hostile goals")
        for (what, _, _, word), res in zip(BURST_GOALS, results):
            r = res.result()
            assert r.status == GoalStatus.STATUS_ABORTED and word in r.result.message, (what, r.result.message)
        search.destroy()                       # the next client to go is the only one

        profile = tmp_path / "short_lease.xml"
        profile.write_text(SHORT_LEASE)
        doomed = subprocess.Popen([sys.executable, "-c", DOOMED_CLIENT.format(si=THESIS_SI, ns=BURST_NS)], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                                  env=dict(os.environ, FASTDDS_DEFAULT_PROFILES_FILE=str(profile)))
        assert _wait_line(doomed, "feedback", 90.0), "the doomed client's search never ran"
        os.killpg(doomed.pid, signal.SIGKILL)
        doomed.wait()
        killed = time.monotonic()

        def abandoned() -> bool:
            return any(kv.key == "abandoned_search" for d in diagnostics for s in d.status for kv in s.values)

        spin_until(executor, lambda: abandoned() or solver.poll() is not None, 30.0)
        assert solver.poll() is None, "the stroke solver died while its abandoned search ran"
        feedback = f"{BURST_NS}/search_motion_space/_action/feedback"
        left = [f"{i.node_namespace}/{i.node_name}" for i in node.get_subscriptions_info_by_topic(feedback)]
        assert abandoned(), f"no stop of the killed client's search after 30 s; subscribers of {feedback}: {left}"
        print(f"\nkilled client's search stopped {time.monotonic() - killed:.2f} s after the kill")
        search = ActionClient(node, SearchMotionSpace, f"{BURST_NS}/search_motion_space")
        until(search.server_is_ready, 30.0, "search action server")
        fut = search.send_goal_async(SearchMotionSpace.Goal(base=params(), axes=[axis("release1_time", values=[0.15, 0.175])]))
        until(fut.done, 30.0, "goal response")
        assert fut.result().accepted
        res = fut.result().get_result_async()
        until(res.done, 60.0, "search result")
        assert res.result().status == GoalStatus.STATUS_SUCCEEDED, res.result().result.message

        t0 = time.monotonic()
        good = service.call_async(SolveStroke.Request(parameters=params()))
        until(good.done, 60.0, "answer to the good request")
        print(f"\ngood request after the burst answered in {time.monotonic() - t0:.3f} s")
        assert solver.poll() is None, "the stroke solver died"
        reply = good.result()
        assert reply.success and f"configuration {ATHLETE}" in reply.message, reply.message
        ref = piston_solution.ledger
        sol = reply.solution
        assert (sol.muscle_energy, sol.impact_loss, sol.distance, sol.cost_per_metre) == pytest.approx(
            (ref.muscle_energy, ref.impact_loss, ref.distance, ref.cost_per_metre), rel=1e-9)
    finally:
        if doomed is not None and doomed.poll() is None:
            os.killpg(doomed.pid, signal.SIGKILL)
        rc, out = stop(solver, signal.SIGINT, 20.0)
        if sys.exc_info()[0] is not None:
            print(f"\nthe stroke solver's output (exit {rc}):\n{out[-3000:]}")   # for a failure above
    assert rc == 0, out[-3000:]
    assert out.count("(refused_request)") == 1 and "Traceback" not in out, out[-3000:]


HOSTILE_CASES = (
    [Case("stroke_solver request", f"config_name of {n} characters", "RequestError naming the limit of 128",
          f"test_a_long_config_name_is_refused_with_the_limit[{n}]") for n in (251, 255, 300, 5000)]
    + [Case("stroke_solver request", f"{f} of 100000 characters", "RequestError naming the limit",
            f"test_long_option_strings_are_refused_with_the_limit[{f}]") for f in ("lock_rule", "limit_policy")]
    + [Case("stroke_solver request", f"lock_margin_deg {m}", "RequestError: give the margin in degrees, or NaN",
            f"test_an_infinite_lock_margin_is_a_request_error[{m}]") for m in ("inf", "-inf")]
    + [Case("stroke_solver request", "config_name with a NUL byte", "RequestError: no such file",
            "test_a_config_name_with_a_nul_byte_is_a_request_error"),
       Case("stroke_solver request", "config_yaml nested 500 levels deep", "RequestError: nested deeper than 64 levels",
            "test_deeply_nested_config_yaml_is_refused_not_a_recursion_error"),
       Case("YAML guard", "2 kB alias bomb (billion laughs)", "YamlError: expands to more than 100000 nodes",
            "test_the_guard_refuses_an_alias_bomb"),
       Case("YAML guard", "a key given twice (a parameter file stating release1_time_s twice)",
            "YamlError: key given twice, with both lines", "test_a_key_given_twice_is_refused_not_silently_replaced"),
       Case("stroke_solver request", "config_yaml alias bomb under a 512 MiB cap", "RequestError in about a second",
            "test_an_alias_bomb_request_is_refused_under_a_memory_cap")]
    + [Case("stroke_solver request", f"config_yaml: {row[0]}", f"RequestError: {row[2]}",
            f"test_bad_config_yaml_is_refused_with_the_reason[{row[0]}]") for row in BAD_CONFIG_YAML]
    + [Case("stroke_solver search grid", row[0], f"refused before values are built: grid of {row[2]} points",
            f"test_huge_grids_are_sized_exactly_and_refused_before_values_are_built[{row[0]}]") for row in HUGE_GRIDS]
    + [Case("stroke parameter file", row[0], "ConfigError naming the file and the missing/unknown keys",
            f"test_incomplete_parameter_files_are_refused[{row[0]}]") for row in BAD_PARAMETER_FILES]
    + [Case("stroke parameter file", "a file naming itself as its base", "ConfigError: names itself as a base",
            "test_a_file_naming_its_base_takes_the_rest_from_it")]
    + [Case("CLI " + c, "--params with a misspelt section (parameter:)", "exit 2, one line naming the unknown key",
            f"test_the_cli_reads_parameter_files_through_the_same_loader[{c}]") for c in ("solve", "inverse")]
    + [Case("stroke_solver burst (node process)", f"solve_stroke: {what}", f"success=false naming {word!r}", BURST_TEST)
       for what, _, word in BURST_CALLS]
    + [Case("stroke_solver burst (node process)", f"search goal: {what}", f"ABORTED naming {word!r}", BURST_TEST)
       for what, _, _, word in BURST_GOALS]
    + [Case("stroke_solver burst (node process)", "search client SIGKILLed during a 1000-point search",
            "search stopped (abandoned_search on /diagnostics), next goal accepted and succeeds; same PID; good "
            "request equals the in-process solve", BURST_TEST)])
