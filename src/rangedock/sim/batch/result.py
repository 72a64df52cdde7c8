"""What the batch engine returns: :class:`BatchResult` (B worlds, batch axis first)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._jsonutil import jsonable
from ..._numeric import row_norms
from ..._tables import dataframe
from ..trajectory import STATUS_CODES, criterion_radius
from .problem import Problem

__all__ = ["BatchResult", "FiniteMedian", "concatenate", "assemble"]

_STATUS_NAMES = {code: status.name for status, code in STATUS_CODES.items()}


class FiniteMedian(NamedTuple):
    """A median over the rows where a value is defined, and how many rows were skipped."""

    value: float
    """Median over the finite rows (nan when there is none)."""
    used: int
    """Rows with a finite value."""
    skipped: int
    """Rows where the value is undefined (nan), e.g. the time ratio of a world that did not dock
    or that started inside the docking radius."""


#: Per-world columns :meth:`BatchResult.median` and :meth:`BatchResult.summary` accept.
_MEDIAN_COLUMNS = (
    "docking_time", "time_ratio", "final_distance", "final_error", "initial_distance", "max_command",
    "rms_error_window", "mean_distance_window",
)


@dataclass(frozen=True, eq=False)
class BatchResult:
    """B simulated worlds; every array has the batch axis first.

    Attributes
    ----------
    final_relative_position, final_estimate : (B, m) [m]
        q and q_hat at the last step run (the docking step when stopping early).
    docked : (B,) bool
        The one definition of docked (:func:`rangedock.sim.trajectory.docking_rule`, the rule
        in words in ``meta["docking_rule"]``): with d_eps > 0 the navigator declared DOCKED
        (measured range < d_eps); with d_eps = 0 the true distance settled below
        ``docking_radius`` and stayed there to the end of the run.
    docking_time : (B,) [s]
        d_eps > 0: the time the navigator declared DOCKED (with either ``stop_when_docked``;
        the same as :meth:`Trajectory.metrics`). d_eps = 0: ``stop_when_docked=False``, the
        first time after which the true distance stays below ``docking_radius`` to the end of
        the run, exactly as :meth:`Trajectory.metrics` (0 if it never was above, nan if it is
        above at the last step); ``stop_when_docked=True``, the first time it is below (the
        world stops there, so that is the end of its run). nan when not docked.
    final_distance : (B,) [m]
        True distance ||q|| at the last step run.
    final_error : (B,) [m]
        ||q_hat - q|| at the last step run.
    initial_distance : (B,) [m]
        ||q_0||.
    time_ratio : (B,)
        docking_time / ((d_0 - docking_radius) / U), as in :class:`~rangedock.sim.Metrics`
        (nan when not docked or d_0 <= docking_radius: undefined rows; :meth:`median` skips them).
    steps_run : (B,) int
        Control periods simulated for each world.
    status : (B,) int
        Final navigator status (``rangedock.sim.trajectory.STATUS_CODES``: 0 WAITING,
        1 RUNNING, 2 DOCKED, 3 FAULT); names in :attr:`status_names`.
    max_command : (B,) [m/s]
        Largest ||u_bar_k|| commanded (<= U).
    rejections : (B,) int
        Readings the navigator rejected (negative noisy ranges).
    t : (n_rec,) [s] or None
        Times of the recorded rows (``record="trajectory"``): every ``decimate``-th step.
    relative_position, estimate, command : (B, n_rec, m) or None
        q_k [m], q_hat_k [m], u_bar_k [m/s] at the recorded steps; nan after a world stopped.
    distance : (B, n_rec) or None
        True distance ||q_k|| [m].
    rms_error_window, mean_distance_window : (B,) or None
        With ``window=W``: RMS ||q_hat - q|| and mean true distance over the steps with
        t >= t_end - W, t_end = steps * T, exactly the final window of
        :meth:`Trajectory.metrics` (nan for a world that stopped before the window) [m].
    fault_reason : (B,) str or None
        The per-world kernel only: why a world ended in FAULT, in the words of
        ``DockingNavigator.fault_reason`` ("N consecutive rejected readings", "range timeout: no
        accepted range for X s (...)", "non-finite command"); "" for the others.
    docking_radius : float
        [m], the radius of the criterion: d_eps when d_eps > 0, else the scenario's
        ``metrics_radius``.
    period : float
        T [s].
    meta : dict
        How the batch was run (scenario, seed, world_offset, steps, backend, ...).
    """

    final_relative_position: NDArray[np.float64]
    final_estimate: NDArray[np.float64]
    docked: NDArray[np.bool_]
    docking_time: NDArray[np.float64]
    final_distance: NDArray[np.float64]
    final_error: NDArray[np.float64]
    initial_distance: NDArray[np.float64]
    time_ratio: NDArray[np.float64]
    steps_run: NDArray[np.int64]
    status: NDArray[np.int64]
    max_command: NDArray[np.float64]
    rejections: NDArray[np.int64]
    t: NDArray[np.float64] | None = None
    relative_position: NDArray[np.float64] | None = None
    estimate: NDArray[np.float64] | None = None
    command: NDArray[np.float64] | None = None
    distance: NDArray[np.float64] | None = None
    rms_error_window: NDArray[np.float64] | None = None
    mean_distance_window: NDArray[np.float64] | None = None
    fault_reason: NDArray[np.str_] | None = None
    docking_radius: float = 0.5
    period: float = 0.1
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.docked.shape[0]
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and f.name != "t" and v.shape[0] != n:
                raise ValueError(f"BatchResult.{f.name} has {v.shape[0]} worlds, docked has {n}")

    @property
    def n_worlds(self) -> int:
        return int(self.docked.shape[0])

    @property
    def status_names(self) -> NDArray[np.str_]:
        """The final status of each world by name ("RUNNING", "DOCKED", ...)."""
        return np.array([_STATUS_NAMES[int(c)] for c in self.status])

    @property
    def success_rate(self) -> float:
        """Fraction of worlds docked."""
        return float(np.mean(self.docked)) if self.n_worlds else math.nan

    def median(self, name: str) -> FiniteMedian:
        """The median of a per-world column over the worlds where it is finite, and the count of
        worlds skipped (``np.median`` would give nan as soon as one world is undefined).

        Parameters
        ----------
        name : str
            One of docking_time, time_ratio, final_distance, final_error, initial_distance,
            max_command, rms_error_window, mean_distance_window.
        """
        if name not in _MEDIAN_COLUMNS:
            raise ValueError(f"median of {name!r}: expected one of {', '.join(_MEDIAN_COLUMNS)}")
        col = getattr(self, name)
        if col is None:
            raise ValueError(f"{name} was not computed (pass window=... to simulate_batch)")
        values = np.asarray(col, dtype=float)
        ok = np.isfinite(values)
        used = int(np.count_nonzero(ok))
        value = float(np.median(values[ok])) if used else math.nan
        return FiniteMedian(value, used, int(values.size - used))

    def summary(self) -> dict[str, Any]:
        """Worlds, docked, success rate, the docking rule, and the medians of :meth:`median`
        (docking_time, time_ratio, final_distance, final_error) as ``{"median", "used", "skipped"}``."""
        out: dict[str, Any] = {
            "worlds": self.n_worlds,
            "docked": int(np.count_nonzero(self.docked)),
            "success_rate": self.success_rate,
            "docking_rule": self.meta.get("docking_rule"),
        }
        for name in ("docking_time", "time_ratio", "final_distance", "final_error"):
            m = self.median(name)
            out[name] = {"median": m.value, "used": m.used, "skipped": m.skipped}
        return out

    def columns(self) -> dict[str, NDArray[Any]]:
        """One row per world, units in the names: ``world``, ``initial_distance_m``,
        ``docked``, ``docking_time_s``, ``time_ratio``, ``final_distance_m``,
        ``final_error_m``, ``max_command_mps``, ``rejections``, ``steps_run``, ``status`` (by
        name), the final q and q_hat per axis (``q_x_m``, ``qhat_x_m``, ...), and the final-window
        figures when accumulated (``rms_error_window_m``, ``mean_distance_window_m``), and
        ``fault_reason`` from the per-world kernel. Missing
        values are nan (a world that did not dock has no docking time)."""
        offset = int(self.meta.get("world_offset", 0))
        cols: dict[str, NDArray[Any]] = {
            "world": np.arange(offset, offset + self.n_worlds),
            "initial_distance_m": self.initial_distance,
            "docked": self.docked,
            "docking_time_s": self.docking_time,
            "time_ratio": self.time_ratio,
            "final_distance_m": self.final_distance,
            "final_error_m": self.final_error,
            "max_command_mps": self.max_command,
            "rejections": self.rejections,
            "steps_run": self.steps_run,
            "status": self.status_names,
        }
        for name, arr in (("q", self.final_relative_position), ("qhat", self.final_estimate)):
            for i in range(arr.shape[1]):
                cols[f"{name}_{'xyz'[i]}_m"] = arr[:, i]
        optional = {"rms_error_window_m": self.rms_error_window, "mean_distance_window_m": self.mean_distance_window,
                    "fault_reason": self.fault_reason}
        return cols | {key: value for key, value in optional.items() if value is not None}

    def to_dataframe(self) -> Any:
        """:meth:`columns` as a pandas DataFrame, one row per world (needs the ``data`` extra)."""
        return dataframe(self.columns(), "BatchResult")

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers (JSON-ready); trajectories included when recorded."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = jsonable(v)  # JSON has no nan: None
        return out


def concatenate(results: Sequence[BatchResult]) -> BatchResult:
    """Join chunks of worlds (in order) into one result, e.g. calls with increasing ``world_offset``."""
    if not results:
        raise ValueError("concatenate needs at least one BatchResult")
    first = results[0]
    kw: dict[str, Any] = {}
    for f in fields(BatchResult):
        v = getattr(first, f.name)
        if f.name == "t" or not isinstance(v, np.ndarray):
            kw[f.name] = v
            continue
        parts = [getattr(r, f.name) for r in results]
        if any(p is None for p in parts):
            raise ValueError(f"cannot concatenate: {f.name} is recorded in some chunks only")
        kw[f.name] = np.concatenate(parts, axis=0)
    for name in ("relative_position", "estimate", "command", "distance"):
        if (getattr(first, name) is None) != all(getattr(r, name) is None for r in results):
            raise ValueError(f"cannot concatenate: {name} is recorded in some chunks only")
    meta = dict(first.meta)
    meta["chunks"] = len(results)
    kw["meta"] = meta
    return BatchResult(**kw)



def _norms(x: np.ndarray) -> np.ndarray:
    """Row norms of a (B, m) array as ``row_norms`` gives them (no overflow: inf where a row holds
    inf, nan where nan), by ``np.hypot`` over the columns: one pass instead of four, which was a tenth
    of a 100,000-world call on two threads."""
    if x.ndim != 2 or x.shape[1] == 0:
        return row_norms(x)
    out = np.abs(x[:, 0])
    for j in range(1, x.shape[1]):
        out = np.hypot(out, x[:, j])
    return out


def assemble(prob: Problem, raw: dict[str, Any], meta: dict[str, Any]) -> BatchResult:
    """The kernels' raw outputs as a :class:`BatchResult`."""
    T = prob.period
    steps = raw["steps"]
    q = raw["q"]
    qhat = raw["qhat"]
    if prob.dock_on_status or prob.stop_when_docked:
        # d_eps > 0: the step the navigator declared DOCKED (whether or not the world stopped
        # there); d_eps = 0 and stopping: the first entry, where the run ends
        docked = raw["first"] >= 0
        t_dock = np.where(docked, raw["first"] * T, np.nan)
    else:  # d_eps = 0, whole run: the distance settles below the radius to the end
        la = raw["last_above"]
        t_dock = np.where(la < 0, 0.0, np.where(la + 1 <= steps, (la + 1) * T, np.nan))
        docked = np.isfinite(t_dock)
    d0 = raw["d0"]
    radius = criterion_radius(prob.d_eps, prob.radius)
    bound = np.maximum(d0 - radius, 0.0) / prob.umax
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where((bound > 0) & np.isfinite(t_dock), t_dock / np.where(bound > 0, bound, 1.0), np.nan)
    kw: dict[str, Any] = {}
    if prob.window_start <= prob.steps:
        with np.errstate(divide="ignore", invalid="ignore"):
            cnt = np.where(raw["wcn"] > 0, raw["wcn"], np.nan)
            kw["rms_error_window"] = np.sqrt(raw["wse"] / cnt)
            kw["mean_distance_window"] = raw["wsd"] / cnt
    if "fault_reason" in raw:
        kw["fault_reason"] = raw["fault_reason"]
    if prob.record:
        n_rec = prob.steps // prob.decimate + 1
        kw |= {
            "t": np.arange(n_rec) * (prob.decimate * T),
            "relative_position": raw["rec_q"],
            "estimate": raw["rec_qhat"],
            "command": raw["rec_cmd"],
            "distance": raw["rec_d"],
        }
    return BatchResult(
        final_relative_position=q,
        final_estimate=qhat,
        docked=docked,
        docking_time=t_dock,
        final_distance=_norms(q),
        final_error=_norms(qhat - q),
        initial_distance=d0,
        time_ratio=ratio,
        steps_run=steps,
        status=raw["status"],
        max_command=raw["umax"],
        rejections=raw["rej"],
        docking_radius=radius,
        period=T,
        meta=meta,
        **kw,
    )
