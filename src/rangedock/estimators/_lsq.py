"""Robust nonlinear least squares for a range-only landmark fit (shared maths, numpy only).

The model, for vehicle positions x_k (odometry frame) at times t_k and ranges r_k:

    r_k = || x_k - p*(t_k) || + b + n_k,    p*(t) = p0            (static)
                                            p*(t) = p0 + v t      (constant velocity)

solved by iteratively reweighted Gauss-Newton with Huber weights and hard outlier rejection
(residuals beyond ``threshold`` robust scales get weight 0), the same maths as the offline
yardstick ``rangedock.analysis.batch_fit`` (which this package may not import). The robust
linear start (r^2 = ||x||^2 - 2 x'p* + c by IRLS-L1) and its mirror images for a nearly
planar trajectory are here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Fit", "robust_scale", "linear_start", "starts", "truncated_huber", "gauss_newton"]

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, eq=False)
class Fit:
    """One robust fit over a window.

    Attributes
    ----------
    landmark : ndarray, shape (m,)
        p0, the landmark at t = 0 of the times given [m].
    velocity : ndarray, shape (m,)
        v [m/s] (zeros for the static model).
    bias : float
        b [m].
    scale : float
        Robust std of the residuals (1.4826 MAD, at least the floor) [m].
    weights : ndarray, shape (n,)
        IRLS weights (0 = outlier).
    residuals : ndarray, shape (n,)
    sigma_min : float
        Smallest singular value of the weighted Jacobian divided by sqrt(sum of weights): 0 for
        an unobservable window (a straight-line approach), about 0.3-0.6 for good geometry.
    """

    landmark: NDArray[np.float64]
    velocity: NDArray[np.float64]
    bias: float
    scale: float
    weights: NDArray[np.float64]
    residuals: NDArray[np.float64]
    sigma_min: float
    #: scale / sqrt(lambda_min(J'WJ)): the std of the worst-determined parameter [m].
    std: float

    def loss(self, scale: float, huber: float, threshold: float) -> float:
        """sum rho(residual / scale): the truncated Huber loss on a common scale."""
        return truncated_huber(self.residuals / scale, huber, threshold)


def _median(a: NDArray[np.float64]) -> float:
    """The (upper) median by one partition: cheaper than np.median, and enough for a scale."""
    k = a.shape[0] // 2
    return float(np.partition(a, k)[k])


def robust_scale(res: NDArray[np.float64], floor: float) -> float:
    """1.4826 x the median absolute deviation, at least ``floor``."""
    med = _median(res)
    return max(_MAD_TO_SIGMA * _median(np.abs(res - med)), floor)


def linear_start(x: NDArray[np.float64], r: NDArray[np.float64], iterations: int = 20) -> NDArray[np.float64]:
    """p* from r^2 = ||x||^2 - 2 x'p* + c by IRLS-L1 (robust to gross range outliers)."""
    A = np.column_stack([-2.0 * x, np.ones(x.shape[0])])
    y = r * r - np.sum(x * x, axis=1)
    w = np.ones(x.shape[0])
    sol = np.zeros(A.shape[1])
    for _ in range(iterations):
        sw = np.sqrt(w)
        sol, *_ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
        res = np.abs(A @ sol - y)
        w = 1.0 / np.maximum(res, 1e-6 * max(float(np.median(res)), 1e-12))
    return sol[:-1]


