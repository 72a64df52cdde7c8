"""Monte Carlo: many seeded runs of one scenario, any one of which can be replayed alone.

With the loop engine, run i of ``monte_carlo(scenario, runs, seed)`` draws everything random -
its start (when ``start_radius`` is given) and then its sensor noise - from one generator built
on the i-th child of ``np.random.SeedSequence(seed)``; with the batch engine, from the
counter-based generator keyed by (seed, i). Either way :func:`run_one` ``(scenario, seed, i)``
with the same engine reproduces row i exactly, alone, in any order and in any process.

A run never raises: an exception inside it, a FAULT of the navigator, a run that does not
dock, are recorded in its row as a :class:`RunStatus` with a message.

Two engines give the rows (the vocabulary of docs/execution.md). ``engine="loop"`` flies
each run with :func:`rangedock.simulate` (any sensor model, any estimator). ``engine="batch"``
flies all of them at once in the batch engine (:func:`rangedock.sim.simulate_batch`: every
sensor model of :mod:`rangedock.sim.sensors`, the estimators with a compiled core: paper, ekf,
recommended), much faster (the table of docs/montecarlo.md, written by
``benchmarks/montecarlo_estimators.py``); there run i draws its start and its noise from the
counter-based generator keyed by (seed, i), so :func:`run_one` with the same engine still
replays it alone. ``engine="auto"`` (the default) takes the batch
engine whenever it supports the scenario and its kernel is installed. Either runs on any
executor of :mod:`rangedock.analysis.executor` (in this process, a process pool, Dask). The
metrics are defined identically in both, by :func:`rangedock.sim.trajectory.docking_rule`
(d_eps > 0: the navigator declared DOCKED; d_eps = 0: the true distance settles below the
docking radius to the end of the run; the rule in words is ``meta["docking_rule"]``); the
random streams differ, so the two engines give statistically, not bitwise, equal batches.
"""

from __future__ import annotations

import csv
import enum
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as check
from .._jsonutil import jsonable
from .._outputs import Outputs, write_file
from .._tables import dataframe
from ..errors import ParameterError
from ..estimators import make_estimator
from ..navigator import DEFAULT_MAX_DISTANCE, NavigatorStatus
from ..sim.batch import rng as batch_rng
from ..sim.batch import simulate_batch, unsupported_reason
from ..sim.batch.worlds import needs_worlds
from ..sim.scenario import Scenario
from ..sim.simulate import simulate
from ..sim.trajectory import STATUS_CODES, criterion_radius, docking_rule
from .executor import cores, map_ordered, threads_for
from .executor import describe as describe_executor

__all__ = [
    "RunStatus",
    "RunResult",
    "MonteCarloSummary",
    "MonteCarloResult",
    "monte_carlo",
    "run_one",
    "run_generator",
    "random_start",
    "ball_offsets",
    "counter_starts",
    "wilson_interval",
    "resolve_engine",
    "batch_unsupported",
    "ENGINES",
]

#: Engines :func:`monte_carlo` and :func:`run_one` accept.
ENGINES = ("auto", "loop", "batch")

#: Kernels of the batch engine a Monte Carlo takes (not ``simulate_batch``'s "worlds": the batch
#: engine picks the per-world kernel itself, with the numba kernel, where the run needs it).
KERNELS = ("numba", "numpy")

#: Runs per task of an executor other than None with the loop engine.
_LOOP_TASK = 16

_FAULT_CODE = STATUS_CODES[NavigatorStatus.FAULT]

#: Worlds per call of the batch engine (bounds memory; results do not depend on it).
_CHUNK = 50_000

#: Quantiles reported in the summary, in percent.
QUANTILES: tuple[int, ...] = (5, 25, 50, 75, 95)


class RunStatus(enum.Enum):
    """How one run ended (values are readable sentences)."""

    DOCKED = (
        "Docked: the navigator declared DOCKED (d_eps > 0), or the distance settled below the docking "
        "radius until the end (d_eps = 0)"
    )
    NOT_DOCKED = (
        "Not docked: the navigator never declared DOCKED (d_eps > 0), or the distance did not settle below "
        "the docking radius within the duration (d_eps = 0)"
    )
    FAULT = (
        "Fault: the navigator ended in FAULT (too many rejected readings in a row, or no accepted "
        "range within the range timeout; the message says which)"
    )
    ERROR = "Error: the run raised an exception (see its message)"


