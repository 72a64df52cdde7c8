"""Recursive least squares with forgetting on the model (5): the ICRA 2019 baseline."""

from __future__ import annotations

import math
from typing import Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..params import DockingParams
from .robust import Prepared, RobustEstimator, RobustOptions, _forgetting, _initial_std

__all__ = ["RLSEstimator"]


class RLSEstimator(RobustEstimator):
    """Weighted recursive least squares with exponential forgetting on zeta = h' theta.

    Reference: T.-M. Nguyen, T. H. Nguyen, M. Cao, Z. Qiu, L. Xie, "Integrated UWB-vision
    approach for autonomous docking of UAVs in GPS-denied environments", ICRA 2019: recursive
    least squares on the same linear model (5) for the approach phase.

    With theta = q_i (or [q_i; b] with ``estimate_bias``) and h = Phi (or [Phi; r_j - r_i]):

        e = zeta - h' theta,   s = lambda w + h' P h,   K = P h / s
        theta <- theta + K e,  P <- (P - K h' P) / lambda,   then q_j = q_i + Phi

    where w = ``noise.zeta_std``^2 weighs each equation by the noise it carries (the noise of
    zeta grows with the distance, dzeta/dr = r). P is the usual covariance-like matrix; its trace is
    capped at its initial value so that forgetting without excitation cannot wind it up. The
    shift q_j = q_i + Phi is a known translation and leaves P unchanged.

    Parameters
    ----------
    params : DockingParams
    initial_estimate : array_like, shape (m,), optional
    forgetting : float
        lambda in (0, 1]; 1 is plain RLS. Default 0.995 (a memory of ~200 readings).
    initial_std : float or None
        sqrt of P_0's diagonal for q [m]; None uses the first range d_0 (with q_hat_0 = 0,
        ||q_tilde_0|| = d_0).
    initial_bias_std : float
        sqrt of P_0's bias entry [m].
    gate, estimate_bias, project, noise, initial_bias
        See :class:`~rangedock.estimators.robust.RobustEstimator`; the gate uses the predicted
        innovation std sqrt(h' P h + w).
    """

    name = "rls"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        forgetting: float = 0.995,
        initial_std: float | None = None,
        initial_bias_std: float = 0.5,
        **options: Unpack[RobustOptions],
    ) -> None:
        super().__init__(params, initial_estimate, **options)
        self.forgetting = _forgetting(forgetting, "; 0.99-0.999 is typical")
        self.initial_std = _initial_std(initial_std)
        self.initial_bias_std = float(initial_bias_std)
        self._n = self.m + (1 if self.estimate_bias else 0)
        self._reset_state()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """P, shape (m,) or (m + 1, m + 1) with the bias last."""
        return self._P.copy()

    def _reset_state(self) -> None:
        s = 1.0 if self.initial_std is None else float(self.initial_std)
        self._set_prior(s)

    def _set_prior(self, s: float) -> None:
        diag = [s * s] * self.m + ([self.initial_bias_std**2] if self.estimate_bias else [])
        self._P = np.diag(diag)
        self._trace_cap = float(np.trace(self._P))

    def initialize(self, distance: float) -> None:
        if self.initial_std is None:
            scale = distance + math.sqrt(float(self._q @ self._q))
            self._set_prior(max(scale, 1.0))

    def _prepare(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> Prepared:
        zeta, h, theta, e = self._regression(distance, previous_distance, displacement)
        w = self.noise.zeta_std(distance, previous_distance, distance, steps) ** 2
        Ph = self._P @ h
        hph = float(h @ Ph)
        return Prepared(
            distance, previous_distance, displacement, steps, e, math.sqrt(hph + w), 0.0,
            {"h": h, "theta": theta, "Ph": Ph, "hph": hph, "w": w},
        )

    def _commit(self, prep: Prepared) -> None:
        x = prep.extra
        lam = self.forgetting
        s = lam * x["w"] + x["hph"]
        K = x["Ph"] / s
        theta = x["theta"] + K * prep.innovation
        P = (self._P - np.outer(K, x["Ph"])) / lam
        P = 0.5 * (P + P.T)
        tr = float(np.trace(P))
        if tr > self._trace_cap:
            P *= self._trace_cap / tr
        self._P = P
        self._q = theta[: self.m] + prep.displacement
        if self.estimate_bias:
            self._b = float(theta[self.m])

    def options(self) -> dict[str, object]:
        return {**super().options(), "forgetting": self.forgetting, "initial_std": self.initial_std}
