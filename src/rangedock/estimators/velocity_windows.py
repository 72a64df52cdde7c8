"""The constant-velocity windows of :class:`~rangedock.estimators.info.InformationEstimator`.

A constant-velocity landmark p0 + v t fitted (robust Gauss-Newton) over each of the last 1, 2
and 4 ``compare_time`` seconds (:data:`~rangedock.estimators.constants.CV_WINDOWS`): a local
model, whose validity time depends on the landmark's acceleration, which is not known. Each
window keeps its prequential (one-step-ahead) prediction error; the chosen one is the window of
least expected squared error, that error squared plus its worst-direction variance. While the
landmark moves every window is re-solved every 0.1 ``compare_time``; while it is static the
published one is, and the others once per their own length. The module docstring of
:mod:`.info` says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .constants import CV_EVERY, CV_STATIC_EVERY, CV_WINDOWS, RESOLUTION
from .criteria import effective_count
from .growing_fit import GrowingFit
from .lsq import Fit

__all__ = ["VelocityWindows"]


class VelocityWindows:
    """The windows over the readings of ``fit`` (a :class:`~rangedock.estimators.growing_fit.GrowingFit`).

    Per window i: :attr:`has` (fitted), :attr:`p`, :attr:`v`, :attr:`b`, :attr:`t` (the
    landmark at its solve time t, its velocity and bias), :attr:`cov` (of (p0, v) at the solve
    time), :attr:`err` (its prequential error), :attr:`worst` (its worst std) and :attr:`ready`
    (it has predicted a reading since it was first fitted); :attr:`best` the chosen window,
    :attr:`published` whether the estimator publishes it, :attr:`any` whether one is fitted.
    A solve whose landmark is faster than ``max_speed`` [m/s] (None: no bound) is dropped like one
    that failed (counted in :attr:`too_fast`): while the landmark is close to the vehicle's path
    the ranges of a short window are fitted about as well by a landmark that moves with the
    vehicle, which the vehicle would chase for ever.
    The per-window scalars are lists of Python floats and bools: they are read at every reading,
    and a numpy scalar costs several times as much per operation.
    """

    def __init__(self, fit: GrowingFit, *, compare_time: float, compare_clip: float,
                 max_speed: float | None = None) -> None:
        self.fit = fit
        self.max_speed = max_speed
        self.m = fit.m
        self.compare_time = compare_time
        self.compare_clip = compare_clip
        self.clear()

    def clear(self) -> None:
        """Forget everything (the estimator's reset)."""
        k = len(CV_WINDOWS)
        self.p = np.zeros((k, self.m))
        self.v = np.zeros((k, self.m))
        self.b = [0.0] * k
        self.t = [0.0] * k
        self.cov: list[NDArray[np.float64] | None] = [None] * k
        self.too_fast = 0  # solves dropped for a landmark faster than max_speed
        self.reset()

    def reset(self) -> None:
        """Forget every window's fit, error and schedule (the solutions are kept, unused): the
        windows start afresh when the landmark is declared moving."""
        k = len(CV_WINDOWS)
        self.has = [False] * k
        self.err = [0.0] * k
        self.worst = [math.inf] * k
        self.ready = [False] * k
        self._tried = [-math.inf] * k  # while static: when each was last solved or tried
        self._due = -math.inf  # while moving: the next solve of all
        self._next = -math.inf  # while static: the next solve (re-planned at the next static schedule)
        self._next_window = 0
        self.best = k - 1
        self.published = False  # the published estimate is the chosen window's
        self.any = False  # some window is fitted (kept by _choose: any(has))
        # each window's (p0, v, b, solve time) as Python floats, for the per-reading prequential
        self._lists: list[tuple[list[float], list[float], float, float]] = [([], [], 0.0, 0.0)] * k

    def landmark(self, i: int, t: float) -> NDArray[np.float64]:
        """Window i's landmark at time t: p0 + v (t - t_solve)."""
        return self.p[i] + self.v[i] * (t - self.t[i])

    def length(self, i: int) -> float:
        """Window i's length [s]."""
        return CV_WINDOWS[i] * self.compare_time

    def publish(self, flag: bool) -> None:
        """The estimator publishes the chosen window (or no longer): its solve is due sooner (or not)."""
        self.published = flag
        self._next = -math.inf

    def prequential(self, x: list[float], d: float, t: float, dt: float) -> float:
        """Every window's one-step-ahead prediction error at time t (averaged over compare_time);
        returns the chosen window's."""
        a0 = 1.0 - math.exp(-dt / self.compare_time)
        out = math.inf
        clip = self.compare_clip
        for i, (p, v, b, t0) in enumerate(self._lists):
            if not self.has[i]:
                continue
            dtc = t - t0
            e = abs(d - math.dist(x, [c + w * dtc for c, w in zip(p, v, strict=True)]) - b)
            if math.isfinite(e):
                # each window's average starts at its own first prediction (not at 0)
                a = a0 if self.ready[i] else 1.0
                self.ready[i] = True
                self.err[i] += a * (min(e, clip) - self.err[i])
            if i == self.best:
                out = e
        return out

    # -- schedules ----------------------------------------------------------------------------
    def schedule(self, t_last: float, fallback_start: Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]]
                 ) -> None:
        """While the landmark moves: re-solve every window (every 0.1 compare_time), then choose;
        ``fallback_start()`` is (p0, v0) of the fallback, a fresh window's start."""
        if t_last < self._due:
            return
        self._due = t_last + CV_EVERY * self.compare_time
        for i in range(len(CV_WINDOWS)):
            self._solve(i, t_last, fallback_start)
        self._choose()

    def static_schedule(self, t_last: float) -> None:
        """While the landmark is static (in the odometry's frame, which drifts): the window most
        overdue, if due, is re-solved, then the choice is made. The published window is due every
        0.1 compare_time (as while the landmark moves: it is extrapolated on), the others every
        ``CV_STATIC_EVERY`` times their own length (a solve per window of new data, not per
        reading: the cost). Candidates are compared at every reading on their extrapolation
        since their last solve, so a stale one predicts worse and is not chosen: the slower
        cadence costs a candidate its chances, not the published estimate its freshness."""
        if t_last < self._next:
            return
        self._plan()
        if t_last < self._next:
            return
        i = self._next_window
        self._tried[i] = t_last
        self._solve(i, t_last, None)
        self._choose()
        self._plan()

    def _plan(self) -> None:
        """When the next window is due while static, and which (see :meth:`static_schedule`)."""
        best, pub = self.best, self.published
        self._next, self._next_window = math.inf, 0
        for j, f in enumerate(CV_WINDOWS):
            every = CV_EVERY if (pub and j == best) else CV_STATIC_EVERY * f
            due = self._tried[j] + every * self.compare_time
            if due < self._next:
                self._next, self._next_window = due, j

    # -- one window -----------------------------------------------------------------------------
    def _solve(self, i: int, t_last: float,
               fallback_start: Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]] | None) -> None:
        """Re-solve window i over the last ``CV_WINDOWS[i]`` compare_time, warm from its own
        fit; a fresh one starts from the fallback (the landmark moves: the static fit is stale)
        or from the static fit. A window that cannot be re-solved is dropped, not extrapolated on."""
        fit, rd = self.fit, self.fit.readings
        n, m = rd.n, self.m
        X, R, T = rd.X[:n], rd.R[:n], rd.T[:n]
        lo = int(np.searchsorted(T, t_last - self.length(i), side="right"))
        was = bool(self.has[i])
        err, ready = float(self.err[i]), bool(self.ready[i])
        self.has[i] = False
        self.ready[i] = False
        self.err[i] = 0.0
        if n - lo < 2 * m + 3:
            return
        tc = T[lo:n] - t_last
        if was:
            p0, v0, b0, iters = self.landmark(i, t_last), self.v[i].copy(), float(self.b[i]), 3
        elif fallback_start is not None:
            # the fallback's estimate, moved on by the displacement since it was last fed
            p0, v0 = fallback_start()
            b0, iters = fit.b, 8
        else:
            p0, v0, b0, iters = fit.landmark(), np.zeros(m), fit.b, 8
        if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(v0))):
            return
        sol = fit.gn(X[lo:n], R[lo:n], p0, b0, fit.with_bias, iters, t=tc, velocity=v0)
        if not (np.all(np.isfinite(sol.landmark)) and np.all(np.isfinite(sol.velocity))
                and math.isfinite(sol.bias)):
            return
        if self.max_speed is not None and float(sol.velocity @ sol.velocity) > self.max_speed * self.max_speed:
            # a landmark faster than the bound (the fallback's drift-state bound: slower than the
            # vehicle) is no solution but the degenerate one that moves with the vehicle
            self.too_fast += 1
            return
        cov = self._covariance(X[lo:n], tc, sol)
        self.p[i], self.v[i] = sol.landmark, sol.velocity
        self.b[i] = sol.bias if fit.with_bias else 0.0
        self.t[i] = t_last
        self._lists[i] = (sol.landmark.tolist(), sol.velocity.tolist(), float(self.b[i]), t_last)
        self.cov[i] = cov
        pos = np.diag(cov)[:m]
        self.worst[i] = math.sqrt(max(float(np.max(pos)), 0.0)) if np.all(np.isfinite(cov)) else math.inf
        self.has[i] = True
        if was:
            self.err[i], self.ready[i] = err, ready

    def _choose(self) -> None:
        """The window of the least expected squared error: its prediction error (the misfit of the
        constant-velocity model over it, with the noise all share) squared, plus its
        worst-direction variance (a short window predicts well along the ranges while leaving
        the landmark undetermined across them); the longest before any comparison."""
        fitted = [i for i in range(len(CV_WINDOWS)) if self.has[i]]
        self.any = bool(fitted)
        if fitted:
            err, worst = self.err, self.worst
            compared = [i for i in fitted if self.ready[i]]
            self.best = (min(compared, key=lambda i: (err[i] * err[i] + worst[i] * worst[i], -i))
                         if compared else fitted[-1])

    def _covariance(self, X: NDArray[np.float64], tc: NDArray[np.float64], sol: Fit) -> NDArray[np.float64]:
        """Covariance of a window's (p0, v) at its solve time: s^2 (J'WJ + bias prior)^-1 n / n_eff."""
        m = self.m
        fit = self.fit
        n = X.shape[0]
        diff = X - sol.landmark - tc[:, None] * sol.velocity
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-9)
        k = 2 * m + (1 if fit.with_bias else 0)
        J = np.empty((n, k))
        J[:, :m] = -diff / dist[:, None]
        J[:, m : 2 * m] = J[:, :m] * tc[:, None]
        if fit.with_bias:
            J[:, -1] = 1.0
        n_eff = effective_count(sol.residuals, sol.weights, resolution=RESOLUTION * fit.scale_floor)
        tau = n / max(n_eff, 1.0)
        s = max(sol.scale, fit.scale_floor)
        H = (J * sol.weights[:, None]).T @ J
        if fit.with_bias:
            H[-1, -1] += s * s * tau / (fit.bias_std * fit.bias_std)
        H += 1e-9 * max(float(np.trace(H)), 1e-12) * np.eye(k)
        try:
            P = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return np.full((2 * m, 2 * m), math.inf)
        cov = s * s * tau * P[: 2 * m, : 2 * m]
        return np.asarray(0.5 * (cov + cov.T)) if np.all(np.isfinite(cov)) else np.full((2 * m, 2 * m), math.inf)
