"""The shared skeleton of the robust estimators: gate, re-anchor, projection, bias bookkeeping."""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..estimator import Estimator, EstimatorUpdate, regression_target
from ..params import DockingParams
from .robust import InnovationGate, NoiseModel, biased_regression, project_biased

__all__ = ["RobustEstimator", "Prepared"]


@dataclass
class Prepared:
    """What an estimator computed for one reading before deciding to use it.

    Nothing in the estimator's state changes until :meth:`RobustEstimator._commit` is called
    with it, so a refused reading leaves no trace (the navigator then re-sends its displacement
    accumulated with the next one).
    """

    distance: float
    previous_distance: float
    displacement: NDArray[np.float64]
    steps: int
    innovation: float
    #: Predicted standard deviation of ``innovation`` (same unit), for the gate.
    std: float
    #: A bound on |innovation| explained by estimation error alone (added before gating).
    slack: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class RobustEstimator(Estimator):
    """Base of the estimators in :mod:`rangedock.estimators` (not the faithful (6)).

    Options every subclass takes (all keyword-only):

    gate : InnovationGate or None
        Innovation gating; None (default) accepts every reading.
    estimate_bias : bool
        Add the range bias b (r = ||q|| + b) as an unknown.
    project : bool or None
        The journal's projection onto ||q|| <= d - b after each update; None uses
        ``params.project_estimate``.
    noise : NoiseModel
        The noise the estimator assumes (gating, Kalman weights).
    """

    name = "robust"

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        gate: InnovationGate | None = None,
        estimate_bias: bool = False,
        project: bool | None = None,
        noise: NoiseModel | None = None,
        initial_bias: float = 0.0,
    ) -> None:
        if not isinstance(params, DockingParams):
            raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
        if gate is not None and not isinstance(gate, InnovationGate):
            raise ParameterError(f"gate must be an InnovationGate or None, got {type(gate).__name__}")
        self.params = params
        self.m = params.dimension
        self.gate = gate
        self.estimate_bias = bool(estimate_bias)
        self.project = params.project_estimate if project is None else bool(project)
        self.noise = NoiseModel() if noise is None else noise
        self.initial_bias = float(initial_bias)
        self._initial = np.zeros(self.m) if initial_estimate is None else np.array(initial_estimate, dtype=float)
        self._q = self._initial.copy()
        self._b = self.initial_bias if self.estimate_bias else 0.0
        self.reanchors = 0

    # -- interface ------------------------------------------------------------------------
    @property
    def estimate(self) -> NDArray[np.float64]:
        return self._q

    @property
    def bias(self) -> float:
        """b_hat, the estimated range bias [m] (0 unless ``estimate_bias``)."""
        return self._b

    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        self._q = np.array(initial_estimate, dtype=float)
        self._b = self.initial_bias if self.estimate_bias else 0.0
        self.reanchors = 0
        if self.gate is not None:
            self.gate.reset()
        self._reset_state()

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        prep = self._prepare(float(distance), float(previous_distance), np.asarray(displacement, float), int(steps))
        if self.gate is not None:
            excess = max(abs(prep.innovation) - prep.slack, 0.0) if math.isfinite(prep.innovation) else math.inf
            decision = self.gate.check(excess, prep.std)
            if not decision.accept:
                return EstimatorUpdate(
                    False, prep.innovation, f"innovation gate: {decision.score:.1f} sigma > {self.gate.sigmas:g}"
                )
            if decision.forced:
                self.reanchors += 1
                self._reanchor(prep)
                return EstimatorUpdate(True, prep.innovation, "")
        self._commit(prep)
        if self.project:
            self._q = project_biased(self._q, prep.distance, self._b)
        return EstimatorUpdate(True, prep.innovation)

    # -- hooks ----------------------------------------------------------------------------
    def _reset_state(self) -> None:  # noqa: B027 - optional hook
        """Forget estimator-specific state (covariances, windows)."""

    @abstractmethod
    def _prepare(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> Prepared:
        """Compute the innovation of a reading without changing state."""

    @abstractmethod
    def _commit(self, prep: Prepared) -> None:
        """Apply the update and propagate to the time of ``prep.distance``."""

    def _regression(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64]
    ) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
        """The linear model of a reading: (zeta, regressor h, parameters theta, innovation).

        zeta = h' theta with theta = q (model (5)), or theta = [q, b] with the range bias
        (``robust.biased_regression``); the innovation is zeta - h' theta_hat.
        """
        if self.estimate_bias:
            zeta, h = biased_regression(distance, previous_distance, displacement)
            theta = np.append(self._q, self._b)
        else:
            zeta, h = regression_target(distance, previous_distance, displacement), displacement
            theta = self._q
        return zeta, h, theta, zeta - float(h @ theta)

    def _reanchor(self, prep: Prepared) -> None:
        """Propagate by the displacement without using the reading (a forced gate pass)."""
        self._q = self._q + prep.displacement

    def options(self) -> dict[str, Any]:
        """The options this estimator was built with (for reports)."""
        return {
            "gate": None if self.gate is None else self.gate.to_dict(),
            "estimate_bias": self.estimate_bias,
            "project": self.project,
            "noise": self.noise.to_dict(),
        }

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.options()})"
