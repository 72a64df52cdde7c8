"""Offline robust batch least squares: the landmark position and the range bias from all ranges.

The yardstick a recursive estimator is measured against on real data. Given the whole
odometry trajectory p_k (relative to the first position) and every range r_k of one anchor,
find the landmark p* and a constant range bias b that minimise

    sum_k rho( (r_k - ||p_k - p*|| - b) / s )

with rho the Huber loss and s a robust scale (1.4826 x the median absolute residual),
by iteratively reweighted Gauss-Newton; residuals beyond ``outlier_threshold`` s get weight
0 (a gross UWB outlier, hundreds of metres off, then has no influence at all). Ranges that
are not finite or not positive are outliers from the start.

Starting point: the linear model r_k^2 = ||p_k||^2 - 2 p_k' p* + c (c = ||p*||^2, bias
ignored), solved by iteratively reweighted L1 regression, which tolerates gross outliers in
r without an initial guess. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from .replay import BATCH_FIT_NAME, ReplayInputs, ReplayResult, result_from_estimates

__all__ = ["BatchFit", "fit_landmark", "replay_batch_fit"]

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, eq=False)
class BatchFit:
    """Result of :func:`fit_landmark`.

    Attributes
    ----------
    landmark : ndarray, shape (m,)
        p*, in the frame of the positions given [m].
    bias : float
        b, the constant range offset r - ||p - p*|| [m] (0 when not estimated).
    scale : float
        Robust standard deviation of the inlier residuals [m].
    weights : ndarray, shape (n,)
        Final IRLS weight of each range (0 for an outlier).
    residuals : ndarray, shape (n,)
        r_k - ||p_k - p*|| - b [m] (nan for an invalid range).
    iterations : int
    converged : bool
        The last Gauss-Newton step was below the tolerance.
    """

    landmark: NDArray[np.float64]
    bias: float
    scale: float
    weights: NDArray[np.float64]
    residuals: NDArray[np.float64]
    iterations: int
    converged: bool

    @property
    def inliers(self) -> NDArray[np.bool_]:
        return self.weights > 0

    @property
    def n_outliers(self) -> int:
        return int(np.count_nonzero(self.weights == 0))

    def to_dict(self) -> dict[str, Any]:
        return {
            "landmark_m": self.landmark.tolist(),
            "bias_m": self.bias,
            "scale_m": self.scale,
            "outliers": self.n_outliers,
            "iterations": self.iterations,
            "converged": self.converged,
        }


def _robust_scale(res: NDArray[np.float64], floor: float) -> float:
    med = float(np.median(res))
    return max(_MAD_TO_SIGMA * float(np.median(np.abs(res - med))), floor)


def _linear_start(p: NDArray[np.float64], r: NDArray[np.float64], iterations: int = 30) -> NDArray[np.float64]:
    """p* from r^2 = ||p||^2 - 2 p'p* + c by IRLS-L1 (robust to gross range outliers)."""
    A = np.column_stack([-2.0 * p, np.ones(p.shape[0])])
    y = r * r - np.sum(p * p, axis=1)
    w = np.ones(p.shape[0])
    x = np.zeros(A.shape[1])
    for _ in range(iterations):
        sw = np.sqrt(w)
        x, *_ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
        res = np.abs(A @ x - y)
        w = 1.0 / np.maximum(res, 1e-6 * max(float(np.median(res)), 1e-12))
    return x[:-1]


def fit_landmark(
    positions: ArrayLike,
    ranges: ArrayLike,
    *,
    estimate_bias: bool = True,
    huber: float = 1.345,
    outlier_threshold: float = 4.0,
    scale_floor: float = 0.01,
    max_iterations: int = 100,
    tolerance: float = 1e-7,
    initial_landmark: ArrayLike | None = None,
) -> BatchFit:
    """Robust batch fit of the landmark position p* and range bias b.

    Parameters
    ----------
    positions : array_like, shape (n, m)
        Vehicle positions at the ranges [m] (from odometry: relative to any fixed origin).
    ranges : array_like, shape (n,)
        The ranges as measured [m]; NaN, inf and values <= 0 are treated as outliers.
    estimate_bias : bool
        Fit b (default) or hold it at 0.
    huber : float
        Huber threshold in units of the robust scale (1.345: 95 % efficiency for Gaussian noise).
    outlier_threshold : float
        Residuals beyond this many robust scales get weight 0.
    scale_floor : float
        Smallest robust scale [m] (ranges quantised at 1 cm can make the MAD 0).
    max_iterations : int
    tolerance : float
        Stop when the Gauss-Newton step is shorter than this [m].
    initial_landmark : array_like, shape (m,), optional
        Start here instead of the linear robust start.

    Returns
    -------
    BatchFit

    Raises
    ------
    ParameterError
        Fewer valid ranges than unknowns + 1, or mismatched shapes.
    """
    p = np.asarray(positions, dtype=float)
    r = np.asarray(ranges, dtype=float).reshape(-1)
    if p.ndim != 2 or p.shape[0] != r.shape[0]:
        raise ParameterError(f"positions must have shape (n, m) with n = len(ranges) = {r.shape[0]}, got {p.shape}")
    n, m = p.shape
    valid = np.isfinite(r) & (r > 0) & np.all(np.isfinite(p), axis=1)
    unknowns = m + (1 if estimate_bias else 0)
    if int(valid.sum()) < unknowns + 1:
        raise ParameterError(
            f"a batch fit of {unknowns} unknowns needs at least {unknowns + 1} valid ranges, got {int(valid.sum())}"
        )
    pv, rv = p[valid], r[valid]
    if initial_landmark is not None:
        starts = [np.asarray(initial_landmark, dtype=float).reshape(m)]
    else:
        starts = _starts(pv, rv)
    solutions = [
        _gauss_newton(pv, rv, x0, estimate_bias, huber, outlier_threshold, scale_floor, max_iterations, tolerance)
        for x0 in starts
    ]
    # Compare the candidates on one loss with one scale (the smallest any of them reached).
    s_ref = min(sol.scale for sol in solutions)
    best = min(solutions, key=lambda sol: _truncated_huber(sol.residuals / s_ref, huber, outlier_threshold))
    weights = np.zeros(n)
    weights[valid] = best.weights
    residuals = np.full(n, math.nan)
    residuals[valid] = best.residuals
    return BatchFit(
        landmark=best.landmark, bias=best.bias, scale=best.scale, weights=weights, residuals=residuals,
        iterations=best.iterations, converged=best.converged,
    )


