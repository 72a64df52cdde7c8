"""The paper's gradient estimator (6) with the robust options: gate, range bias, projection.

The faithful (6) itself is :class:`rangedock.estimators.paper.PaperEstimator` (re-exported here);
:class:`GradientEstimator` is the same update with the options of issue 3 switched on one by one.
"""

from __future__ import annotations

import math
from typing import Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..params import DockingParams
from .paper import PaperEstimator
from .robust import Prepared, RobustEstimator, RobustOptions

__all__ = ["PaperEstimator", "GradientEstimator"]


class GradientEstimator(RobustEstimator):
    """The adaptive estimator (6) of Nguyen et al. (IROS 2018), with robust options.

    theta_j = theta_i + Gamma_e h eps,  eps = zeta - h' theta_i,  then q_j = q_i + Phi,

    with theta = q and h = Phi (exactly (6)), or with ``estimate_bias`` theta = [q; b] and
    h = [Phi; r_j - r_i] (:func:`~rangedock.estimators.robust.biased_regression`), Gamma_e =
    diag(Gamma, bias_gain). As in :class:`~rangedock.estimators.paper.PaperEstimator` the gain is scaled by
    (T U)^2 / ||h||^2 when ||h|| > T U so that the step condition (9) keeps holding.

    With all options off this equals :class:`PaperEstimator` to rounding (tested).

    The gate (if any) compares eps with the noise it can hold,
    ``noise.zeta_std`` [m^2], after removing what an estimation error can explain:
    |Phi' q_tilde| <= ||Phi|| (||q_hat|| + d), by the triangle inequality, so a reading is
    refused only when no estimate could explain it.

    Parameters
    ----------
    params : DockingParams
    initial_estimate : array_like, shape (m,), optional
    bias_gain : float
        Gain of the bias component [1/m^2]; default the scalar estimator gain.
    gate, estimate_bias, project, noise, initial_bias
        See :class:`~rangedock.estimators.robust.RobustEstimator`.
    """

    name = "gradient"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        bias_gain: float | None = None,
        **options: Unpack[RobustOptions],
    ) -> None:
        super().__init__(params, initial_estimate, **options)
        g = params.gain_matrix
        bg = float(np.max(np.linalg.eigvalsh(g))) if bias_gain is None else bias_gain
        self.bias_gain = check.real(bg, "bias_gain", minimum=0.0, strict=True, hint=" [1/m^2]")
        if self.estimate_bias:
            full = np.zeros((self.m + 1, self.m + 1))
            full[: self.m, : self.m] = g
            full[self.m, self.m] = bg
            self._gain = full
        else:
            self._gain = g
        self._step2 = params.step_length**2

    def _prepare(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> Prepared:
        zeta, h, theta, eps = self._regression(distance, previous_distance, displacement)
        scale = math.sqrt(float(self._q @ self._q)) + previous_distance
        slack = math.sqrt(float(displacement @ displacement)) * scale
        if self.estimate_bias:
            slack += abs(distance - previous_distance) * (abs(self._b) + 1.0)
        std = self.noise.zeta_std(distance, previous_distance, distance, steps)
        return Prepared(distance, previous_distance, displacement, steps, eps, std, slack, {"h": h, "theta": theta})

    def _commit(self, prep: Prepared) -> None:
        h = prep.extra["h"]
        h2 = float(h @ h)
        gain = self._gain
        if h2 > self._step2:
            gain = gain * (self._step2 / h2)
        theta = prep.extra["theta"] + (gain @ h) * prep.innovation
        self._q = theta[: self.m] + prep.displacement
        if self.estimate_bias:
            self._b = float(theta[self.m])

    def options(self) -> dict[str, object]:
        return {**super().options(), "bias_gain": self.bias_gain}
