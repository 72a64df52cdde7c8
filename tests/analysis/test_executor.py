"""Executors: a real Dask LocalCluster on 127.0.0.1 gives exactly the numbers of in-process runs."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import pytest

import rangedock as rd
from rangedock.analysis.executor import (
    MALLOC_TRIM_THRESHOLD,
    dask_client,
    local_cluster,
    map_ordered,
    split_worlds,
    worker_environment,
    worker_environment_mismatches,
)
from rangedock.analysis.sweep import METRICS, SweepResult, sweep
from rangedock.sim.sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain

distributed = pytest.importorskip("distributed")

GRID = {"estimator_gain": [10.0, 400.0], "excitation_gain": [2.0, 4.0, 6.0]}


def noisy() -> rd.Scenario:
    return rd.load_scenario("fig2d").replace(
        duration=12.0,
        range_sensor=SensorChain([GaussianRangeNoise(0.05)]),
        odometry_sensor=SensorChain([GaussianOdometryNoise(0.005)]),
    )


def run(**kwargs: object) -> SweepResult:
    return sweep(noisy(), GRID, runs_per_cell=3, seed=11, start_radius=4.0, **kwargs)  # type: ignore[arg-type]


def assert_same(a: SweepResult, b: SweepResult) -> None:
    for name in METRICS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.holds_conditions, b.holds_conditions)


@pytest.fixture(scope="module")
def in_process() -> SweepResult:
    return run()


@pytest.fixture(scope="module")
def cluster() -> Iterator[object]:
    # A value already in the environment beats Dask's config: the cluster must still give the
    # workers ours, and give the caller back its own.
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("OMP_NUM_THREADS", "7")
        mp.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
        with local_cluster(n_workers=2) as c:
            assert os.environ["OMP_NUM_THREADS"] == "7"
            assert "MALLOC_TRIM_THRESHOLD_" not in os.environ
            yield c


def test_worker_environment() -> None:
    env = worker_environment(3)
    assert env["NUMBA_NUM_THREADS"] == "3"
    assert env["OMP_NUM_THREADS"] == env["OPENBLAS_NUM_THREADS"] == env["MKL_NUM_THREADS"] == "1"
    assert int(env["MALLOC_TRIM_THRESHOLD_"]) == MALLOC_TRIM_THRESHOLD > 65536  # not Dask's default
    with pytest.raises(rd.ParameterError, match="threads per worker must be >= 1"):
        worker_environment(0)


def test_split_worlds_covers_the_range_once() -> None:
    parts = split_worlds(5, 28, 10)
    assert parts == [(5, 15), (15, 25), (25, 28)]
    with pytest.raises(rd.ParameterError, match="chunk_size"):
        split_worlds(0, 3, 0)


@pytest.mark.parametrize(
    ("executor", "match"),
    [("udp://127.0.0.1:1", "neither 'local' nor"), ("tcp://nohost", "neither 'local' nor"), (3, "a Dask executor is")],
)
def test_bad_dask_executor(executor: object, match: str) -> None:
    with pytest.raises(rd.ParameterError, match=match), dask_client(executor):
        pass


@pytest.mark.parametrize(
    ("executor", "workers", "match"),
    [("udp://127.0.0.1:1", None, "is none of"), ("thread", None, "is none of"), (None, 2, "workers applies to"),
     ("processes", 0, "workers must be an integer >= 1"), (3, None, "executor must be")],
)
def test_bad_executor_is_refused_before_any_work(executor: object, workers: object, match: str) -> None:
    with pytest.raises(rd.ParameterError, match=match):
        map_ordered(abs, [-1, 2], executor=executor, workers=workers)  # type: ignore[arg-type]


def test_map_ordered_keeps_the_order_on_every_executor(cluster: object) -> None:
    items = list(range(-7, 7))
    seen: list[int] = []
    assert map_ordered(abs, items, progress=seen.append) == [abs(i) for i in items] and sum(seen) == len(items)
    assert map_ordered(abs, items, executor="processes", workers=2) == [abs(i) for i in items]
    address = cluster.scheduler_address  # type: ignore[attr-defined]
    assert map_ordered(abs, items, executor=address, weight=lambda i: 2, progress=seen.append) == [
        abs(i) for i in items
    ]
    assert sum(seen) == 3 * len(items)


def test_process_pool_sweep_equals_in_process(in_process: SweepResult) -> None:
    pooled = run(executor="processes", workers=2, chunk_size=4)
    assert pooled.meta["executor"] == "processes"
    assert_same(pooled, in_process)


def test_local_cluster_equals_in_process(in_process: SweepResult) -> None:
    on_cluster = run(executor="local", workers=2, chunk_size=4)
    assert on_cluster.meta["executor"] == "dask-local" and on_cluster.meta["chunks"] == 5
    assert_same(on_cluster, in_process)
    assert 0 < in_process.success_rate.sum() < in_process.n_cells  # the maps are not trivially equal


def test_tcp_address_of_an_existing_cluster(cluster: object, in_process: SweepResult) -> None:
    address = cluster.scheduler_address  # type: ignore[attr-defined]
    assert address.startswith("tcp://127.0.0.1:")
    with pytest.raises(rd.ParameterError, match="workers applies to 'processes' and 'local' only"), dask_client(
        address, workers=2
    ):
        pass
    seen: list[int] = []
    remote = run(executor=address, chunk_size=5, progress=seen.append)
    assert remote.meta["executor"] == f"dask {address}"
    assert sorted(seen) == [3, 5, 5, 5] and sum(seen) == in_process.n_worlds
    assert_same(remote, in_process)


def test_workers_see_the_environment_we_set(cluster: object) -> None:
    with distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        # os.getenv runs on the worker; os.environ.get would not: the bound method pickles this
        # process's os.environ along with it, so it would report our own environment.
        for name, value in worker_environment(1).items():
            assert set(client.run(os.getenv, name).values()) == {value}, name
        assert worker_environment_mismatches(client) == {}
        assert worker_environment_mismatches(client, threads=2) != {}
        info = client.scheduler_info()["workers"]
        assert {w["nthreads"] for w in info.values()} == {1}
        assert all(w["host"] == "127.0.0.1" for w in info.values())


@pytest.mark.parametrize("executor", [None, "processes"])
def test_on_result_reports_each_item_once_as_it_finishes(executor) -> None:  # type: ignore[no-untyped-def]
    import math

    from rangedock.analysis.executor import map_ordered

    seen: list[tuple[int, float]] = []
    items = [4.0, 9.0, 16.0, 25.0]
    out = map_ordered(math.sqrt, items, executor=executor, workers=2 if executor else None,
                      on_result=lambda i, r: seen.append((i, r)))
    assert out == [2.0, 3.0, 4.0, 5.0]  # in the order of the items, whatever order they finished in
    assert sorted(seen) == [(0, 2.0), (1, 3.0), (2, 4.0), (3, 5.0)]


_KILLED_PARENT = """
import os, sys, time
from rangedock.analysis.executor import map_ordered