def starts(x: NDArray[np.float64], r: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The robust linear start and, for a nearly flat 3D trajectory, its mirror images."""
    p = linear_start(x, r)
    out = [p]
    if x.shape[1] >= 3:
        centre = x.mean(axis=0)
        _, sv, vt = np.linalg.svd(x - centre, full_matrices=False)
        normal = vt[-1]
        offset = float((p - centre) @ normal) if np.all(np.isfinite(p)) else 0.0
        if not np.all(np.isfinite(p)) or sv[-1] < 0.25 * sv[0]:
            lift = 0.05 * float(np.sqrt(np.mean(np.sum((x - centre) ** 2, axis=1))))
            out.append(p - 2.0 * offset * normal)
            out.append(p - offset * normal + lift * normal)
            out.append(p - offset * normal - lift * normal)
    return [v for v in out if np.all(np.isfinite(v))] or [x.mean(axis=0)]


def truncated_huber(a: NDArray[np.float64], huber: float, threshold: float) -> float:
    """sum rho(a): a^2 / 2 inside ``huber``, linear beyond, constant beyond ``threshold``."""
    a = np.minimum(np.abs(a), threshold)
    return float(np.sum(np.where(a <= huber, 0.5 * a * a, huber * (a - 0.5 * huber))))


def _weights(res: NDArray[np.float64], huber: float, threshold: float, floor: float) -> tuple[
    NDArray[np.float64], float
]:
    s = robust_scale(res, floor)
    a = np.abs(res) / s
    w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
    w[a > threshold] = 0.0
    return w, s


def gauss_newton(
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    landmark: NDArray[np.float64],
    bias: float,
    *,
    t: NDArray[np.float64] | None = None,
    velocity: NDArray[np.float64] | None = None,
    with_bias: bool = True,
    iterations: int = 3,
    huber: float = 1.345,
    threshold: float = 4.0,
    floor: float = 0.01,
    tolerance: float = 1e-6,
) -> Fit:
    """A few IRLS Gauss-Newton iterations from (landmark, bias[, velocity]).

    Parameters
    ----------
    x : ndarray, shape (n, m)
        Vehicle positions [m].
    r : ndarray, shape (n,)
        Ranges [m] (finite).
    landmark, bias
        Start [m].
    t : ndarray, shape (n,), optional
        Times [s]; with it the constant-velocity model is fitted (``velocity`` its start,
        default zeros).
    with_bias : bool
        Fit b (default); False holds it at ``bias``.
    iterations : int
        At most this many steps (warm-started calls need 1-3).
    huber, threshold, floor
        Huber threshold and outlier threshold in robust scales; smallest scale [m].
    tolerance : float
        Stop when a step is shorter than this [m].
    """
    n, m = x.shape
    cv = t is not None
    p0 = np.array(landmark, dtype=float)
    v = np.zeros(m) if velocity is None or not cv else np.array(velocity, dtype=float)
    b = float(bias)
    k = (2 * m if cv else m) + (1 if with_bias else 0)

    def residual(pp: NDArray[np.float64], vv: NDArray[np.float64], bb: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64]
    ]:
        diff = x - pp if not cv else x - pp - t[:, None] * vv  # type: ignore[index]
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-9)
        return r - dist - bb, diff / dist[:, None]

    res, U = residual(p0, v, b)
    J = np.empty((n, k))
    for _ in range(iterations):
        w, _s = _weights(res, huber, threshold, floor)
        # d res / d p0 = u, d res / d v = u t, d res / d b = -1 (u = (x - p) / ||x - p||)
        J[:, :m] = U
        if cv:
            J[:, m : 2 * m] = U * t[:, None]  # type: ignore[index]
        if with_bias:
            J[:, -1] = -1.0
        Jw = J * w[:, None]
        H = Jw.T @ J
        g = Jw.T @ res
        damping = 1e-9 * max(float(np.trace(H)), 1e-12)
        try:
            step = -np.linalg.solve(H + damping * np.eye(k), g)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            break
        cost = float(w @ res**2)
        for _ in range(12):
            pn = p0 + step[:m]
            vn = v + step[m : 2 * m] if cv else v
            bn = b + float(step[-1]) if with_bias else b
            res_n, U_n = residual(pn, vn, bn)
            if float(w @ res_n**2) <= cost:
                break
            step = 0.5 * step
        else:
            break
        p0, v, b, res, U = pn, vn, bn, res_n, U_n
        if float(np.linalg.norm(step)) < tolerance:
            break
    w, s = _weights(res, huber, threshold, floor)
    J[:, :m] = U
    if cv:
        J[:, m : 2 * m] = U * t[:, None]  # type: ignore[index]
    if with_bias:
        J[:, -1] = -1.0
    sw = float(w.sum())
    if sw > 0 and n >= k:
        lam = np.linalg.eigvalsh((J * w[:, None]).T @ J)
        lam0 = max(float(lam[0]), 0.0)
        sigma_min = math.sqrt(lam0 / sw)
        std = s / math.sqrt(lam0) if lam0 > 0 else math.inf
    else:
        sigma_min, std = 0.0, math.inf
    return Fit(p0, v, b, s, w, res, sigma_min, std)
