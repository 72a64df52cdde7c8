"""Parameter sweeps: many worlds per cell of a grid of gains, summarised per cell.

``sweep(scenario, {"estimator_gain": [...], "excitation_gain": [...]}, runs_per_cell=50)`` runs
``runs_per_cell`` worlds in every cell of the grid with the batch engine and reports, per cell,
the success rate, the median docking-time ratio, the median final error and distance, and
whether conditions (9)-(10) of the paper hold there. Sweeps are meant to leave the proven
region, so every cell's parameters are built with ``enforce_conditions=False``; the
ParameterWarning that follows is silenced and the finding is recorded instead.

Reproducibility: worlds are numbered in a fixed order that depends on the grid only (cells in
C order, runs inside a cell), and the engine keys its random numbers by (seed, world, step);
the random starts are drawn from ``np.random.SeedSequence(seed)``. The same call gives the same
numbers whatever the back end, the chunk size or the number of workers.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import re
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from .._jsonutil import jsonable
from .._outputs import write_file
from .._tables import dataframe
from ..errors import ParameterError, ParameterWarning
from ..params import ConditionReport, DockingParams, check_conditions
from ..sim.scenario import Scenario
from ..sim.trajectory import docking_rule
from .executor import ChunkTask, Simulator, check_executor, describe, run_chunks, split_worlds, threads_for
from .montecarlo import ball_offsets, check_start_radius

__all__ = [
    "PER_WORLD_PARAMETERS",
    "SWEEPABLE_PARAMETERS",
    "SweepResult",
    "parse_grid",
    "parse_grid_spec",
    "sweep",
]

#: Parameters the batch engine varies per world (``overrides``): cells differing only in these
#: share one engine call.
PER_WORLD_PARAMETERS: tuple[str, ...] = ("estimator_gain", "control_gain", "excitation_gain", "max_speed")

#: Every scalar field of DockingParams a sweep can vary. The ones not in
#: :data:`PER_WORLD_PARAMETERS` give each of their values its own scenario (and engine calls).
SWEEPABLE_PARAMETERS: tuple[str, ...] = (*PER_WORLD_PARAMETERS, "period", "terminal_distance", "excitation_limit")

#: Columns of the per-cell metrics, in the order of the CSV.
METRICS: tuple[str, ...] = (
    "success_rate",
    "time_ratio",
    "docking_time",
    "final_error",
    "final_distance",
)

#: Names of the per-cell metrics in ``sweep.json`` and ``sweep.csv``, with their units.
COLUMN_NAMES: dict[str, str] = {
    "success_rate": "success_rate",
    "time_ratio": "time_ratio_median",
    "docking_time": "docking_time_median_s",
    "final_error": "final_error_median_m",
    "final_distance": "final_distance_median_m",
}

DEFAULT_CHUNK_SIZE = 2000

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^({_NUMBER}):({_NUMBER}):(\d+)$")


# -- grid specs -------------------------------------------------------------------------------


def parse_grid_spec(spec: str) -> tuple[str, NDArray[np.float64]]:
    """Parse one ``--grid`` value.

    ``name=start:stop:count`` gives ``count`` evenly spaced values from start to stop, both
    included (``numpy.linspace``); ``name=v1,v2,v3`` gives the listed values; ``name=v`` one
    value.

    Returns
    -------
    (str, ndarray, shape (count,))

    Raises
    ------
    ParameterError
        For an unknown parameter name (the message lists the valid ones) or a malformed spec.
    """
    if not isinstance(spec, str) or spec.count("=") != 1:
        raise ParameterError(
            f"grid spec {spec!r} is malformed: expected NAME=START:STOP:COUNT or NAME=V1,V2,... "
            "(e.g. estimator_gain=1:300:25 or excitation_gain=0,2,4)"
        )
    name, _, body = (s.strip() for s in spec.partition("="))
    _check_name(name)
    body = body.replace(" ", "")
    m = _RANGE.match(body)
    if m:
        start, stop, count = float(m.group(1)), float(m.group(2)), int(m.group(3))
        if count < 1:
            raise ParameterError(f"grid spec {spec!r}: COUNT must be >= 1, got {count}")
        if count > 1 and start == stop:
            raise ParameterError(f"grid spec {spec!r}: START equals STOP, so COUNT = {count} repeats one value")
        values = np.linspace(start, stop, count)
    elif ":" in body:
        raise ParameterError(
            f"grid spec {spec!r} is malformed: a range is START:STOP:COUNT with numbers START, STOP "
            "and a whole number COUNT (e.g. estimator_gain=1:300:25)"
        )
    else:
        try:
            values = np.array([float(v) for v in body.split(",")], dtype=float)
        except ValueError:
            raise ParameterError(
                f"grid spec {spec!r} is malformed: the values of a list must be numbers separated by "
                "commas (e.g. excitation_gain=0,2,4)"
            ) from None
        if len(set(values.tolist())) != values.size:
            raise ParameterError(f"grid spec {spec!r} lists a value twice")
    if not np.all(np.isfinite(values)):
        raise ParameterError(f"grid spec {spec!r}: values must be finite")
    return name, values


def parse_grid(specs: Iterable[str]) -> dict[str, NDArray[np.float64]]:
    """Parse several ``--grid`` values into the ``grid`` of :func:`sweep` (in their order)."""
    grid: dict[str, NDArray[np.float64]] = {}
    for spec in specs:
        name, values = parse_grid_spec(spec)
        if name in grid:
            raise ParameterError(f"parameter {name!r} is given twice in the grid; give each one once")
        grid[name] = values
    if not grid:
        raise ParameterError("a sweep needs at least one --grid NAME=... (e.g. --grid estimator_gain=1:300:25)")
    return grid


def _check_name(name: str) -> None:
    if name not in SWEEPABLE_PARAMETERS:
        raise ParameterError(
            f"unknown sweep parameter {name!r}; the scalar DockingParams fields a sweep can vary are "
            f"{', '.join(SWEEPABLE_PARAMETERS)}"
        )


# -- result -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Per-cell summary of a sweep. Metric arrays have the grid's shape, one axis per parameter.

    Attributes
    ----------
    parameters : tuple of str
        Swept DockingParams fields, in axis order.
    values : tuple of ndarray
        ``values[i]`` the grid values along axis i (shape (n_i,)).
    success_rate : ndarray, shape (n_0, n_1, ...)
        Fraction of the cell's worlds that docked [0, 1], by the one definition of
        :func:`rangedock.sim.trajectory.docking_rule` (d_eps > 0: the navigator declared
        DOCKED; d_eps = 0: the true distance settled below the docking radius to the end).
    time_ratio : ndarray
        Median over the docked worlds of docking time / (d_0 - r) U^-1, the speed-limit bound,
        r the criterion's radius (d_eps when > 0); nan where none docked.
    docking_time : ndarray
        Median docking time of the docked worlds [s]; nan where none docked.
    final_error : ndarray
        Median ||q_tilde|| at the end of the run [m].
    final_distance : ndarray
        Median true distance at the end of the run [m].
    holds_conditions : ndarray of bool
        Whether (9) alpha (TU)^2 < 2 and (10) C < beta < 1/T hold in the cell (with C > 0).
    runs_per_cell : int
    seed : int
    start_radius : float or None
        Starts drawn uniformly within this radius of the landmark [m]; None: the scenario's.
    scenario : str
        The scenario's name.
    base_params : dict of str to float
        The scenario's scalar parameters (period, max_speed, estimator_gain as lambda_max,
        control_gain, excitation_gain): the values of the parameters not swept.
    meta : dict
        How it ran: back end, chunk size, wall time [s], worlds, world-steps bound, and
        ``docking_rule``: the definition of docked used, one sentence per distinct d_eps of the
        grid (a list).
    """

    parameters: tuple[str, ...]
    values: tuple[NDArray[np.float64], ...]
    success_rate: NDArray[np.float64]
    time_ratio: NDArray[np.float64]
    docking_time: NDArray[np.float64]
    final_error: NDArray[np.float64]
    final_distance: NDArray[np.float64]
    holds_conditions: NDArray[np.bool_]
    runs_per_cell: int
    seed: int
    start_radius: float | None
    scenario: str
    base_params: dict[str, float]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.parameters) != len(self.values) or not self.parameters:
            raise ValueError("a SweepResult needs one values array per parameter, and at least one parameter")
        shape = self.shape
        for name in (*METRICS, "holds_conditions"):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"SweepResult.{name} has shape {np.shape(getattr(self, name))}, the grid {shape}")

    @property
    def shape(self) -> tuple[int, ...]:
        """Cells along each parameter."""
        return tuple(int(v.size) for v in self.values)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def n_worlds(self) -> int:
        return self.n_cells * self.runs_per_cell

    def metric(self, name: str) -> NDArray[Any]:
        """One per-cell array by name (one of ``METRICS`` or ``holds_conditions``)."""
        if name not in (*METRICS, "holds_conditions"):
            raise ParameterError(f"unknown sweep metric {name!r}; expected one of {', '.join(METRICS)}")
        return np.asarray(getattr(self, name))

    def conditions_at(self, **values: float) -> ConditionReport:
        """Conditions (9)-(10) at the base parameters with some of them replaced by ``values``."""
        p = {**self.base_params, **{k: float(v) for k, v in values.items() if k in self.base_params}}
        return check_conditions(
            p["period"], p["max_speed"], p["estimator_gain"], p["control_gain"], p["excitation_gain"]
        )

    def summary(self) -> dict[str, Any]:
        """A few numbers that say what the map shows.

        Returns
        -------
        dict
            ``cells``, ``worlds``; ``cells_in_region`` (cells where (9)-(10) hold);
            ``success_inside`` / ``success_outside``: mean success rate of the cells inside /
            outside that region (nan when there is none); ``best``: the cell with the highest
            success rate, ties broken by the lowest median time ratio (its parameter values and
            metrics).
        """
        sr = self.success_rate.reshape(-1)
        inside = self.holds_conditions.reshape(-1)
        ratio = np.where(np.isnan(self.time_ratio), np.inf, self.time_ratio).reshape(-1)
        best = int(np.lexsort((ratio, -sr))[0])
        rows = list(self.cells())
        return {
            "cells": self.n_cells,
            "worlds": self.n_worlds,
            "cells_in_region": int(inside.sum()),
            "success_inside": float(sr[inside].mean()) if inside.any() else math.nan,
            "success_outside": float(sr[~inside].mean()) if (~inside).any() else math.nan,
            "best": rows[best],
        }

    def cells(self) -> Iterator[dict[str, Any]]:
        """One dict per cell, C order: parameter values, metrics, holds_conditions."""
        for idx in itertools.product(*(range(n) for n in self.shape)):
            row: dict[str, Any] = {p: float(self.values[i][idx[i]]) for i, p in enumerate(self.parameters)}
            for name in METRICS:
                row[name] = float(getattr(self, name)[idx])
            row["holds_conditions"] = bool(self.holds_conditions[idx])
            yield row

    # -- files ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: nested lists in grid order, nan as None."""
        return {
            "kind": "rangedock.sweep",
            "version": 2,
            "scenario": self.scenario,
            "parameters": list(self.parameters),
            "values": [v.tolist() for v in self.values],
            "runs_per_cell": self.runs_per_cell,
            "seed": self.seed,
            "start_radius": self.start_radius,
            "base_params": dict(self.base_params),
            "meta": jsonable(self.meta),
            "cells": {
                COLUMN_NAMES[name]: jsonable(np.asarray(getattr(self, name), dtype=float)) for name in METRICS
            } | {"holds_conditions": self.holds_conditions.tolist()},
        }

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> SweepResult:
        """Inverse of :meth:`to_dict`."""
        if table.get("kind") != "rangedock.sweep":
            raise ParameterError("not a rangedock sweep (no kind = 'rangedock.sweep')")
        cells = table["cells"]
        # version 1 named the cells' metrics without units (success_rate, time_ratio, ...)
        key = (lambda name: name) if int(table.get("version", 1)) < 2 else COLUMN_NAMES.__getitem__
        return cls(
            parameters=tuple(table["parameters"]),
            values=tuple(np.asarray(v, dtype=float) for v in table["values"]),
            **{name: np.array(cells[key(name)], dtype=float) for name in METRICS},
            holds_conditions=np.array(cells["holds_conditions"], dtype=bool),
            runs_per_cell=int(table["runs_per_cell"]),
            seed=int(table["seed"]),
            start_radius=None if table.get("start_radius") is None else float(table["start_radius"]),
            scenario=str(table["scenario"]),
            base_params={k: float(v) for k, v in table["base_params"].items()},
            meta=dict(table.get("meta", {})),
        )

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON (strict: nan written as null)."""
        text = json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        return write_file(path, lambda tmp: tmp.write_text(text, "utf-8"))

    @classmethod
    def from_json(cls, path: str | Path) -> SweepResult:
        return cls.from_dict(json.loads(Path(path).read_text("utf-8")))

    def columns(self) -> dict[str, NDArray[Any]]:
        """One row per cell (C order): parameter columns, then the metrics with units in the names."""
        rows = list(self.cells())
        cols: dict[str, NDArray[Any]] = {p: np.array([r[p] for r in rows]) for p in self.parameters}
        for name in METRICS:
            cols[COLUMN_NAMES[name]] = np.array([r[name] for r in rows])
        cols["holds_conditions"] = np.array([r["holds_conditions"] for r in rows])
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV (nan written as ``nan``, as in every CSV rangedock writes)."""
        cols = self.columns()
        lines = [",".join(cols)]
        for i in range(self.n_cells):
            cells = []
            for name, col in cols.items():
                v = col[i]
                if name == "holds_conditions":
                    cells.append(str(int(bool(v))))
                elif math.isnan(float(v)):
                    cells.append("nan")
                else:
                    cells.append(f"{float(v):.10g}")
            lines.append(",".join(cells))
        return write_file(path, lambda tmp: tmp.write_text("\n".join(lines) + "\n", "utf-8"))

    def to_dataframe(self) -> Any:
        """:meth:`columns` as a pandas DataFrame (needs the ``data`` extra)."""
        return dataframe(self.columns(), "SweepResult")


