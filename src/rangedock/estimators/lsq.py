"""The robust nonlinear least squares of a range-only landmark fit (numpy only).

The model, for vehicle positions x_k (odometry frame) at times t_k and ranges r_k:

    r_k = || x_k - p*(t_k) || + b + n_k,    p*(t) = p0            (static)
                                            p*(t) = p0 + v t      (constant velocity)

solved by iteratively reweighted Gauss-Newton (:func:`gauss_newton`) with Huber weights on a
robust scale s (1.4826 x the median absolute residual) and hard outlier rejection: residuals
beyond ``threshold`` s get weight 0, so a gross UWB outlier, hundreds of metres off, has no
influence at all. The start needs no guess: the linear model r^2 = ||x||^2 - 2 x'p* + c solved
by iteratively reweighted L1 regression (:func:`linear_start`), plus its mirror images for a
nearly planar trajectory (:func:`starts`).

This is the one implementation of that fit. Two callers use it with different settings:

* :func:`fit_landmark`, the offline batch fit of all the ranges (the real-data yardstick of
  ``--estimator batch-fit``): the exact ``np.median``, 30 linear-start iterations, up to 20
  step halvings (taking the last halved step when none decreased the cost), iterated to
  convergence. It runs once per log, so it can afford to be the exact reference.
* :class:`~rangedock.estimators.window.WindowedEstimator`, the same fit made causal over a
  sliding window: it re-solves after every reading, so it needs the O(n) one-partition upper
  median, 20 linear-start iterations, a bounded number of halvings (12, stopping when none
  helps) and a few warm-started iterations.

The defaults of :func:`gauss_newton`, :func:`starts` and :func:`linear_start` are the windowed
estimator's; :data:`OFFLINE` and :data:`OFFLINE_LINEAR_ITERATIONS` hold the offline fit's. (The
two used to be separate copies that had drifted apart in exactly these constants; they were
merged without changing either one's numbers.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:  # the C einsum np.einsum calls when not optimising (the same function, without its wrapper)
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy versions
    _einsum = np.einsum

from .._numeric import lstsq, solve
from ..errors import ParameterError
from .constants import HUBER, MAD_TO_SIGMA, OUTLIER_THRESHOLD

__all__ = [
    "Fit",
    "BatchFit",
    "fit_landmark",
    "robust_scale",
    "linear_start",
    "starts",
    "start_bias",
    "truncated_huber",
    "gauss_newton",
    "lean_gauss_newton",
    "OFFLINE",
    "OFFLINE_LINEAR_ITERATIONS",
]

#: The :func:`gauss_newton` settings of the offline fit (:func:`fit_landmark`); see the module
#: docstring for why they differ from the per-reading defaults.
OFFLINE: Mapping[str, Any] = MappingProxyType({"exact": True, "halvings": 20, "keep_last_halving": True})

#: The :func:`linear_start` iterations of the offline fit (the per-reading default is 20).
OFFLINE_LINEAR_ITERATIONS = 30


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
    #: Gauss-Newton steps taken.
    iterations: int = 0
    #: The last step was shorter than the tolerance.
    converged: bool = False

    def loss(self, scale: float, huber: float, threshold: float) -> float:
        """sum rho(residual / scale): the truncated Huber loss on a common scale."""
        return truncated_huber(self.residuals / scale, huber, threshold)


def _median(a: NDArray[np.float64]) -> float:
    """The (upper) median by one partition: cheaper than np.median, and enough for a scale."""
    k = a.shape[0] // 2
    return float(np.partition(a, k)[k])


def _exact_median(a: NDArray[np.float64]) -> float:
    """``float(np.median(a))``, the same value, by one partition for a 1-D float64 array.

    np.median's own wrapper costs several times its partition on the short arrays of a
    per-reading fit. Anything else - another dtype or shape, an empty array, a largest value
    that is not finite (a nan, +inf, or all -inf), two middle values whose sum is not finite -
    is np.median itself, warnings and all.
    """
    n = a.shape[0] if a.ndim == 1 and a.dtype == np.float64 else 0
    if n == 0:
        return float(np.median(a))
    h = n // 2
    part = np.partition(a, [h - 1, h, -1] if n % 2 == 0 and n > 1 else [h, -1])
    if not math.isfinite(part[-1]):
        return float(np.median(a))
    # np.median's mean of the middle value or two: their sum from 0 (so -0.0 gives 0.0), divided
    # by their count
    if n % 2:
        return 0.0 + float(part[h])
    total = 0.0 + float(part[h - 1]) + float(part[h])
    return total / 2.0 if math.isfinite(total) else float(np.median(a))


def robust_scale(res: NDArray[np.float64], floor: float, *, exact: bool = False) -> float:
    """1.4826 x the median absolute deviation, at least ``floor``.

    ``exact`` uses ``np.median`` (the mean of the two middle values for an even count, a
    sort); the default, the upper median by one O(n) partition, is cheaper per reading and
    differs by half a gap between two order statistics, which is immaterial for a scale.
    """
    if exact:
        med = _exact_median(res)
        return max(MAD_TO_SIGMA * _exact_median(np.abs(res - med)), floor)
    dev = np.abs(res - _median(res))
    k = res.shape[0] // 2
    dev.partition(k)  # (_median in place: dev is ours, so no copy)
    return max(MAD_TO_SIGMA * float(dev[k]), floor)


def linear_start(x: NDArray[np.float64], r: NDArray[np.float64], iterations: int = 20) -> NDArray[np.float64]:
    """p* from r^2 = ||x||^2 - 2 x'p* + c by IRLS-L1 (robust to gross range outliers).

    ``iterations``: IRLS-L1 passes (20 per window restart; the offline fit uses 30).
    """
    A = np.column_stack([-2.0 * x, np.ones(x.shape[0])])
    y = r * r - np.sum(x * x, axis=1)
    w = np.ones(x.shape[0])
    sol = np.zeros(A.shape[1])
    for _ in range(iterations):
        sw = np.sqrt(w)
        sol = lstsq(A * sw[:, None], y * sw)
        res = np.abs(A @ sol - y)
        w = 1.0 / np.maximum(res, 1e-6 * max(_exact_median(res), 1e-12))
    return sol[:-1]


def starts(x: NDArray[np.float64], r: NDArray[np.float64], *, linear_iterations: int = 20,
           mirrors: bool = True) -> list[NDArray[np.float64]]:
    """The robust linear start and, for a nearly flat 3D trajectory, its mirror images.

    Ranges from a trajectory confined to a plane cannot tell a landmark from its reflection in
    that plane, and the linear start's out-of-plane coordinate is then ill-determined; both
    sides of the plane (and the plane itself) are tried and the best fit kept.
    ``linear_iterations`` goes to :func:`linear_start`; ``mirrors=False`` leaves the mirror
    images out (a caller that tests the plane itself). Never empty: the trajectory's centre
    when no start is finite.
    """
    p = linear_start(x, r, linear_iterations)
    out = [p]
    if mirrors and x.shape[1] >= 3:
        centre = x.mean(axis=0)
        _, sv, vt = np.linalg.svd(x - centre, full_matrices=False)
        normal = vt[-1]
        offset = float((p - centre) @ normal) if np.all(np.isfinite(p)) else 0.0
        if not np.all(np.isfinite(p)) or sv[-1] < 0.25 * sv[0]:
            # A start exactly in the plane is a stationary point of the cost (by symmetry),
            # so the in-plane candidates start a little off it, on either side.
            lift = 0.05 * float(np.sqrt(np.mean(np.sum((x - centre) ** 2, axis=1))))
            out.append(p - 2.0 * offset * normal)
            out.append(p - offset * normal + lift * normal)
            out.append(p - offset * normal - lift * normal)
    return [v for v in out if np.all(np.isfinite(v))] or [x.mean(axis=0)]


def start_bias(x: NDArray[np.float64], r: NDArray[np.float64], landmark: NDArray[np.float64]) -> float:
    """The bias start for a landmark start: the median of r - ||x - p*|| [m]."""
    return _exact_median(r - np.linalg.norm(x - landmark, axis=1))


def truncated_huber(a: NDArray[np.float64], huber: float, threshold: float) -> float:
    """sum rho(a): a^2 / 2 inside ``huber``, linear beyond, constant beyond ``threshold``."""
    a = np.minimum(np.abs(a), threshold)
    return float(np.sum(np.where(a <= huber, 0.5 * a * a, huber * (a - 0.5 * huber))))


def _weights(res: NDArray[np.float64], huber: float, threshold: float, floor: float, exact: bool) -> tuple[
    NDArray[np.float64], float
]:
    s = robust_scale(res, floor, exact=exact)
    a = np.abs(res) / s
    w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
    w[a > threshold] = 0.0
    return w, s


def _unknowns(x: NDArray[np.float64], landmark: ArrayLike, bias: float, t: NDArray[np.float64] | None,
              velocity: ArrayLike | None, with_bias: bool) -> tuple[
    bool, NDArray[np.float64], NDArray[np.float64], float, int, NDArray[np.float64] | None
]:
    """A fit's start: (constant velocity?, p, v, b, the number of unknowns k, t[:, None] or None)."""
    m = x.shape[1]
    cv = t is not None
    p = np.array(landmark, dtype=float)
    v = np.zeros(m) if velocity is None or not cv else np.array(velocity, dtype=float)
    k = (2 * m if cv else m) + (1 if with_bias else 0)
    return cv, p, v, float(bias), k, (t[:, None] if cv else None)  # type: ignore[index]


