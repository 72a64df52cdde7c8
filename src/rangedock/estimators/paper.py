"""The paper's adaptive estimator (6) and its Lyapunov function (12).

:func:`estimator_update` is the mathematics, one call per accepted range. :class:`PaperEstimator`
is the thin stateful object the navigator drives; the other estimators of
:mod:`rangedock.estimators` follow the same :class:`~rangedock.estimators.base.Estimator`
interface.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..params import DockingParams
from .base import Estimator, EstimatorUpdate

__all__ = [
    "regression_target",
    "estimator_update",
    "project_onto_ball",
    "lyapunov",
    "lyapunov_series",
    "PaperEstimator",
]


def regression_target(distance: float, previous_distance: float, displacement: NDArray[np.float64]) -> float:
    """zeta_k of the parametric model (5): (d_k^2 - d_{k-1}^2 - ||phi_{k-1}||^2) / 2 = phi' q_{k-1}."""
    return 0.5 * (distance * distance - previous_distance * previous_distance - float(displacement @ displacement))


def project_onto_ball(vector: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    """The journal's estimate projection: radius / max(||v||, radius) v, onto ||v|| <= radius."""
    norm = math.sqrt(float(vector @ vector))
    if norm <= radius:
        return vector
    return (radius / norm) * vector


def estimator_update(
    estimate: NDArray[np.float64],
    displacement: NDArray[np.float64],
    distance: float,
    previous_distance: float,
    gain: float | NDArray[np.float64],
    *,
    project: bool = False,
) -> tuple[NDArray[np.float64], float]:
    """One step of the adaptive estimator (6).

    q_hat_k = q_hat_{k-1} + phi_{k-1} + Gamma phi_{k-1} eps_k,
    eps_k = zeta_k - phi_{k-1}' q_hat_{k-1}, zeta_k from (5).

    With ``project=True`` the result is then projected onto ||q_hat_k|| <= d_k (journal).

    Parameters
    ----------
    estimate : ndarray, shape (m,)
        q_hat_{k-1} [m].
    displacement : ndarray, shape (m,)
        phi_{k-1}, the odometry of the move from k-1 to k [m].
    distance, previous_distance : float
        d_k and d_{k-1} [m].
    gain : float or ndarray, shape (m, m)
        Gamma [1/m^2]; a scalar means Gamma = gain I.
    project : bool
        Apply the journal's projection.

    Returns
    -------
    q_hat : ndarray, shape (m,)
        q_hat_k [m].
    eps : float
        The innovation eps_k [m^2].
    """
    eps = regression_target(distance, previous_distance, displacement) - float(displacement @ estimate)
    if isinstance(gain, float) or np.ndim(gain) == 0:
        correction = (float(gain) * eps) * displacement
    else:
        correction = (np.asarray(gain) @ displacement) * eps
    q_hat = estimate + displacement + correction
    if project:
        q_hat = project_onto_ball(q_hat, distance)
    return q_hat, eps


def lyapunov(error: ArrayLike, gain: float | NDArray[np.float64]) -> float:
    """V_k = q_tilde' Gamma^-1 q_tilde of (12) [dimensionless]."""
    e = np.asarray(error, dtype=float)
    if np.ndim(gain) == 0:
        return float(e @ e) / float(gain)
    return float(e @ np.linalg.solve(np.asarray(gain, dtype=float), e))


def lyapunov_series(errors: ArrayLike, gain: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """V_k of (12) for every row of ``errors`` (shape (n, m)), shape (n,)."""
    e = np.asarray(errors, dtype=float)
    if np.ndim(gain) == 0:
        return np.einsum("ij,ij->i", e, e) / float(gain)
    return np.einsum("ij,ij->i", e, np.linalg.solve(np.asarray(gain, dtype=float), e.T).T)


class PaperEstimator(Estimator):
    """The faithful adaptive estimator (6) of Nguyen et al. (IROS 2018).

    Gamma is reduced where needed so that (9) holds for the displacement it is given:
    when ||Phi|| > T U (several steps accumulated across rejected ranges, or odometry noise)
    the gain is scaled by (T U)^2 / ||Phi||^2, so lambda_max(Gamma_eff) ||Phi||^2 <=
    lambda_max(Gamma) (T U)^2 < 2 and (12) still gives Delta V <= 0. With ideal sensors and
    no rejection ||phi|| <= T U and the update is exactly (6).

    Parameters
    ----------
    params : DockingParams
        Supplies Gamma, T U and the journal's ``project_estimate`` option.
    initial_estimate : array_like, shape (m,), optional
        q_hat_0; zero by default.
    """

    name = "paper"

    def __init__(self, params: DockingParams, initial_estimate: ArrayLike | None = None) -> None:
        self.params = params
        self._gain = params.estimator_gain
        self._step2 = params.step_length**2
        m = params.dimension
        self._initial = np.zeros(m) if initial_estimate is None else np.array(initial_estimate, dtype=float)
        self._q_hat = self._initial.copy()

    @property
    def estimate(self) -> NDArray[np.float64]:
        return self._q_hat

    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        self._q_hat = np.array(initial_estimate, dtype=float)

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        gain = self._gain
        phi2 = float(displacement @ displacement)
        if phi2 > self._step2:
            gain = gain * (self._step2 / phi2)
        self._q_hat, eps = estimator_update(
            self._q_hat, displacement, distance, previous_distance, gain, project=self.params.project_estimate
        )
        return EstimatorUpdate(True, eps)
