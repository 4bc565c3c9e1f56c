"""The search's parallel backends (issue 15): the process pool and Dask give the serial table bit
for bit; a killed Dask worker loses nothing and duplicates nothing; cancel reaches the workers.
One LocalCluster of 2 single-threaded worker processes on 127.0.0.1 serves the module."""

from __future__ import annotations

import os
import pathlib
import signal
import time

import numpy as np
import pytest

from wheelchair_ros.model.search import Axis, make_space, run_search
from wheelchair_ros.model.stroke import load_stroke_parameters
from test_search_engine import CONFIG, grid3x3, same_rows

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def params():
    return load_stroke_parameters(CONFIG / "piston_cycle_1.yaml")


@pytest.fixture(scope="module")
def serial(params):
    return run_search(grid3x3(params), backend="serial")


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client

    from wheelchair_ros.model.search_backends import local_cluster

    with local_cluster(2) as c, Client(c) as client:
        client.wait_for_workers(2)
        yield c, client


def worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


def test_the_cluster_binds_loopback_only(cluster):
    c, client = cluster
    assert c.scheduler_address.startswith("tcp://127.0.0.1:")
    assert all(a.startswith("tcp://127.0.0.1:") for a in worker_pids(client))
    assert c.dashboard_link is None or "127.0.0.1" in c.dashboard_link


def test_pool_equals_serial_bit_for_bit(params, serial):
    pooled = run_search(grid3x3(params), backend="pool", workers=2)
    assert pooled.success and same_rows(pooled.table(), serial.table())


def test_dask_equals_serial_bit_for_bit(params, serial, cluster):
    c, _ = cluster
    result = run_search(grid3x3(params), scheduler=c.scheduler_address)
    assert result.success and same_rows(result.table(), serial.table())


def test_cancel_reaches_the_workers(params, cluster):
    """Cancel after the first finished chunk: workers stop before their next point; the rest is
    kind 'cancelled', and the result says so."""
    c, _ = cluster
    space = make_space(params, [Axis("elbow_limit", tuple(np.radians(np.arange(155.0, 168.0, 2.5)))),
                                Axis("upper_arm_end_angle", tuple(np.radians([-35.0, -31.0, -27.0, -24.0]))),
                                Axis("release1_time", (0.16,))], max_points=24)
    seen = []
    result = run_search(space, scheduler=c.scheduler_address, progress=seen.append, cancel=lambda: bool(seen))
    kinds = [o.kind for o in result.outcomes]
    assert result.cancelled and result.status == 6 and "cancelled" in result.message
    # 6 chunks of 4 on 2 workers: the first is whole; a chunk running when the flag is set stops
    # between points (a worker asks at most every 0.1 s), one started later before its first point:
    # at most the two or three chunks started by then finish, even on a fast machine
    assert 4 <= kinds.count("solved") < 24 and kinds.count("cancelled") == 24 - kinds.count("solved"), kinds
    assert {o.chunk for o in result.outcomes if o.kind == "cancelled"} >= {4, 5}


def test_a_killed_worker_loses_nothing_and_duplicates_nothing(params, serial, cluster):
    """SIGKILL one worker process while chunks run: the scheduler recomputes its chunk on the other
    (or the restarted) worker; the table equals the serial one, every point once."""
    from distributed import default_client

    c, client = cluster
    before = worker_pids(client)
    killed, current = [], []

    def kill_one(progress) -> None:
        # the search's own client is the current one, not this test's (which was made first): a
        # result lost with the killed worker is waited for on the search client's event loop (once,
        # with the test's client current, result() failed: "bound to a different event loop")
        current.append(default_client() is not client)
        if not killed:                   # at the first finished chunk the other worker is busy
            pid = sorted(before.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    result = run_search(grid3x3(params), scheduler=c.scheduler_address, progress=kill_one)
    assert killed and result.success and current and all(current)
    assert sorted(o.index for o in result.outcomes) == list(range(9))
    assert same_rows(result.table(), serial.table())
    deadline = time.monotonic() + 120.0            # the nanny restarts the worker (busy machine: generous)
    while time.monotonic() < deadline and (len(worker_pids(client)) < 2 or killed[0] in worker_pids(client).values()):
        time.sleep(0.5)
    assert killed[0] not in worker_pids(client).values()


def _forkserver_children() -> set[int]:
    """Processes forked by this process's fork server (the pool's and the LocalCluster's workers)."""
    import multiprocessing.forkserver

    server = multiprocessing.forkserver._forkserver._forkserver_pid      # test-only peek: no public accessor
    out = set()
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == server:
            out.add(int(stat.parent.name))
    return out


@pytest.mark.skipif(not pathlib.Path("/proc").is_dir(), reason="finds the pool's workers in /proc")
def test_a_broken_pool_is_reported_and_the_search_resumes_from_the_cache(params, serial, tmp_path):
    from wheelchair_ros.model.search_backends import worker_context

    worker_context()
    before = _forkserver_children()              # the module's LocalCluster workers stay alive
    killed = []

    def kill_one(progress) -> None:
        if not killed:
            new = sorted(_forkserver_children() - before)
            os.kill(new[0], signal.SIGKILL)
            killed.append(new[0])

    broken = run_search(grid3x3(params), backend="pool", workers=2, cache_dir=tmp_path, progress=kill_one)
    assert killed and not broken.success and "process pool broke" in broken.message
    assert 3 <= sum(o.kind == "solved" for o in broken.outcomes) < 9
    cached = list((tmp_path / broken.cache_key).glob("chunk_*.pkl"))
    assert 1 <= len(cached) < 3
    resumed = []
    again = run_search(grid3x3(params), backend="pool", workers=2, cache_dir=tmp_path, progress=resumed.append)
    assert again.success and same_rows(again.table(), serial.table())
    assert len(resumed) == 3 * (3 - len(cached))          # only the chunks not in the cache were solved