def _moved(p: NDArray[np.float64], v: NDArray[np.float64], b: float, step: NDArray[np.float64], cv: bool,
           with_bias: bool) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """(p, v, b) moved by a Gauss-Newton step ordered (p, v, b)."""
    m = p.shape[0]
    return (p + step[:m], v + step[m : 2 * m] if cv else v, b + float(step[-1]) if with_bias else b)


def _offsets(x: NDArray[np.float64], p: NDArray[np.float64], v: NDArray[np.float64],
             tcol: NDArray[np.float64] | None, exact: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """x - p*(t) and its norms (at least 1e-9): p* = p, or p + t v with ``tcol`` = t[:, None].

    ``exact``: ``np.linalg.norm`` (the offline fit's), else the einsum norm (cheaper; the two
    differ in the last digit in 3D)."""
    diff = x - p if tcol is None else x - p - tcol * v
    dist = np.linalg.norm(diff, axis=1) if exact else np.sqrt(_einsum("ij,ij->i", diff, diff))
    np.maximum(dist, 1e-9, out=dist)
    return diff, dist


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
    huber: float = HUBER,
    threshold: float = OUTLIER_THRESHOLD,
    floor: float = 0.01,
    tolerance: float = 1e-6,
    halvings: int = 12,
    keep_last_halving: bool = False,
    exact: bool = False,
) -> Fit:
    """IRLS Gauss-Newton iterations from (landmark, bias[, velocity]).

    Each iteration takes Huber weights (zero beyond ``threshold``) on the robust scale of the
    current residuals, solves the weighted normal equations (damped by 1e-9 trace) and halves
    the step until the weighted cost, weights held, does not increase: Gauss-Newton on a range
    model can overshoot when the start is far.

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
    halvings : int
        Step halvings tried per iteration (default 12, a bounded cost per reading; the offline
        fit tries 20).
    keep_last_halving : bool
        When no halving decreased the cost: False (default) stops there and keeps the current
        point; True takes the last (smallest) halved step anyway and carries on (the offline fit).
    exact : bool
        The offline fit's arithmetic: ``np.median`` for the robust scale and ``np.linalg.norm``
        for the distances. The default, the one-partition upper median (O(n)) and an einsum
        norm, is cheaper per reading. Kept as an option so that neither caller's numbers moved
        when the two copies were merged (the two norms differ in the last digit in 3D).

    Returns
    -------
    Fit
        Stopping early when the normal equations cannot be solved or give a non-finite step.
    """
    n, m = x.shape
    cv, p0, v, b, k, tcol = _unknowns(x, landmark, bias, t, velocity, with_bias)

    def residual(pp: NDArray[np.float64], vv: NDArray[np.float64], bb: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64]
    ]:
        diff, dist = _offsets(x, pp, vv, tcol, exact)
        return r - dist - bb, diff / dist[:, None]

    res, U = residual(p0, v, b)
    J = np.empty((n, k))
    taken = 0
    converged = False
    for _ in range(iterations):
        # The scale comes from all residuals (the MAD ignores a minority of outliers by itself).
        w, _s = _weights(res, huber, threshold, floor, exact)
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
        for _ in range(halvings):
            pn, vn, bn = _moved(p0, v, b, step, cv, with_bias)
            res_n, U_n = residual(pn, vn, bn)
            if float(w @ res_n**2) <= cost:
                break
            step = 0.5 * step
        else:
            if not keep_last_halving or halvings < 1:
                break
        p0, v, b, res, U = pn, vn, bn, res_n, U_n
        taken += 1
        # (after an exhausted halving ``step`` is half the one taken, as the offline fit always had it)
        if float(np.linalg.norm(step)) < tolerance:
            converged = True
            break
    w, s = _weights(res, huber, threshold, floor, exact)
    J[:, :m] = U
    if cv:
        J[:, m : 2 * m] = U * t[:, None]  # type: ignore[index]
    if with_bias:
        J[:, -1] = -1.0
    sw = float(w.sum())
    H = (J * w[:, None]).T @ J
    if sw > 0 and n >= k and np.all(np.isfinite(H)):
        lam = np.linalg.eigvalsh(H)
        lam0 = max(float(lam[0]), 0.0)
        sigma_min = math.sqrt(lam0 / sw)
        std = s / math.sqrt(lam0) if lam0 > 0 else math.inf
    else:
        sigma_min, std = 0.0, math.inf
    return Fit(p0, v, b, s, w, res, sigma_min, std, taken, converged)


