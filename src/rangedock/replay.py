"""Open-loop replay of a recorded range log through the navigator's estimator (docs/replay.md).

Open loop: the vehicle flew the logged trajectory, not our controller's commands. Every
range of one anchor is fed, in time order, through :meth:`DockingNavigator.step` with the
displacement since the previous range of that anchor; the commands are ignored. Going
through the navigator (rather than calling the estimator's ``update`` directly) replays
exactly what would run on board: the rejection of negative / non-finite ranges, the
accumulation of the displacement across a rejected range, and the estimator's own gating
all apply, and their count is the replay's ``rejections``.

Where the log has ground truth, the landmark estimate p_k - q_hat_k (p_k the true vehicle
position) is compared with the true landmark position p*_k: the error
e_k = ||p_k - q_hat_k - p*_k|| [m].

The offline robust batch fit (:func:`~rangedock.estimators.lsq.fit_landmark`) is scored the
same way by :func:`replay_batch_fit` (``estimator="batch-fit"``): the yardstick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _validate as check
from . import excitation as _excitation
from ._jsonutil import jsonable
from ._tables import dataframe, write_numeric_csv
from .errors import LogError, ParameterError
from .estimators import Estimator, make_estimator
from .estimators.lsq import fit_landmark
from .gate import RangeGate
from .io.logs import RangeLog
from .io.readers import read_range_log
from .navigator import DockingNavigator
from .params import DockingParams

__all__ = [
    "ReplayInputs",
    "ReplayResult",
    "ReplaySummary",
    "prepare_replay",
    "replay",
    "replay_batch_fit",
    "result_from_estimates",
    "replay_params",
    "DIVERGENCE_THRESHOLD_M",
    "BATCH_FIT_NAME",
]

#: A replay has diverged when its final landmark error exceeds this [m] (or is not finite).
DIVERGENCE_THRESHOLD_M = 10.0

#: The estimator name that selects the offline robust batch fit (the yardstick).
BATCH_FIT_NAME = "batch-fit"

#: Default estimator gain of the replay (the paper's alpha = 10), reduced where (9) needs it.
_DEFAULT_GAIN = 10.0


@dataclass(frozen=True, eq=False)
class ReplayInputs:
    """What an estimator is allowed to see of one anchor's ranges, plus the scoring truth.

    Attributes
    ----------
    t : ndarray, shape (n,)  [s]
    range : ndarray, shape (n,)  the ranges as logged [m]
    displacement : ndarray, shape (n, m)
        Odometry between consecutive ranges (row 0 zero), with the modelled noise added [m].
    odometry_position : ndarray, shape (n, m)
        Cumulative sum of ``displacement``: the trajectory as the odometry knows it, relative
        to the first range [m].
    true_position : ndarray, shape (n, m), or None
        Ground-truth vehicle position (scoring only) [m].
    true_landmark : ndarray, shape (n, m), or None
        Ground-truth landmark position (scoring only) [m].
    anchor : int or None
    odometry_noise : float
        sigma of the N(0, sigma^2) noise added per axis to each displacement [m].
    source : str
    """

    t: NDArray[np.float64]
    range: NDArray[np.float64]
    displacement: NDArray[np.float64]
    odometry_position: NDArray[np.float64]
    true_position: NDArray[np.float64] | None
    true_landmark: NDArray[np.float64] | None
    anchor: int | None
    odometry_noise: float
    source: str = ""

    @property
    def dimension(self) -> int:
        return int(self.displacement.shape[1])

    @property
    def has_ground_truth(self) -> bool:
        return self.true_position is not None and self.true_landmark is not None


def prepare_replay(
    log: RangeLog | str | Path,
    *,
    anchor: int | None = None,
    tag: int | None = None,
    odometry_noise: float = 0.0,
    seed: int | np.random.Generator | None = None,
) -> ReplayInputs:
    """Select one anchor's ranges and build the displacements an estimator is given.

    The displacement between consecutive ranges of the anchor is the difference of the
    logged positions (or the sum of the logged displacements), plus N(0, sigma^2) per axis
    from ``np.random.default_rng(seed)`` when ``odometry_noise = sigma > 0``: the noise is per
    range interval, so it accumulates into a random-walk drift of the odometry position.

    Raises
    ------
    LogError
        If the log holds several anchors (or tags) and none was chosen; if the chosen one is
        not in the log.
    ParameterError
        If ``odometry_noise`` is negative or not finite.
    """
    if not isinstance(log, RangeLog):
        log = read_range_log(log)  # a CSV log, a bag or a ULog, by its path
    sigma = float(odometry_noise)
    if not math.isfinite(sigma) or sigma < 0.0:
        raise ParameterError(f"odometry_noise must be a finite sigma >= 0 [m], got {odometry_noise!r}")
    for name, value, known in (("anchor", anchor, log.anchors), ("tag", tag, log.tags)):
        if value is None and len(known) > 1:
            raise LogError(
                f"{log.source or 'log'}: the log holds {name}s {', '.join(map(str, known))}; "
                f"choose the one to treat as the landmark with {name}= (--{name} on the command line)"
            )
    sel = log.select(anchor=anchor, tag=tag)
    m = sel.dimension
    disp = sel.displacements()
    if sigma > 0.0 and sel.n_rows > 1:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(
            None if seed is None else check.seed(seed)
        )
        disp = disp.copy()
        disp[1:] += rng.normal(0.0, sigma, size=(sel.n_rows - 1, m))
    chosen = anchor if anchor is not None else (sel.anchors[0] if len(sel.anchors) == 1 else None)
    return ReplayInputs(
        t=sel.t,
        range=sel.range,
        displacement=disp,
        odometry_position=np.cumsum(disp, axis=0),
        true_position=None if sel.true_position is None else sel.true_position[:, :m].copy(),
        true_landmark=None if sel.landmark_position is None else sel.landmark_position[:, :m].copy(),
        anchor=None if chosen is None else int(chosen),
        odometry_noise=sigma,
        source=sel.source,
    )


def replay_params(inputs: ReplayInputs, *, estimator_gain: float = _DEFAULT_GAIN) -> DockingParams:
    """Default parameters for replaying a log whose sample times are uneven.

    The estimator (6) never reads a clock: time enters only through the displacement Phi
    between two ranges and through T U, the longest displacement one period can hold, which
    sets condition (9) lambda_max(Gamma) (T U)^2 < 2 and the gain scaling of
    :class:`~rangedock.estimators.PaperEstimator` (Gamma (T U)^2 / ||Phi||^2 when ||Phi|| > T U).
    So:

    * T = the median interval between consecutive ranges of the anchor [s];
    * U = the largest observed speed ||Phi_k|| / dt_k over intervals with dt_k > 0 [m/s]
      (at least 0.01 m/s), so a typical interval has ||Phi|| <= T U and a long gap (dt > T)
      gets a proportionally reduced gain;
    * Gamma = min(estimator_gain, 1 / (T U)^2) I: the paper's 10 unless (9) needs less (the
      cap keeps lambda_max (T U)^2 <= 1, half the bound);
    * beta = 0.5 / T and C = 0.25 / T satisfy (10); they shape only the (ignored) commands;
    * the excitation is ``planar(36)`` (m = 2) or ``spatial(96)`` (m = 3), also command-only;
    * terminal_distance = 0, so the navigator never stops estimating (no DOCKED state).

    Raises
    ------
    LogError
        If the anchor has fewer than two ranges at distinct times.
    """
    dt = np.diff(inputs.t)
    pos = dt[dt > 0]
    if pos.size == 0:
        raise LogError(
            f"{inputs.source or 'log'}: "
            + ("the log has" if inputs.anchor is None else f"anchor {inputs.anchor} has")
            + " fewer than two ranges at distinct times; a replay needs at least two"
        )
    T = float(np.median(pos))
    step = np.linalg.norm(inputs.displacement[1:], axis=1)
    speed = step[dt > 0] / pos
    U = max(float(np.max(speed[np.isfinite(speed)], initial=0.0)), 0.01)
    gain = min(float(estimator_gain), 1.0 / (T * U) ** 2)
    exc = _excitation.planar(36) if inputs.dimension == 2 else _excitation.spatial(96)
    return DockingParams(
        period=T,
        max_speed=U,
        estimator_gain=gain,
        control_gain=0.5 / T,
        excitation_gain=0.25 / T,
        excitation=exc,
        terminal_distance=0.0,
    )


@dataclass(frozen=True)
class ReplaySummary:
    """The numbers a replay is judged by (all errors in m, times in s; nan without ground truth).

    Attributes
    ----------
    estimator : str
    anchor : int or None
    n_ranges : int
    duration_s : float
    rejections : int
        Ranges the navigator or the estimator refused (for the batch fit: ranges given zero
        weight).
    median_error_second_half_m : float
        Median of e_k over the ranges with t_k >= (t_0 + t_end) / 2.
    rms_error_second_half_m : float
    final_error_m : float
        e at the last range.
    diverged : bool
        The final error is not finite or exceeds ``divergence_threshold_m``, or an estimate
        became non-finite. Without ground truth: the final estimate is not finite or
        | ||q_hat|| - d | exceeds the threshold at the last valid range.
    final_landmark_estimate, true_landmark : list of float or None  [m]
    odometry_noise_m : float
    divergence_threshold_m : float
    """

    estimator: str
    anchor: int | None
    n_ranges: int
    duration_s: float
    rejections: int
    median_error_second_half_m: float
    rms_error_second_half_m: float
    final_error_m: float
    diverged: bool
    final_landmark_estimate: list[float] | None
    true_landmark: list[float] | None
    odometry_noise_m: float
    divergence_threshold_m: float = DIVERGENCE_THRESHOLD_M
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (nan becomes None)."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            out[k] = jsonable(v)
        return out


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """One estimator replayed over one anchor's ranges. Time axis first.

    Attributes
    ----------
    t : ndarray, shape (n,)  [s]
    range : ndarray, shape (n,)  the ranges given [m]
    estimate : ndarray, shape (n, m)
        q_hat_k, vehicle minus landmark, after the range at t_k [m].
    position : ndarray, shape (n, m)
        The vehicle position the landmark estimate is expressed from: the true position when
        the log has it, else the odometry position [m].
    landmark_estimate : ndarray, shape (n, m)
        position_k - q_hat_k [m].
    true_landmark : ndarray, shape (n, m), or None  [m]
    error : ndarray, shape (n,)
        ||landmark_estimate_k - true_landmark_k|| [m] (nan without ground truth).
    accepted : ndarray of bool, shape (n,)
    estimator : str
    anchor : int or None
    params : DockingParams or None
        What the navigator ran with (None for the batch fit).
    odometry_noise : float  [m]
    source : str
    info : dict
        Anything else the estimator reports (the batch fit puts its bias here).
    """

    t: NDArray[np.float64]
    range: NDArray[np.float64]
    estimate: NDArray[np.float64]
    position: NDArray[np.float64]
    landmark_estimate: NDArray[np.float64]
    true_landmark: NDArray[np.float64] | None
    error: NDArray[np.float64]
    accepted: NDArray[np.bool_]
    estimator: str
    anchor: int | None
    params: DockingParams | None
    odometry_noise: float
    source: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def rejections(self) -> int:
        return int(np.count_nonzero(~self.accepted))

    @property
    def has_ground_truth(self) -> bool:
        return self.true_landmark is not None

    def summary(self, divergence_threshold: float = DIVERGENCE_THRESHOLD_M) -> ReplaySummary:
        """The scalar figures of merit (see :class:`ReplaySummary`)."""
        t = self.t
        second = t >= 0.5 * (t[0] + t[-1])
        finite_estimates = bool(np.all(np.isfinite(self.estimate)))
        if self.has_ground_truth:
            err = self.error[second]
            median = float(np.median(err))
            rms = float(np.sqrt(np.mean(err**2)))
            final = float(self.error[-1])
            diverged = (not finite_estimates) or not math.isfinite(final) or final > divergence_threshold
        else:
            median = rms = final = math.nan
            valid = np.flatnonzero(np.isfinite(self.range) & (self.range >= 0))
            if not finite_estimates or valid.size == 0:
                diverged = not finite_estimates
            else:
                j = int(valid[-1])
                mismatch = abs(float(np.linalg.norm(self.estimate[j])) - float(self.range[j]))
                diverged = mismatch > divergence_threshold
        lm = self.landmark_estimate[-1]
        return ReplaySummary(
            estimator=self.estimator,
            anchor=self.anchor,
            n_ranges=int(t.shape[0]),
            duration_s=float(t[-1] - t[0]),
            rejections=self.rejections,
            median_error_second_half_m=median,
            rms_error_second_half_m=rms,
            final_error_m=final,
            diverged=bool(diverged),
            final_landmark_estimate=[float(v) for v in lm] if np.all(np.isfinite(lm)) else None,
            true_landmark=None if self.true_landmark is None else [float(v) for v in self.true_landmark[-1]],
            odometry_noise_m=self.odometry_noise,
            divergence_threshold_m=float(divergence_threshold),
            source=self.source,
        )

    def columns(self) -> dict[str, NDArray[Any]]:
        """The time series as flat named columns with units in the names (the CSV layout).

        ``t_s``, ``range_m``, ``accepted`` (1 used, 0 refused), ``qhat_{x,y[,z]}_m`` (q_hat_k),
        ``position_{x,...}_m`` (the position the landmark estimate is expressed from),
        ``landmark_estimate_{x,...}_m``, with ground truth ``true_landmark_{x,...}_m``, and
        ``error_m`` (nan without ground truth).
        """
        axes = "xyz"
        cols: dict[str, NDArray[Any]] = {
            "t_s": self.t, "range_m": self.range, "accepted": self.accepted.astype(np.int64),
        }
        blocks = [("qhat", self.estimate), ("position", self.position), ("landmark_estimate", self.landmark_estimate)]
        if self.true_landmark is not None:
            blocks.append(("true_landmark", self.true_landmark))
        for name, arr in blocks:
            for i in range(arr.shape[1]):
                cols[f"{name}_{axes[i]}_m"] = arr[:, i]
        cols["error_m"] = self.error
        return cols

    def to_dataframe(self) -> Any:
        """:meth:`columns` as a pandas DataFrame (needs the ``data`` extra)."""
        return dataframe(self.columns(), "ReplayResult")

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV with a header (nan written as ``nan``)."""
        return write_numeric_csv(path, self.columns())

    def to_dict(self, *, arrays: bool = False) -> dict[str, Any]:
        """The summary (and with ``arrays=True`` the time series) as a JSON-ready dict."""
        out = self.summary().to_dict()
        out["params"] = None if self.params is None else self.params.to_dict()
        out["info"] = {k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool, list))}
        if arrays:
            out["t"] = self.t.tolist()
            out["error_m"] = jsonable(self.error)
            out["landmark_estimate_m"] = self.landmark_estimate.tolist()
            out["accepted"] = self.accepted.tolist()
        return out


