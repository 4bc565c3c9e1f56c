"""A search's resumable cache (docs/search.md#cache): one file per finished chunk, in a folder
named by the search's key.

The key is the sha256 of a JSON text holding everything a chunk's outcomes depend on:

* the space (:meth:`wheelchair_ros.model.search.SearchSpace.describe`: the base stroke parameters
  including the solver options ``lock_time_s`` and ``limit_policy``, the axes, the sampling, the
  seed and the chunk sizes);
* the athlete/chair configuration's content (the file's bytes, or the given configuration's
  repr when it was built in code);
* the code version: the package version and a sha256 of every ``wheelchair_ros/model/*.py``
  source (the solver's tolerances live there), so any change of the model starts a new cache.

Objective and limits are not in it: a chunk stores raw outcomes, scored when the result is
assembled.  Only complete chunks are stored (a cancelled chunk is recomputed whole, from its own
start, so it comes out the same).  Files are pickles written atomically (a temporary file, then
a rename); only read a cache you wrote.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import pickle
import tempfile
from functools import lru_cache
from typing import Any

MODEL_DIR = pathlib.Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version + the sha256 of the model sources (sorted by name)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        package = version("wheelchair_ros")
    except PackageNotFoundError:
        package = "unknown"
    h = hashlib.sha256()
    for path in sorted(MODEL_DIR.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return f"{package}+{h.hexdigest()[:16]}"


def config_content(space) -> str:
    """What the configuration of ``space`` contains (a file's sha256 or a built config's repr)."""
    from wheelchair_ros.model.config import config_path

    config = space.system_config
    if config is not None and not isinstance(config, str):
        return repr(config)
    path = config_path(config or space.base.system)
    return f"{path.name}:{hashlib.sha256(path.read_bytes()).hexdigest()}"


def cache_key(space) -> str:
    """The sha256 key of ``space`` (module docstring)."""
    text = json.dumps({"space": space.describe(), "config": config_content(space), "code": code_version()},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


class ChunkCache:
    """Finished chunks of one search: ``<dir>/<key>/chunk_NNNNNN.pkl``."""

    def __init__(self, directory: Any, key: str) -> None:
        self.folder = pathlib.Path(directory) / key
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, number: int) -> pathlib.Path:
        return self.folder / f"chunk_{number:06d}.pkl"

    def load(self, number: int):
        """The stored ChunkResult, or None (missing or unreadable: it is then recomputed)."""
        path = self.path(number)
        try:
            with path.open("rb") as f:
                return pickle.load(f)
        except FileNotFoundError:
            return None
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            return None

    def store(self, result) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".chunk_", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(result, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, self.path(result.number))
        except BaseException:
            pathlib.Path(tmp).unlink(missing_ok=True)
            raise

    def stored(self) -> list[int]:
        """Chunk numbers on disk."""
        return sorted(int(p.stem.split("_")[1]) for p in self.folder.glob("chunk_*.pkl"))
