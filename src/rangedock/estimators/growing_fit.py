"""The growing-window static fit of :class:`~rangedock.estimators.info.InformationEstimator`.

:class:`Readings` stores every reading since the start (the memory bound ``max_readings`` drops the
oldest half). :class:`GrowingFit` locates a static landmark from all of them: a recursive
information (RLS) update per reading at the current linearisation, and exact robust
Gauss-Newton re-solves on a geometric schedule, each with the model selection (bias or not, by
the information criterion, with Akaike-weight averaging of the two), and at the restarts the
drift test (is the landmark moving?) and the planar-ambiguity test (is the height above the
trajectory's plane observable?). The module docstring of :mod:`.info` says why each is so.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from operator import mul as _mul
from operator import sub as _sub
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .constants import HUBER, OUTLIER_THRESHOLD, RESOLUTION
from .criteria import bic, effective_count
from .lsq import Fit, lean_gauss_newton, start_bias, starts

__all__ = ["Readings", "GrowingFit"]


class Readings:
    """The stored readings: positions ``X`` (n, m), ranges ``R`` and times ``T`` (n,), in arrival order.

    The arrays grow by doubling from 256 rows up to ``max_readings``; a reading beyond that drops
    the oldest half. ``X[:n]``, ``R[:n]``, ``T[:n]`` are the readings held.
    """

    def __init__(self, m: int, max_readings: int) -> None:
        self.m = m
        self.max_readings = max_readings
        self.clear()

    def clear(self) -> None:
        cap = 256
        self.X = np.zeros((cap, self.m))
        self.R = np.zeros(cap)
        self.T = np.zeros(cap)
        self.n = 0

    def add(self, x: NDArray[np.float64], r: float, t: float) -> int | None:
        """Store one reading; returns the number of readings kept when the oldest half was dropped."""
        n = self.n
        kept = None
        if n == self.R.shape[0]:
            if n >= self.max_readings:
                keep = n // 2
                self.X[:keep] = self.X[n - keep : n]
                self.R[:keep] = self.R[n - keep : n]
                self.T[:keep] = self.T[n - keep : n]
                n = self.n = kept = keep
            else:
                cap = min(2 * n, self.max_readings)
                self.X = np.concatenate([self.X, np.zeros((cap - n, self.m))])
                self.R = np.concatenate([self.R, np.zeros(cap - n)])
                self.T = np.concatenate([self.T, np.zeros(cap - n)])
        self.X[n] = x
        self.R[n] = r
        self.T[n] = t
        self.n = n + 1
        return kept


class GrowingFit:
    """The static landmark fitted to every stored reading (see the module docstring).

    The settings are :class:`~rangedock.estimators.info.InformationEstimator`'s of the same names.
    What the estimator and the windows read: :attr:`p` and :attr:`b` (the selected model's
    solution, moved on by the recursion), :attr:`offset` and :attr:`b_offset` (the other model's
    share, so the published landmark is ``p + offset``), :attr:`with_bias`, :attr:`scale`,
    :attr:`model`, :attr:`moving`, :attr:`ambiguous`, :attr:`n_eff`, :attr:`tau`,
    :attr:`solved`, :attr:`worst` (the in-plane worst std at the last solve) and
    :attr:`interval` (time per independent reading).
    """

    def __init__(self, m: int, *, range_std: float, refit_growth: float, restart_growth: float,
                 scale_floor: float, max_readings: int, criterion: str, bias_std: float,
                 estimate_bias: bool, test_drift: bool) -> None:
        self.m = m
        self.range_std = range_std
        self.refit_growth = refit_growth
        self.restart_growth = restart_growth
        self.scale_floor = scale_floor
        self.criterion = criterion
        self.bias_std = bias_std
        self.estimate_bias = estimate_bias
        self.test_drift = test_drift
        self.readings = Readings(m, max_readings)

    def reset(self, q0: NDArray[np.float64]) -> None:
        m = self.m
        self.readings.clear()
        self.p = -q0
        self.b = 0.0
        self.offset = np.zeros(m)
        self._offl = self.offset.tolist()  # the same as a list (set with the offset by solve)
        self.b_offset = 0.0
        self._weight_other = 0.0
        self._pb: NDArray[np.float64] | None = None  # the biased model's last solution
        self._pnb: NDArray[np.float64] | None = None  # the unbiased model's
        self._bb = 0.0
        self._k = m + 1  # unknowns of the recursion: p and b (b held at 0 without a bias)
        self._P: NDArray[np.float64] | None = None  # (J'WJ + bias prior)^-1 of (p, b), unit weight
        self._Pl: list[list[float]] | None = None  # the same as lists, updated per reading
        self._pl: list[float] = [float(v) for v in self.p]
        self._P_stale = False
        self.scale = self.range_std
        self.with_bias = False
        self.model = "static"
        self.ambiguous = False
        self._normal = np.zeros(m)
        self._centre = np.zeros(m)
        self.moving = False
        self.n_eff = 0.0
        self.tau = 1.0  # n / n_eff of the last solve (the readings' correlation time, in readings)
        self._n_solved = 0
        self._n_restart = 0
        self.solved = False
        self.worst = math.inf
        self.interval = 0.0

    # -- per reading ------------------------------------------------------------------------------
    def store(self, x: NDArray[np.float64], r: float, t: float) -> None:
        kept = self.readings.add(x, r, t)
        if kept is not None:
            self._n_solved = min(self._n_solved, kept)
            self._n_restart = min(self._n_restart, kept)

    def prediction_error(self, x: list[float], d: float) -> float:
        """|d - predicted range| of the published landmark p + offset (Python floats: per reading)."""
        dist = math.sqrt(sum([(a - (c + o)) ** 2 for a, c, o in zip(x, self._pl, self._offl, strict=True)]))
        return abs(d - dist - self.b - self.b_offset)

    def recursive(self, x: list[float], r: float) -> None:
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
        b = self.b
        e = r - dist - b
        a = abs(e) / self.scale
        if a > OUTLIER_THRESHOLD:
            return
        w = 1.0 if a <= HUBER else HUBER / a
        h = [-d / dist for d in diff]  # d(range)/dp
        if self.with_bias:
            h.append(1.0)
        Ph = [sum(map(_mul, row, h)) for row in P]
        denom = 1.0 / w + sum(map(_mul, h, Ph))
        K = [v / denom for v in Ph]
        for i in range(self.m):
            p[i] += K[i] * e
        if self.with_bias:
            self.b = b + K[-1] * e
        self._Pl = [list(map(_sub, row, map(Ki.__mul__, Ph))) for row, Ki in zip(P, K, strict=True)]
        self.p = np.array(p)
        self._P_stale = True

    # -- exact solves ---------------------------------------------------------------------------
    def schedule(self, fallback_landmark: Callable[[], NDArray[np.float64]]) -> bool:
        """Re-solve when the readings have grown by ``refit_growth`` (a full solve when by
        ``restart_growth``); ``fallback_landmark()`` is a start of the full solve. True when the
        landmark has just been declared moving."""
        n = self.readings.n
        need = self.m + 3
        if n < need:
            return False
        if not self.solved or n >= self._n_solved * (1.0 + self.refit_growth):
            return self._solve(fallback_landmark, full=not self.solved or n >= self.restart_growth * self._n_restart)
        return False

    def gn(self, X: NDArray[np.float64], R: NDArray[np.float64], p: NDArray[np.float64], b: float, bias: bool,
           iterations: int, **kw: Any) -> Fit:
        """:func:`~rangedock.estimators.lsq.lean_gauss_newton` with this fit's floor and bias prior."""
        # Steps below 0.1 mm are immaterial against a range noise of centimetres.
        # The bias is fitted under its prior (MAP), weighed as the criterion weighs it: the
        # loss counts n_eff of the n readings, so the prior counts n / n_eff times as much per
        # unit of loss (tau, the last solve's n / n_eff).
        return lean_gauss_newton(X, R, p, b if bias else 0.0, with_bias=bias, iterations=iterations,
                                 floor=self.scale_floor, tolerance=1e-4,
                                 bias_precision=self.tau / self.bias_std**2, **kw)

    def _map_loss(self, fit: Fit, scale: float, bias: bool) -> float:
        """The fit's loss on ``scale`` plus the bias prior's, in loss units (the MAP objective)."""
        loss = fit.loss(scale, HUBER, OUTLIER_THRESHOLD)
        return loss + 0.5 * self.tau * (fit.bias / self.bias_std) ** 2 if bias else loss

    def _starts(self, X: NDArray[np.float64], R: NDArray[np.float64], full: bool,
                fallback_landmark: Callable[[], NDArray[np.float64]]) -> list[tuple[NDArray[np.float64], float | None]]:
        """The solve's starts: each model's last solution; at a restart also the robust linear start
        and the fallback's estimate. A start within 1 mm of an earlier one adds nothing."""
        cands: list[tuple[NDArray[np.float64], float | None]] = []
        if self._pb is not None and self.estimate_bias:
            cands.append((self._pb, self._bb))
        if self.solved:
            cands.append((self.p.copy(), self.b if self.with_bias else None))
        if full:
            self._n_restart = self.readings.n
            # The robust linear start (its mirror image is the planar test's business).
            cands.append((starts(X, R, linear_iterations=10, mirrors=False)[0], None))
            fb = fallback_landmark()
            if np.all(np.isfinite(fb)):
                cands.append((fb, None))
        elif len(cands) > 1:
            cands = cands[:1]
        unique: list[tuple[NDArray[np.float64], float | None]] = []
        for c, b in cands:
            if all(float(np.max(np.abs(c - u))) > 1e-3 for u, _ in unique):
                unique.append((c, b))
        return unique

    def _candidates(self, X: NDArray[np.float64], R: NDArray[np.float64], full: bool,
                    fallback_landmark: Callable[[], NDArray[np.float64]]) -> dict[bool, Fit]:
        """The best fit of each model (keyed by with_bias)."""
        first = bool(self.estimate_bias)
        cands = self._starts(X, R, full, fallback_landmark)
        iters = 8 if full else 3
        fits: dict[bool, Fit] = {}
        # The richer model is searched from every start; the simpler one from its solution
        # (and from its own previous one), so a full solve costs one multi-start search.
        trial = []
        for c, b in cands:
            b0 = (b if b is not None else start_bias(X, R, c)) if first else 0.0
            trial.append(self.gn(X, R, c, b0, first, iters))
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
            trial = [self.gn(X, R, c, 0.0, False, iters) for c in starts_nb]
            trial = [f for f in trial if np.all(np.isfinite(f.landmark))]
            if trial:
                s_ref = min(f.scale for f in trial)
                fits[False] = min(trial, key=lambda f: f.loss(s_ref, HUBER, OUTLIER_THRESHOLD))
                self._pnb = fits[False].landmark.copy()
        return fits

    def _solve(self, fallback_landmark: Callable[[], NDArray[np.float64]], full: bool) -> bool:
        rd = self.readings
        n = rd.n
        X, R, T = rd.X[:n], rd.R[:n], rd.T[:n]
        m = self.m
        self._n_solved = n
        # Each model warm-starts from its own last solution (the one not selected keeps its
        # basin too); a restart adds the robust linear start and the fallback's estimate.
        fits = self._candidates(X, R, full, fallback_landmark)
        if not fits:
            self.solved = False
            return False
        # Model selection on one scale: the smaller of the two fits' robust scales.
        s_ref = min(f.scale for f in fits.values())
        # The noise's correlation is judged under the richest model: the residual structure a
        # simpler, wrong model leaves is not noise and must not shrink n_eff.
        richest = fits[True] if True in fits else fits[False]
        n_eff = effective_count(richest.residuals, richest.weights, resolution=RESOLUTION * self.scale_floor)
        crit = {bias: bic(f, s_ref, m + int(bias), n_eff, self.criterion) for bias, f in fits.items()}
        if True in crit:
            # The sensor's prior on the bias, b ~ N(0, bias_std^2): -2 log of its density.
            crit[True] += (fits[True].bias / self.bias_std) ** 2
        with_bias = min(crit, key=lambda k: (crit[k], k))
        fit = fits[with_bias]
        self.with_bias = with_bias
        self.p = fit.landmark.copy()
        self.b = float(fit.bias) if with_bias else 0.0
        self.scale = max(fit.scale, self.scale_floor)
        self.n_eff = n_eff
        self.tau = n / max(n_eff, 1.0)
        # Time per independent reading: the fallback is fed at this rate (faster readings carry
        # no new information, only correlated error the filter would count as independent).
        self.interval = float(T[-1] - T[0]) / max(n_eff, 1.0)
        self.model = "static+bias" if with_bias else "static"
        # Akaike weights: the other model's share of the evidence moves the published
        # landmark towards its solution (model averaging; no knife edge between the two).
        self.offset = np.zeros(m)
        self.b_offset = 0.0
        other = not with_bias
        if other in crit:
            w_other = 1.0 / (1.0 + math.exp(min(0.5 * (crit[other] - crit[with_bias]), 700.0)))
            self.offset = w_other * (fits[other].landmark - fit.landmark)
            self.b_offset = w_other * ((float(fits[other].bias) if other else 0.0) - self.b)
            self._weight_other = w_other
        became_moving = False
        if full and self.test_drift and n >= 2 * m + 4:
            # The drift test runs at the restarts; its verdict stands until the next one.
            was = self.moving
            self.moving = self._drift_test(X, R, T, fit, s_ref)
            became_moving = self.moving and not was
        if self.moving:
            self.model = "moving"
        self._k = m + (1 if with_bias else 0)
        self._P = self._information_inverse(X, R, fit)
        self._P_stale = False
        if full and self._P is not None and self._planar_test(X, R, fit, s_ref, n_eff):
            self._P = self._information_inverse(X, R, fit)  # moved to the mirror image
        self.solved = self._P is not None
        self._Pl = None if self._P is None else self._P.tolist()
        self._pl = [float(v) for v in self.p]
        self._offl = self.offset.tolist()
        if self.solved:
            cov = self.landmark_cov(plane_only=True)
            self.worst = (math.sqrt(max(float(np.max(np.diag(cov))), 0.0)) if np.all(np.isfinite(cov))
                          else math.inf)
        return became_moving

    def _information_inverse(self, X: NDArray[np.float64], R: NDArray[np.float64],
                             fit: Fit) -> NDArray[np.float64] | None:
        m = self.m
        diff = X - self.p
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-9)
        J = np.empty((X.shape[0], self._k))
        J[:, :m] = -diff / dist[:, None]
        if self._k > m:
            J[:, m] = 1.0
        H = (J * fit.weights[:, None]).T @ J
        if self._k > m:
            # the bias prior, in these unit-weight units (the covariance is s^2 tau H^-1)
            H[m, m] += self.scale**2 * self.tau / self.bias_std**2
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
        cv = self.gn(X, R, static.landmark, static.bias, self.with_bias, 8, t=tc, velocity=np.zeros(self.m))
        if not (np.all(np.isfinite(cv.landmark)) and np.all(np.isfinite(cv.velocity))):
            return False
        n_eff = effective_count(cv.residuals, cv.weights, resolution=RESOLUTION * self.scale_floor)
        scale = min(s_ref, cv.scale)
        k = self.m + int(self.with_bias)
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
        """Set :attr:`ambiguous`; True when the fit moved to its mirror image."""
        self.ambiguous = False
        if self.m < 3:
            return False
        centre = X.mean(axis=0)
        _, _, vt = np.linalg.svd(X - centre, full_matrices=False)
        normal = vt[-1]
        h = float((self.p - centre) @ normal)
        self._normal, self._centre = normal, centre
        # The fit's own std along the normal: a mirror image within it cannot be told apart.
        assert self._P is not None
        var_h = (self.scale**2 * (self.readings.n / max(n_eff, 1.0))
                 * float(normal @ self._P[: self.m, : self.m] @ normal))
        if not math.isfinite(var_h) or var_h >= h * h:
            self.ambiguous = True
            return False
        mirror = self.p - 2.0 * h * normal
        mfit = self.gn(X, R, mirror, self.b, self.with_bias, 4)
        if not np.all(np.isfinite(mfit.landmark)):
            return False
        if float(np.linalg.norm(mfit.landmark - self.p)) < abs(h):
            return False  # the mirror image is no minimum: it slid back (the data tell the sides apart)
        k = self.m + int(self.with_bias)
        gap = bic(mfit, s_ref, k, n_eff, self.criterion) - bic(fit, s_ref, k, n_eff, self.criterion)
        decisive = math.log(max(n_eff, 1.0))
        if gap < -decisive:
            # The mirror is decisively better: move there (the search had missed it).
            self.offset = np.zeros(self.m)
            self.b_offset = 0.0
            self.p = mfit.landmark.copy()
            self.b = float(mfit.bias) if self.with_bias else 0.0
            return True
        self.ambiguous = abs(gap) < decisive
        return False

    # -- publication ------------------------------------------------------------------------
    def landmark(self) -> NDArray[np.float64]:
        """The published landmark: the selected model's, moved by the other's share."""
        return self.p + self.offset

    def landmark_cov(self, plane_only: bool = False) -> NDArray[np.float64]:
        """Covariance of :meth:`landmark` [m^2]: s^2 (J'WJ + the bias prior)^-1 n / n_eff (plus
        h^2 n n' for a planar ambiguity; only its in-plane part with ``plane_only``)."""
        m = self.m
        if self._P_stale and self._Pl is not None:
            self._P = np.array(self._Pl)
            self._P_stale = False
        if self._P is None:
            return np.full((m, m), math.inf)
        inflate = self.readings.n / max(self.n_eff, 1.0)
        cov = self.scale**2 * inflate * self._P[:m, :m]
        cov = 0.5 * (cov + cov.T)
        if self.ambiguous:
            nn = np.outer(self._normal, self._normal)
            if plane_only:
                # What the trajectory's plane can tell: the in-plane part of the covariance.
                proj = np.eye(m) - nn
                return np.asarray(proj @ cov @ proj)
            h = float((self.p - self._centre) @ self._normal)
            cov = cov + h * h * nn
        return np.asarray(cov)
