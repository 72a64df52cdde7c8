"""The result of one simulated world, and the metrics the paper's claims are checked with."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._numeric import row_norms
from .._outputs import write_file
from .._tables import dataframe, write_numeric_csv
from ..navigator import NavigatorStatus

__all__ = ["Trajectory", "Metrics", "settle_time", "docking_rule", "criterion_radius", "STATUS_CODES"]

#: Integer codes of the per-step status array (stable: files store them).
STATUS_CODES: dict[NavigatorStatus, int] = {
    NavigatorStatus.WAITING: 0,
    NavigatorStatus.RUNNING: 1,
    NavigatorStatus.DOCKED: 2,
    NavigatorStatus.FAULT: 3,
}
_STATUS_BY_CODE = {v: k for k, v in STATUS_CODES.items()}


def criterion_radius(terminal_distance: float, docking_radius: float) -> float:
    """The radius of the docking criterion [m]: d_eps when d_eps > 0, else the docking radius.

    It is also the radius of the speed-limit bound (d_0 - radius) / U of the time ratio.
    """
    return float(terminal_distance) if terminal_distance > 0 else float(docking_radius)


def docking_rule(terminal_distance: float, docking_radius: float, stop_when_docked: bool = False) -> str:
    """The one definition of "docked" every engine uses, as a sentence (``meta["docking_rule"]``).

    * d_eps > 0: the navigator declared DOCKED (its measured range fell below d_eps; it then
      hovers); the docking time is the time of that declaration.
    * d_eps = 0 (the paper's asymptotic scheme; the navigator never stops): the true distance
      settles below the docking radius and stays there to the end of the run; the docking time
      is the first time after which it stays below.

    A batch run with ``stop_when_docked=True`` and d_eps = 0 ends each world at its first
    entry into the radius, so there the end of the run is that entry (said in the sentence).

    See docs/user-guide.md, "What docked means".
    """
    if terminal_distance > 0:
        return f"navigator DOCKED: measured range < d_eps = {float(terminal_distance):g} m (then hovers)"
    if stop_when_docked:
        return f"true distance below {float(docking_radius):g} m; the run stops at its first entry (d_eps = 0)"
    return f"true distance settles below {float(docking_radius):g} m to the end of the run (d_eps = 0)"


def settle_time(t: NDArray[np.float64], values: NDArray[np.float64], threshold: float) -> float:
    """First time after which ``values`` stays below ``threshold`` to the end; nan if it never does."""
    above = np.flatnonzero(~(values < threshold))
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    return float(t[last + 1]) if last + 1 < t.size else math.nan


@dataclass(frozen=True)
class Metrics:
    """Scalar summary of a trajectory. Times in s, distances in m; nan where not reached.

    Attributes
    ----------
    docked : bool
        The one definition of :func:`docking_rule`: with d_eps > 0 the navigator declared
        DOCKED (measured range < d_eps); with d_eps = 0 the true distance is below
        ``docking_radius`` at the end and stays there from ``docking_time`` on.
    docking_time : float
        d_eps > 0: the time the navigator declared DOCKED; d_eps = 0: the first time after
        which the true distance stays below ``docking_radius`` [s]. nan when not docked.
    localization_time : float
        First time after which ||q_tilde|| stays below ``localization_threshold`` [s].
    path_length : float
        Length of the UAV's path [m].
    final_distance, final_error : float
        True distance and ||q_tilde|| at the last step [m].
    initial_distance : float
    time_bound : float
        (d_0 - docking_radius) / U (``docking_radius`` the criterion's: d_eps when > 0),
        the fastest any controller within the speed limit could get there [s].
    time_ratio : float
        docking_time / time_bound (>= 1; 1 is a straight line at full speed).
    mean_distance_window, rms_error_window : float
        Mean true distance and RMS ||q_tilde|| over the last ``window`` seconds.
    rejections : int
        Readings the navigator rejected.
    status : str
        Final navigator status (its name).
    docking_radius : float
        The radius of the criterion [m]: d_eps when d_eps > 0, else the docking radius.
    docking_rule : str
        The criterion in words (:func:`docking_rule`).
    """

    docked: bool
    docking_time: float
    localization_time: float
    path_length: float
    final_distance: float
    final_error: float
    initial_distance: float
    time_bound: float
    time_ratio: float
    mean_distance_window: float
    rms_error_window: float
    rejections: int
    status: str
    docking_radius: float
    localization_threshold: float
    window: float
    docking_rule: str = ""
    #: d_eps of the run [m]; > 0 means "docked" is the navigator's DOCKED (see docking_rule).
    terminal_distance: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One simulated run. Arrays have the time axis first: row k is step k (t = k T).

    Attributes
    ----------
    t : (n+1,) [s]
    uav_position, landmark_position : (n+1, w) [m], w the world's dimension
    relative_position : (n+1, m)  q_k = p_k - p*_k (planar part when planar) [m]
    estimate : (n+1, m)  q_hat_k [m]
    error : (n+1, m)  q_tilde_k = q_hat_k - q_k [m]
    command : (n+1, m)  u_bar_k commanded at step k [m/s]
    distance : (n+1,)  true (planar) distance ||q_k|| [m]
    measured_distance : (n+1,)  what the navigator was given [m] (nan for a dropout)
    measured_displacement : (n+1, m)  phi_{k-1} given at step k (row 0 zero) [m]
    lyapunov : (n+1,)  V_k = q_tilde' Gamma^-1 q_tilde of (12)
    status : (n+1,) int  navigator status after step k (see ``STATUS_CODES``)
    accepted : (n+1,) bool  whether step k's reading was accepted
    """

    t: NDArray[np.float64]
    uav_position: NDArray[np.float64]
    landmark_position: NDArray[np.float64]
    relative_position: NDArray[np.float64]
    estimate: NDArray[np.float64]
    error: NDArray[np.float64]
    command: NDArray[np.float64]
    distance: NDArray[np.float64]
    measured_distance: NDArray[np.float64]
    measured_displacement: NDArray[np.float64]
    lyapunov: NDArray[np.float64]
    status: NDArray[np.int64]
    accepted: NDArray[np.bool_]
    max_speed: float = 1.0
    terminal_distance: float = 0.0
    docking_radius: float = 0.5
    localization_threshold: float = 0.5
    name: str = "custom"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and v.shape[0] != n:
                raise ValueError(f"Trajectory.{f.name} has {v.shape[0]} rows, t has {n}")

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0] - 1)

    @property
    def final_status(self) -> NavigatorStatus:
        return _STATUS_BY_CODE[int(self.status[-1])]

    @property
    def rejections(self) -> int:
        return int(np.count_nonzero(~self.accepted))

    @property
    def lyapunov_change(self) -> NDArray[np.float64]:
        """Delta V_k = V_k - V_{k-1} of (12); row 0 is 0."""
        return np.concatenate([[0.0], np.diff(self.lyapunov)])

    def metrics(
        self,
        docking_radius: float | None = None,
        localization_threshold: float | None = None,
        window: float = 100.0,
    ) -> Metrics:
        """Docking and localization times, path length, final values, the time-bound ratio.

        Parameters
        ----------
        docking_radius : float, optional
            [m]; default the scenario's (the terminal distance, or 0.5 m). The radius of the
            d_eps = 0 rule; with d_eps > 0 the criterion is the navigator's DOCKED and its
            radius d_eps (:func:`docking_rule`).
        localization_threshold : float, optional
            [m]; default the scenario's (0.5 m).
        window : float
            Length of the final window for the mean distance and RMS error [s].
        """
        r = self.docking_radius if docking_radius is None else float(docking_radius)
        thr = self.localization_threshold if localization_threshold is None else float(localization_threshold)
        err = row_norms(self.error)
        d_eps = float(self.terminal_distance)
        if d_eps > 0:  # the navigator's own criterion: the step it declared DOCKED
            k = np.flatnonzero(self.status == STATUS_CODES[NavigatorStatus.DOCKED])
            t_dock = float(self.t[k[0]]) if k.size else math.nan
        else:
            t_dock = settle_time(self.t, self.distance, r)
        t_loc = settle_time(self.t, err, thr)
        d0 = float(self.distance[0])
        radius = criterion_radius(d_eps, r)
        bound = max(d0 - radius, 0.0) / self.max_speed
        ratio = t_dock / bound if bound > 0 and math.isfinite(t_dock) else math.nan
        tail = self.t >= self.t[-1] - window
        return Metrics(
            docked=bool(math.isfinite(t_dock)),
            docking_time=t_dock,
            localization_time=t_loc,
            path_length=float(np.sum(np.linalg.norm(np.diff(self.uav_position, axis=0), axis=1))),
            final_distance=float(self.distance[-1]),
            final_error=float(err[-1]),
            initial_distance=d0,
            time_bound=bound,
            time_ratio=ratio,
            mean_distance_window=float(np.mean(self.distance[tail])),
            rms_error_window=_rms(err[tail]),
            rejections=self.rejections,
            status=self.final_status.name,
            docking_radius=radius,
            localization_threshold=thr,
            window=float(window),
            docking_rule=docking_rule(d_eps, r),
            terminal_distance=d_eps,
        )

    # -- tables and files -------------------------------------------------------------------
    def columns(self) -> dict[str, NDArray[Any]]:
        """Flat named columns with units in the names (the CSV and DataFrame layout)."""
        axes = "xyz"
        cols: dict[str, NDArray[Any]] = {"t_s": self.t}
        m = self.estimate.shape[1]
        w = self.uav_position.shape[1]
        cols["measured_distance_m"] = self.measured_distance
        for i in range(m):
            cols[f"measured_d{axes[i]}_m"] = self.measured_displacement[:, i]
        for i in range(w):
            cols[f"uav_{axes[i]}_m"] = self.uav_position[:, i]
        for i in range(w):
            cols[f"landmark_{axes[i]}_m"] = self.landmark_position[:, i]
        for name, arr in (("q", self.relative_position), ("qhat", self.estimate), ("qtilde", self.error)):
            for i in range(m):
                cols[f"{name}_{axes[i]}_m"] = arr[:, i]
        for i in range(m):
            cols[f"u_{axes[i]}_mps"] = self.command[:, i]
        cols["distance_m"] = self.distance
        cols["lyapunov"] = self.lyapunov
        cols["status"] = self.status
        cols["accepted"] = self.accepted.astype(np.int64)
        return cols

    def to_dataframe(self) -> Any:
        """The columns as a pandas DataFrame (needs the ``data`` extra)."""
        return dataframe(self.columns(), "Trajectory")

    def to_csv(self, path: str | Path) -> Path:
        """Write the columns as CSV with a header naming each column and its unit."""
        return write_numeric_csv(path, self.columns())

    def save(self, path: str | Path) -> Path:
        """Save to ``.npz`` (every array and the metadata); ``.csv`` writes :meth:`to_csv`."""
        path = Path(path)
        if path.suffix == ".csv":
            return self.to_csv(path)
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)}
        scalars = {
            f.name: getattr(self, f.name) for f in fields(self) if not isinstance(getattr(self, f.name), np.ndarray)
        }
        meta = np.array(json.dumps(scalars, default=_json_default))
        target = path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")
        return write_file(target, lambda tmp: np.savez_compressed(tmp, __meta__=meta, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save` (``.npz``)."""
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["__meta__"]))
            arrays = {k: data[k] for k in data.files if k != "__meta__"}
        return cls(**arrays, **meta)


def _rms(x: NDArray[np.float64]) -> float:
    with np.errstate(over="ignore"):  # a diverged run's error squares to inf: that is its RMS
        return float(np.sqrt(np.mean(x**2)))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"cannot store {type(obj).__name__} in trajectory metadata")