@dataclass(frozen=True)
class _Solution:
    landmark: NDArray[np.float64]
    bias: float
    scale: float
    weights: NDArray[np.float64]
    residuals: NDArray[np.float64]
    iterations: int
    converged: bool


def _starts(p: NDArray[np.float64], r: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The robust linear start and, for a nearly flat trajectory, its mirror image.

    Ranges from a trajectory confined to a plane cannot tell a landmark from its reflection in
    that plane, and the linear start's out-of-plane coordinate is then ill-determined; both
    sides of the plane (and the plane itself) are tried and the best fit kept.
    """
    x = _linear_start(p, r)
    out = [x]
    if p.shape[1] >= 3:
        centre = p.mean(axis=0)
        _, sv, vt = np.linalg.svd(p - centre, full_matrices=False)
        normal = vt[-1]
        offset = float((x - centre) @ normal)
        if not np.all(np.isfinite(x)) or sv[-1] < 0.25 * sv[0]:
            # A start exactly in the plane is a stationary point of the cost (by symmetry),
            # so the in-plane candidates start a little off it, on either side.
            lift = 0.05 * float(np.sqrt(np.mean(np.sum((p - centre) ** 2, axis=1))))
            out.append(x - 2.0 * offset * normal)
            out.append(x - offset * normal + lift * normal)
            out.append(x - offset * normal - lift * normal)
    return [v for v in out if np.all(np.isfinite(v))] or [p.mean(axis=0)]


def _truncated_huber(a: NDArray[np.float64], huber: float, threshold: float) -> float:
    """sum rho(a): a^2 / 2 inside huber, linear beyond, constant beyond threshold (outliers)."""
    a = np.minimum(np.abs(a), threshold)
    rho = np.where(a <= huber, 0.5 * a * a, huber * (a - 0.5 * huber))
    return float(np.sum(rho))


def _irls_weights(res: NDArray[np.float64], huber: float, threshold: float, floor: float) -> tuple[
    NDArray[np.float64], float
]:
    s = _robust_scale(res, floor)
    a = np.abs(res) / s
    w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
    w[a > threshold] = 0.0
    return w, s


def _gauss_newton(
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    x0: NDArray[np.float64],
    estimate_bias: bool,
    huber: float,
    threshold: float,
    floor: float,
    max_iterations: int,
    tolerance: float,
) -> _Solution:
    m = p.shape[1]
    x = x0.astype(float).copy()
    b = float(np.median(r - np.linalg.norm(p - x, axis=1))) if estimate_bias else 0.0

    def residual(xx: NDArray[np.float64], bb: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        diff = p - xx
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        return r - dist - bb, diff / dist[:, None]

    converged = False
    it = 0
    res, J = residual(x, b)
    for it in range(1, max_iterations + 1):  # noqa: B007 - the count is reported
        # The scale comes from all residuals (the MAD ignores a minority of outliers by itself).
        w, _ = _irls_weights(res, huber, threshold, floor)
        # d res / d p* = (p - p*) / ||p - p*||, d res / d b = -1
        Jf = np.column_stack([J, -np.ones(p.shape[0])]) if estimate_bias else J
        H = (Jf * w[:, None]).T @ Jf
        g = (Jf * w[:, None]).T @ res
        damping = 1e-9 * max(float(np.trace(H)), 1e-12)
        step = -np.linalg.solve(H + damping * np.eye(H.shape[0]), g)
        cost = float(w @ res**2)
        # Halve the step until the weighted cost (weights held) decreases: Gauss-Newton on a
        # range model can overshoot when the start is far.
        for _ in range(20):
            xn = x + step[:m]
            bn = b + float(step[m]) if estimate_bias else b
            res_n, J_n = residual(xn, bn)
            if float(w @ res_n**2) <= cost:
                break
            step = 0.5 * step
        x, b, res, J = xn, bn, res_n, J_n
        if float(np.linalg.norm(step)) < tolerance:
            converged = True
            break
    w, s = _irls_weights(res, huber, threshold, floor)
    return _Solution(
        landmark=x, bias=float(b), scale=float(s), weights=w, residuals=res, iterations=it, converged=converged,
    )


def replay_batch_fit(inputs: ReplayInputs, **options: Any) -> ReplayResult:
    """The batch fit scored as a replay: q_hat_k = p_odo_k - p*_fit for every k.

    Uses only what an estimator may see (the ranges and the odometry trajectory relative to
    the first range, noise included); ``options`` go to :func:`fit_landmark`. The result's
    ``rejections`` are the ranges the fit gave zero weight; ``info`` holds the bias.
    """
    fit = fit_landmark(inputs.odometry_position, inputs.range, **options)
    estimate = inputs.odometry_position - fit.landmark
    info = {"bias_m": fit.bias, "scale_m": fit.scale, "iterations": fit.iterations, "converged": fit.converged}
    return result_from_estimates(inputs, estimate, fit.inliers, estimator=BATCH_FIT_NAME, params=None, info=info)
