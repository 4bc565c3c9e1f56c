"""Shared numba options of the fast path, and the on-disk cache of its compiled code.

``JIT``: no ZeroDivisionError checks (numpy error model); allow FMA contraction and reassociation,
but keep exact sin/cos/sqrt and NaN semantics (no 'afn', 'nnan', 'ninf'). ``cache=True`` stores
the compiled code on disk (the module's ``__pycache__``, or ``NUMBA_CACHE_DIR`` when set).

Cache invalidation. numba stamps a cached function with a hash of the one file it is defined in,
but compiled code also holds copies of the kernels it calls (the integrator's right-hand side
holds ``fast.derivative`` and the generated kernels of ``_fast_kernels``), and compile-time
constants read from other files. So every compiled function of :data:`KERNEL_FILES` is stamped
with :func:`kernel_digest`, a SHA-256 of the contents of all of them: an edit to any one makes
every cached entry of the set stale, numba finds the stamp changed and recompiles (and overwrites
the entry). numba itself adds the rest of the key: its version (the index's version tag), the
Python version (the file name), the signature and the CPU (the target machine's name and
features), so a cache copied to another numba or another CPU is not used either.

Installed by importing this module, before any of the set's functions is decorated: the locators
below go first in numba's list and answer only for :data:`KERNEL_FILES` (every other function
keeps numba's own locators). ``NUMBA_CACHE_LOCATOR_CLASSES`` replaces numba's list and with it
this stamp (the per-file stamps remain). A model module that adds compiled code must join
:data:`KERNEL_FILES` (test_model_fast checks that every model module importing numba is listed).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching

JIT = dict(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
CACHED = dict(cache=True)
"""numba's default options, cached (the integrator: its arithmetic stays IEEE-exact)."""

HERE = Path(__file__).resolve().parent
KERNEL_FILES = ("_jit.py", "_fast_kernels.py", "fast.py", "integrate.py", "shooting_kernels.py")
"""The model modules that hold numba-compiled code (in this directory); one stamp for all."""

_DIGESTS: dict[tuple, str] = {}


def kernel_digest(directory: Path = HERE, files: tuple[str, ...] = KERNEL_FILES) -> str:
    """SHA-256 (hex) of the names and contents of ``files`` in ``directory``: the source stamp of
    every cached function defined in them.  Memoised on the files' (mtime, size), so a file that
    changes while the process runs is hashed again."""
    paths = [directory / name for name in files]
    key = tuple((str(p), st.st_mtime_ns, st.st_size) for p in paths for st in (os.stat(p),))
    if key not in _DIGESTS:
        h = hashlib.sha256()
        for p in paths:
            h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def kernel_set_locators(directory: Path, files: tuple[str, ...]) -> list[type]:
    """numba cache locators for the functions defined in ``files`` of ``directory`` (None for any
    other function, which keeps numba's own locators), stamped with :func:`kernel_digest` of the
    whole set: numba's cache directory (NUMBA_CACHE_DIR when set), the module's __pycache__, or
    the user's cache directory when __pycache__ is not writable."""
    directory = Path(directory).resolve()
    files = tuple(files)

    class KernelSetStamp:
        @classmethod
        def from_function(cls, py_func, py_file):
            path = Path(py_file).resolve()
            if path.parent != directory or path.name not in files:
                return None
            return super().from_function(py_func, py_file)

        def get_source_stamp(self):
            return ("wheelchair_ros kernel set", kernel_digest(directory, files))

    return [type(f"KernelSet{base.__name__}", (KernelSetStamp, base), {})
            for base in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                         caching.UserWideCacheLocator)]


def install(locators: list[type]) -> None:
    """Put ``locators`` first in numba's list of cache locators."""
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
    impl._locator_classes[:0] = [c for c in locators if c not in impl._locator_classes]


LOCATORS = kernel_set_locators(HERE, KERNEL_FILES)
install(LOCATORS)
