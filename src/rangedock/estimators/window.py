"""Causal sliding-window robust least squares ("windowed batch fit") with a drift test."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import ParameterError
from ..params import DockingParams
from .base import Estimator, EstimatorUpdate, FallbackEstimator
from .constants import HUBER, OUTLIER_THRESHOLD
from .lsq import Fit, gauss_newton, start_bias, starts

__all__ = ["WindowedEstimator"]


class WindowedEstimator(FallbackEstimator):
    """Online robust fit of the landmark (and range bias) over a window of past readings.

    The vehicle's own positions x_k in its odometry frame are the running sum of the
    displacements the navigator passes (x_j = x_i + Phi, i the last accepted range), so every
    reading - accepted or not - is a pair (x_k, r_k) at time t_k (steps x T). After each
    reading a few warm-started IRLS Gauss-Newton iterations (Huber weights, residuals beyond
    ``outlier_threshold`` robust scales dropped: :func:`~rangedock.estimators.lsq.gauss_newton`)
    re-solve

        min_{p*, b}  sum_k rho( (r_k - ||x_k - p*|| - b) / s )                  (static model)

    over the last ``window`` readings; q_hat = x_last - p*. This is the offline robust batch
    fit (:func:`~rangedock.estimators.lsq.fit_landmark`, the real-data yardstick), made causal,
    with the per-reading settings of :mod:`~rangedock.estimators.lsq` (O(n) median, bounded
    step halving). Every
    ``restart_every`` readings the fit is restarted from the robust linear start (and its
    mirror images for a flat 3D trajectory) and from the fallback's estimate, keeping the
    lowest truncated-Huber loss, so it cannot stay in a wrong local minimum.

    *Drift test.* Every ``test_every`` readings a constant-velocity model
    p*(t) = p0 + v (t - t_last) is fitted over the last ``test_window`` readings as well; the
    landmark is declared moving when the static model's robust residual scale exceeds the
    constant-velocity one's by ``drift_ratio`` or the fitted speed ||v|| exceeds
    ``drift_speed`` (and static again below ``static_ratio`` and ``static_speed``:
    hysteresis). A static landmark leaves both scales at the noise level (ratio ~1) and
    ||v|| ~ 0.001 m/s on the RCV recordings; the journal's landmark (0.05-0.15 m/s) gives
    metres of static residual over 100 s. (A static fit with a free bias can also absorb a
    moving landmark as one far away with a large negative bias - a plane wave - which is why
    the speed test is needed besides the scale ratio.)

    *Fallback.* While the fallback predicts the ranges better (``compare``), the window is
    too short (``min_readings``), its geometry unobservable (smallest singular value of the
    normalised weighted Jacobian below ``min_sigma``, or the predicted std of the worst
    unknown above ``max_std``: a straight-line approach cannot locate the landmark), |b| is
    implausible (``max_bias``) or the landmark is moving, the estimate is the ``fallback``
    estimator's (the EKF with bias, drift state and gate, whose drift model tracks a moving
    landmark). The fallback sees every reading and decides which ones the navigator counts as
    accepted; the window fit does its own outlier rejection.

    Parameters
    ----------
    params : DockingParams
        T (time per step).
    initial_estimate : array_like, shape (m,), optional
    fallback : Estimator
        The estimator used outside the static, observable regime (required).
    window : int
        Readings kept (default 1500: 150 s at 10 Hz; all of a 160 s RCV sequence).
    min_readings : int
        Readings before the fit is used (default 30).
    min_sigma : float
        Smallest normalised singular value of the Jacobian for the fit to be used (default 0.01).
    max_std : float
        Largest predicted std of the worst-determined unknown, s / sqrt(lambda_min(J'WJ)), for
        the fit to be used [m] (default 0.25).
    max_bias : float
        Largest |b| for the fit to be used [m] (default 1; UWB reads 0.1-0.3 m long). A free
        bias admits a degenerate fit - the landmark far away along the right bearing and a
        large negative bias, a plane wave - that predicts ranges well over a short arc and
        puts the landmark metres off; this rules it out.
    iterations : int
        Gauss-Newton iterations per reading (warm start; default 2).
    restart_every : int
        Readings between restarts from the robust linear start (default 100).
    test_every, test_window : int
        Readings between drift tests (default 20) and the readings a test uses (default 1000).
    drift_ratio, static_ratio : float
        Hysteresis of the drift test on s_static / s_cv (defaults 1.5 and 1.2).
    drift_speed, static_speed : float
        Hysteresis of the drift test on ||v_cv|| [m/s] (defaults 0.03 and 0.015): the landmark
        is moving when either test says so, static again when both say static.
    compare, compare_readings, compare_clip
        Also require the fit to predict the ranges at least as well as the fallback: the mean
        one-step-ahead prediction error |r_k - r_hat_k| of each (clipped at ``compare_clip``
        [m], exponentially averaged over about ``compare_readings`` readings), computed before
        either sees the reading. Odometry that drifts as a random walk moves the landmark in
        the odometry frame, and a long window then lags where a filter follows. Default on,
        100 readings, 1 m.
    estimate_bias : bool
        Fit the range bias b (default True).
    huber, outlier_threshold, scale_floor
        Huber threshold and outlier threshold [robust scales], smallest robust scale [m].
    """

    name = "window"
    OPTIONS = (
        "window", "min_readings", "min_sigma", "max_std", "max_bias", "iterations", "restart_every",
        "test_every", "test_window", "drift_ratio", "static_ratio", "drift_speed", "static_speed", "compare",
        "compare_readings", "compare_clip", "estimate_bias", "huber", "outlier_threshold", "scale_floor",
    )

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        fallback: Estimator,
        window: int = 1500,
        min_readings: int = 30,
        min_sigma: float = 0.01,
        max_std: float = 0.25,
        max_bias: float = 1.0,
        iterations: int = 2,
        restart_every: int = 100,
        test_every: int = 20,
        test_window: int = 1000,
        drift_ratio: float = 1.5,
        static_ratio: float = 1.2,
        drift_speed: float = 0.03,
        static_speed: float = 0.015,
        compare: bool = True,
        compare_readings: int = 100,
        compare_clip: float = 1.0,
        estimate_bias: bool = True,
        huber: float = HUBER,
        outlier_threshold: float = OUTLIER_THRESHOLD,
        scale_floor: float = 0.01,
    ) -> None:
        super().__init__(params, fallback)
        m = self.m
        self.window = check.count(window, "window", minimum=2 * m + 3)
        self.min_readings = check.count(min_readings, "min_readings", minimum=m + 2)
        self.iterations = check.count(iterations, "iterations", minimum=1)
        self.restart_every = check.count(restart_every, "restart_every", minimum=1)
        self.test_every = check.count(test_every, "test_every", minimum=1)
        self.test_window = check.count(test_window, "test_window", minimum=2 * m + 3)
        self.min_sigma = check.real(min_sigma, "min_sigma", minimum=0.0, hint="; 0.01 is the default")
        self.drift_ratio = check.real(drift_ratio, "drift_ratio")
        self.static_ratio = check.real(static_ratio, "static_ratio")
        if not (1.0 <= self.static_ratio <= self.drift_ratio):
            raise ParameterError(
                f"need 1 <= static_ratio <= drift_ratio, got {static_ratio!r} and {drift_ratio!r} (defaults 1.2, 1.5)"
            )
        self.scale_floor = check.real(scale_floor, "scale_floor", minimum=0.0, strict=True, hint=" [m]")
        self.huber = check.real(huber, "huber", minimum=0.0, strict=True)
        self.outlier_threshold = check.real(outlier_threshold, "outlier_threshold")
        if not self.outlier_threshold > self.huber:
            raise ParameterError(
                f"need 0 < huber < outlier_threshold, got {huber!r} and {outlier_threshold!r} (defaults 1.345, 4)"
            )
        self.max_std = check.real(max_std, "max_std", minimum=0.0, strict=True, hint=" [m]; 0.25 is the default")
        self.max_bias = check.real(max_bias, "max_bias", minimum=0.0, strict=True, hint=" [m]; 1.0 is the default")
        self.drift_speed = check.real(drift_speed, "drift_speed")
        self.static_speed = check.real(static_speed, "static_speed")
        if not (0 < self.static_speed <= self.drift_speed):
            raise ParameterError(
                f"need 0 < static_speed <= drift_speed [m/s], got {static_speed!r} and {drift_speed!r} "
                "(defaults 0.015, 0.03)"
            )
        self.compare = bool(compare)
        self.compare_readings = check.count(compare_readings, "compare_readings", minimum=1)
        self._compare_rate = 1.0 / self.compare_readings
        self.compare_clip = check.real(compare_clip, "compare_clip", minimum=0.0, strict=True, hint=" [m]")
        self.estimate_bias = bool(estimate_bias)
        q0 = np.zeros(m) if initial_estimate is None else np.array(initial_estimate, dtype=float)
        self.reset(q0)

    # -- state ----------------------------------------------------------------------------
    @property
    def estimate(self) -> NDArray[np.float64]:
        if self._use_fit:
            return self._x_last - self._p
        return self.fallback.estimate

    @property
    def using_fit(self) -> bool:
        """True while the estimate comes from the window fit (static, observable)."""
        return self._use_fit

    @property
    def moving(self) -> bool:
        """The drift test's verdict: True when the landmark looks like it moves."""
        return self._moving

    @property
    def bias(self) -> float:
        """b_hat [m] of the window fit (the fallback's while it is in use)."""
        return self._b if self._use_fit else float(self.fallback.bias)

    @property
    def last_fit(self) -> Fit | None:
        """The last static fit (None before ``min_readings``)."""
        return self._fit

    @property
    def drift_ratio_last(self) -> float:
        """s_static / s_cv of the last drift test (nan before the first)."""
        return self._ratio

    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        q0 = np.array(initial_estimate, dtype=float)
        self.fallback.reset(q0.copy())
        m = self.m
        self._X = np.zeros((self.window, m))
        self._R = np.zeros(self.window)
        self._T = np.zeros(self.window)
        self._n = 0
        self._head = 0
        self._x_last = np.zeros(m)
        self._t_last = 0.0
        self._p = -q0
        self._b = 0.0
        self._fit: Fit | None = None
        self._cv: Fit | None = None
        self._cv_time = 0.0
        self._use_fit = False
        self._moving = False
        self._ratio = math.nan
        self._since_restart = 0
        self._since_test = 0
        self._err_fit = 0.0
        self._err_fb = 0.0

    def initialize(self, distance: float) -> None:
        self.fallback.initialize(distance)
        self._store(self._x_last, float(distance), self._t_last)

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        x = self._x_last + np.asarray(displacement, dtype=float)
        t = self._t_last + max(int(steps), 1) * self.params.period
        d = float(distance)
        if self.compare and self._fit is not None and math.isfinite(d):
            # One-step-ahead range prediction of both, before either sees the reading.
            q_fb = self.fallback.estimate + np.asarray(displacement, dtype=float)
            e_fb = abs(d - math.sqrt(float(q_fb @ q_fb)) - float(self.fallback.bias))
            diff = x - self._p
            e_fit = abs(d - math.sqrt(float(diff @ diff)) - self._b)
            if math.isfinite(e_fb) and math.isfinite(e_fit):
                a = self._compare_rate
                self._err_fb += a * (min(e_fb, self.compare_clip) - self._err_fb)
                self._err_fit += a * (min(e_fit, self.compare_clip) - self._err_fit)
        result = self.fallback.update(distance, previous_distance, displacement, steps)
        if math.isfinite(d) and np.all(np.isfinite(x)):
            self._store(x, d, t)
        if result.accepted:
            self._x_last = x
            self._t_last = t
        self._refit()
        return result

    # -- the fit --------------------------------------------------------------------------
    def _store(self, x: NDArray[np.float64], r: float, t: float) -> None:
        i = self._head
        self._X[i] = x
        self._R[i] = r
        self._T[i] = t
        self._head = (i + 1) % self.window
        self._n = min(self._n + 1, self.window)

    def _data(self, last: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        n = self._n
        if last is None or last >= n:
            if n < self.window:
                return self._X[:n], self._R[:n], self._T[:n]
            return self._X, self._R, self._T
        idx = (self._head - 1 - np.arange(last)) % self.window
        return self._X[idx], self._R[idx], self._T[idx]

    def _gn(self, X: NDArray[np.float64], R: NDArray[np.float64], p: NDArray[np.float64], b: float,
            iterations: int, **kw: Any) -> Fit:
        fit = gauss_newton(
            X, R, p, b if self.estimate_bias else 0.0, with_bias=self.estimate_bias, iterations=iterations,
            huber=self.huber, threshold=self.outlier_threshold, floor=self.scale_floor, **kw,
        )
        return fit

    def _refit(self) -> None:
        if self._n < self.min_readings:
            self._use_fit = False
            return
        X, R, _ = self._data()
        self._since_restart += 1
        if self._fit is None or self._since_restart >= self.restart_every:
            self._since_restart = 0
            candidates = starts(X, R)
            fb = self._x_last - self.fallback.estimate
            if np.all(np.isfinite(fb)):
                candidates.append(fb)
            if self._fit is not None:
                candidates.append(self._p)
            fits = []
            for c in candidates:
                b0 = start_bias(X, R, c) if self.estimate_bias else 0.0
                fits.append(self._gn(X, R, c, b0, 8))
            fits = [f for f in fits if np.all(np.isfinite(f.landmark)) and math.isfinite(f.bias)]
            if not fits:
                self._use_fit = False
                return
            s_ref = min(f.scale for f in fits)
            fit = min(fits, key=lambda f: f.loss(s_ref, self.huber, self.outlier_threshold))
        else:
            fit = self._gn(X, R, self._p, self._b, self.iterations)
        if not (np.all(np.isfinite(fit.landmark)) and math.isfinite(fit.bias)):
            self._fit = None
            self._use_fit = False
            return
        self._fit = fit
        self._p = fit.landmark
        self._b = fit.bias
        self._since_test += 1
        if self._since_test >= self.test_every:
            self._since_test = 0
            self._drift_test()
        better = not self.compare or self._err_fit <= self._err_fb
        self._use_fit = (
            fit.sigma_min >= self.min_sigma and fit.std <= self.max_std and abs(fit.bias) <= self.max_bias
            and not self._moving and better
        )

    def _drift_test(self) -> None:
        X, R, T = self._data(self.test_window)
        tc = T - self._t_last
        # Two starts: the last constant-velocity fit carried forward, and the static fit (v = 0);
        # the better one on a common scale is kept, so a wrong early solution cannot persist.
        fits = [self._gn(X, R, self._p, self._b, 4, t=tc, velocity=np.zeros(self.m))]
        if self._cv is not None:
            p0 = self._cv.landmark + self._cv.velocity * (self._t_last - self._cv_time)
            fits.append(self._gn(X, R, p0, self._cv.bias, 3, t=tc, velocity=self._cv.velocity))
        fits = [f for f in fits if np.all(np.isfinite(f.landmark)) and np.all(np.isfinite(f.velocity))]
        if not fits:
            self._cv = None
            return
        s_ref = min(f.scale for f in fits)
        cv = min(fits, key=lambda f: f.loss(s_ref, self.huber, self.outlier_threshold))
        self._cv, self._cv_time = cv, self._t_last
        static = self._fit if len(R) >= self._n else self._gn(X, R, self._p, self._b, 1)
        assert static is not None
        self._ratio = static.scale / cv.scale
        # The speed counts only when the moving model actually fits better than the static one.
        speed = float(np.linalg.norm(cv.velocity)) if self._ratio > 1.0 else 0.0
        if self._moving:
            self._moving = self._ratio > self.static_ratio or speed > self.static_speed
        else:
            self._moving = self._ratio > self.drift_ratio or speed > self.drift_speed
