"""Extended Kalman filter on q (with range bias and a constant-velocity landmark-drift state)."""

from __future__ import annotations

import math
from typing import Any, Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import ParameterError
from ..params import DockingParams
from .robust import Prepared, RobustEstimator, RobustOptions, _initial_std

__all__ = ["KalmanEstimator"]


class KalmanEstimator(RobustEstimator):
    """EKF on x = [q; b; v]: relative position, range bias (optional), landmark velocity (optional).

    Reference: the standard EKF for single-beacon range-only localisation (e.g. Y. Bar-Shalom,
    X. R. Li, T. Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001,
    ch. 5 and 10; the constant-velocity model of ch. 6), here on the same measurements as the
    paper's (6): ranges r = ||q|| + b + n and odometry Phi. The issue's third baseline.

    Process (between two accepted ranges i -> j, tau = steps T):

        q_j = q_i + Phi - tau v,   b_j = b_i,   v_j = v_i

    v = dp*/dt is the landmark's velocity (``drift=True``); without it the landmark is static.
    Process noise: odometry ``noise.odometry_std``^2 per step and axis on q; a random-walk v of
    intensity ``drift_std``^2 [m^2/s^3] (the white-noise-acceleration model: Q_vv = s tau,
    Q_qv = -s tau^2 / 2, Q_qq += s tau^3 / 3); a random-walk b of intensity ``bias_std``^2 [m^2/s].

    Measurement, in two regimes (the range is nonlinear in q, and q_hat_0 = 0 carries no
    direction):

    * *linear* while the estimate is poor (sqrt(trace P_qq) > ``switch_ratio`` d): the
      pseudo-measurement y = (r_j^2 - r_i^2) / 2 = D' q_j - ||D||^2 / 2 + (r_j - r_i) b,
      D = Phi - tau v (the model (5) / :func:`~rangedock.estimators.robust.biased_regression`
      written at time j), noise variance sigma_r^2 (r_i^2 + r_j^2). Exact in q for a static
      landmark, so it converges from any start, like (6).
    * *range* once the estimate is good (below half that ratio, so the regimes do not flap):
      y = r_j, h(x) = ||q_j|| + b, H = [q_j' / ||q_j||, 1, 0], noise sigma_r^2 - the
      statistically efficient form.

    Innovation gating (``gate``) uses the predicted std sqrt(H P H' + R). A forced pass of a
    locked gate keeps the prediction, skips the measurement and inflates P_qq by d^2, which
    drops the filter back to the linear regime to re-acquire.

    Parameters
    ----------
    params : DockingParams
        T (for tau) and the journal's projection option.
    initial_estimate : array_like, shape (m,), optional
    drift : bool
        Model the landmark's velocity (constant-velocity drift). Default False.
    drift_std : float
        Random-walk intensity of v, sqrt(s) [m / s^1.5]. Default 0.01.
    initial_velocity_std : float
        Prior std of v [m/s]. Default 0.2.
    bias_std : float
        Random-walk intensity of b [m / s^0.5]. Default 0 (a constant bias).
    initial_bias_std : float
        Prior std of b [m]. Default 0.3 (UWB reads 0.1-0.3 m long).
    initial_std : float or None
        Prior std of q per axis [m]; None uses d_0 + ||q_hat_0|| (at least 1 m).
    switch_ratio : float
        The linear -> range switch threshold on sqrt(trace P_qq) / d. Default 0.3; 0 keeps
        the filter in the linear regime for good (what ``recommended`` does: the range regime
        is more efficient far away but can lock onto a mirror solution near the landmark).
    bias_min_distance : float
        Learn b only from pairs whose predicted ranges both exceed this [m]. Close to the
        landmark b and ||q|| are nearly indistinguishable (r = ||q|| + b with ||q|| ~ 0), and a
        bias learnt there wanders; it is then kept at its last value. Default 0.
    max_drift_speed : float or None
        Bound on ||v_hat|| [m/s] (the landmark is slower than the vehicle). Default None.
    gate, estimate_bias, project, noise, initial_bias
        See :class:`~rangedock.estimators.robust.RobustEstimator`.
    """

    name = "ekf"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        drift: bool = False,
        drift_std: float = 0.01,
        initial_velocity_std: float = 0.2,
        bias_std: float = 0.0,
        initial_bias_std: float = 0.3,
        initial_std: float | None = None,
        switch_ratio: float = 0.3,
        bias_min_distance: float = 0.0,
        max_drift_speed: float | None = None,
        **options: Unpack[RobustOptions],
    ) -> None:
        super().__init__(params, initial_estimate, **options)
        self.drift = bool(drift)
        self.drift_std = check.real(drift_std, "drift_std", minimum=0.0)
        self.initial_velocity_std = check.real(initial_velocity_std, "initial_velocity_std", minimum=0.0)
        self.bias_std = check.real(bias_std, "bias_std", minimum=0.0)
        self.initial_bias_std = check.real(initial_bias_std, "initial_bias_std", minimum=0.0)
        self.initial_std = _initial_std(initial_std)
        self.switch_ratio = check.real(switch_ratio, "switch_ratio", minimum=0.0, hint="; 0.3 is the default")
        if not self.switch_ratio < 10:
            raise ParameterError(f"switch_ratio must be in [0, 10), got {switch_ratio!r}; 0.3 is the default")
        self.bias_min_distance = check.real(bias_min_distance, "bias_min_distance", minimum=0.0, hint=" [m]")
        self.max_drift_speed = None if max_drift_speed is None else check.real(
            max_drift_speed, "max_drift_speed", minimum=0.0, strict=True, hint=" (a speed in m/s, or None)"
        )
        m = self.m
        self._ib = m if self.estimate_bias else -1
        self._iv = m + (1 if self.estimate_bias else 0)
        self._n = self._iv + (m if self.drift else 0)
        self._reset_state()

    # -- state ----------------------------------------------------------------------------
    @property
    def velocity(self) -> NDArray[np.float64]:
        """v_hat, the landmark's estimated velocity [m/s] (zeros unless ``drift``)."""
        return self._v.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """P over [q; b; v] (the blocks present), shape (n, n)."""
        return self._P.copy()

    @property
    def linear_regime(self) -> bool:
        """True while the filter uses the linear pseudo-measurement (estimate still poor)."""
        return self._linear

    def _reset_state(self) -> None:
        self._restarted = False
        self._process_cache: dict[tuple[float, int, bool, float, float], tuple[Any, Any, Any]] = {}
        self._v = np.zeros(self.m)
        self._linear = True
        self._set_prior(1.0 if self.initial_std is None else float(self.initial_std))

    def _set_prior(self, s: float) -> None:
        m = self.m
        P = np.zeros((self._n, self._n))
        P[:m, :m] = s * s * np.eye(m)
        if self.estimate_bias:
            P[self._ib, self._ib] = self.initial_bias_std**2
        if self.drift:
            iv = self._iv
            P[iv:, iv:] = self.initial_velocity_std**2 * np.eye(m)
        self._P = P

    def initialize(self, distance: float) -> None:
        if self._restarted:
            # a new pair of a running filter (restart): its covariance, bias and drift carry on
            self._restarted = False
            return
        if self.initial_std is None:
            self._set_prior(max(distance + math.sqrt(float(self._q @ self._q)), 1.0))
        self._linear = True

    def restart(self, displacement: NDArray[np.float64], steps: int) -> None:
        """A new pair: the state is predicted over the move (the covariance grows by the odometry's
        noise over ``steps`` periods, the bias's and the drift's over their time), nothing is forgotten."""
        x, P = self._predict(np.asarray(displacement, dtype=float), steps)
        self._set_x(x)
        self._P = P
        self._restarted = True

    def _x(self) -> NDArray[np.float64]:
        """A new array [q; b; v] (the blocks present)."""
        x = np.empty(self._n)
        x[: self.m] = self._q
        if self.estimate_bias:
            x[self._ib] = self._b
        if self.drift:
            x[self._iv :] = self._v
        return x

    def _set_x(self, x: NDArray[np.float64]) -> None:
        self._q = x[: self.m].copy()
        if self.estimate_bias:
            self._b = float(x[self._ib])
        if self.drift:
            self._v = x[self._iv :].copy()

    # -- filter ---------------------------------------------------------------------------
    def _predict(
        self, displacement: NDArray[np.float64], steps: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.m
        tau = max(steps, 1) * self.params.period
        x = self._x()
        P = self._P
        F, Q, D = self._process(tau, max(steps, 1))
        if self.drift:
            iv = self._iv
            x[:m] += displacement - tau * x[iv:]
            P = F @ P @ F.T
            P = P + Q
        else:
            x[:m] += displacement
            P = P.copy()
        P[:m, :m] += D
        if self.estimate_bias and self.bias_std > 0:
            P[self._ib, self._ib] += self.bias_std**2 * tau
        return x, P

    def _process(self, tau: float, steps: int) -> tuple[
        NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64]
    ]:
        """(F, Q, odometry noise on q) of one prediction over ``steps`` periods of ``tau`` s in all.

        They depend on the period and the noise settings only, so they are made once per
        (steps, settings) and kept read-only: building them was most of a prediction's cost.
        """
        key = (tau, steps, self.drift, self.drift_std, self.noise.odometry_std)
        cache = self._process_cache
        out = cache.get(key)
        if out is not None:
            return out
        m, n = self.m, self._n
        F = Q = None
        if self.drift:
            iv = self._iv
            F = np.eye(n)
            F[:m, iv:] = -tau * np.eye(m)
            s = self.drift_std**2
            Q = np.zeros((n, n))
            Q[:m, :m] = (s * tau**3 / 3) * np.eye(m)
            Q[:m, iv:] = Q[iv:, :m] = (-s * tau**2 / 2) * np.eye(m)
            Q[iv:, iv:] = (s * tau) * np.eye(m)
        D = (self.noise.odometry_std**2 * steps) * np.eye(m)
        for a in (F, Q, D):
            if a is not None:
                a.flags.writeable = False
        if len(cache) > 64:  # (irregular steps: a bounded cache)
            cache.clear()
        out = cache[key] = (F, Q, D)
        return out

    def _prepare(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> Prepared:
        m = self.m
        x, P = self._predict(displacement, steps)
        q = x[:m]
        b = float(x[self._ib]) if self.estimate_bias else 0.0
        spread = math.sqrt(float(P[:m, :m].trace()))
        rq = math.sqrt(float(q @ q))
        linear = self._linear
        if linear and spread < self.switch_ratio * max(distance - b, 1e-9):
            linear = False
        elif not linear and spread > 2 * self.switch_ratio * max(distance - b, 1e-9):
            linear = True
        if rq < 1e-9:
            linear = True
        H = np.zeros(self._n)
        sr2 = self.noise.range_std**2
        if linear:
            tau = max(steps, 1) * self.params.period
            D = displacement - tau * x[self._iv :] if self.drift else displacement
            y = 0.5 * (distance * distance - previous_distance * previous_distance)
            qi = q - D
            rqi = math.sqrt(float(qi @ qi))
            # b multiplies the *predicted* range change, not the measured one: the measured
            # r_j - r_i carries the range noise that also drives y, and regressing on it would
            # pull b towards d (errors in variables).
            pred = float(D @ q) - 0.5 * float(D @ D) + (rq - rqi) * b
            H[:m] = D
            learn_bias = self.estimate_bias and min(rq, rqi) >= self.bias_min_distance
            if learn_bias:
                H[self._ib] = rq - rqi
                if rqi > 1e-9:
                    H[:m] += b * (q / rq - qi / rqi)
            if self.drift:
                H[self._iv :] = -tau * qi
                if learn_bias and rqi > 1e-9:
                    H[self._iv :] -= (b * tau / rqi) * qi
            R = sr2 * (distance * distance + previous_distance * previous_distance + 2 * sr2)
        else:
            y = distance
            pred = rq + b
            H[:m] = q / rq
            if self.estimate_bias:
                H[self._ib] = 1.0
            R = sr2
        PH = P @ H
        S = float(H @ PH) + R
        innov = y - pred
        return Prepared(
            distance, previous_distance, displacement, steps, innov, math.sqrt(S), 0.0,
            {"x": x, "P": P, "PH": PH, "S": S, "linear": linear},
        )

    def _commit(self, prep: Prepared) -> None:
        e = prep.extra
        K = e["PH"] / e["S"]
        x = e["x"] + K * prep.innovation
        P = e["P"] - K[:, None] * e["PH"][None, :]  # (np.outer's arithmetic, without its wrapper)
        self._P = 0.5 * (P + P.T)
        self._linear = e["linear"]
        self._set_x(x)
        if self.drift and self.max_drift_speed is not None:
            # A landmark slower than the vehicle: without this bound the filter can explain the
            # vehicle's own motion as the landmark's (v_hat = Phi / tau) and follow it away.
            speed = math.sqrt(float(self._v @ self._v))
            if speed > self.max_drift_speed:
                self._v = self._v * (self.max_drift_speed / speed)

    def _reanchor(self, prep: Prepared) -> None:
        e = prep.extra
        P = e["P"].copy()
        P[: self.m, : self.m] += prep.distance**2 * np.eye(self.m)
        self._P = P
        self._linear = True
        self._set_x(e["x"])

    def options(self) -> dict[str, object]:
        return {
            **super().options(), "drift": self.drift, "drift_std": self.drift_std,
            "initial_velocity_std": self.initial_velocity_std, "bias_std": self.bias_std,
            "initial_bias_std": self.initial_bias_std, "initial_std": self.initial_std,
            "switch_ratio": self.switch_ratio, "bias_min_distance": self.bias_min_distance,
            "max_drift_speed": self.max_drift_speed,
        }
