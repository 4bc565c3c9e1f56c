"""The compiled model's on-disk cache (wheelchair_ros.model._jit): one stamp for the whole kernel set.

A function that calls a kernel from another file holds a compiled copy of it, so its cache entry
must go stale when EITHER file changes. Checked on a two-file kernel set in a temporary directory,
each run in a fresh process (a cache is only read from disk by a new process): the second run
loads the entry; after an edit to the callee's file only, the caller is recompiled and returns
the new value (a stale entry is not used).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from numba import njit

from wheelchair_ros.model import _jit

CALLER = """from numba import njit
from kset.callee import g


@njit(cache=True)
def f(x):
    return g(x) + 1.0
"""
CALLEE = """from numba import njit


@njit(cache=True)
def g(x):
    return {value} * x
"""
CHILD = """import importlib.util, json, sys
from pathlib import Path
sys.path[:0] = [{tmp!r}]
spec = importlib.util.spec_from_file_location("_jit", {jit!r})   # the module alone, not the model package
_jit = importlib.util.module_from_spec(spec)
spec.loader.exec_module(_jit)
_jit.install(_jit.kernel_set_locators(Path({tmp!r}) / "kset", ("caller.py", "callee.py")))
from kset.caller import f
value = f(2.0)
print(json.dumps({{"value": value, "hits": sum(f.stats.cache_hits.values()),
                  "misses": sum(f.stats.cache_misses.values())}}))
"""


def _run(tmp: Path) -> dict:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp)}       # no NUMBA_CACHE_DIR: the in-tree __pycache__
    out = subprocess.run([sys.executable, "-c", CHILD.format(jit=_jit.__file__, tmp=str(tmp))], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_edit_to_a_callee_file_makes_the_callers_entry_stale(tmp_path):
    pkg = tmp_path / "kset"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER)
    (pkg / "callee.py").write_text(CALLEE.format(value="3.0"))
    first = _run(tmp_path)
    assert first == {"value": 7.0, "hits": 0, "misses": 1}          # compiled and written
    again = _run(tmp_path)
    assert again == {"value": 7.0, "hits": 1, "misses": 0}          # fresh: loaded from disk
    (pkg / "callee.py").write_text(CALLEE.format(value="5.0"))     # the caller's own file is unchanged
    edited = _run(tmp_path)
    assert edited == {"value": 11.0, "hits": 0, "misses": 1}        # stale entry refused, recompiled
    assert list((pkg / "__pycache__").glob("caller.f-*.nbi"))      # where numba keeps it by default


def test_the_digest_covers_every_file_of_the_set(tmp_path):
    for name, text in (("a.py", "x = 1\n"), ("b.py", "y = 2\n")):
        (tmp_path / name).write_text(text)
    before = _jit.kernel_digest(tmp_path, ("a.py", "b.py"))
    (tmp_path / "b.py").write_text("y = 3\n")
    assert _jit.kernel_digest(tmp_path, ("a.py", "b.py")) != before
    (tmp_path / "b.py").write_text("y = 2\n")                       # the same contents: the same stamp
    assert _jit.kernel_digest(tmp_path, ("a.py", "b.py")) == before


def test_every_model_module_with_compiled_code_is_in_the_kernel_set():
    """A model module that imports numba holds compiled code; outside the set its cache entries
    would be stamped by its own file only (and keep stale copies of the kernels it calls)."""
    uses_numba = {p.name for p in _jit.HERE.glob("*.py")
                  if re.search(r"^\s*(import numba|from numba)", p.read_text(), re.M)}
    assert uses_numba == set(_jit.KERNEL_FILES)


def test_the_model_kernels_use_the_kernel_set_stamp():
    from wheelchair_ros.model import fast, integrate

    for dispatcher in (fast.derivative, integrate.integrate_batch):
        locator = dispatcher._cache._impl.locator
        assert type(locator) in _jit.LOCATORS
        assert locator.get_source_stamp()[1] == _jit.kernel_digest()


@njit(cache=False)
def _callee(x, flag):
    return x + 1.0 if flag else x - 1.0


@njit(cache=False)
def _caller(x):
    return _callee(x, True)     # compiles _callee for Literal[bool](True)


def test_entry_point_fixes_the_overload_of_its_callers_types():
    """integrate.entry_point: after a caller has compiled a callee with a literal argument type,
    the entry point still runs the overload of the types Python passes (here: flag False)."""
    from wheelchair_ros.model.integrate import entry_point

    assert _caller(1.0) == 2.0
    assert any("Literal" in str(sig) for sig in _callee.signatures)
    call = entry_point(_callee)
    assert call(1.0, False) == 0.0 and call(1.0, False) == 0.0 and call(3.0, True) == 4.0


def test_the_solver_caches_no_literal_overload_of_the_shared_kernels():
    """Compiled callers pass typed values (np.int64(0), np.bool_(True)), not literal constants, to
    integrate_batch and two_arc, so the cache holds only the overloads Python calls too: numba
    compiles a callee once more for each literal-typed call site (setup's first compile took
    51.9 s with them, 43.1 s without)."""
    from wheelchair_ros.model.integrate import integrate_batch
    from wheelchair_ros.model.shooting_kernels import two_arc
    from wheelchair_ros.model.stroke import load_stroke_parameters, solve_stroke

    assert solve_stroke(load_stroke_parameters("piston_cycle_1.yaml")).success
    for dispatcher in (integrate_batch, two_arc):
        index = dispatcher._cache._cache_file._load_index()    # {(signature, target, ...): file}, this stamp's
        literal = [key[0] for key in index if any("Literal" in str(t) for t in key[0])]
        assert index and not literal, (dispatcher.py_func.__name__, literal)
