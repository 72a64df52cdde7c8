"""The adaptive estimator (6) and its Lyapunov function (12).

:func:`estimator_update` is the mathematics, one call per accepted range. :class:`PaperEstimator`
is the thin stateful object the navigator drives; other estimators (``rangedock.estimators``)
follow the same :class:`Estimator` interface.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import DockingParams

__all__ = [
    "regression_target",
    "estimator_update",
    "project_onto_ball",
    "lyapunov",
    "lyapunov_series",
    "Estimator",
    "EstimatorUpdate",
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


class EstimatorUpdate(NamedTuple):
    """What an estimator did with one range.

    Attributes
    ----------
    accepted : bool
        False when the estimator refused the reading (an innovation gate, say); the navigator
        then counts a rejection and keeps accumulating the displacement.
    innovation : float
        eps of the update (units depend on the estimator; m^2 for (6)).
    reason : str
        Why a reading was refused ("" when accepted).
    """

    accepted: bool
    innovation: float = 0.0
    reason: str = ""


class Estimator(ABC):
    """Interface between the navigator and an estimator of q = p - p*.

    The navigator calls :meth:`reset` once, then :meth:`update` for every range it accepts,
    with the displacement accumulated since the previous accepted range and the number of
    control steps that displacement spans. Between accepted ranges it reports
    ``estimate + accumulated displacement`` itself, so an estimator only ever sees consistent
    (range, displacement) pairs: zeta = Phi' q_i holds for each of them.
    """

    #: Name used by ``rangedock.estimators.by_name`` and the CLI.
    name: str = "estimator"

    @property
    @abstractmethod
    def estimate(self) -> NDArray[np.float64]:
        """q_hat at the time of the last accepted range, shape (m,) [m]."""

    @abstractmethod
    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        """Forget everything; start from q_hat_0 = initial_estimate."""

    def initialize(self, distance: float) -> None:  # noqa: B027 - optional hook
        """Called with the first accepted range (no displacement to pair it with yet)."""

    @abstractmethod
    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        """Use range ``distance`` (d_j) paired with ``previous_distance`` (d_i) and Phi = p_j - p_i.

        ``steps`` is j - i, the number of control periods between the two ranges.
        """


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
