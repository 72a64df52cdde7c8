"""Where many-run work executes: in this process, or on a Dask cluster (the ``distributed`` extra).

The unit of work is a :class:`ChunkTask`: a block of consecutive worlds of one scenario, with
their starts and per-world gains, and the index of its first world (``world_offset``). The batch
engine keys its random numbers by (seed, world_offset + b, step), so a world's numbers do not
depend on which chunk, thread, process or machine ran it: every back end gives the same results,
bit for bit.

Back ends
---------
``scheduler=None``
    In this process, chunk after chunk; the engine uses every core through its own threads.
``scheduler="local"``
    A ``dask.distributed.LocalCluster`` on 127.0.0.1: one worker process per core, one thread
    each, no dashboard, workers' environments set by :func:`worker_environment` before they are
    spawned (numpy/BLAS/numba single-threaded, a sane ``MALLOC_TRIM_THRESHOLD_``).
``scheduler="tcp://HOST:PORT"``
    An existing Dask scheduler. Its workers were started by someone else, so their environment
    is theirs: start them with ``--nthreads 1`` and the variables of :func:`worker_environment`
    (see docs/sweeps.md); :func:`worker_environment_mismatches` tells what differs.
``scheduler=<distributed.Client>``
    An existing client, used as is and not closed.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, ParameterWarning
from ..sim.scenario import Scenario

__all__ = [
    "ChunkOutcome",
    "ChunkTask",
    "MALLOC_TRIM_THRESHOLD",
    "execute_chunk",
    "local_cluster",
    "run_chunks",
    "split_worlds",
    "worker_environment",
    "worker_environment_mismatches",
]

#: glibc's ``MALLOC_TRIM_THRESHOLD_`` for Dask workers [bytes]. Dask sets 65536 (64 KiB), which
#: makes glibc hand memory back to the kernel after nearly every large ``free`` and fault it in
#: again on the next allocation; that was measured to slow this work 1.7x. 64 MiB keeps a chunk's
#: working arrays (a few MB per 10,000 worlds) in the heap between chunks while still returning
#: memory after a big result has been sent.
MALLOC_TRIM_THRESHOLD = 64 * 1024 * 1024

#: Signature of the batch engine (``rangedock.analysis.simulate_batch``).
Engine = Callable[..., Any]


def worker_environment(threads: int = 1) -> dict[str, str]:
    """Environment variables a worker process needs before it starts.

    Parameters
    ----------
    threads : int
        Threads the engine may use inside one worker (``NUMBA_NUM_THREADS``). The BLAS and
        OpenMP pools are held at 1: the engine parallelises across worlds itself, and a worker
        per core with a BLAS pool per worker would oversubscribe the cores.

    Returns
    -------
    dict of str to str
        ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` (1),
        ``NUMBA_NUM_THREADS`` (``threads``) and ``MALLOC_TRIM_THRESHOLD_``
        (:data:`MALLOC_TRIM_THRESHOLD`).
    """
    threads = int(threads)
    if threads < 1:
        raise ParameterError(f"threads per worker must be >= 1, got {threads}")
    return {
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": str(threads),
        "MALLOC_TRIM_THRESHOLD_": str(MALLOC_TRIM_THRESHOLD),
    }


# -- the unit of work ------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ChunkTask:
    """A block of consecutive worlds of one scenario, ready to send to any back end.

    Attributes
    ----------
    scenario : Scenario
        Shared by the chunk's worlds (its params built with ``enforce_conditions=False``).
    world_offset : int
        Global index of the chunk's first world: the key of its random numbers.
    n_worlds : int
        B, worlds in the chunk.
    seed : int
        Seed of the whole run (the same for every chunk).
    initial_relative_positions : ndarray, shape (B, w) or None
        q_0 of each world, UAV minus landmark [m]; None: the scenario's start.
    overrides : dict of str to ndarray, shape (B,)
        Per-world values of estimator_gain, control_gain, excitation_gain, max_speed.
    threads : int or None
        Engine threads; None lets the engine use every core.
    stop_when_docked : bool
        Passed to the engine: stop each world at its first docking (True), or fly the whole
        duration and call it docked only if it stays within the docking radius to the end
        (False, the criterion of ``Trajectory.metrics``).
    engine_options : dict
        Further keyword arguments of the engine (``backend=``, ``steps=`` ...).
    """

    scenario: Scenario
    world_offset: int
    n_worlds: int
    seed: int
    initial_relative_positions: NDArray[np.float64] | None = None
    overrides: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    threads: int | None = None
    stop_when_docked: bool = False
    engine_options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ChunkOutcome:
    """What a chunk sends back: per-world summary metrics (shape (B,) each), nothing per step.

    Attributes
    ----------
    world_offset, n_worlds : int
    docked : ndarray of bool
    docking_time : ndarray [s] (nan if not docked)
    time_ratio : ndarray (docking time over the speed-limit bound; nan if not docked)
    final_distance, final_error : ndarray [m]
    """

    world_offset: int
    n_worlds: int
    docked: NDArray[np.bool_]
    docking_time: NDArray[np.float64]
    time_ratio: NDArray[np.float64]
    final_distance: NDArray[np.float64]
    final_error: NDArray[np.float64]


def _default_engine() -> Engine:
    from . import simulate_batch

    return simulate_batch


def execute_chunk(task: ChunkTask, engine: Engine | None = None) -> ChunkOutcome:
    """Run one chunk with the batch engine and keep its per-world summary.

    Runs wherever it is called: in this process or inside a Dask worker. ParameterWarnings are
    silenced here: a sweep is meant to leave the proven region, and it records per cell whether
    (9)-(10) hold instead.
    """
    run = _default_engine() if engine is None else engine
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        result = run(
            task.scenario,
            task.initial_relative_positions,
            record="summary",
            stop_when_docked=task.stop_when_docked,
            seed=task.seed,
            world_offset=task.world_offset,
            overrides=dict(task.overrides) or None,
            threads=task.threads,
            **dict(task.engine_options),
        )

    def col(name: str, dtype: Any) -> NDArray[Any]:
        a = np.asarray(getattr(result, name), dtype=dtype).reshape(-1)
        if a.shape != (task.n_worlds,):
            raise RuntimeError(f"the engine returned {a.shape[0]} values of {name} for a chunk of {task.n_worlds}")
        return a

    return ChunkOutcome(
        world_offset=task.world_offset,
        n_worlds=task.n_worlds,
        docked=col("docked", bool),
        docking_time=col("docking_time", float),
        time_ratio=col("time_ratio", float),
        final_distance=col("final_distance", float),
        final_error=col("final_error", float),
    )


def split_worlds(start: int, stop: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[(a, b), ...]``: half-open world ranges of at most ``chunk_size`` covering [start, stop)."""
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise ParameterError(f"chunk_size must be >= 1 world, got {chunk_size}")
    return [(a, min(a + chunk_size, stop)) for a in range(start, stop, chunk_size)]


# -- running chunks ---------------------------------------------------------------------------


def run_chunks(
    tasks: Sequence[ChunkTask],
    *,
    scheduler: Any = None,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    engine: Engine | None = None,
) -> list[ChunkOutcome]:
    """Execute chunks on a back end; outcomes come back in the order of ``tasks``.

    Parameters
    ----------
    tasks : sequence of ChunkTask
    scheduler : None, "local", "tcp://HOST:PORT" or distributed.Client
        See the module docstring.
    workers : int, optional
        Worker processes of a ``"local"`` cluster; default the number of cores.
    progress : callable, optional
        Called with the number of worlds of each chunk as it finishes.
    engine : callable, optional
        The batch engine (default ``rangedock.analysis.simulate_batch``); it must be importable
        by the workers of a Dask cluster.
    """
    if scheduler is None:
        out = []
        for task in tasks:
            out.append(execute_chunk(task, engine))
            if progress is not None:
                progress(task.n_worlds)
        return out
    with dask_client(scheduler, workers=workers) as client:
        return _run_on_client(client, tasks, progress, engine)


def _run_on_client(
    client: Any, tasks: Sequence[ChunkTask], progress: Callable[[int], None] | None, engine: Engine | None
) -> list[ChunkOutcome]:
    from distributed import as_completed

    futures = [client.submit(execute_chunk, task, engine, pure=False) for task in tasks]
    index = {f.key: i for i, f in enumerate(futures)}
    out: list[ChunkOutcome | None] = [None] * len(futures)
    for future in as_completed(futures):
        outcome = future.result()
        out[index[future.key]] = outcome
        if progress is not None:
            progress(outcome.n_worlds)
        future.release()
    return [o for o in out if o is not None]


def threads_for(scheduler: Any) -> int | None:
    """Engine threads per task: one on a Dask worker (a process per core), all cores in process."""
    return None if scheduler is None else 1


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "a Dask back end needs dask.distributed: pip install 'rangedock[distributed]'"
        ) from None
    return distributed


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def local_cluster(n_workers: int | None = None, threads: int = 1) -> Iterator[Any]:
    """A ``LocalCluster`` on 127.0.0.1 whose workers get :func:`worker_environment` at spawn.

    One process per core (``n_workers`` default), ``threads`` threads each (1 by default), no
    dashboard. The variables go into ``distributed.nanny.pre-spawn-environ``, the only config
    key that reaches a worker before its interpreter starts (``MALLOC_TRIM_THRESHOLD_`` is read
    by glibc at process start, the thread counts when numpy / numba load; the plain
    ``distributed.nanny.environ`` is applied too late for both). Two details of how Dask reads
    that key are handled here: a variable already in this process's environment beats the
    config value, so ours are put in the environment while the workers spawn; and the nanny
    copies the variables into this process's ``os.environ``, which is restored afterwards so the
    caller's own numpy/numba are not throttled.

    Yields
    ------
    distributed.LocalCluster
    """
    distributed = _import_distributed()
    import dask

    env = worker_environment(threads)
    n = _cores() if n_workers is None else int(n_workers)
    if n < 1:
        raise ParameterError(f"a local cluster needs >= 1 worker, got {n}")
    saved = {k: os.environ.get(k) for k in (*env, "PYTHONHASHSEED")}
    try:
        os.environ.update(env)
        with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(env)}):
            cluster = distributed.LocalCluster(
                host="127.0.0.1",
                n_workers=n,
                threads_per_worker=int(threads),
                processes=True,
                dashboard_address=None,
            )
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        yield cluster
    finally:
        cluster.close()


@contextlib.contextmanager
def dask_client(scheduler: Any, *, workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client`` for ``scheduler`` ("local", "tcp://HOST:PORT" or a Client)."""
    distributed = _import_distributed()
    if isinstance(scheduler, distributed.Client):
        yield scheduler
        return
    if not isinstance(scheduler, str):
        raise ParameterError(f"scheduler must be None, 'local', 'tcp://HOST:PORT' or a Client, got {scheduler!r}")
    if scheduler == "local":
        with local_cluster(workers) as cluster, distributed.Client(cluster) as client:
            yield client
        return
    if not scheduler.startswith("tcp://") or ":" not in scheduler[len("tcp://") :]:
        raise ParameterError(
            f"scheduler {scheduler!r} is neither 'local' nor an address 'tcp://HOST:PORT' of a Dask scheduler"
        )
    if workers is not None:
        raise ParameterError("workers applies to scheduler='local' only: an existing cluster has its own workers")
    with distributed.Client(scheduler, timeout="10s") as client:
        yield client


def worker_environment_mismatches(client: Any, threads: int = 1) -> dict[str, dict[str, str | None]]:
    """Variables of :func:`worker_environment` that differ on the workers of ``client``.

    Returns
    -------
    dict
        ``{worker address: {variable: value seen on the worker}}`` for every differing
        variable; empty when all workers are set up as this module would set them.
    """
    wanted = worker_environment(threads)
    seen: dict[str, dict[str, str | None]] = client.run(_environment_of, list(wanted))
    out: dict[str, dict[str, str | None]] = {}
    for address, values in seen.items():
        bad = {k: values.get(k) for k, v in wanted.items() if values.get(k) != v}
        if bad:
            out[address] = bad
    return out


def _environment_of(names: list[str]) -> dict[str, str | None]:
    return {k: os.environ.get(k) for k in names}
