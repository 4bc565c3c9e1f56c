"""Where the package's data lives, wherever it is installed: its share directory.

``setup.py`` installs ``config/`` and the sample bag to ``<prefix>/share/wheelchair_ros/`` (pip,
colcon and ament alike). :func:`share_dir` finds that directory for the package as imported: the
source checkout itself when the package is imported from one (what a developer edits), else the
``share/wheelchair_ros`` of the prefix the package is installed in (found by walking up from the
package, then ``AMENT_PREFIX_PATH``, then ``sys.prefix``).

Names and paths (:func:`config_file`): a bare name (``athlete_piston`` or ``athlete_piston.yaml``)
is looked up in the share directory's ``config/`` only, never in the working directory; anything
that looks like a path (it has a directory part) is read as the path the user typed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "wheelchair_ros"


class DataNotFoundError(FileNotFoundError):
    """A data file (or the share directory itself) that is not where the package looks."""


def _is_share(directory: Path) -> bool:
    return (directory / "config").is_dir() and (directory / "package.xml").is_file()


def share_dir() -> Path:
    """The directory holding ``config/``, ``bags/`` and ``package.xml`` for this package."""
    package = Path(__file__).resolve().parent
    if _is_share(package.parent):                 # a source checkout (or an editable install of one)
        return package.parent
    prefixes = [p for p in package.parents]
    prefixes += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    searched = []
    for prefix in prefixes:
        candidate = prefix / "share" / PACKAGE
        if _is_share(candidate):
            return candidate
        searched.append(str(candidate))
    raise DataNotFoundError(f"the {PACKAGE} share directory (config/, package.xml) is not installed; looked in "
                            f"{', '.join(dict.fromkeys(searched))}")


def is_bare_name(value: str | os.PathLike) -> bool:
    """True for a name without a directory part (looked up in the share directory)."""
    return Path(value).name == str(value) and not str(value).startswith(".")


def config_dir() -> Path:
    return share_dir() / "config"


def _shown(value: str | os.PathLike) -> str:
    """A name or path as a message shows it: at most 80 characters, with the length when cut."""
    text = str(value)
    return text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"


def _is_file(path: Path, value: str | os.PathLike) -> bool:
    """``path.is_file()``; a name the operating system refuses to look up (longer than the file
    system allows, ENAMETOOLONG, which pathlib raises) is a DataNotFoundError naming it."""
    try:
        return path.is_file()
    except OSError as exc:
        raise DataNotFoundError(f"no configuration file {_shown(value)}: the system cannot look the name up "
                                f"({exc.strerror})") from None


def config_file(value: str | os.PathLike) -> Path:
    """A configuration file: a bare name (``.yaml`` optional) from the share directory's
    ``config/``, a path as typed. DataNotFoundError names what was tried and what exists."""
    if not is_bare_name(value):
        path = Path(value)
        if not _is_file(path, value):
            raise DataNotFoundError(f"no configuration file {_shown(path)}" + (" (a directory)" if path.is_dir() else ""))
        return path
    name = str(value)
    path = config_dir() / (name if name.endswith((".yaml", ".yml")) else f"{name}.yaml")
    if not _is_file(path, value):
        known = sorted(p.name for p in config_dir().glob("*.yaml"))
        raise DataNotFoundError(f"no configuration {_shown(name)!r} in {config_dir()}; available: {', '.join(known)} "
                                f"(a file elsewhere needs its path, e.g. ./{_shown(name)})")
    return path


def bag_file(name: str) -> Path:
    """A shipped bag (``bags/<name>``) of the share directory."""
    path = share_dir() / "bags" / name
    if not path.is_file():
        raise DataNotFoundError(f"no bag {name!r} in {share_dir() / 'bags'}")
    return path
