"""Growing-window robust fit in information form, with model selection and a quality figure.

The estimator behind ``recommended`` (docs/estimators.md). Every setting is a property of the
sensor or a textbook statistical constant; none is a count of readings, so the same trajectory
ranged at 5 Hz or 100 Hz gives the same estimate:

* **all the data while the landmark is static.** A static landmark is best located by *every*
  range since the start (the offline batch fit, made causal): a window counted in readings is
  2 s at 100 Hz and 8 min at 0.4 Hz. The fit is kept current by a recursive information
  (recursive least squares) update per reading, linearised at the current estimate, and
  re-solved exactly - robust IRLS Gauss-Newton over all stored readings
  (:func:`~rangedock.estimators.lsq.gauss_newton`) - whenever the data have grown by
  ``refit_growth`` (50 %) since the last solve: a geometric schedule, so the cost per reading
  stays bounded however long the run (about 1/growth passes over the data in total). Every
  time the data have doubled, the solve restarts from the robust linear start, its mirror
  images and the fallback's estimate as well, so no wrong local minimum survives.
* **model selection by an information criterion.** At each solve the models with and without a
  range bias, and (every doubling) a constant-velocity landmark, are compared by BIC:
  2 x (truncated-Huber loss) + k log n_eff on one robust scale. A bias is kept only when the
  data pay for it (ranges already bias-corrected then get none, and the bias's degenerate
  plane-wave solution on a short arc is not chosen: it does not lower the loss by log n_eff).
  The biased model is the MAP fit under the sensor's prior b ~ N(0, bias_std^2), which the
  criterion also scores: fitted without it, the search could settle in that degenerate valley.
  n_eff = n (1 - rho_1) / (1 + rho_1), rho_1 the lag-1 autocorrelation of the residuals: UWB
  errors at 100 Hz are strongly correlated (they depend on the direction the anchor is seen
  from), so 100 Hz does not carry 20 times the information of 5 Hz, and the criterion must not
  think so.
* **a planar-ambiguity test.** Ranges from a trajectory in a plane cannot tell the landmark
  from its mirror image in that plane. At each full solve the mirror image is refined too; if
  its BIC is not decisively worse (by less than log n_eff, a Bayes factor below n_eff^(1/2)),
  the height above the plane is declared unobservable (``planar_ambiguous``), the published
  landmark is the midpoint of the two (in the plane: the estimate that minimises the worst
  error) and the published covariance carries the height offset as its uncertainty.
* **a quality figure with every estimate.** :attr:`covariance` is the landmark's covariance
  s^2 (J'WJ + the bias prior)^-1 inflated by n / n_eff (and by the planar ambiguity);
  :attr:`quality` holds it with the model chosen, the number of effective readings and whether
  the fit is in use.
* **a moving landmark: constant-velocity fits over windows of time.** Once the drift test has
  declared the landmark moving, all the data since the start no longer locate it; a
  constant-velocity landmark p0 + v t is fitted (robust Gauss-Newton, every 0.1
  ``compare_time``) over each of the last 1, 2 and 4 ``compare_time`` seconds: a local model,
  whose validity time depends on the landmark's acceleration, which is not known. The
  published one is the window of least expected squared error: its prequential prediction
  error (the constant-velocity misfit over the window, plus the noise all windows share)
  squared, plus its worst-direction variance (a short window predicts the ranges well while
  leaving the landmark undetermined across them). On the journal's orbiting landmark this is
  what beats the drift-state EKF (``benchmarks/accuracy.py``).
* **the same windows while the landmark is static.** In the odometry's frame a static landmark
  walks as the odometry drifts, and the growing window lags the walk (a random walk is no
  drift: the drift test does not declare it moving). The windows are kept as candidates then
  too: the chosen one is published while its expected squared error is below the static fit's
  (prequential error squared plus worst variance, the static fit's in the trajectory's plane);
  with exact odometry they rarely win. The published window is re-solved every 0.1
  ``compare_time``, the others once per their own length (one per reading at most).

While the fit has too little information to locate the landmark better than the range itself
(its worst standard deviation above the last range: not even the bearing known), and while the
``fallback`` (the EKF with bias, drift state and gate) predicts the next range better (a
prequential comparison: the exponentially averaged one-step-ahead absolute prediction error of
each, over ``compare_time`` seconds, computed before either sees the reading), the estimate is
the fallback's. The fallback sees every reading and decides which ones the navigator counts as
accepted; the fit does its own outlier rejection (residuals beyond 4 robust scales).
"""

from __future__ import annotations

import math
from operator import mul as _mul
from operator import sub as _sub
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:  # the C einsum np.einsum calls when not optimising (the same function, without its wrapper)
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy versions
    _einsum = np.einsum

from .. import _validate as check
from .._numeric import solve
from ..errors import ParameterError
from ..params import DockingParams
from .base import Estimator, EstimatorUpdate
from .lsq import Fit, robust_scale, start_bias, starts, truncated_huber

__all__ = ["InformationEstimator", "effective_count", "bic", "lean_gauss_newton"]

_HUBER = 1.345  # 95 % efficiency at the Gaussian (Huber 1964)
_THRESHOLD = 4.0  # residuals beyond 4 robust scales are outliers
_MAX_REFUSED = 10  # readings the fit refuses in a row before it lets one through (as the gate does)
_RESOLUTION = 1e-4  # residuals below 1e-4 scale_floor RMS are rounding, not noise (effective_count)
_CV_WINDOWS = (1.0, 2.0, 4.0)  # the constant-velocity windows, in units of compare_time
_CV_EVERY = 0.1  # while the landmark moves, its fits are re-solved every 0.1 compare_time
_CV_STATIC_EVERY = 1.0  # while it is static, window i once per its own length (one solve per reading at most)


