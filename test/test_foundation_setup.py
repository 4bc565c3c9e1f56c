"""`make setup` (tools/setup_env.py): prerequisites are checked with actionable messages; pins are a real lock."""

from __future__ import annotations

import importlib.util
import re

import pytest
from ros_helpers import ROOT


@pytest.fixture
def setup_env():
    spec = importlib.util.spec_from_file_location("setup_env", ROOT / "tools" / "setup_env.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_prerequisites_present_here(setup_env):
    setup_env.check_prerequisites()


def test_missing_cmake_and_compiler_are_named_with_the_package_to_install(setup_env, monkeypatch):
    monkeypatch.setattr(setup_env.shutil, "which", lambda tool: None if tool in ("cmake", "c++") else "/usr/bin/" + tool)
    with pytest.raises(setup_env.SetupError) as err:
        setup_env.check_prerequisites()
    assert "`cmake` not found: install cmake" in str(err.value)
    assert "`c++` not found: install g++" in str(err.value)


def test_unsupported_python_and_missing_headers_are_explained(setup_env, monkeypatch, tmp_path):
    monkeypatch.setattr(setup_env, "SUPPORTED_PYTHONS", ((3, 8),))
    monkeypatch.setattr(setup_env.sysconfig, "get_paths", lambda: {"include": str(tmp_path)})
    with pytest.raises(setup_env.SetupError) as err:
        setup_env.check_prerequisites()
    assert "exist for CPython 3.11 and 3.12" in str(err.value)
    assert "install python3-dev" in str(err.value)


def _lock_lines():
    return [line for line in (ROOT / "requirements" / "constraints.txt").read_text().splitlines()
            if line and not line.startswith("#")]


@pytest.mark.parametrize("python", ["3.11", "3.12"])
def test_lock_pins_every_top_level_requirement_exactly(python):
    """One lock for both Pythons: on each, every name has exactly one pin (a marker may choose it)."""
    from packaging.markers import Marker

    pins = {}
    for line in _lock_lines():
        pin, _, marker = line.partition(";")
        if marker and not Marker(marker).evaluate({"python_version": python}):
            continue
        name, version = pin.strip().split("==")
        assert name not in pins, f"two pins of {name} for Python {python}"
        pins[name] = version
    top = [re.split(r"[=<>\[ ]", line.strip())[0].lower() for line in
           (ROOT / "requirements" / "requirements.in").read_text().splitlines()
           if line.strip() and not line.startswith("#")]
    assert not [name for name in top if name not in pins]
    assert "rclpy" not in pins and "std-msgs" not in pins  # egg-info names of the wheels are not pins
    assert "pip" not in pins  # setup_env.PIP installs it


def test_lock_setuptools_imports_on_python_3_12():
    """3.11's venv seeds setuptools 65.5.0, which cannot be imported on 3.12 (pkgutil.ImpImporter is
    gone); the lock must come from a resolution that ignores what the venv brought along."""
    setuptools = [line for line in _lock_lines() if line.startswith("setuptools==")]
    assert setuptools and all(int(line.split("==")[1].split(".")[0]) >= 66 for line in setuptools)