def main():
    map_ordered(time.sleep, [60.0] * 4, executor="processes", workers=2)

if __name__ == "__main__":
    main()
"""


def test_pool_workers_end_when_the_process_that_made_them_is_killed(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    script = tmp_path / "parent.py"
    script.write_text(_KILLED_PARENT)
    parent = subprocess.Popen([sys.executable, str(script)], stderr=subprocess.PIPE, text=True)
    try:
        def workers() -> list[int]:
            try:
                return [int(c) for t in Path(f"/proc/{parent.pid}/task").iterdir()
                        for c in (t / "children").read_text().split()]
            except OSError:
                return []

        def pool_workers() -> list[int]:
            out = []
            for k in workers():
                try:
                    if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                        out.append(k)
                except OSError:
                    pass
            return out

        end = time.monotonic() + 120
        while not pool_workers() and parent.poll() is None and time.monotonic() < end:
            time.sleep(0.1)
        assert parent.poll() is None, parent.communicate()[1]
        time.sleep(2.0)
        kids = pool_workers()
        assert kids
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        def running(pid: int) -> bool:  # a zombie has ended (reaped by whoever adopted it, maybe never)
            try:
                return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()[0] != "Z"
            except OSError:
                return False

        end = time.monotonic() + 20
        while any(running(k) for k in kids) and time.monotonic() < end:
            time.sleep(0.1)
        assert not any(running(k) for k in kids)  # no worker left taking the queued items
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stderr.close()


def test_a_worker_whose_parent_died_before_it_started_ends_at_once() -> None:
    # a spawned worker takes seconds to start on a loaded machine: a parent killed meanwhile never
    # triggers the death signal (asked for only in the worker's initializer), so the initializer
    # looks: a parent other than the one that made the pool means it is gone already (a CI run
    # saw both pool workers of a killed parent still sleeping 20 s later)
    import signal
    import subprocess
    import sys

    code = ("import os, time\nfrom rangedock.analysis.executor import _end_with_parent\n"
            "_end_with_parent(os.getppid())\nprint('alive', flush=True)\n"
            "_end_with_parent(os.getppid() + 100000)\ntime.sleep(60)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout == "alive\n" and proc.returncode == -signal.SIGTERM, proc.stderr
