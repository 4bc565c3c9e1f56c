"""Where a search's chunks run (docs/search.md#backends): in this process, on a local process pool
(the default), or on Dask distributed.

* ``serial``: chunk after chunk here; ``cancel`` is polled before every point.
* ``pool``: :class:`concurrent.futures.ProcessPoolExecutor` on a ``forkserver`` context (``spawn``
  where there is none), ``workers`` processes (default the CPU count), which ignore SIGINT (a
  terminal's Ctrl-C reaches the parent, which sets the cancel flag).  Cancel: a flag file the
  workers look for before every point.  A broken pool (a worker killed) is reported in the
  result's message; the finished chunks are in the cache, so a rerun resumes.
* ``dask``: ``scheduler="tcp://HOST:PORT"`` connects to a running scheduler (checked first with a
  plain TCP connection, so a closed port fails at once naming the address); otherwise a
  LocalCluster of ``workers`` single-threaded worker processes bound to 127.0.0.1, without a
  dashboard unless asked (then on a free 127.0.0.1 port).  Cancel: a ``distributed.Event``
  every worker checks before every point.  A lost worker's chunks are recomputed by the scheduler
  (the tasks are pure); each chunk's result is taken once, by chunk number.

Every backend returns the same outcomes, because a chunk is computed from the space alone.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable
from urllib.parse import urlparse

BACKENDS = ("serial", "pool", "dask")


@dataclass(frozen=True)
class Run:
    """How a backend's run ended: ``cancelled`` on request; ``note`` says why points are missing
    otherwise (e.g. a broken pool)."""

    cancelled: bool
    note: str = ""


class FileFlag:
    """A cancel flag any local process can see: set = the file exists."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self) -> bool:
        return os.path.exists(self.path)

    def set(self) -> None:
        with open(self.path, "w", encoding="utf-8") as f:
            f.write("cancel\n")


