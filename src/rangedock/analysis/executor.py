"""Where many-world work executes: the one executor module of Monte Carlo and sweeps.

The vocabulary of every many-world API (docs/execution.md):

* ``engine`` - what flies a world: ``"loop"`` (one :func:`rangedock.simulate` per world: any
  sensor model, any estimator) or ``"batch"`` (:func:`rangedock.sim.simulate_batch`, many
  worlds per call: every sensor model of :mod:`rangedock.sim.sensors`, the estimators with a
  compiled core); ``"auto"`` picks batch where it can run. Sweeps always use the batch engine.
* ``kernel`` - how the batch engine computes: ``"numba"`` (compiled) or ``"numpy"``.
* ``executor`` - where the work runs, this module:

``executor=None``
    In this process, item after item; the batch engine uses every core through its threads.
``executor="processes"``
    A pool of ``workers`` local processes (default: one per core), one engine thread each,
    spawned fresh (a forked copy of a process that has run the parallel kernels would abort).
``executor="local"``
    A ``dask.distributed.LocalCluster`` on 127.0.0.1: one worker process per core, one thread
    each, its HTTP endpoint on a random loopback port, workers' environments set by
    :func:`worker_environment` before they are spawned (numpy/BLAS/numba single-threaded, a
    sane ``MALLOC_TRIM_THRESHOLD_``).
``executor="tcp://HOST:PORT"``
    An existing Dask scheduler. Its workers were started by someone else, so their environment
    is theirs: start them with ``--nthreads 1`` and the variables of :func:`worker_environment`
    (see docs/sweeps.md); :func:`worker_environment_mismatches` tells what differs.
``executor=<distributed.Client>``
    An existing client, used as is and not closed.

The unit of work of a sweep is a :class:`ChunkTask`: a block of consecutive worlds of one
scenario, with their starts and per-world gains, and the index of its first world
(``world_offset``). The batch engine keys its random numbers by (seed, world_offset + b, step),
so a world's numbers do not depend on which chunk, thread, process or machine ran it: every
executor gives the same results, bit for bit. :func:`map_ordered` runs any picklable function
over any items on any executor (Monte Carlo uses it for its runs).
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, ParameterWarning
from ..sim.scenario import Scenario

__all__ = [
    "EXECUTORS",
    "ChunkOutcome",
    "ChunkTask",
    "MALLOC_TRIM_THRESHOLD",
    "check_executor",
    "cores",
    "dask_client",
    "describe",
    "execute_chunk",
    "local_cluster",
    "map_ordered",
    "run_chunks",
    "split_worlds",
    "threads_for",
    "worker_environment",
    "worker_environment_mismatches",
]

#: The executors by name (a ``distributed.Client`` is accepted too).
EXECUTORS = (None, "processes", "local", "tcp://HOST:PORT")

#: glibc's ``MALLOC_TRIM_THRESHOLD_`` for Dask workers [bytes]. Dask sets 65536 (64 KiB), which
#: makes glibc hand memory back to the kernel after nearly every large ``free`` and fault it in
#: again on the next allocation; that was measured to slow this work 1.7x. 64 MiB keeps a chunk's
#: working arrays (a few MB per 10,000 worlds) in the heap between chunks while still returning
#: memory after a big result has been sent.
MALLOC_TRIM_THRESHOLD = 64 * 1024 * 1024

#: Signature of the batch engine (:func:`rangedock.sim.simulate_batch`).
Simulator = Callable[..., Any]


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
    options : dict
        Further keyword arguments of the simulator (``kernel=``, ``steps=`` ...).
    """

    scenario: Scenario
    world_offset: int
    n_worlds: int
    seed: int
    initial_relative_positions: NDArray[np.float64] | None = None
    overrides: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    threads: int | None = None
    stop_when_docked: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)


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


def _default_simulator() -> Simulator:
    from ..sim.batch import simulate_batch

    return simulate_batch


def execute_chunk(task: ChunkTask, simulator: Simulator | None = None) -> ChunkOutcome:
    """Run one chunk with the batch engine and keep its per-world summary.

    Runs wherever it is called: in this process or inside a worker. ParameterWarnings are
    silenced here: a sweep is meant to leave the proven region, and it records per cell whether
    (9)-(10) hold instead.
    """
    run = _default_simulator() if simulator is None else simulator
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
            **dict(task.options),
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


# -- executors --------------------------------------------------------------------------------


