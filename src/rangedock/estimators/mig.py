"""Multi-innovation forgetting gradient on the model (5): the Drones 2023 baseline."""

from __future__ import annotations

import math
from collections import deque
from typing import Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..params import DockingParams
from .robust import Prepared, RobustEstimator, RobustOptions, _forgetting

__all__ = ["MultiInnovationEstimator"]


class MultiInnovationEstimator(RobustEstimator):
    """Sliding-window (multi-innovation) forgetting-gradient estimator.

    Reference: the multi-innovation forgetting-gradient estimator with several past steps of
    "Distance-based UAV navigation ..." , Drones 7(10):613, 2023 (same group as the paper,
    same regressor); the multi-innovation idea is F. Ding's (MI-FG, e.g. IEEE TAC 2007).

    The window holds the last p accepted pairs l = (h_l, zeta_l) and S_l, the odometry from the
    start of pair l to the current pair's start, so that q_{i_l} = q_i - S_l. With
    E_l = zeta_l - h_l' (theta - [S_l; 0]) and the stacked H = [h_1 ... h_p]:

        r <- lambda r + ||h||^2 / w,   theta <- theta + mu H W E / r,   then q_j = q_i + Phi

    W = diag(1 / w_l), w_l the noise variance of zeta_l (``noise.zeta_std``^2), so that near
    and far equations weigh alike. p = 1 and lambda = 1 is a normalised stochastic gradient.
    The step is kept stable: if mu lambda_max(H W H') / r would exceed 1 it is scaled down.

    Parameters
    ----------
    params : DockingParams
    initial_estimate : array_like, shape (m,), optional
    window : int
        p, the number of innovations used per step (>= 1). Default 10.
    forgetting : float
        lambda in (0, 1]. Default 0.95.
    step : float
        mu > 0. Default 1.
    gate, estimate_bias, project, noise, initial_bias
        See :class:`~rangedock.estimators.robust.RobustEstimator`; only the newest innovation is gated.
    """

    name = "mig"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        window: int = 10,
        forgetting: float = 0.95,
        step: float = 1.0,
        **options: Unpack[RobustOptions],
    ) -> None:
        super().__init__(params, initial_estimate, **options)
        self.window = check.count(window, "window", minimum=1, hint="; try 10")
        self.forgetting = _forgetting(forgetting, "; try 0.95")
        self.step = check.real(step, "step", minimum=0.0, strict=True, hint="; try 1")
        self._reset_state()

    def _reset_state(self) -> None:
        # each entry: [h, zeta, w, S] with S updated as the window ages
        self._hist: deque[list[object]] = deque(maxlen=self.window)
        self._r = 0.0

    def _prepare(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> Prepared:
        zeta, h, theta, e = self._regression(distance, previous_distance, displacement)
        w = self.noise.zeta_std(distance, previous_distance, distance, steps) ** 2
        scale = math.sqrt(float(self._q @ self._q)) + previous_distance
        slack = math.sqrt(float(displacement @ displacement)) * scale
        return Prepared(
            distance, previous_distance, displacement, steps, e, math.sqrt(w), slack,
            {"h": h, "zeta": zeta, "theta": theta, "w": w},
        )

    def _commit(self, prep: Prepared) -> None:
        x = prep.extra
        n = self.m + (1 if self.estimate_bias else 0)
        self._hist.append([x["h"], x["zeta"], x["w"], np.zeros(n)])
        theta = x["theta"]
        H = np.array([item[0] for item in self._hist])  # (p, n)
        zetas = np.array([item[1] for item in self._hist])
        ws = np.array([item[2] for item in self._hist])
        S = np.array([item[3] for item in self._hist])
        E = zetas - np.einsum("ij,ij->i", H, theta - S)
        self._r = self.forgetting * self._r + float(x["h"] @ x["h"]) / x["w"]
        HW = H.T / ws  # (n, p)
        step = self.step / self._r
        lam = float(np.max(np.linalg.eigvalsh(HW @ H))) * step
        if lam > 1.0:
            step /= lam
        theta = theta + step * (HW @ E)
        self._q = theta[: self.m] + prep.displacement
        if self.estimate_bias:
            self._b = float(theta[self.m])
        shift = np.zeros(n)
        shift[: self.m] = prep.displacement
        for item in self._hist:
            item[3] = item[3] + shift  # type: ignore[operator]

    def _reanchor(self, prep: Prepared) -> None:
        super()._reanchor(prep)
        self._hist.clear()

    def options(self) -> dict[str, object]:
        return {**super().options(), "window": self.window, "forgetting": self.forgetting, "step": self.step}
