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

The parts are collaborators of their own: :class:`~rangedock.estimators.growing_fit.GrowingFit`
(the stored readings, the recursion, the exact solves with the model selection, the drift and
planar tests), :class:`~rangedock.estimators.velocity_windows.VelocityWindows` (the
constant-velocity windows), :mod:`~rangedock.estimators.criteria` (n_eff and the criterion) and
:func:`~rangedock.estimators.lsq.lean_gauss_newton` (the iteration all of them solve with). This
module holds what the estimator itself does: the prequential comparison with the fallback, the
fallback's feeding, and the choice of the published estimate.
"""

from __future__ import annotations

import math
from operator import mul as _mul
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import ParameterError
from ..params import DockingParams
from .base import Estimator, EstimatorUpdate, FallbackEstimator
from .constants import MAX_REFUSED, OUTLIER_THRESHOLD
from .criteria import bic, effective_count
from .growing_fit import GrowingFit
from .lsq import lean_gauss_newton
from .velocity_windows import VelocityWindows

__all__ = ["InformationEstimator", "effective_count", "bic", "lean_gauss_newton"]


class InformationEstimator(FallbackEstimator):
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
    OPTIONS = ("range_std", "refit_growth", "restart_growth", "compare_time", "compare_clip", "estimate_bias",
               "test_drift", "max_readings", "scale_floor", "criterion", "bias_std")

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
        super().__init__(params, fallback)
        if name is not None:
            self.name = name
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
        self._initial = q0.copy()
        #: The growing-window static fit over every reading (a collaborator).
        self.fit = GrowingFit(
            self.m, range_std=self.range_std, refit_growth=self.refit_growth, restart_growth=self.restart_growth,
            scale_floor=self.scale_floor, max_readings=self.max_readings, criterion=self.criterion,
            bias_std=self.bias_std, estimate_bias=self.estimate_bias, test_drift=self.test_drift,
        )
        #: The constant-velocity windows over the same readings (a collaborator).
        self.windows = VelocityWindows(self.fit, compare_time=self.compare_time, compare_clip=self.compare_clip,
                                       max_speed=getattr(fallback, "max_drift_speed", None))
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
            cv = self.windows
            return float(cv.b[cv.best]) if self._window_published() else self.fit.b + self.fit.b_offset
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
        return self.fit.model

    @property
    def planar_ambiguous(self) -> bool:
        """True when the landmark's mirror image in the trajectory's plane fits about as well."""
        return self.fit.ambiguous

    @property
    def effective_readings(self) -> float:
        """n_eff of the last solve."""
        return self.fit.n_eff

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
            windows = self.windows
            cv = windows.cov[windows.best] if self._window_published() else None
            if cv is None:
                return self.fit.landmark_cov()
            # the landmark p0 + v (t_last - t_solve): A cov A', A = [I, (t_last - t_solve) I]
            m = self.m
            A = np.hstack([np.eye(m), (self._t_last - windows.t[windows.best]) * np.eye(m)])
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
        fit = self.fit
        return {
            "source": "fit" if self._use_fit else self.fallback.name,
            # the length [s] of the constant-velocity window published, None for the static fit
            "window_s": (self.windows.length(self.windows.best)
                         if self._use_fit and self._window_published() else None),
            "model": fit.model,
            "std_m": self.std,
            "planar_ambiguous": fit.ambiguous,
            "effective_readings": fit.n_eff,
            "readings": fit.readings.n,
        }

    # -- lifecycle --------------------------------------------------------------------------
    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        q0 = np.array(initial_estimate, dtype=float)
        self.fallback.reset(q0.copy())
        self._estimate: NDArray[np.float64] | None = None
        m = self.m
        self.fit.reset(q0)
        self.windows.clear()
        self._x_last = np.zeros(m)
        self._t_last = 0.0
        self._use_fit = False
        self._err_fit = 0.0
        self._err_fb = 0.0
        self._cmp_ready = False
        self._fb_disp = np.zeros(m)
        self._fb_steps = 0
        self._fb_prev = math.nan
        self._fb_since = 0.0
        self._refused = 0

    def restart(self, displacement: NDArray[np.float64], steps: int) -> None:
        """A new pair (:meth:`Estimator.restart`): the readings stored so far stay (they locate the
        landmark in this estimator's frame, which goes on by ``displacement``); the fallback restarts
        over its own move since it was last fed."""
        self._estimate = None
        phi = np.asarray(displacement, dtype=float)
        steps = max(int(steps), 0)
        self._x_last = self._x_last + phi
        self._t_last += steps * self.params.period
        self.fallback.restart(self._fb_disp + phi, self._fb_steps + steps)
        self._fb_disp = np.zeros(self.m)
        self._fb_steps = 0
        self._fb_prev = math.nan
        self._refused = 0

    def initialize(self, distance: float) -> None:
        self._estimate = None
        self.fallback.initialize(distance)
        d = float(distance)
        self._fb_prev = d
        if math.isfinite(d) and d > 0:
            self.fit.store(self._x_last, d, self._t_last)

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        self._estimate = None
        fit, windows = self.fit, self.windows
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
        if good and fit.solved:
            # One-step-ahead prediction of all, before any sees the reading (prequential).
            q_fb = (self.fallback.estimate + fb_phi).tolist()
            e_fb = abs(d - math.sqrt(sum(map(_mul, q_fb, q_fb))) - float(self.fallback.bias))
            e_win = windows.prequential(xl, d, t, dt) if windows.any else math.inf
            if fit.model == "moving" and self._window_published():
                e_fit = e_win
            else:
                e_fit = fit.prediction_error(xl, d)
            if math.isfinite(e_fb) and math.isfinite(e_fit):
                a = 1.0 - math.exp(-dt / self.compare_time)
                if not self._cmp_ready:
                    a, self._cmp_ready = 1.0, True
                self._err_fb += a * (min(e_fb, self.compare_clip) - self._err_fb)
                self._err_fit += a * (min(e_fit, self.compare_clip) - self._err_fit)
        self._fb_since += dt
        if not self._use_fit or self._fb_since >= fit.interval or not good or fit.model == "moving":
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
            outlier = self._use_fit and e_pub > OUTLIER_THRESHOLD * fit.scale and self._refused < MAX_REFUSED
            result = EstimatorUpdate(False, e_pub, "fit: outlier") if outlier else EstimatorUpdate(True, e_pub)
            fed = False
        self._refused = 0 if result.accepted else self._refused + 1
        if good:
            fit.store(x, d, t)
            if fit.solved:
                fit.recursive(xl, d)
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
            if fit.schedule(self._fallback_landmark):
                windows.reset()  # the landmark was just declared moving: the windows start afresh
            if fit.solved:
                if fit.model == "moving":
                    windows.schedule(self._t_last, self._fallback_start)
                else:
                    windows.static_schedule(self._t_last)
        self._decide(d)
        return result

    # -- the collaborators' view of the fallback -------------------------------------------------
    def _fallback_landmark(self) -> NDArray[np.float64]:
        """The landmark the fallback's estimate puts at the last accepted reading."""
        return self._x_last - self.fallback.estimate

    def _fallback_start(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(p0, v0) of a fresh window: the fallback's estimate, moved on by the displacement since it
        was last fed, and its drift velocity (0 without one)."""
        p0 = self._x_last - (self.fallback.estimate + self._fb_disp)
        v0 = np.array(getattr(self.fallback, "velocity", np.zeros(self.m)), dtype=float)
        return p0, v0

    # -- publication ------------------------------------------------------------------------
    def _window_published(self) -> bool:
        """True while the published estimate is the chosen window's (see :meth:`_decide`)."""
        windows = self.windows
        return self.fit.solved and windows.published and bool(windows.has[windows.best])

    def _published_landmark(self) -> NDArray[np.float64]:
        if self._window_published():
            return self.windows.landmark(self.windows.best, self._t_last)
        return self.fit.landmark()

    def _decide(self, d: float) -> None:
        fit, windows = self.fit, self.windows
        if not fit.solved:
            self._use_fit = False
            return
        limit = d if math.isfinite(d) and d > 0 else math.inf
        i = windows.best
        ready = bool(windows.has[i] and windows.ready[i])
        if fit.model == "moving":
            # The moving landmark's fit: informative, and predicting better than the fallback.
            windows.publish(True)  # (its schedule is re-planned if the landmark is declared static again)
            self._use_fit = ready and windows.worst[i] < limit and windows.err[i] <= self._err_fb
            return
        # A static landmark in the odometry's frame still moves as the odometry drifts (a random
        # walk): the chosen window is published while its expected squared error is below the
        # static fit's, each its prequential error squared plus its worst-direction variance
        # (the static fit's within the trajectory's plane, the worst at its last solve: the
        # recursion only adds information since).
        e, w = windows.err[i], windows.worst[i]
        pub = ready and e * e + w * w < self._err_fit * self._err_fit + fit.worst * fit.worst
        if pub != windows.published:
            windows.publish(pub)  # the published window is due sooner (or no longer)
        if windows.published:
            self._use_fit = w < limit and e <= self._err_fb
            return
        informative = fit.worst < limit
        self._use_fit = informative and self._err_fit <= self._err_fb