def check_executor(executor: Any, workers: int | None = None) -> None:
    """Raise ParameterError for an executor or a ``workers`` count that cannot run (before any work)."""
    if workers is not None:
        if executor is None:
            raise ParameterError(
                "workers applies to executor='processes' or 'local'; in-process runs use every core"
            )
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    if executor is None or executor in ("processes", "local"):
        return
    if isinstance(executor, str):
        if not executor.startswith("tcp://") or ":" not in executor[len("tcp://") :]:
            raise ParameterError(
                f"executor {executor!r} is none of None, 'processes', 'local' or an address 'tcp://HOST:PORT' "
                "of a Dask scheduler"
            )
        if workers is not None:
            raise ParameterError("workers applies to 'processes' and 'local' only: an existing cluster has its own")
        return
    distributed = _import_distributed()
    if not isinstance(executor, distributed.Client):
        raise ParameterError(
            f"executor must be None, 'processes', 'local', 'tcp://HOST:PORT' or a distributed.Client, got {executor!r}"
        )


def describe(executor: Any) -> str:
    """A short name of an executor for result metadata ("in-process", "processes", "dask-local", ...)."""
    if executor is None:
        return "in-process"
    if executor == "processes":
        return "processes"
    if isinstance(executor, str):
        return "dask-local" if executor == "local" else f"dask {executor}"
    return "dask client"


def threads_for(executor: Any) -> int | None:
    """Engine threads per task: all cores in this process, one in a worker (a process per core)."""
    return None if executor is None else 1


def map_ordered(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    executor: Any = None,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    weight: Callable[[Any], int] | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(item) for item in items]`` on an executor; results in the order of ``items``.

    Parameters
    ----------
    fn : callable
        Picklable (a module-level function or a ``functools.partial`` of one) for any executor
        but None.
    items : sequence
    executor, workers
        See the module docstring; ``workers`` only for "processes" and "local".
    progress : callable, optional
        Called with ``weight(item)`` (default 1) as each item finishes.
    on_result : callable, optional
        ``on_result(i, result)`` in this process as item ``i`` finishes, in the order they finish
        (a flight campaign saves each flight's row at once, so a crash loses only those in the air).
    """
    check_executor(executor, workers)

    def tick(i: int, result: Any) -> None:
        if on_result is not None:
            on_result(i, result)
        if progress is not None:
            progress(1 if weight is None else int(weight(items[i])))

    if executor is None or len(items) == 0:
        out = []
        for i, item in enumerate(items):
            out.append(fn(item))
            tick(i, out[-1])
        return out
    if executor == "processes":
        return _map_on_processes(fn, items, cores() if workers is None else int(workers), tick)
    with dask_client(executor, workers=workers) as client:
        return _map_on_client(client, fn, items, tick)


def _map_on_processes(
    fn: Callable[[Any], Any], items: Sequence[Any], workers: int, tick: Callable[[int, Any], None]
) -> list[Any]:
    """A pool of freshly spawned processes (not forked: a fork of a process whose numba kernels
    have run in parallel aborts, since GNU OpenMP is not fork-safe), each started with
    :func:`worker_environment` (one thread per worker)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = min(workers, len(items))
    env = worker_environment(1)
    results: list[Any] = [None] * len(items)
    with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_end_with_parent, initargs=(os.getpid(),)) as pool:
        with _environment(env):  # spawned workers inherit it; they all start at the first submit
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for future in as_completed(futures):
                i = futures[future]
                results[i] = future.result()
                tick(i, results[i])
        except BaseException:  # an error or Ctrl-C: the items not started are not started
            for future in futures:
                future.cancel()
            raise
    return results


def _end_with_parent(parent: int) -> None:
    """In a pool worker: SIGTERM when the process that made the pool (pid ``parent``) dies (Linux),
    so that a killed Monte Carlo or campaign leaves no worker taking the items it had queued. A
    parent that died before this ran (a spawned worker takes seconds to start on a loaded machine)
    is seen here, after the request: the worker ends at once."""
    import signal

    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # adopted already: the parent is gone
        os.kill(os.getpid(), signal.SIGTERM)


def _map_on_client(
    client: Any, fn: Callable[[Any], Any], items: Sequence[Any], tick: Callable[[int, Any], None]
) -> list[Any]:
    from distributed import as_completed

    futures = [client.submit(fn, item, pure=False) for item in items]
    index = {f.key: i for i, f in enumerate(futures)}
    out: list[Any] = [None] * len(futures)
    done = [False] * len(futures)
    for future in as_completed(futures):
        i = index[future.key]
        out[i] = future.result()
        done[i] = True
        tick(i, out[i])
        future.release()
    if not all(done):  # pragma: no cover - as_completed yields every future
        raise RuntimeError("a task of the Dask executor did not complete")
    return out