@dataclass(frozen=True)
class RunResult:
    """One row of the per-run table.

    Attributes
    ----------
    index : int
        i, the run's position in the batch (and its SeedSequence child).
    start : tuple of float, length w
        p_0 of this run [m].
    docked : bool
    docking_time : float
        When it docked (:func:`rangedock.sim.trajectory.docking_rule`): the time the navigator
        declared DOCKED (d_eps > 0), or the first time after which the true distance stays
        below the docking radius (d_eps = 0) [s]; nan if never.
    time_ratio : float
        docking_time / ((d_0 - r) / U), r the criterion's radius (d_eps when > 0) [-]; nan if
        not docked or d_0 <= r.
    final_distance : float
        True distance at the end [m].
    rms_error : float
        RMS ||q_hat - q|| over the last ``window`` seconds [m].
    rejections : int
        Readings the navigator rejected.
    status : str
        The :class:`RunStatus` name.
    message : str
        Details (the exception for ERROR; empty otherwise).
    max_command : float
        Largest ||u_bar_k|| of the run [m/s] (<= U by (3)).
    any_nan : bool
        Whether a command or an estimate was ever NaN.
    """

    index: int
    start: tuple[float, ...]
    docked: bool
    docking_time: float
    time_ratio: float
    final_distance: float
    rms_error: float
    rejections: int
    status: str
    message: str
    max_command: float
    any_nan: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def same_as(self, other: RunResult) -> bool:
        """Equality of every field, with nan equal to nan (dataclass ``==`` says nan != nan)."""
        a, b = self.to_dict(), other.to_dict()
        return all(_same(a[k], b[k]) for k in a)


def _same(x: Any, y: Any) -> bool:
    if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
        return True
    return bool(x == y)


# -- one run --------------------------------------------------------------------------------
def run_generator(seed: int, index: int) -> np.random.Generator:
    """The generator of run ``index``: ``np.random.SeedSequence(seed).spawn(n)[index]`` for any
    n > index, built without spawning the others."""
    if isinstance(index, bool) or int(index) != index or index < 0:
        raise ParameterError(f"run index must be an integer >= 0, got {index!r}")
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(index),)))