# -- the sweep --------------------------------------------------------------------------------


def sweep(
    scenario: Scenario,
    grid: Mapping[str, ArrayLike],
    *,
    runs_per_cell: int = 1,
    seed: int = 0,
    start_radius: float | None = None,
    executor: Any = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int], None] | None = None,
    stop_when_docked: bool = False,
    kernel: str = "numba",
    simulator: Simulator | None = None,
    simulator_options: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Run ``runs_per_cell`` worlds in every cell of a parameter grid and summarise each cell.

    Parameters
    ----------
    scenario : Scenario
        The world every cell starts from (sensors, landmark motion, duration, the parameters
        not swept).
    grid : dict of str to sequence of float
        Parameter name (a scalar DockingParams field, see :data:`SWEEPABLE_PARAMETERS`) ->
        its values. One name gives a line, two a map, more give facets of maps. Axis order
        follows the dict.
    runs_per_cell : int
        Worlds per cell (R). Their starts are the same in every cell (common random numbers:
        differences between cells come from the parameters, not the draw); the sensor noise of
        each world is its own stream.
    seed : int
        Seed of the starts and of the engine's counter-based noise.
    start_radius : float, optional
        Draw each start uniformly in the disk (ball in 3D) of this radius around the
        landmark's initial position [m]; planar scenarios keep their height. None: every world
        starts at the scenario's ``uav_start``.
    executor : None, "processes", "local", "tcp://HOST:PORT" or distributed.Client
        Where the chunks run (see :mod:`rangedock.analysis.executor`); None: in this process.
    workers : int, optional
        Worker processes of the "processes" or "local" executor (default: one per core).
    chunk_size : int, optional
        Worlds per engine call (default 2000). Does not change the results.
    progress : callable, optional
        Called with the number of worlds each finished chunk held.
    stop_when_docked : bool
        False (default): every world flies the scenario's whole duration and the final error
        and distance are those at the end. Docked is the definition of ``Trajectory.metrics``
        (:func:`rangedock.sim.trajectory.docking_rule`): with d_eps > 0 the navigator declared
        DOCKED; with d_eps = 0 the world stays within the docking radius from its docking time
        to the end (a diverging world that crosses the radius by chance does not count).
        True: each world stops when it docks (d_eps > 0: at DOCKED, the same verdict; d_eps = 0:
        at its first entry into the radius, faster and more lenient).
    kernel : {"numba", "numpy"}
        The batch engine's kernel (the same numbers; numpy needs no numba, and is slower).
        Not passed to a ``simulator`` given by the caller.
    simulator : callable, optional
        The batch engine, default :func:`rangedock.sim.simulate_batch` (a replacement takes
        the same arguments).
    simulator_options : dict, optional
        Further keyword arguments for the simulator (``steps=``).

    Returns
    -------
    SweepResult

    Raises
    ------
    ParameterError
        For an unknown parameter name, an empty or non-finite axis, a value the parameter
        cannot take (e.g. a negative gain; the message names the cell), ``runs_per_cell < 1``.
    """
    names, axes = _validate_grid(grid)
    runs_per_cell = check.count(runs_per_cell, "runs_per_cell")
    seed = check.seed(seed)
    if start_radius is not None:
        start_radius = check_start_radius(start_radius)
    if kernel not in ("numba", "numpy"):
        raise ParameterError(f"kernel must be 'numba' or 'numpy', got {kernel!r}")
    check_executor(executor, workers)
    # the kernel is an argument of the default simulator; a replacement gets only its own options
    options = {**({"kernel": kernel} if simulator is None else {}), **dict(simulator_options or {})}
    chunk = DEFAULT_CHUNK_SIZE if chunk_size is None else int(chunk_size)
    if chunk < 1:
        raise ParameterError(f"chunk_size must be >= 1 world, got {chunk_size}")
    shape = tuple(a.size for a in axes)
    n_cells = int(np.prod(shape))
    base = scenario.params
    group_names = [n for n in names if n not in PER_WORLD_PARAMETERS]
    world_names = [n for n in names if n in PER_WORLD_PARAMETERS]

    # Every cell's parameters: validated (a gain the engine cannot take fails here, naming the
    # cell) and checked against (9)-(10).
    cell_values = [
        {name: float(axis[i]) for name, axis, i in zip(names, axes, idx, strict=True)}
        for idx in itertools.product(*(range(n) for n in shape))
    ]
    holds = np.empty(n_cells, dtype=bool)
    for c, values in enumerate(cell_values):
        holds[c] = _cell_params(base, values).conditions().holds

    # Group cells by the parameters the engine cannot vary per world; number worlds group by
    # group, cell by cell (C order inside a group), run by run.
    groups: dict[tuple[float, ...], list[int]] = {}
    rules: list[str] = []
    for c, values in enumerate(cell_values):
        groups.setdefault(tuple(values[n] for n in group_names), []).append(c)
    starts = _starts(scenario, runs_per_cell, seed, start_radius)
    threads = threads_for(executor)
    per_world_values = {n: np.array([v[n] for v in cell_values], dtype=float) for n in world_names}
    tasks: list[ChunkTask] = []
    world_cell = np.empty(n_cells * runs_per_cell, dtype=np.int64)
    world_run = np.empty(n_cells * runs_per_cell, dtype=np.int64)
    world = 0
    for key, cells in groups.items():
        group_scenario = scenario.replace(params=_cell_params(base, dict(zip(group_names, key, strict=True))))
        rule = docking_rule(group_scenario.params.terminal_distance, group_scenario.metrics_radius,
                            bool(stop_when_docked))
        if rule not in rules:
            rules.append(rule)
        n = len(cells) * runs_per_cell
        world_cell[world : world + n] = np.repeat(np.asarray(cells, dtype=np.int64), runs_per_cell)
        world_run[world : world + n] = np.tile(np.arange(runs_per_cell), len(cells))
        for a, b in split_worlds(world, world + n, chunk):
            cw = world_cell[a:b]
            overrides = {name: per_world_values[name][cw] for name in world_names}
            tasks.append(
                ChunkTask(
                    scenario=group_scenario,
                    world_offset=a,
                    n_worlds=b - a,
                    seed=int(seed),
                    initial_relative_positions=starts[world_run[a:b]],
                    overrides=overrides,
                    threads=threads,
                    stop_when_docked=bool(stop_when_docked),
                    options=options,
                )
            )
        world += n

    t0 = time.perf_counter()
    outcomes = run_chunks(tasks, executor=executor, workers=workers, progress=progress, simulator=simulator)
    wall = time.perf_counter() - t0

    # Worlds back into (cell, run) tables, then one number per cell.
    per_cell: dict[str, NDArray[np.float64]] = {}
    docked = np.zeros((n_cells, runs_per_cell), dtype=bool)
    cols = {k: np.full((n_cells, runs_per_cell), np.nan)
            for k in ("docking_time", "time_ratio", "final_error", "final_distance")}
    for out in outcomes:
        sl = slice(out.world_offset, out.world_offset + out.n_worlds)
        docked[world_cell[sl], world_run[sl]] = out.docked
        for k, table in cols.items():
            table[world_cell[sl], world_run[sl]] = getattr(out, k)
    per_cell["success_rate"] = docked.mean(axis=1)
    for k in ("docking_time", "time_ratio"):
        per_cell[k] = _median_where(cols[k], docked & np.isfinite(cols[k]))
    for k in ("final_error", "final_distance"):
        per_cell[k] = _median_where(cols[k], np.isfinite(cols[k]))

    lam = float(np.max(np.linalg.eigvalsh(base.gain_matrix)))
    return SweepResult(
        parameters=tuple(names),
        values=tuple(axes),
        **{k: v.reshape(shape) for k, v in per_cell.items()},
        holds_conditions=holds.reshape(shape),
        runs_per_cell=runs_per_cell,
        seed=int(seed),
        start_radius=None if start_radius is None else float(start_radius),
        scenario=scenario.name,
        base_params={
            "period": base.period,
            "max_speed": base.max_speed,
            "estimator_gain": lam,
            "control_gain": base.control_gain,
            "excitation_gain": base.excitation_gain,
        },
        meta={
            "executor": describe(executor),
            "kernel": kernel,
            "workers": workers,
            "chunk_size": chunk,
            "chunks": len(tasks),
            "worlds": n_cells * runs_per_cell,
            "wall_time_s": wall,
            "duration_s": scenario.duration,
            "stop_when_docked": bool(stop_when_docked),
            "docking_rule": rules,
        },
    )


def _validate_grid(grid: Mapping[str, ArrayLike]) -> tuple[list[str], list[NDArray[np.float64]]]:
    if not isinstance(grid, Mapping) or not grid:
        raise ParameterError("grid must be a non-empty dict of parameter name -> values")
    names: list[str] = []
    axes: list[NDArray[np.float64]] = []
    for name, values in grid.items():
        _check_name(name)
        a = np.atleast_1d(np.asarray(values, dtype=float))
        if a.ndim != 1 or a.size == 0:
            raise ParameterError(f"grid values of {name!r} must be a non-empty 1-D sequence, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"grid values of {name!r} must be finite, got {a}")
        names.append(name)
        axes.append(a)
    return names, axes


def _cell_params(base: DockingParams, values: Mapping[str, float]) -> DockingParams:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ParameterWarning)
            changes: dict[str, Any] = dict(values)
            return dataclasses.replace(base, enforce_conditions=False, **changes)
    except ParameterError as exc:
        cell = ", ".join(f"{k} = {v:g}" for k, v in values.items())
        raise ParameterError(f"sweep cell ({cell}): {exc}") from None


def _starts(scenario: Scenario, runs: int, seed: int, radius: float | None) -> NDArray[np.float64]:
    """q_0 of each run, UAV minus landmark at step 0, shape (runs, w) [m]."""
    if radius is None:
        q = scenario.uav_start - scenario.landmark.position(0, 0.0)
        return np.tile(q, (runs, 1))
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x5EED,)))
    m = scenario.params.dimension
    normals = rng.standard_normal((runs, m))
    q0 = ball_offsets(normals, rng.random(runs), radius)  # uniform in the disc/ball
    if scenario.planar:
        dz = scenario.uav_start[2] - scenario.landmark.position(0, 0.0)[2]
        q0 = np.column_stack([q0, np.full(runs, dz)])
    return q0


def _median_where(values: NDArray[np.float64], mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    out = np.full(values.shape[0], np.nan)
    for c in range(values.shape[0]):
        v = values[c][mask[c]]
        if v.size:
            out[c] = float(np.median(v))
    return out