class DaskFlag:
    """A cancel flag on the Dask scheduler (a ``distributed.Event``), checked from a worker's task:
    at most every :data:`DASK_FLAG_SECONDS` (a check is a round trip to the scheduler)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.checked = -math.inf

    def __call__(self) -> bool:
        from distributed import Event

        now = time.monotonic()
        if now - self.checked < DASK_FLAG_SECONDS:
            return False
        self.checked = now
        return Event(self.name).is_set()


DASK_FLAG_SECONDS = 0.1
"""How often a Dask worker asks the scheduler whether the search was cancelled (between points)."""


def chunk_task(space, chunk, flag) -> Any:
    """What a worker runs: one chunk (module-level, so that it pickles by reference)."""
    from wheelchair_ros.model.search import solve_chunk

    return solve_chunk(space, chunk, flag)


def run_chunks(space, chunks, *, backend: str, workers: int | None, scheduler: str | None,
               record: Callable, finished: Callable, cancel: Callable[[], bool] | None,
               dashboard: bool = False) -> Run:
    """Solve ``chunks``; ``record(outcome)`` for each point, then ``finished(chunk_result)``."""
    if not chunks:
        return Run(False)
    if backend == "serial":
        return _serial(space, chunks, record, finished, cancel)
    if backend == "pool":
        return _pool(space, chunks, workers, record, finished, cancel)
    return _dask(space, chunks, workers, scheduler, record, finished, cancel, dashboard)


def _serial(space, chunks, record, finished, cancel) -> Run:
    from wheelchair_ros.model.search import solve_chunk

    for chunk in chunks:
        result = solve_chunk(space, chunk, cancel, lambda o, r: record(o))
        finished(result)
        if not result.complete:
            return Run(True)
    return Run(False)


def _take(result, record, finished) -> None:
    for o in result.outcomes:
        record(o)
    finished(result)


PRELOAD = ["wheelchair_ros.model.search", "wheelchair_ros.model.characteristics", "distributed",
           "wheelchair_ros.model.search_warm"]
"""What the fork server imports once, so that every worker process forked from it starts warm
(the model's compiled kernels take seconds to import and to load; search_warm solves one stroke)."""


def worker_context():
    """The multiprocessing context for worker processes: a fork server started with :data:`PRELOAD`
    (``spawn`` where there is no fork server)."""
    import multiprocessing
    import multiprocessing.forkserver

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    # started now, with our preload (Dask would set its own), and with SIGINT ignored: a terminal's
    # Ctrl-C reaches the whole process group, and the server would die in its seconds of preloading
    # with a KeyboardInterrupt traceback (it ignores SIGINT only afterwards); the ignored disposition
    # is inherited by the server and, through it, by every worker forked from it
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    return ctx


def ignore_sigint() -> None:
    """A pool worker's initializer: a terminal's Ctrl-C reaches the whole process group, but only
    the parent decides (it sets the cancel flag the workers poll); a worker would otherwise die
    printing a KeyboardInterrupt traceback (a worker forked from the fork server already ignores
    it; a spawned one does not)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(space, chunks, workers, record, finished, cancel) -> Run:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = worker_context()
    n = min(int(workers or os.cpu_count() or 1), len(chunks))
    with tempfile.TemporaryDirectory(prefix="wheelchair_search_") as tmp:
        flag = FileFlag(os.path.join(tmp, "cancel"))
        cancelled = False
        with ProcessPoolExecutor(n, mp_context=ctx, initializer=ignore_sigint) as pool:
            pending = {pool.submit(chunk_task, space, c, flag) for c in chunks}
            try:
                while pending:
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    for f in done:
                        result = f.result()
                        _take(result, record, finished)
                        cancelled |= not result.complete
                    if not cancelled and cancel is not None and cancel():
                        flag.set()
                        cancelled = True
            except BrokenProcessPool as exc:
                for f in pending:
                    f.cancel()
                return Run(False, f"the process pool broke ({exc}); the finished chunks are kept (in the cache when "
                                  f"one is used: run the search again with the same cache to resume)")
        return Run(cancelled)


def check_scheduler(address: str, timeout: float = 3.0) -> None:
    """Refuse an address that is not tcp://HOST:PORT or where nothing listens (SearchError)."""
    from wheelchair_ros.model.search import SearchError

    url = urlparse(address)
    if url.scheme != "tcp" or not url.hostname or url.port is None:
        raise SearchError(f"scheduler = {address!r}: give tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)")
    try:
        socket.create_connection((url.hostname, url.port), timeout=timeout).close()
    except OSError as exc:
        raise SearchError(f"scheduler = {address!r}: no Dask scheduler reachable there "
                          f"({exc.strerror or exc}); start one with `dask scheduler --host {url.hostname} "
                          f"--port {url.port}` or leave out --scheduler") from None


def local_cluster(workers: int | None, *, dashboard: bool = False):
    """A LocalCluster of single-threaded worker processes, everything on 127.0.0.1."""
    import dask
    from distributed import LocalCluster

    method = worker_context().get_start_method()
    # a worker solves in a thread beside its event loop, which wakes for its own checks and competes
    # for the GIL: the 10 ms statistical profiler off, and the loop's health tick (20 ms), memory
    # monitor (100 ms) and system monitor (500 ms) slowed; a chunk then solves ~14 % faster
    quiet = {"distributed.worker.multiprocessing-method": method,
             "distributed.worker.profile.enabled": False,
             "distributed.admin.tick.interval": "1s",
             "distributed.worker.memory.monitor-interval": "2s",
             "distributed.admin.system-monitor.interval": "2s"}
    with dask.config.set(quiet):
        # the scheduler serves HTTP (/health, /metrics; the dashboard too when asked) in any case: on a free
        # 127.0.0.1 port, never on 8787, where a user's own cluster may be (Dask would warn and move)
        return LocalCluster(n_workers=int(workers or os.cpu_count() or 1), threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address="127.0.0.1:0" if dashboard else None,
                            scheduler_kwargs={"dashboard_address": "127.0.0.1:0", "dashboard": dashboard},
                            silence_logs=40)


def _dask(space, chunks, workers, scheduler, record, finished, cancel, dashboard) -> Run:
    from distributed import Client, Event, TimeoutError as DaskTimeout, wait

    cluster = None
    if scheduler is not None:
        client = Client(scheduler, timeout="20s")
    else:
        cluster = local_cluster(workers, dashboard=dashboard)
        client = Client(cluster)
    try:
        # this client is the current one while the search runs: distributed.wait() works on the
        # default client's event loop, and with another client already in the process (a notebook's,
        # a test's) a future lost with a killed worker then failed in result() ("bound to a different
        # event loop") instead of waiting for its recomputation
        with client.as_current():
            name = f"wheelchair-search-cancel-{uuid.uuid4().hex}"
            event = Event(name, client=client)
            flag = DaskFlag(name)
            futures = [client.submit(chunk_task, space, c, flag, pure=False, key=f"chunk-{c.number}-{name}")
                       for c in chunks]
            pending, taken, cancelled = set(futures), set(), False
            while pending:
                try:
                    done = wait(list(pending), timeout=0.2, return_when="FIRST_COMPLETED").done
                except DaskTimeout:
                    done = set()
                for f in done:
                    pending.discard(f)
                    result = f.result()
                    if result.number not in taken:
                        taken.add(result.number)
                        _take(result, record, finished)
                        cancelled |= not result.complete
                if not cancelled and cancel is not None and cancel():
                    event.set()
                    cancelled = True
            return Run(cancelled)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