def result_from_estimates(
    inputs: ReplayInputs,
    estimate: NDArray[np.float64],
    accepted: NDArray[np.bool_],
    *,
    estimator: str,
    params: DockingParams | None,
    info: dict[str, Any] | None = None,
) -> ReplayResult:
    """Score a sequence of estimates q_hat_k against the inputs' ground truth."""
    position = inputs.true_position if inputs.true_position is not None else inputs.odometry_position
    landmark = position - estimate
    if inputs.has_ground_truth:
        assert inputs.true_landmark is not None
        error = np.linalg.norm(landmark - inputs.true_landmark, axis=1)
    else:
        error = np.full(inputs.t.shape[0], math.nan)
    return ReplayResult(
        t=inputs.t,
        range=inputs.range,
        estimate=estimate,
        position=position,
        landmark_estimate=landmark,
        true_landmark=inputs.true_landmark,
        error=error,
        accepted=accepted,
        estimator=estimator,
        anchor=inputs.anchor,
        params=params,
        odometry_noise=inputs.odometry_noise,
        source=inputs.source,
        info=dict(info or {}),
    )


def replay(
    log: RangeLog | str | Path,
    *,
    estimator: str | Estimator | None = "paper",
    params: DockingParams | None = None,
    odometry_noise: float = 0.0,
    seed: int | np.random.Generator | None = None,
    anchor: int | None = None,
    tag: int | None = None,
    gate: RangeGate | None = None,
) -> ReplayResult:
    """Replay one anchor's ranges of ``log`` open loop through a navigator's estimator.

    Parameters
    ----------
    log : RangeLog or path
        A log of any kind :func:`~rangedock.io.read_range_log` reads (CSV, ROS bag, PX4 ULog), with
        its reader's defaults (read it first for a bag's other topics).
    estimator : str, Estimator or None
        A registered name (``rangedock.estimators.available()``: "paper", the faithful (6), by
        default; "recommended", "rls", "mig", "ekf", or one of ``register_estimator``), an
        :class:`Estimator` object (None: the paper's), or ``"batch-fit"`` for the offline robust
        least-squares fit :func:`rangedock.estimators.lsq.fit_landmark` (the yardstick, not an
        online estimator).
    params : DockingParams, optional
        Default :func:`replay_params` (T from the median sample interval, U from the largest
        observed speed, Gamma capped by (9)). Its dimension must match the log's odometry.
    odometry_noise : float
        sigma [m] of the N(0, sigma^2) noise added per axis to each displacement.
    seed : int or numpy.random.Generator, optional
        Source of that noise.
    anchor, tag : int, optional
        Which anchor is the landmark (required when the log holds several), which tag.
    gate : RangeGate, optional
        The navigator's physics gate (:mod:`rangedock.gate`), as a flight flies it. Default
        None: the estimator alone sees every finite, non-negative range (how the estimators are
        scored against each other, docs/realdata.md).

    Returns
    -------
    ReplayResult
    """
    inputs = prepare_replay(log, anchor=anchor, tag=tag, odometry_noise=odometry_noise, seed=seed)
    if estimator == BATCH_FIT_NAME:
        return replay_batch_fit(inputs)
    if params is None:
        params = replay_params(inputs)
    elif params.dimension != inputs.dimension:
        raise ParameterError(
            f"params are {params.dimension}D (excitation {params.excitation.kind}) but the log's odometry is "
            f"{inputs.dimension}D; use an excitation of dimension {inputs.dimension}"
        )
    try:
        est = make_estimator(estimator, params)
    except ParameterError as exc:
        raise ParameterError(f"{exc}; or {BATCH_FIT_NAME!r} (the offline batch fit)") from None
    # one replayed step spans the time between two ranges, however long: no step-length limit
    nav = DockingNavigator(params, estimator=est, max_rejections=max(inputs.t.shape[0], 1), max_displacement=math.inf,
                          gate=gate)
    n = inputs.t.shape[0]
    m = inputs.dimension
    q_hat = np.empty((n, m))
    accepted = np.empty(n, dtype=bool)
    nav.start(float(inputs.range[0]))
    q_hat[0] = nav.estimate
    accepted[0] = nav.last.accepted
    for k in range(1, n):
        nav.step(float(inputs.range[k]), inputs.displacement[k])
        q_hat[k] = nav.estimate
        accepted[k] = nav.last.accepted
    name = estimator if isinstance(estimator, str) else est.name
    return result_from_estimates(inputs, q_hat, accepted, estimator=name, params=params)


def replay_batch_fit(inputs: ReplayInputs, **options: Any) -> ReplayResult:
    """The batch fit scored as a replay: q_hat_k = p_odo_k - p*_fit for every k.

    Uses only what an estimator may see (the ranges and the odometry trajectory relative to
    the first range, noise included); ``options`` go to
    :func:`~rangedock.estimators.lsq.fit_landmark`. The result's ``rejections`` are the ranges
    the fit gave zero weight; ``info`` holds the bias.
    """
    fit = fit_landmark(inputs.odometry_position, inputs.range, **options)
    estimate = inputs.odometry_position - fit.landmark
    info = {"bias_m": fit.bias, "scale_m": fit.scale, "iterations": fit.iterations, "converged": fit.converged}
    return result_from_estimates(inputs, estimate, fit.inliers, estimator=BATCH_FIT_NAME, params=None, info=info)