def run_chunks(
    tasks: Sequence[ChunkTask],
    *,
    executor: Any = None,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    simulator: Simulator | None = None,
) -> list[ChunkOutcome]:
    """Execute chunks on an executor; outcomes come back in the order of ``tasks``.

    Parameters
    ----------
    tasks : sequence of ChunkTask
    executor : None, "processes", "local", "tcp://HOST:PORT" or distributed.Client
        See the module docstring.
    workers : int, optional
        Worker processes of "processes" or "local"; default the number of cores.
    progress : callable, optional
        Called with the number of worlds of each chunk as it finishes.
    simulator : callable, optional
        The batch engine (default :func:`rangedock.sim.simulate_batch`); it must be importable
        by the workers of a Dask cluster.
    """
    fn = execute_chunk if simulator is None else partial(execute_chunk, simulator=simulator)
    return map_ordered(fn, tasks, executor=executor, workers=workers, progress=progress, weight=_n_worlds)


def _n_worlds(task: ChunkTask) -> int:
    return task.n_worlds


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "a Dask back end needs dask.distributed: pip install 'rangedock[distributed]'"
        ) from None
    return distributed


def cores() -> int:
    """Cores this process may run on (its CPU affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _environment(env: Mapping[str, str], restore: Sequence[str] = ()) -> Iterator[None]:
    """Set ``env`` in this process's environment for the block (so that processes started in
    it inherit it), then put back what was there before, for ``env`` and ``restore`` alike."""
    saved = {k: os.environ.get(k) for k in (*env, *restore)}
    try:
        os.environ.update(env)
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def local_cluster(n_workers: int | None = None, threads: int = 1) -> Iterator[Any]:
    """A ``LocalCluster`` on 127.0.0.1 whose workers get :func:`worker_environment` at spawn.

    One process per core (``n_workers`` default), ``threads`` threads each (1 by default), the
    scheduler's HTTP endpoint on a random loopback port. The variables go into
    ``distributed.nanny.pre-spawn-environ``, the only config key that reaches a worker before
    its interpreter starts (``MALLOC_TRIM_THRESHOLD_`` is read by glibc at process start, the
    thread counts when numpy / numba load; the plain ``distributed.nanny.environ`` is applied
    too late for both). Two details of how Dask reads that key are handled here: a variable
    already in this process's environment beats the config value, so ours are put in the
    environment while the workers spawn; and the nanny copies the variables into this process's
    ``os.environ``, which is restored afterwards so the caller's own numpy/numba are not
    throttled.

    Yields
    ------
    distributed.LocalCluster
    """
    distributed = _import_distributed()
    import dask

    env = worker_environment(threads)
    n = cores() if n_workers is None else int(n_workers)
    if n < 1:
        raise ParameterError(f"a local cluster needs >= 1 worker, got {n}")
    # the nanny also copies PYTHONHASHSEED into this process's environment: restore it too
    with _environment(env, restore=("PYTHONHASHSEED",)), dask.config.set(
        {"distributed.nanny.pre-spawn-environ": dict(env)}
    ):
        cluster = distributed.LocalCluster(
            host="127.0.0.1",
            n_workers=n,
            threads_per_worker=int(threads),
            processes=True,
            # None would still start the scheduler's HTTP server on port 8787 (and warn when
            # that is taken): a random port on loopback instead
            dashboard_address="127.0.0.1:0",
        )
    try:
        yield cluster
    finally:
        cluster.close()


@contextlib.contextmanager
def dask_client(executor: Any, *, workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client`` for ``executor`` ("local", "tcp://HOST:PORT" or a Client)."""
    distributed = _import_distributed()
    if isinstance(executor, distributed.Client):
        yield executor
        return
    if not isinstance(executor, str) or executor == "processes":
        raise ParameterError(f"a Dask executor is 'local', 'tcp://HOST:PORT' or a Client, got {executor!r}")
    if executor == "local":
        with local_cluster(workers) as cluster, distributed.Client(cluster) as client:
            yield client
        return
    if not executor.startswith("tcp://") or ":" not in executor[len("tcp://") :]:
        raise ParameterError(
            f"executor {executor!r} is neither 'local' nor an address 'tcp://HOST:PORT' of a Dask scheduler"
        )
    if workers is not None:
        raise ParameterError("workers applies to 'processes' and 'local' only: an existing cluster has its own workers")
    with distributed.Client(executor, timeout="10s") as client:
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