def ball_offsets(normals: NDArray[np.float64], uniforms: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    """Points uniform in the disc/ball of ``radius`` from standard normals (the direction) and
    uniforms in [0, 1) (the radius: r = R u^(1/dim)), whatever generator drew them.

    Parameters
    ----------
    normals : ndarray, shape (n, dim)
    uniforms : ndarray, shape (n,)
    radius : float  [m]

    Returns
    -------
    ndarray, shape (n, dim)  [m]
    """
    dim = normals.shape[1]
    direction = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return (radius * np.asarray(uniforms, dtype=float) ** (1.0 / dim))[:, None] * direction


def random_start(scenario: Scenario, radius: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """A start uniform in the disc (2D) or ball (3D) of ``radius`` [m] around the landmark's
    initial position p*_0. In the planar case (a 3D world flown at constant height) the disc
    is horizontal and the height is the scenario's.

    Returns
    -------
    ndarray, shape (w,)  [m]
    """
    if not (math.isfinite(radius) and radius > 0):
        raise ParameterError(f"start_radius must be a finite number > 0 m, got {radius!r}")
    centre = scenario.landmark.positions(0, scenario.params.period)[0]
    dim = 2 if scenario.planar else scenario.world_dimension
    normals = rng.standard_normal((1, dim))
    offset = ball_offsets(normals, np.array([rng.random()]), radius)[0]
    start = np.array(scenario.uav_start, dtype=float)
    if scenario.planar:
        start[:2] = centre[:2] + offset
    else:
        start = centre + offset
    return start


def _check_estimator(name: str | None, scenario: Scenario) -> None:
    # A wrong name is a usage error: raise before the batch starts, not once per run.
    if name is not None and not isinstance(name, str):
        raise ParameterError(f"estimator must be a registered name (each run builds its own) or None, got "
                             f"{type(name).__name__} {name!r}")
    make_estimator(name, scenario.params)


def check_start_radius(radius: Any) -> float:
    """A start radius [m]: > 0, and no farther than the navigator's ``max_distance`` (a start
    beyond it sees every range rejected, in every engine)."""
    return check.real(radius, "start_radius [m]", minimum=0, strict=True, maximum=DEFAULT_MAX_DISTANCE,
                      hint=" (the navigator's max_distance: a start farther away has every range rejected)")


def resolve_engine(engine: str, scenario: Scenario, estimator: str | None, kernel: str = "numba") -> str:
    """The engine a batch will use: "loop" or "batch" (``"auto"``: batch if it can run).

    Raises
    ------
    ParameterError
        For an unknown engine or kernel name, or ``"batch"`` where it cannot run (the
        message says why).
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if kernel not in KERNELS:
        raise ParameterError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    if engine == "loop":
        return "loop"
    reason = batch_unsupported(scenario, estimator, kernel)
    if reason is None:
        return "batch"
    if engine == "batch":
        raise ParameterError(f"the batch engine cannot run this Monte Carlo: {reason}; use the loop engine")
    return "loop"


def batch_unsupported(scenario: Scenario, estimator: str | None = None, kernel: str = "numba") -> str | None:
    """Why the batch engine cannot fly this Monte Carlo (an estimator without a compiled core, a
    planar or callable-landmark scenario, a sensor model of the user's own, the numpy kernel for
    what only the per-world kernel flies, a missing numba), or None when it can."""
    reason = unsupported_reason(scenario, estimator)
    if reason is not None:
        return reason
    if kernel == "numpy" and needs_worlds(scenario, make_estimator(estimator, scenario.params)):
        return (
            "the numpy kernel flies the paper's estimator (6) with ideal or Gaussian sensors only; "
            f"estimator {estimator or 'paper'!r} with these sensors needs the numba kernel"
        )
    if kernel == "numba":
        try:
            import numba  # noqa: F401
        except ImportError:
            return "numba is not installed (pip install 'rangedock[fast]', or use the numpy kernel)"
    return None


def counter_starts(
    scenario: Scenario, seed: int, indices: Sequence[int] | NDArray[np.int64], radius: float
) -> NDArray[np.float64]:
    """Random starts of the batch engine's runs: uniform in the disc/ball of ``radius``
    around p*_0, from the counter-based generator keyed by (seed, run index).

    Returns
    -------
    ndarray, shape (len(indices), w)  [m]
    """
    if not (math.isfinite(radius) and radius > 0):
        raise ParameterError(f"start_radius must be a finite number > 0 m, got {radius!r}")
    keys = batch_rng.world_keys(batch_rng.seed_key(int(seed)), np.asarray(indices, dtype=np.uint64))
    dim = scenario.world_dimension
    c = batch_rng.START_COUNTER
    z0, z1 = batch_rng.normal_pairs(keys, c)
    z2, _ = batch_rng.normal_pairs(keys, c + 1)
    u = batch_rng.uniforms(keys, c + 2)
    centre = scenario.landmark.positions(0, scenario.params.period)[0]
    return centre + ball_offsets(np.stack([z0, z1, z2][:dim], axis=1), u, radius)


def _batch_rows(
    scenario: Scenario,
    seed: int,
    start_radius: float | None,
    window: float,
    kernel: str,
    threads: int | None,
    part: Sequence[int],
    estimator: str | None = None,
) -> list[RunResult]:
    """Rows of runs ``part`` (consecutive indices) flown by one call of the batch engine."""
    part = np.asarray(part, dtype=np.int64)
    p0 = scenario.landmark.positions(0, scenario.params.period)[0]
    if start_radius is None:
        starts = np.tile(scenario.uav_start, (part.size, 1))
    else:
        starts = counter_starts(scenario, seed, part, float(start_radius))
    res = simulate_batch(
        scenario, starts - p0, stop_when_docked=False, seed=int(seed), world_offset=int(part[0]),
        window=window, kernel=kernel, threads=threads, estimator=estimator,  # type: ignore[arg-type]
    )
    finite = np.isfinite(res.final_estimate).all(axis=1) & np.isfinite(res.max_command)
    rows = []
    for b, i in enumerate(part.tolist()):
        if res.status[b] == _FAULT_CODE and res.fault_reason is not None:  # the per-world kernel: as the loop
            status, message = RunStatus.FAULT, f"FAULT after {int(res.rejections[b])} rejected readings: " + str(
                res.fault_reason[b])
        elif res.status[b] == _FAULT_CODE:
            # the SIMD kernels (no fault_reason): rejections in a row, bounded by max_rejections and by
            # the range timeout (problem.py)
            status, message = RunStatus.FAULT, (
                f"FAULT after {int(res.rejections[b])} rejected readings (in a row: max_rejections = "
                f"{scenario.max_rejections} or range_timeout = {scenario.range_timeout:g} s, whichever came first)"
            )
        elif res.docked[b]:
            status, message = RunStatus.DOCKED, ""
        else:
            status, message = RunStatus.NOT_DOCKED, f"final distance {res.final_distance[b]:.3g} m"
        rows.append(RunResult(
            index=i,
            start=tuple(float(v) for v in starts[b]),
            docked=bool(res.docked[b]),
            docking_time=float(res.docking_time[b]),
            time_ratio=float(res.time_ratio[b]),
            final_distance=float(res.final_distance[b]),
            rms_error=float(res.rms_error_window[b]),  # type: ignore[index]
            rejections=int(res.rejections[b]),
            status=status.name,
            message=message,
            max_command=float(res.max_command[b]),
            any_nan=not bool(finite[b]),
        ))
    return rows


def _batch_parts(order: Sequence[int], size: int) -> list[list[int]]:
    """``order`` cut into runs of consecutive indices of at most ``size`` (one engine call each)."""
    idx = np.asarray(order, dtype=np.int64)
    breaks = np.flatnonzero(np.diff(idx) != 1) + 1
    return [g[lo : lo + size].tolist() for g in np.split(idx, breaks) for lo in range(0, g.size, size)]


def _loop_rows(one: Callable[[int], RunResult], part: Sequence[int]) -> list[RunResult]:
    return [one(i) for i in part]


def run_one(
    scenario: Scenario,
    seed: int,
    index: int,
    *,
    start_radius: float | None = None,
    estimator: str | None = None,
    window: float = 100.0,
    engine: str = "auto",
    kernel: str = "numba",
) -> RunResult:
    """Run ``index`` of the Monte Carlo batch ``(scenario, seed)``, alone.

    Draws the start (if ``start_radius``) and then all sensor noise from
    :func:`run_generator` ``(seed, index)``; never raises for what happens inside the run.

    Parameters
    ----------
    scenario : Scenario
    seed : int
        The batch seed S.
    index : int
        i >= 0.
    start_radius : float, optional
        Random start uniform within this radius of the landmark [m]; None: the scenario's start.
    estimator : str, optional
        A name for ``rangedock.estimators.by_name``; None: the paper's estimator (6).
    window : float
        Length of the final window of the RMS estimation error [s].
    engine : {"auto", "loop", "batch"}
        As in :func:`monte_carlo`; use the engine of the batch being replayed.
    kernel : {"numba", "numpy"}
        The batch engine's kernel (the same rows either way).

    Returns
    -------
    RunResult
    """
    seed = check.seed(seed)
    window = check.real(window, "window [s]", minimum=0, strict=True)
    if start_radius is not None:
        start_radius = check_start_radius(start_radius)
    if resolve_engine(engine, scenario, estimator, kernel) == "batch":
        index = check.count(index, "run index", minimum=0)
        return _batch_rows(scenario, seed, start_radius, window, kernel, None, [index], estimator)[0]
    rng = run_generator(seed, index)
    start = np.array(scenario.uav_start, dtype=float)
    try:
        if start_radius is not None:
            start = random_start(scenario, float(start_radius), rng)
        world = scenario.replace(uav_start=start)
        tr = simulate(world, rng=rng, estimator=make_estimator(estimator, world.params))
        m = tr.metrics(window=window)
    except Exception as exc:  # noqa: BLE001 - recorded, never raised: a batch always finishes
        return RunResult(
            index=int(index),
            start=tuple(float(v) for v in start),
            docked=False,
            docking_time=math.nan,
            time_ratio=math.nan,
            final_distance=math.nan,
            rms_error=math.nan,
            rejections=0,
            status=RunStatus.ERROR.name,
            message=f"{type(exc).__name__}: {exc}",
            max_command=math.nan,
            any_nan=False,
        )
    speed = np.linalg.norm(tr.command, axis=1)
    any_nan = bool(np.isnan(tr.command).any() or np.isnan(tr.estimate).any())
    if m.status == "FAULT":
        reason = tr.meta.get("fault_reason", "")
        status, message = RunStatus.FAULT, f"FAULT after {m.rejections} rejected readings" + (
            f": {reason}" if reason else ""
        )
    elif m.docked:
        status, message = RunStatus.DOCKED, ""
    else:
        status, message = RunStatus.NOT_DOCKED, f"final distance {m.final_distance:.3g} m"
    return RunResult(
        index=int(index),
        start=tuple(float(v) for v in start),
        docked=m.docked,
        docking_time=m.docking_time,
        time_ratio=m.time_ratio,
        final_distance=m.final_distance,
        rms_error=m.rms_error_window,
        rejections=m.rejections,
        status=status.name,
        message=message,
        max_command=float(np.nanmax(speed)) if not np.isnan(speed).all() else math.nan,
        any_nan=any_nan,
    )


# -- statistics -----------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (Wilson 1927), two-sided.

    Returns ``(nan, nan)`` for n = 0.
    """
    if n <= 0:
        return (math.nan, math.nan)
    from statistics import NormalDist

    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def _quantiles(values: NDArray[np.float64]) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {f"p{q}": math.nan for q in QUANTILES}
    return {f"p{q}": float(np.percentile(v, q)) for q in QUANTILES}


def _mean(values: NDArray[np.float64]) -> float:
    v = values[np.isfinite(values)]
    return float(np.mean(v)) if v.size else math.nan


@dataclass(frozen=True)
class MonteCarloSummary:
    """Summary statistics of a batch. Quantiles are over the runs where the value is finite
    (docking time and time ratio: the docked runs); keys ``p5`` ... ``p95``.

    Attributes
    ----------
    runs, docked : int
    success_rate : float
        docked / runs [-].
    success_interval : tuple of float
        95 % Wilson interval of the success rate.
    docking_time, time_ratio, final_distance, rms_error : dict of str to float
        Quantiles [s], [-], [m], [m].
    mean_docking_time, mean_time_ratio, mean_final_distance, mean_rms_error : float
    statuses : dict of str to int
        Runs per :class:`RunStatus` name.
    runs_with_nan : int
    max_command : float
        Largest command norm over all runs [m/s].
    """

    runs: int
    docked: int
    success_rate: float
    success_interval: tuple[float, float]
    docking_time: dict[str, float]
    time_ratio: dict[str, float]
    final_distance: dict[str, float]
    rms_error: dict[str, float]
    mean_docking_time: float
    mean_time_ratio: float
    mean_final_distance: float
    mean_rms_error: float
    statuses: dict[str, int]
    runs_with_nan: int
    max_command: float

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["success_interval"] = list(self.success_interval)
        return d


# -- the batch ------------------------------------------------------------------------------
#: Columns of the per-run table (``runs.csv``, :meth:`MonteCarloResult.to_dataframe`): the
#: :class:`RunResult` field -> its column name, with the unit in the name.
_COLUMNS = {
    "index": "index",
    "docked": "docked",
    "docking_time": "docking_time_s",
    "time_ratio": "time_ratio",
    "final_distance": "final_distance_m",
    "rms_error": "rms_error_m",
    "rejections": "rejections",
    "status": "status",
    "max_command": "max_command_mps",
    "any_nan": "any_nan",
    "message": "message",
}


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """A batch of runs: the per-run table (batch axis first) and its summary.

    Attributes
    ----------
    rows : tuple of RunResult
        Row i is run i.
    scenario, seed, start_radius, estimator, window
        What produced it (``scenario`` is the scenario's name; ``start_radius`` None: every run
        started at the scenario's ``uav_start``; ``estimator`` the estimator's name, "paper" for
        the paper's (6)).
    meta : dict
        How it ran (engine, kernel, executor) and ``docking_rule``, the definition of docked.
    """

    rows: tuple[RunResult, ...]
    scenario: str
    seed: int
    start_radius: float | None = None
    estimator: str = "paper"
    window: float = 100.0
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rows)

    def row(self, index: int) -> RunResult:
        return self.rows[index]

    def column(self, name: str) -> NDArray[Any]:
        """One column of the table, shape (runs,) (``start``: (runs, w))."""
        return np.array([getattr(r, name) for r in self.rows])

    @property
    def summary(self) -> MonteCarloSummary:
        n = len(self.rows)
        docked = int(np.count_nonzero(self.column("docked"))) if n else 0
        dock_t = self.column("docking_time").astype(float)
        ratio = self.column("time_ratio").astype(float)
        final = self.column("final_distance").astype(float)
        rms = self.column("rms_error").astype(float)
        cmd = self.column("max_command").astype(float)
        statuses = {s.name: 0 for s in RunStatus}
        for r in self.rows:
            statuses[r.status] += 1
        return MonteCarloSummary(
            runs=n,
            docked=docked,
            success_rate=docked / n if n else math.nan,
            success_interval=wilson_interval(docked, n),
            docking_time=_quantiles(dock_t),
            time_ratio=_quantiles(ratio),
            final_distance=_quantiles(final),
            rms_error=_quantiles(rms),
            mean_docking_time=_mean(dock_t),
            mean_time_ratio=_mean(ratio),
            mean_final_distance=_mean(final),
            mean_rms_error=_mean(rms),
            statuses=statuses,
            runs_with_nan=int(sum(r.any_nan for r in self.rows)),
            max_command=float(np.nanmax(cmd)) if n and not np.isnan(cmd).all() else math.nan,
        )

    def to_dict(self, *, include_runs: bool = True) -> dict[str, Any]:
        """Summary, provenance and (optionally) every row; nan becomes None (valid JSON)."""
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "seed": self.seed,
            "runs": len(self.rows),
            "start_radius": self.start_radius,
            "estimator": self.estimator,
            "window": self.window,
            "meta": self.meta,
            "summary": self.summary.to_dict(),
        }
        if include_runs:
            out["rows"] = [r.to_dict() for r in self.rows]
        return jsonable(out)

    def write_json(self, path: str | Path, *, include_runs: bool = False) -> Path:
        """Write :meth:`to_dict` as JSON (the summary only unless ``include_runs``)."""
        text = json.dumps(self.to_dict(include_runs=include_runs), indent=2) + "\n"
        return write_file(path, lambda tmp: tmp.write_text(text, "utf-8"))

    def table(self) -> dict[str, list[Any]]:
        """The per-run table as named columns, units in the names (``docking_time_s``,
        ``final_distance_m``, ``rms_error_m``, ``max_command_mps``; the start split into
        ``start_x_m``, ``start_y_m``[, ``start_z_m``]); ``status`` by name."""
        cols: dict[str, list[Any]] = {"index": [r.index for r in self.rows]}
        w = len(self.rows[0].start) if self.rows else 0
        for i in range(w):
            cols[f"start_{'xyz'[i]}_m"] = [r.start[i] for r in self.rows]
        for field_name, column in list(_COLUMNS.items())[1:]:
            cols[column] = [getattr(r, field_name) for r in self.rows]
        return cols

    def write_csv(self, path: str | Path) -> Path:
        """Write the per-run table as CSV with a header; nan is written as ``nan``."""
        cols = self.table()
        names = list(cols)

        def write(tmp: Path) -> None:
            with tmp.open("w", newline="", encoding="utf-8") as fh:
                writer = csv.writer(fh)
                writer.writerow(names)
                for i in range(len(self.rows)):
                    writer.writerow([_csv_cell(cols[n][i]) for n in names])

        return write_file(path, write)

    def to_dataframe(self) -> Any:
        """The per-run table as a pandas DataFrame (needs the ``data`` extra)."""
        return dataframe(self.table(), "MonteCarloResult")

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write ``summary.json`` and ``runs.csv`` into ``directory`` (created if missing, its parent
        must exist), both or neither."""
        out = Path(directory)
        with Outputs() as files:
            files.folder(out)
            files.write(out / "summary.json", self.write_json)
            files.write(out / "runs.csv", self.write_csv)
        return {"summary": out / "summary.json", "runs": out / "runs.csv"}


def _csv_cell(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)  # round-trips exactly; nan as 'nan'
    return v


def monte_carlo(
    scenario: Scenario,
    runs: int,
    seed: int = 0,
    *,
    start_radius: float | None = None,
    estimator: str | None = None,
    window: float = 100.0,
    progress: Callable[[int], Any] | None = None,
    indices: Sequence[int] | None = None,
    engine: str = "auto",
    kernel: str = "numba",
    executor: Any = None,
    workers: int | None = None,
) -> MonteCarloResult:
    """Run ``runs`` seeded copies of ``scenario``; row i is :func:`run_one` ``(scenario, seed, i)``.

    Parameters
    ----------
    scenario : Scenario
    runs : int
        Number of runs (>= 1).
    seed : int
        Batch seed S; run i uses the i-th child of ``np.random.SeedSequence(S)``.
    start_radius : float, optional
        Random starts uniform in the disc/ball of this radius around the landmark [m].
    estimator : str, optional
        Name for ``rangedock.estimators.by_name``; None: the paper's (6).
    window : float
        Final window of the RMS estimation error [s].
    progress : callable, optional
        Called with the number of runs finished, as they finish (e.g. ``Progress.update``).
    indices : sequence of int, optional
        Run only these indices (default ``range(runs)``).
    engine : {"auto", "loop", "batch"}
        "loop": one :func:`rangedock.simulate` per run (any sensors and estimator);
        "batch": the batch engine (the sensor models of :mod:`rangedock.sim.sensors`, the
        estimators with a compiled core; much faster); "auto" (default): batch where it can
        run. The result's ``meta["engine"]`` says which ran.
    kernel : {"numba", "numpy"}
        The batch engine's kernel.
    executor : None, "processes", "local", "tcp://HOST:PORT" or distributed.Client
        Where the runs execute (:mod:`rangedock.analysis.executor`); the rows do not depend on it.
    workers : int, optional
        Processes of the "processes" or "local" executor (default: one per core).

    Returns
    -------
    MonteCarloResult
    """
    runs = check.count(runs, "runs")
    seed = check.seed(seed)
    window = check.real(window, "window [s]", minimum=0, strict=True)
    if start_radius is not None:
        start_radius = check_start_radius(start_radius)
    _check_estimator(estimator, scenario)
    used = resolve_engine(engine, scenario, estimator, kernel)
    order = list(range(int(runs))) if indices is None else [int(i) for i in indices]
    if any(i < 0 for i in order):
        raise ParameterError("run indices must be >= 0")
    threads = threads_for(executor)
    if used == "batch":
        size = _CHUNK if executor is None else max(1, min(_CHUNK, -(-len(order) // (4 * (workers or cores())))))
        fn: Callable[[Any], list[RunResult]] = partial(
            _batch_rows, scenario, seed, start_radius, window, kernel, threads, estimator=estimator
        )
        parts = _batch_parts(order, size)
    else:
        one = partial(run_one, scenario, seed, start_radius=start_radius, estimator=estimator, window=window,
                      engine="loop")
        fn = partial(_loop_rows, one)
        size = 1 if executor is None else _LOOP_TASK
        parts = [order[i : i + size] for i in range(0, len(order), size)]
    chunks = map_ordered(fn, parts, executor=executor, workers=workers, progress=progress, weight=len)
    rows = [row for chunk in chunks for row in chunk]
    return MonteCarloResult(
        rows=tuple(rows),
        scenario=scenario.name,
        seed=int(seed),
        start_radius=None if start_radius is None else float(start_radius),
        estimator="paper" if estimator is None else str(estimator),
        window=float(window),
        meta={
            "duration": scenario.duration,
            "period": scenario.params.period,
            "max_speed": scenario.params.max_speed,
            "docking_radius": criterion_radius(scenario.params.terminal_distance, scenario.metrics_radius),
            "docking_rule": docking_rule(scenario.params.terminal_distance, scenario.metrics_radius),
            "engine": used,
            "kernel": kernel if used == "batch" else None,
            "executor": describe_executor(executor),
        },
    )
