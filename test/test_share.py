"""Config and data are found wherever the package is installed (wheelchair_ros.share), and a bare
config name never comes from the working directory."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from wheelchair_ros import share
from wheelchair_ros.model import load_config

ROOT = Path(__file__).resolve().parents[1]


def test_a_bare_name_is_read_from_the_share_directory_never_from_the_working_directory(tmp_path, monkeypatch):
    """A modified athlete_piston.yaml in the working directory used to be solved instead of the
    shipped one, silently: a bare name now resolves in config/ only; the local file needs its path."""
    shipped = yaml.safe_load((ROOT / "config" / "athlete_piston.yaml").read_text())
    local = dict(shipped, body_mass=shipped["body_mass"] + 20.0)
    (tmp_path / "athlete_piston.yaml").write_text(yaml.safe_dump(local))
    monkeypatch.chdir(tmp_path)
    assert share.config_file("athlete_piston.yaml") == ROOT / "config" / "athlete_piston.yaml"
    assert load_config("athlete_piston.yaml").body_mass == pytest.approx(shipped["body_mass"])
    assert load_config("athlete_piston").body_mass == pytest.approx(shipped["body_mass"])
    assert load_config("./athlete_piston.yaml").body_mass == pytest.approx(shipped["body_mass"] + 20.0)
    with pytest.raises(share.DataNotFoundError, match="no configuration 'nope' in .*available: .*athlete_piston"):
        share.config_file("nope")
    with pytest.raises(share.DataNotFoundError, match="no configuration file .* \\(a directory\\)"):
        share.config_file(str(tmp_path))


@pytest.mark.timeout(180)
def test_the_package_installed_into_a_fresh_prefix_finds_its_config_and_sample_bag(tmp_path):
    """pip install into a new prefix (from a copy of the sources, so the checkout is not touched),
    then run from outside any checkout: the package, its config and the sample bag come from the
    prefix's share/wheelchair_ros, and `solve` with a bare parameter-file name works.

    The checkout's compiled-model cache is copied into the install first: its entries are stamped
    with a digest of the kernel files' contents, not their path (wheelchair_ros.model._jit), so the
    install loads them instead of compiling the model afresh (90 s of this test on a slow 2-core
    host; compiling from an empty cache is what `make setup` does on every fresh clone).  A stale
    copy is recompiled, so the test holds either way."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("setup.py", "setup.cfg", "package.xml", "resource", "config", "launch", "bags", "wheelchair_ros"):
        (shutil.copytree if (ROOT / name).is_dir() else shutil.copy2)(
            ROOT / name, src / name, **({"ignore": shutil.ignore_patterns("__pycache__")}
                                        if (ROOT / name).is_dir() else {}))
    prefix = tmp_path / "prefix"
    # --ignore-installed: without it pip uninstalls the venv's own (editable) wheelchair_ros first
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--ignore-installed", "--prefix", str(prefix), str(src)], check=True, capture_output=True, timeout=150)
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    cache = site / "wheelchair_ros" / "model" / "__pycache__"
    cache.mkdir(exist_ok=True)
    for entry in (ROOT / "wheelchair_ros" / "model" / "__pycache__").glob("*.nb[ic]"):
        shutil.copy2(entry, cache / entry.name)
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    where = subprocess.run([sys.executable, "-c", "import wheelchair_ros, wheelchair_ros.share as s; "
                            "print(wheelchair_ros.__file__); print(s.share_dir()); "
                            "print(s.bag_file('sample_trial.mcap'))"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60, check=True)
    module, share_dir, bag = where.stdout.split()
    assert module.startswith(str(site)) and share_dir == str(prefix / "share" / "wheelchair_ros"), where.stdout
    assert Path(bag).is_file() and Path(bag).stat().st_size == (ROOT / "bags" / "sample_trial.mcap").stat().st_size
    solved = subprocess.run([sys.executable, "-m", "wheelchair_ros.cli", "solve", "--params", "piston_cycle_1.yaml",
                             "--json"], cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=150)              # ~90 s on a slow host if the copied cache is stale
    assert solved.returncode == 0, solved.stderr
    assert json.loads(solved.stdout)["success"] is True


@pytest.mark.parametrize("name, why", [("1" * 400, "the system cannot look the name up (File name too long)"),
                                       ("dir/" + "a" * 300 + ".yaml", "")])
def test_a_name_too_long_for_the_file_system_is_a_clear_config_error(name, why):
    """A configuration name longer than the file system allows (found by test_fuzz_yaml's pipeline
    file on Python 3.12, where pathlib's is_file raises ENAMETOOLONG for it), or a long path that
    does not exist: a ConfigError naming it cut to 80 characters with its length, not an OSError."""
    from wheelchair_ros.model.errors import ConfigError

    with pytest.raises(ConfigError, match=r"no configuration file .{60}\.\.\. \(\d+ characters\)") as info:
        load_config(name)
    assert why in str(info.value) and len(str(info.value)) < 200