_EYES: dict[int, NDArray[np.float64]] = {}


def _eye(k: int) -> NDArray[np.float64]:
    """np.eye(k), made once per size (read only)."""
    e = _EYES.get(k)
    if e is None:
        e = _EYES[k] = np.eye(k)
        e.flags.writeable = False
    return e


def bic(fit: Fit, scale: float, parameters: int, n_eff: float, penalty: str = "bic") -> float:
    """2 x truncated-Huber loss on ``scale`` (scaled to n_eff readings) + k log n_eff (or 2 k: "aic")."""
    n = max(int(fit.residuals.shape[0]), 1)
    loss = truncated_huber(fit.residuals / scale, HUBER, OUTLIER_THRESHOLD)
    per = 2.0 if penalty == "aic" else math.log(max(n_eff, 1.0))
    return 2.0 * loss * (n_eff / n) + parameters * per


def lean_gauss_newton(
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    landmark: NDArray[np.float64],
    bias: float,
    *,
    with_bias: bool,
    iterations: int,
    floor: float,
    t: NDArray[np.float64] | None = None,
    velocity: NDArray[np.float64] | None = None,
    halvings: int = 8,
    tolerance: float = 1e-6,
    bias_precision: float = 0.0,
) -> Fit:
    """The IRLS Gauss-Newton of :func:`~rangedock.estimators.lsq.gauss_newton`, lean.

    The same iteration (Huber weights on the one-partition robust scale, zero beyond 4
    scales, normal equations damped by 1e-9 trace, step halving while the weighted cost
    increases) without the final eigen-analysis (:class:`InformationEstimator` computes its
    own information matrix), so a per-reading caller pays about half the fixed cost.
    ``sigma_min`` and ``std`` of the returned :class:`Fit` are nan.

    ``bias_precision`` [1/m^2] (with ``with_bias``) adds a prior on the bias: the cost is
    sum w res^2 + lambda b^2 with lambda = bias_precision s^2 (s the iteration's robust scale).
    :class:`InformationEstimator` passes bias_precision = tau / bias_std^2 (tau = n / n_eff), so
    that the cost is s^2 tau [sum w (res / s)^2 / tau + (b / bias_std)^2]: the iteratively
    reweighted quadratic form of its criterion 2 loss n_eff / n + (b / bias_std)^2 (2 loss is
    the sum of (res / s)^2 inside Huber's corner), i.e. the MAP fit under b ~ N(0, bias_std^2).
    """
    if not (math.isfinite(bias_precision) and bias_precision >= 0.0):
        raise ParameterError(f"bias_precision must be finite and >= 0 [1/m^2], got {bias_precision!r}")
    n, m = x.shape
    cv, p, v, b, k, tcol = _unknowns(x, landmark, bias, t, velocity, with_bias)

    def residual(pp: NDArray[np.float64], vv: NDArray[np.float64], bb: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
    ]:
        diff, dist = _offsets(x, pp, vv, tcol, False)
        return r - dist - bb, diff, dist

    def weights(res: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        sc = robust_scale(res, floor)
        a = np.abs(res) * (1.0 / sc)
        w = np.minimum(1.0, HUBER / np.maximum(a, 1e-12))
        w[a > OUTLIER_THRESHOLD] = 0.0
        return w, sc

    prior = bias_precision if with_bias else 0.0
    res, diff, dist = residual(p, v, b)
    res2 = res * res
    # The Jacobian's columns: the unit vectors, the unit vectors x t (constant velocity), and
    # -1 for the bias, which never changes. Each array operation below is one numpy call (a
    # fixed cost of a microsecond or so, the most of it at these sizes), written into J where
    # it can be, without changing a single value.
    J = np.empty((n, k))
    Ju = J[:, :m]
    Jt = J[:, m : 2 * m] if cv else None
    if with_bias:
        J[:, -1] = -1.0
    taken = 0
    converged = False
    eye = _eye(k)
    for _ in range(iterations):
        w, sc = weights(res)
        lam = prior * sc * sc
        np.divide(diff, dist[:, None], out=Ju)
        if cv:
            np.multiply(Ju, tcol, out=Jt)
        Jw = J * w[:, None]
        H = Jw.T @ J
        g = Jw.T @ res
        if lam > 0.0:
            # the prior's pseudo-residual sqrt(lam) b (gradient lam b, curvature lam)
            H[-1, -1] += lam
            g[-1] += lam * b
        try:
            step = -solve(H + 1e-9 * max(float(H.trace()), 1e-12) * eye, g)
        except np.linalg.LinAlgError:
            break
        if not np.isfinite(step).all():
            break
        cost = float(w @ res2) + lam * b * b
        for _ in range(halvings):
            pn, vn, bn = _moved(p, v, b, step, cv, with_bias)
            res_n, diff_n, dist_n = residual(pn, vn, bn)
            res2_n = res_n * res_n
            if float(w @ res2_n) + lam * bn * bn <= cost:
                break
            step = 0.5 * step
        else:
            break
        p, v, b, res, diff, dist, res2 = pn, vn, bn, res_n, diff_n, dist_n, res2_n
        taken += 1
        if math.sqrt(float(step @ step)) < tolerance:
            converged = True
            break
    w, sc = weights(res)
    return Fit(p, v, b, sc, w, res, math.nan, math.nan, taken, converged)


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


def fit_landmark(
    positions: ArrayLike,
    ranges: ArrayLike,
    *,
    estimate_bias: bool = True,
    huber: float = HUBER,
    outlier_threshold: float = OUTLIER_THRESHOLD,
    scale_floor: float = 0.01,
    max_iterations: int = 100,
    tolerance: float = 1e-7,
    initial_landmark: ArrayLike | None = None,
) -> BatchFit:
    """Offline robust batch fit of the landmark position p* and range bias b from all ranges.

    The yardstick a recursive estimator is measured against on real data: given the whole
    odometry trajectory p_k and every range r_k of one anchor, minimise

        sum_k rho( (r_k - ||p_k - p*|| - b) / s )

    (rho the Huber loss truncated at ``outlier_threshold``, s the robust scale) by
    :func:`gauss_newton` with the :data:`OFFLINE` settings from each of :func:`starts` (or
    ``initial_landmark``), the bias started at :func:`start_bias`; the candidate with the
    lowest truncated-Huber loss on a common scale wins. Ranges that are not finite or not
    positive are outliers from the start.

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
        candidates = [np.asarray(initial_landmark, dtype=float).reshape(m)]
    else:
        candidates = starts(pv, rv, linear_iterations=OFFLINE_LINEAR_ITERATIONS)
    fits = [
        gauss_newton(
            pv, rv, x0, start_bias(pv, rv, x0) if estimate_bias else 0.0, with_bias=estimate_bias,
            iterations=max_iterations, huber=huber, threshold=outlier_threshold, floor=scale_floor,
            tolerance=tolerance, **OFFLINE,
        )
        for x0 in candidates
    ]
    # Compare the candidates on one loss with one scale (the smallest any of them reached).
    s_ref = min(f.scale for f in fits)
    best = min(fits, key=lambda f: f.loss(s_ref, huber, outlier_threshold))
    weights = np.zeros(n)
    weights[valid] = best.weights
    residuals = np.full(n, math.nan)
    residuals[valid] = best.residuals
    return BatchFit(
        landmark=best.landmark, bias=float(best.bias), scale=float(best.scale), weights=weights,
        residuals=residuals, iterations=best.iterations, converged=best.converged,
    )