def effective_count(residuals: NDArray[np.float64], weights: NDArray[np.float64] | None = None, *,
                    resolution: float = 0.0) -> float:
    """n / tau: the readings' worth in independent ones (tau the integrated autocorrelation time).

    tau = 1 + 2 sum_k rho_k over the lags k >= 1 of the (inlier) residuals in time order,
    summed up to Sokal's automatic window (the first lag M with M >= 5 tau_M), the standard
    estimate for a correlated series; at least 1, at most n.

    Residuals whose RMS about their mean is below ``resolution`` [m] are n: they are the
    arithmetic's rounding (a fit of noise-free ranges), whose autocorrelation is no property of
    the sensor, and would make the estimator's decisions depend on the order of floating-point
    sums (:class:`InformationEstimator` passes 1e-4 scale_floor, a micrometre).
    """
    e = np.asarray(residuals, dtype=float)
    if weights is not None:
        e = e[np.asarray(weights) > 0]
    n = e.shape[0]
    if n < 3:
        return float(max(n, 1))
    e = e - e.mean()
    if resolution > 0 and math.sqrt(float(e @ e) / n) < resolution:
        return float(n)
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(e, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n]
    if acf[0] <= 0.0:
        return float(n)
    rho = acf / acf[0]
    tau = 1.0 + 2.0 * np.cumsum(rho[1:])
    lags = np.arange(1, n)
    ok = lags >= 5.0 * tau
    t = float(tau[int(np.argmax(ok))]) if ok.any() else float(tau[-1])
    return float(min(max(n / max(t, 1.0), 1.0), n))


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
    loss = truncated_huber(fit.residuals / scale, _HUBER, _THRESHOLD)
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
    cv = t is not None
    p = np.array(landmark, dtype=float)
    v = np.zeros(m) if velocity is None or not cv else np.array(velocity, dtype=float)
    b = float(bias)
    k = (2 * m if cv else m) + (1 if with_bias else 0)
    tcol = t[:, None] if cv else None  # type: ignore[index]

    def residual(pp: NDArray[np.float64], vv: NDArray[np.float64], bb: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
    ]:
        diff = x - pp if not cv else x - pp - tcol * vv
        dist = np.sqrt(_einsum("ij,ij->i", diff, diff))
        np.maximum(dist, 1e-9, out=dist)
        return r - dist - bb, diff, dist

    def weights(res: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        sc = robust_scale(res, floor)
        a = np.abs(res) * (1.0 / sc)
        w = np.minimum(1.0, _HUBER / np.maximum(a, 1e-12))
        w[a > _THRESHOLD] = 0.0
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
            pn = p + step[:m]
            vn = v + step[m : 2 * m] if cv else v
            bn = b + float(step[-1]) if with_bias else b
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


class InformationEstimator(Estimator):
    """Growing-window robust landmark fit in information form (see the module docstring).

    Parameters
    ----------
    params : DockingParams
        T (time per step: readings are time-stamped steps x T).
    initial_estimate : array_like, shape (m,), optional
    fallback : Estimator
        Used while the fit is not (required; ``recommended`` gives the EKF).
    range_std : float
        The range noise the sensor is specified at [m] (UWB: 0.1): the robust scale before the
        data give one, and its floor is the 1 cm quantisation (``scale_floor``).
    refit_growth : float
        Re-solve exactly when the readings have grown by this fraction (default 0.5).
    restart_growth : float
        Restart the solve from the robust linear start and the fallback's estimate, and run the
        drift and planar tests, when the readings have grown by this factor since the last
        restart (default 2: every doubling).
    compare_time : float
        Time constant of the prequential comparison with the fallback [s] (default 10 s).
    compare_clip : float
        Prediction errors are clipped here before averaging [m] (default 1 m: one gross
        outlier must not decide).
    estimate_bias : bool
        Let the model selection consider a range bias (default True).
    test_drift : bool
        Let it consider a moving (constant-velocity) landmark (default True).
    max_readings : int
        Memory bound: the oldest half is dropped beyond this (default 200,000).
    scale_floor : float
        Smallest robust scale [m] (default 0.01, the UWB quantisation).
    criterion : str
        "aic" (default) or "bic" for the bias decision (the drift test always takes BIC).
    bias_std : float
        The sensor's prior on the range bias, b ~ N(0, bias_std^2) [m] (default 0.3): the
        biased model is fitted under it (MAP) and scored with it.
    name : str, optional
        What reports call it (default "information"; ``recommended`` gives "recommended").
    """

    name = "information"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        fallback: Estimator,
        range_std: float = 0.1,
        refit_growth: float = 0.5,
        restart_growth: float = 2.0,
        compare_time: float = 10.0,
        compare_clip: float = 1.0,
        estimate_bias: bool = True,
        test_drift: bool = True,
        max_readings: int = 200_000,
        scale_floor: float = 0.01,
        criterion: str = "aic",
        bias_std: float = 0.3,
        name: str | None = None,
    ) -> None:
        if not isinstance(params, DockingParams):
            raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
        if not isinstance(fallback, Estimator):
            raise ParameterError(f"fallback must be an Estimator, got {type(fallback).__name__}")
        if name is not None:
            self.name = name
        self.params = params
        self.m = params.dimension
        self.fallback = fallback
        self.range_std = check.real(range_std, "range_std", minimum=0.0, strict=True, hint=" [m]; UWB: 0.1")
        self.refit_growth = check.real(refit_growth, "refit_growth", minimum=0.0, strict=True, hint="; 0.5 default")
        self.restart_growth = check.real(restart_growth, "restart_growth", minimum=1.0, strict=True,
                                         hint="; 2 is the default")
        self.compare_time = check.real(compare_time, "compare_time", minimum=0.0, strict=True, hint=" [s]")
        self.compare_clip = check.real(compare_clip, "compare_clip", minimum=0.0, strict=True, hint=" [m]")
        self.scale_floor = check.real(scale_floor, "scale_floor", minimum=0.0, strict=True, hint=" [m]")
        self.max_readings = check.count(max_readings, "max_readings", minimum=64)
        if criterion not in ("aic", "bic"):
            raise ParameterError(f"criterion must be 'aic' or 'bic', got {criterion!r}")
        self.criterion = criterion
        self.bias_std = check.real(bias_std, "bias_std", minimum=0.0, strict=True, hint=" [m]; UWB: 0.3")
        self.estimate_bias = bool(estimate_bias)
        self.test_drift = bool(test_drift)
        q0 = np.zeros(self.m) if initial_estimate is None else np.array(initial_estimate, dtype=float)
        self.reset(q0)

    # -- published state ------------------------------------------------------------------
    @property
    def estimate(self) -> NDArray[np.float64]:
        # Computed once per reading (the navigator asks up to three times; update, initialize
        # and reset clear it), and read-only: the same array is handed to every caller.
        q = self._estimate
        if q is None:
            if self._use_fit:
                q = self._x_last - self._published_landmark()
            else:
                q = self.fallback.estimate + self._fb_disp
            q.flags.writeable = False
            self._estimate = q
        return q

    @property
    def bias(self) -> float:
        if self._use_fit:
            return float(self._cv_b[self._cv_best]) if self._window_published() else self._b + self._b_offset
        return float(self.fallback.bias)

    @property
    def using_fit(self) -> bool:
        """True while the estimate comes from the fit (informative, predicting better than the fallback):
        the static fit, or a windowed constant-velocity fit (while the landmark moves, and while it
        is static when the window's expected error is the lower)."""
        return self._use_fit

    @property
    def model(self) -> str:
        """The model the last selection chose: "static", "static+bias" or "moving"."""
        return self._model

    @property
    def planar_ambiguous(self) -> bool:
        """True when the landmark's mirror image in the trajectory's plane fits about as well."""
        return self._ambiguous

    @property
    def effective_readings(self) -> float:
        """n_eff of the last solve."""
        return self._n_eff

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Covariance of the published landmark position [m^2], shape (m, m).

        The fit's s^2 (J'WJ + the bias prior)^-1 n / n_eff (plus h^2 n n' for a planar ambiguity,
        h the offset of the fit from the plane); while a window is published, the chosen
        window's (of p0 + v dt, dt the time since its solve; it leaves out the misfit of the
        constant-velocity model and any planar ambiguity); the fallback's covariance of q (or
        inf) while the fallback is in use.
        """
        if self._use_fit:
            cv = self._cv_cov[self._cv_best] if self._window_published() else None
            if cv is None:
                return self._landmark_cov()
            # the landmark p0 + v (t_last - t_solve): A cov A', A = [I, (t_last - t_solve) I]
            m = self.m
            A = np.hstack([np.eye(m), (self._t_last - self._cv_t[self._cv_best]) * np.eye(m)])
            return np.asarray(A @ cv @ A.T)
        cov = getattr(self.fallback, "covariance", None)
        if isinstance(cov, np.ndarray) and cov.shape[0] >= self.m:
            return np.array(cov[: self.m, : self.m])
        return np.full((self.m, self.m), math.inf)

    @property
    def std(self) -> float:
        """sqrt of the largest eigenvalue of :attr:`covariance`: the worst-direction std [m]."""
        cov = self.covariance
        if not np.all(np.isfinite(cov)):
            return math.inf
        return math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (cov + cov.T))[-1]), 0.0))

    @property
    def quality(self) -> dict[str, Any]:
        """The quality figure published with the estimate (JSON-ready)."""
        return {
            "source": "fit" if self._use_fit else self.fallback.name,
            # the length [s] of the constant-velocity window published, None for the static fit
            "window_s": (_CV_WINDOWS[self._cv_best] * self.compare_time
                         if self._use_fit and self._window_published() else None),
            "model": self._model,
            "std_m": self.std,
            "planar_ambiguous": self._ambiguous,
            "effective_readings": self._n_eff,
            "readings": self._n,
        }

    # -- lifecycle --------------------------------------------------------------------------
    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        q0 = np.array(initial_estimate, dtype=float)
        self.fallback.reset(q0.copy())
        self._estimate: NDArray[np.float64] | None = None
        m = self.m
        cap = 256
        self._X = np.zeros((cap, m))
        self._R = np.zeros(cap)
        self._T = np.zeros(cap)
        self._n = 0
        self._x_last = np.zeros(m)
        self._t_last = 0.0
        self._p = -q0
        self._b = 0.0
        self._offset = np.zeros(m)
        self._offl = self._offset.tolist()  # the same as a list (set with the offset by _solve)
        self._b_offset = 0.0
        self._weight_other = 0.0
        self._pb: NDArray[np.float64] | None = None  # the biased model's last solution
        self._pnb: NDArray[np.float64] | None = None  # the unbiased model's
        self._bb = 0.0
        self._k = m + 1  # unknowns of the recursion: p and b (b held at 0 without a bias)
        self._P: NDArray[np.float64] | None = None  # (J'WJ + bias prior)^-1 of (p, b), unit weight
        self._Pl: list[list[float]] | None = None  # the same as lists, updated per reading
        self._pl: list[float] = [float(v) for v in self._p]
        self._P_stale = False
        self._s = self.range_std
        self._with_bias = False
        self._model = "static"
        self._ambiguous = False
        self._normal = np.zeros(m)
        self._centre = np.zeros(m)
        self._moving = False
        k = len(_CV_WINDOWS)
        # Per window: the landmark at its solve time, its velocity, bias, solve time and
        # covariance; _cv_reset sets the rest. (The per-window scalars are lists of Python
        # floats and bools: they are read at every reading, and a numpy scalar costs several
        # times as much per operation.)
        self._cv_p = np.zeros((k, m))
        self._cv_v = np.zeros((k, m))
        self._cv_b = [0.0] * k
        self._cv_t = [0.0] * k
        self._cv_cov: list[NDArray[np.float64] | None] = [None] * k  # of (p0, v), at the solve time
        self._cv_reset()
        self._n_eff = 0.0
        self._tau = 1.0  # n / n_eff of the last solve (the readings' correlation time, in readings)
        self._n_solved = 0
        self._n_restart = 0
        self._use_fit = False
        self._solved = False
        self._worst = math.inf
        self._err_fit = 0.0
        self._err_fb = 0.0
        self._cmp_ready = False
        self._fb_disp = np.zeros(m)
        self._fb_steps = 0
        self._fb_prev = math.nan
        self._fb_since = 0.0
        self._fb_interval = 0.0
        self._refused = 0

    def initialize(self, distance: float) -> None:
        self._estimate = None
        self.fallback.initialize(distance)
        d = float(distance)
        self._fb_prev = d
        if math.isfinite(d) and d > 0:
            self._store(self._x_last, d, self._t_last)

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        self._estimate = None
        phi = np.asarray(displacement, dtype=float)
        x = self._x_last + phi
        xl = x.tolist()
        steps = max(int(steps), 1)
        dt = steps * self.params.period
        t = self._t_last + dt
        d = float(distance)
        good = math.isfinite(d) and d > 0 and all(map(math.isfinite, xl))
        fb_phi = self._fb_disp + phi  # the fallback's displacement since its last accepted range
        e_fit = e_win = math.inf
        if good and self._solved:
            # One-step-ahead prediction of all, before any sees the reading (prequential).
            q_fb = (self.fallback.estimate + fb_phi).tolist()
            e_fb = abs(d - math.sqrt(sum(map(_mul, q_fb, q_fb))) - float(self.fallback.bias))
            e_win = self._cv_prequential(xl, d, t, dt) if self._cv_any else math.inf
            if self._model == "moving" and self._window_published():
                e_fit = e_win
            else:
                # (the published landmark p + offset, in Python floats)
                dist = math.sqrt(sum([(a - (c + o)) ** 2 for a, c, o in zip(xl, self._pl, self._offl, strict=True)]))
                e_fit = abs(d - dist - self._b - self._b_offset)
            if math.isfinite(e_fb) and math.isfinite(e_fit):
                a = 1.0 - math.exp(-dt / self.compare_time)
                if not self._cmp_ready:
                    a, self._cmp_ready = 1.0, True
                self._err_fb += a * (min(e_fb, self.compare_clip) - self._err_fb)
                self._err_fit += a * (min(e_fit, self.compare_clip) - self._err_fit)
        self._fb_since += dt
        if not self._use_fit or self._fb_since >= self._fb_interval or not good or self._model == "moving":
            # While the fit is published the fallback is a standby and sees one reading per
            # decorrelation time of the range errors; while its own estimate is, every reading;
            # and while the landmark moves (the static fit's n_eff then counts its misfit, not the
            # correlation of the noise), every reading too.
            self._fb_since = 0.0
            result = self.fallback.update(distance, self._fb_prev, fb_phi, self._fb_steps + steps)
            fed = True
        else:
            # the readings are gated by the published fit's prediction (a window's, when one is)
            e_pub = e_win if self._window_published() else e_fit
            outlier = self._use_fit and e_pub > _THRESHOLD * self._s and self._refused < _MAX_REFUSED
            result = EstimatorUpdate(False, e_pub, "fit: outlier") if outlier else EstimatorUpdate(True, e_pub)
            fed = False
        self._refused = 0 if result.accepted else self._refused + 1
        if good:
            self._store(x, d, t)
            if self._solved:
                self._recursive(xl, d)
        if result.accepted:
            self._x_last = x
            self._t_last = t
            if fed:
                self._fb_disp = np.zeros(self.m)
                self._fb_steps = 0
                self._fb_prev = d
            else:
                self._fb_disp = fb_phi
                self._fb_steps += steps
        if good:
            self._schedule()
            if self._solved:
                if self._model == "moving":
                    self._cv_schedule()
                else:
                    self._cv_static_schedule()
        self._decide(d)
        return result

    # -- constant-velocity fits over windows of time ---------------------------------------------
    def _window_published(self) -> bool:
        """True while the published estimate is the chosen window's (see :meth:`_decide`)."""
        return self._solved and self._cv_pub and bool(self._cv_has[self._cv_best])

    def _cv_landmark(self, i: int, t: float) -> NDArray[np.float64]:
        return self._cv_p[i] + self._cv_v[i] * (t - self._cv_t[i])

    def _cv_prequential(self, x: list[float], d: float, t: float, dt: float) -> float:
        """Every window's one-step-ahead prediction error at time t (averaged over compare_time);
        returns the chosen window's."""
        a0 = 1.0 - math.exp(-dt / self.compare_time)
        out = math.inf
        clip = self.compare_clip
        for i, (p, v, b, t0) in enumerate(self._cv_lists):
            if not self._cv_has[i]:
                continue
            dtc = t - t0
            e = abs(d - math.dist(x, [c + w * dtc for c, w in zip(p, v, strict=True)]) - b)
            if math.isfinite(e):
                # each window's average starts at its own first prediction (not at 0)
                a = a0 if self._cv_ready[i] else 1.0
                self._cv_ready[i] = True
                self._cv_err[i] += a * (min(e, clip) - self._cv_err[i])
            if i == self._cv_best:
                out = e
        return out

    def _cv_reset(self) -> None:
        k = len(_CV_WINDOWS)
        self._cv_has = [False] * k  # per window: whether fitted, its prequential error, its
        self._cv_err = [0.0] * k  # worst std, whether it has predicted a reading since it was
        self._cv_worst = [math.inf] * k  # first fitted, and (while static) when it was last
        self._cv_ready = [False] * k  # solved or tried;
        self._cv_tried = [-math.inf] * k
        self._cv_due = -math.inf  # the schedule, the chosen window, whether it is published
        self._cv_next = -math.inf  # (re-planned at the next static schedule)
        self._cv_next_window = 0
        self._cv_best = k - 1
        self._cv_pub = False  # the published estimate is the chosen window's
        self._cv_any = False  # some window is fitted (kept by _cv_choose: any(_cv_has))
        # each window's (p0, v, b, solve time) as Python floats, for the per-reading prequential
        self._cv_lists: list[tuple[list[float], list[float], float, float]] = [([], [], 0.0, 0.0)] * k

    def _cv_solve(self, i: int, from_fallback: bool) -> None:
        """Re-solve window i over the last ``_CV_WINDOWS[i]`` compare_time, warm from its own
        fit; a fresh one starts from the fallback (the landmark moves: the static fit is stale)
        or from the static fit. A window that cannot be re-solved is dropped, not extrapolated on."""
        n, m = self._n, self.m
        X, R, T = self._X[:n], self._R[:n], self._T[:n]
        lo = int(np.searchsorted(T, self._t_last - _CV_WINDOWS[i] * self.compare_time, side="right"))
        was = bool(self._cv_has[i])
        err, ready = float(self._cv_err[i]), bool(self._cv_ready[i])
        self._cv_has[i] = False
        self._cv_ready[i] = False
        self._cv_err[i] = 0.0
        if n - lo < 2 * m + 3:
            return
        tc = T[lo:n] - self._t_last
        if was:
            p0, v0, b0, iters = self._cv_landmark(i, self._t_last), self._cv_v[i].copy(), float(self._cv_b[i]), 3
        elif from_fallback:
            # the fallback's estimate, moved on by the displacement since it was last fed
            p0 = self._x_last - (self.fallback.estimate + self._fb_disp)
            v0 = np.array(getattr(self.fallback, "velocity", np.zeros(m)), dtype=float)
            b0, iters = self._b, 8
        else:
            p0, v0, b0, iters = self._p + self._offset, np.zeros(m), self._b, 8
        if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(v0))):
            return
        fit = self._gn(X[lo:n], R[lo:n], p0, b0, self._with_bias, iters, t=tc, velocity=v0)
        if not (np.all(np.isfinite(fit.landmark)) and np.all(np.isfinite(fit.velocity))
                and math.isfinite(fit.bias)):
            return
        cov = self._cv_covariance(X[lo:n], tc, fit)
        self._cv_p[i], self._cv_v[i] = fit.landmark, fit.velocity
        self._cv_b[i] = fit.bias if self._with_bias else 0.0
        self._cv_t[i] = self._t_last
        self._cv_lists[i] = (fit.landmark.tolist(), fit.velocity.tolist(), float(self._cv_b[i]), self._t_last)
        self._cv_cov[i] = cov
        pos = np.diag(cov)[:m]
        self._cv_worst[i] = math.sqrt(max(float(np.max(pos)), 0.0)) if np.all(np.isfinite(cov)) else math.inf
        self._cv_has[i] = True
        if was:
            self._cv_err[i], self._cv_ready[i] = err, ready

    def _cv_choose(self) -> None:
        """The window of the least expected squared error: its prediction error (the misfit of the
        constant-velocity model over it, with the noise all share) squared, plus its
        worst-direction variance (a short window predicts well along the ranges while leaving
        the landmark undetermined across them); the longest before any comparison."""
        fitted = [i for i in range(len(_CV_WINDOWS)) if self._cv_has[i]]
        self._cv_any = bool(fitted)
        if fitted:
            err, worst = self._cv_err, self._cv_worst
            compared = [i for i in fitted if self._cv_ready[i]]
            self._cv_best = (min(compared, key=lambda i: (err[i] * err[i] + worst[i] * worst[i], -i))
                             if compared else fitted[-1])

    def _cv_schedule(self) -> None:
        """While the landmark moves: re-solve every window (every 0.1 compare_time), then choose."""
        if self._t_last < self._cv_due:
            return
        self._cv_due = self._t_last + _CV_EVERY * self.compare_time
        for i in range(len(_CV_WINDOWS)):
            self._cv_solve(i, True)
        self._cv_choose()

    def _cv_static_schedule(self) -> None:
        """While the landmark is static (in the odometry's frame, which drifts): the window most
        overdue, if due, is re-solved, then the choice is made. The published window is due every
        0.1 compare_time (as while the landmark moves: it is extrapolated on), the others every
        ``_CV_STATIC_EVERY`` times their own length (a solve per window of new data, not per
        reading: the cost). Candidates are compared at every reading on their extrapolation
        since their last solve, so a stale one predicts worse and is not chosen: the slower
        cadence costs a candidate its chances, not the published estimate its freshness."""
        if self._t_last < self._cv_next:
            return
        self._cv_plan()
        if self._t_last < self._cv_next:
            return
        i = self._cv_next_window
        self._cv_tried[i] = self._t_last
        self._cv_solve(i, False)
        self._cv_choose()
        self._cv_plan()

    def _cv_plan(self) -> None:
        """When the next window is due while static, and which (see :meth:`_cv_static_schedule`)."""
        best, pub = self._cv_best, self._cv_pub
        self._cv_next, self._cv_next_window = math.inf, 0
        for j, f in enumerate(_CV_WINDOWS):
            every = _CV_EVERY if (pub and j == best) else _CV_STATIC_EVERY * f
            due = self._cv_tried[j] + every * self.compare_time
            if due < self._cv_next:
                self._cv_next, self._cv_next_window = due, j

    def _cv_covariance(self, X: NDArray[np.float64], tc: NDArray[np.float64], fit: Fit) -> NDArray[np.float64]:
        """Covariance of a window's (p0, v) at its solve time: s^2 (J'WJ + bias prior)^-1 n / n_eff."""
        m = self.m
        n = X.shape[0]
        diff = X - fit.landmark - tc[:, None] * fit.velocity
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-9)
        k = 2 * m + (1 if self._with_bias else 0)
        J = np.empty((n, k))
        J[:, :m] = -diff / dist[:, None]
        J[:, m : 2 * m] = J[:, :m] * tc[:, None]
        if self._with_bias:
            J[:, -1] = 1.0
        n_eff = effective_count(fit.residuals, fit.weights, resolution=_RESOLUTION * self.scale_floor)
        tau = n / max(n_eff, 1.0)
        s = max(fit.scale, self.scale_floor)
        H = (J * fit.weights[:, None]).T @ J
        if self._with_bias:
            H[-1, -1] += s * s * tau / (self.bias_std * self.bias_std)
        H += 1e-9 * max(float(np.trace(H)), 1e-12) * np.eye(k)
        try:
            P = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return np.full((2 * m, 2 * m), math.inf)
        cov = s * s * tau * P[: 2 * m, : 2 * m]
        return np.asarray(0.5 * (cov + cov.T)) if np.all(np.isfinite(cov)) else np.full((2 * m, 2 * m), math.inf)

    # -- data -----------------------------------------------------------------------------
    def _store(self, x: NDArray[np.float64], r: float, t: float) -> None:
        n = self._n
        if n == self._R.shape[0]:
            if n >= self.max_readings:
                keep = n // 2
                self._X[:keep] = self._X[n - keep : n]
                self._R[:keep] = self._R[n - keep : n]
                self._T[:keep] = self._T[n - keep : n]
                n = self._n = keep
                self._n_solved = min(self._n_solved, keep)
                self._n_restart = min(self._n_restart, keep)
            else:
                cap = min(2 * n, self.max_readings)
                self._X = np.concatenate([self._X, np.zeros((cap - n, self.m))])
                self._R = np.concatenate([self._R, np.zeros(cap - n)])
                self._T = np.concatenate([self._T, np.zeros(cap - n)])
        self._X[n] = x
        self._R[n] = r
        self._T[n] = t
        self._n = n + 1

    # -- the recursion between solves ----------------------------------------------------------
    def _recursive(self, x: list[float], r: float) -> None:
        """One recursive-least-squares step (scalar Python: k <= 4 unknowns, cheaper than numpy).

        The sums are ``sum`` over ``map(operator.mul, ...)``, in index order: the arithmetic of
        explicit loops, at a third of the cost of list comprehensions in CPython.
        """
        P = self._Pl
        if P is None:
            return
        p = self._pl
        diff = list(map(_sub, x, p))
        dist = math.sqrt(sum(map(_mul, diff, diff)))
        if dist < 1e-9:
            return
        b = self._b
        e = r - dist - b
        a = abs(e) / self._s
        if a > _THRESHOLD:
            return
        w = 1.0 if a <= _HUBER else _HUBER / a
        h = [-d / dist for d in diff]  # d(range)/dp
        if self._with_bias:
            h.append(1.0)
        Ph = [sum(map(_mul, row, h)) for row in P]
        denom = 1.0 / w + sum(map(_mul, h, Ph))
        K = [v / denom for v in Ph]
        for i in range(self.m):
            p[i] += K[i] * e
        if self._with_bias:
            self._b = b + K[-1] * e
        self._Pl = [list(map(_sub, row, map(Ki.__mul__, Ph))) for row, Ki in zip(P, K, strict=True)]
        self._p = np.array(p)
        self._P_stale = True

    # -- exact solves ---------------------------------------------------------------------------
    def _schedule(self) -> None:
        n = self._n
        need = self.m + 3
        if n < need:
            return
        if not self._solved or n >= self._n_solved * (1.0 + self.refit_growth):
            self._solve(full=not self._solved or n >= self.restart_growth * self._n_restart)

    def _gn(self, X: NDArray[np.float64], R: NDArray[np.float64], p: NDArray[np.float64], b: float, bias: bool,
            iterations: int, **kw: Any) -> Fit:
        # Steps below 0.1 mm are immaterial against a range noise of centimetres.
        # The bias is fitted under its prior (MAP), weighed as the criterion weighs it: the
        # loss counts n_eff of the n readings, so the prior counts n / n_eff times as much per
        # unit of loss (tau, the last solve's n / n_eff).
        return lean_gauss_newton(X, R, p, b if bias else 0.0, with_bias=bias, iterations=iterations,
                                 floor=self.scale_floor, tolerance=1e-4,
                                 bias_precision=self._tau / self.bias_std**2, **kw)

    def _map_loss(self, fit: Fit, scale: float, bias: bool) -> float:
        """The fit's loss on ``scale`` plus the bias prior's, in loss units (the MAP objective)."""
        loss = fit.loss(scale, _HUBER, _THRESHOLD)
        return loss + 0.5 * self._tau * (fit.bias / self.bias_std) ** 2 if bias else loss

    def _solve(self, full: bool) -> None:
        n = self._n
        X, R, T = self._X[:n], self._R[:n], self._T[:n]
        m = self.m
        self._n_solved = n
        # Each model warm-starts from its own last solution (the one not selected keeps its
        # basin too); a restart adds the robust linear start and the fallback's estimate.
        first = bool(self.estimate_bias)
        cands: list[tuple[NDArray[np.float64], float | None]] = []
        if self._pb is not None and first:
            cands.append((self._pb, self._bb))
        if self._solved:
            cands.append((self._p.copy(), self._b if self._with_bias else None))
        if full:
            self._n_restart = n
            # The robust linear start (its mirror image is the planar test's business).
            cands.append((starts(X, R, linear_iterations=10, mirrors=False)[0], None))
            fb = self._x_last - self.fallback.estimate
            if np.all(np.isfinite(fb)):
                cands.append((fb, None))
        elif len(cands) > 1:
            cands = cands[:1]
        # (a start that repeats an earlier one to within 1 mm adds nothing)
        unique: list[tuple[NDArray[np.float64], float | None]] = []
        for c, b in cands:
            if all(float(np.max(np.abs(c - u))) > 1e-3 for u, _ in unique):
                unique.append((c, b))
        cands = unique
        iters = 8 if full else 3
        fits: dict[bool, Fit] = {}
        # The richer model is searched from every start; the simpler one from its solution
        # (and from its own previous one), so a full solve costs one multi-start search.
        trial = []
        for c, b in cands:
            b0 = (b if b is not None else start_bias(X, R, c)) if first else 0.0
            trial.append(self._gn(X, R, c, b0, first, iters))
        trial = [f for f in trial if np.all(np.isfinite(f.landmark)) and math.isfinite(f.bias)]
        if trial:
            s_ref = min(f.scale for f in trial)
            fits[first] = min(trial, key=lambda f: self._map_loss(f, s_ref, first))
            if first:
                self._pb, self._bb = fits[True].landmark.copy(), float(fits[True].bias)
        if first:
            # Warm: from its own last solution only; at a restart also from the biased model's.
            starts_nb = [] if self._pnb is None else [self._pnb]
            if (full or not starts_nb) and True in fits:
                starts_nb.append(fits[True].landmark)
            trial = [self._gn(X, R, c, 0.0, False, iters) for c in starts_nb]
            trial = [f for f in trial if np.all(np.isfinite(f.landmark))]
            if trial:
                s_ref = min(f.scale for f in trial)
                fits[False] = min(trial, key=lambda f: f.loss(s_ref, _HUBER, _THRESHOLD))
                self._pnb = fits[False].landmark.copy()
        if not fits:
            self._solved = False
            return
        # Model selection on one scale: the smaller of the two fits' robust scales.
        s_ref = min(f.scale for f in fits.values())
        # The noise's correlation is judged under the richest model: the residual structure a
        # simpler, wrong model leaves is not noise and must not shrink n_eff.
        richest = fits[True] if True in fits else fits[False]
        n_eff = effective_count(richest.residuals, richest.weights, resolution=_RESOLUTION * self.scale_floor)
        crit = {bias: bic(f, s_ref, m + int(bias), n_eff, self.criterion) for bias, f in fits.items()}
        if True in crit:
            # The sensor's prior on the bias, b ~ N(0, bias_std^2): -2 log of its density.
            crit[True] += (fits[True].bias / self.bias_std) ** 2
        with_bias = min(crit, key=lambda k: (crit[k], k))
        fit = fits[with_bias]
        self._with_bias = with_bias
        self._p = fit.landmark.copy()
        self._b = float(fit.bias) if with_bias else 0.0
        self._s = max(fit.scale, self.scale_floor)
        self._n_eff = n_eff
        self._tau = n / max(n_eff, 1.0)
        # Time per independent reading: the fallback is fed at this rate (faster readings carry
        # no new information, only correlated error the filter would count as independent).
        self._fb_interval = float(T[-1] - T[0]) / max(n_eff, 1.0)
        self._model = "static+bias" if with_bias else "static"
        # Akaike weights: the other model's share of the evidence moves the published
        # landmark towards its solution (model averaging; no knife edge between the two).
        self._offset = np.zeros(m)
        self._b_offset = 0.0
        other = not with_bias
        if other in crit:
            w_other = 1.0 / (1.0 + math.exp(min(0.5 * (crit[other] - crit[with_bias]), 700.0)))
            self._offset = w_other * (fits[other].landmark - fit.landmark)
            self._b_offset = w_other * ((float(fits[other].bias) if other else 0.0) - self._b)
            self._weight_other = w_other
        if full and self.test_drift and n >= 2 * m + 4:
            # The drift test runs at the restarts; its verdict stands until the next one.
            was = self._moving
            self._moving = self._drift_test(X, R, T, fit, s_ref)
            if self._moving and not was:
                self._cv_reset()
        if self._moving:
            self._model = "moving"
        self._k = m + (1 if with_bias else 0)
        self._P = self._information_inverse(X, R, fit)
        self._P_stale = False
        if full and self._P is not None and self._planar_test(X, R, fit, s_ref, n_eff):
            self._P = self._information_inverse(X, R, fit)  # moved to the mirror image
        self._solved = self._P is not None
        self._Pl = None if self._P is None else self._P.tolist()
        self._pl = [float(v) for v in self._p]
        self._offl = self._offset.tolist()
        if self._solved:
            cov = self._landmark_cov(plane_only=True)
            self._worst = (math.sqrt(max(float(np.max(np.diag(cov))), 0.0)) if np.all(np.isfinite(cov))
                           else math.inf)

    def _information_inverse(self, X: NDArray[np.float64], R: NDArray[np.float64],
                             fit: Fit) -> NDArray[np.float64] | None:
        m = self.m
        diff = X - self._p
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-9)
        J = np.empty((X.shape[0], self._k))
        J[:, :m] = -diff / dist[:, None]
        if self._k > m:
            J[:, m] = 1.0
        H = (J * fit.weights[:, None]).T @ J
        if self._k > m:
            # the bias prior, in these unit-weight units (the covariance is s^2 tau H^-1)
            H[m, m] += self._s**2 * self._tau / self.bias_std**2
        H += 1e-9 * max(float(np.trace(H)), 1e-12) * np.eye(self._k)
        try:
            P = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return None
        return P if np.all(np.isfinite(P)) else None

    def _drift_test(self, X: NDArray[np.float64], R: NDArray[np.float64], T: NDArray[np.float64], static: Fit,
                    s_ref: float) -> bool:
        """True when the constant-velocity landmark has the lower criterion.

        Both models are scored on the moving model's scale and n_eff (the richer model's
        residuals are the ones that show the noise, not the misfit).
        """
        if static.scale <= self.range_std:
            return False  # the condition below cannot hold (s_cv >= 0): no need to fit
        tc = T - T[-1]
        cv = self._gn(X, R, static.landmark, static.bias, self._with_bias, 8, t=tc, velocity=np.zeros(self.m))
        if not (np.all(np.isfinite(cv.landmark)) and np.all(np.isfinite(cv.velocity))):
            return False
        n_eff = effective_count(cv.residuals, cv.weights, resolution=_RESOLUTION * self.scale_floor)
        scale = min(s_ref, cv.scale)
        k = self.m + int(self._with_bias)
        # BIC, whatever the bias criterion: declaring the landmark moving is a structural decision
        # (it drops the static fit), so it takes the consistent criterion, not the predictive one.
        # And a condition from the sensor: the motion must explain at least the range noise's
        # variance (s_static^2 > s_cv^2 + range_std^2). Slow, direction-dependent ranging
        # errors let a moving model fit static anchors a little better, never by that much.
        if static.scale**2 <= cv.scale**2 + self.range_std**2:
            return False
        return bool(bic(cv, scale, k + self.m, n_eff, "bic") < bic(static, scale, k, n_eff, "bic"))

    def _planar_test(self, X: NDArray[np.float64], R: NDArray[np.float64], fit: Fit, s_ref: float,
                     n_eff: float) -> bool:
        """Set :attr:`planar_ambiguous`; True when the fit moved to its mirror image."""
        self._ambiguous = False
        if self.m < 3:
            return False
        centre = X.mean(axis=0)
        _, _, vt = np.linalg.svd(X - centre, full_matrices=False)
        normal = vt[-1]
        h = float((self._p - centre) @ normal)
        self._normal, self._centre = normal, centre
        # The fit's own std along the normal: a mirror image within it cannot be told apart.
        assert self._P is not None
        var_h = self._s**2 * (self._n / max(n_eff, 1.0)) * float(normal @ self._P[: self.m, : self.m] @ normal)
        if not math.isfinite(var_h) or var_h >= h * h:
            self._ambiguous = True
            return False
        mirror = self._p - 2.0 * h * normal
        mfit = self._gn(X, R, mirror, self._b, self._with_bias, 4)
        if not np.all(np.isfinite(mfit.landmark)):
            return False
        if float(np.linalg.norm(mfit.landmark - self._p)) < abs(h):
            return False  # the mirror image is no minimum: it slid back (the data tell the sides apart)
        k = self.m + int(self._with_bias)
        gap = bic(mfit, s_ref, k, n_eff, self.criterion) - bic(fit, s_ref, k, n_eff, self.criterion)
        decisive = math.log(max(n_eff, 1.0))
        if gap < -decisive:
            # The mirror is decisively better: move there (the search had missed it).
            self._offset = np.zeros(self.m)
            self._b_offset = 0.0
            self._p = mfit.landmark.copy()
            self._b = float(mfit.bias) if self._with_bias else 0.0
            return True
        self._ambiguous = abs(gap) < decisive
        return False

    # -- publication ------------------------------------------------------------------------
    def _published_landmark(self) -> NDArray[np.float64]:
        if self._window_published():
            return self._cv_landmark(self._cv_best, self._t_last)
        return self._p + self._offset

    def _landmark_cov(self, plane_only: bool = False) -> NDArray[np.float64]:
        m = self.m
        if self._P_stale and self._Pl is not None:
            self._P = np.array(self._Pl)
            self._P_stale = False
        if self._P is None:
            return np.full((m, m), math.inf)
        inflate = self._n / max(self._n_eff, 1.0)
        cov = self._s**2 * inflate * self._P[:m, :m]
        cov = 0.5 * (cov + cov.T)
        if self._ambiguous:
            nn = np.outer(self._normal, self._normal)
            if plane_only:
                # What the trajectory's plane can tell: the in-plane part of the covariance.
                proj = np.eye(m) - nn
                return np.asarray(proj @ cov @ proj)
            h = float((self._p - self._centre) @ self._normal)
            cov = cov + h * h * nn
        return np.asarray(cov)

    def _decide(self, d: float) -> None:
        if not self._solved:
            self._use_fit = False
            return
        limit = d if math.isfinite(d) and d > 0 else math.inf
        i = self._cv_best
        ready = bool(self._cv_has[i] and self._cv_ready[i])
        if self._model == "moving":
            # The moving landmark's fit: informative, and predicting better than the fallback.
            self._cv_pub = True
            self._cv_next = -math.inf  # re-planned if the landmark is declared static again
            self._use_fit = ready and self._cv_worst[i] < limit and self._cv_err[i] <= self._err_fb
            return
        # A static landmark in the odometry's frame still moves as the odometry drifts (a random
        # walk): the chosen window is published while its expected squared error is below the
        # static fit's, each its prequential error squared plus its worst-direction variance
        # (the static fit's within the trajectory's plane, the worst at its last solve: the
        # recursion only adds information since).
        e, w = self._cv_err[i], self._cv_worst[i]
        pub = ready and e * e + w * w < self._err_fit * self._err_fit + self._worst * self._worst
        if pub != self._cv_pub:
            self._cv_pub = pub
            self._cv_next = -math.inf  # the published window is due sooner (or no longer)
        if self._cv_pub:
            self._use_fit = w < limit and e <= self._err_fb
            return
        informative = self._worst < limit
        self._use_fit = informative and self._err_fit <= self._err_fb

    def options(self) -> dict[str, Any]:
        """The options this estimator was built with (for reports)."""
        names = ("range_std", "refit_growth", "restart_growth", "compare_time", "compare_clip", "estimate_bias",
                 "test_drift", "max_readings", "scale_floor", "criterion", "bias_std")
        opts: dict[str, Any] = {k: getattr(self, k) for k in names}
        opts["fallback"] = {"name": self.fallback.name, **self.fallback.options()}
        return opts

    def __repr__(self) -> str:
        return f"InformationEstimator({self.options()})"
