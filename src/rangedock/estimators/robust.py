"""The robust estimators' shared skeleton and building blocks: model, gate, noise, projection.

* :class:`RobustEstimator` - the base of the gradient, RLS, multi-innovation and Kalman
  estimators: gate, re-anchor, projection and bias bookkeeping around two hooks
  (``_prepare`` a reading without changing state, ``_commit`` it), with :class:`Prepared`
  carrying what was computed in between.
* :func:`biased_regression` - the model (5) with a constant range bias b as an extra unknown.
* :class:`InnovationGate` - reject a reading whose innovation is implausible for the configured
  noise, with an escape so that a wrong estimate cannot lock the gate shut.
* :func:`project_biased` - the journal's projection onto ||q|| <= d - b.
* :func:`range_step_consistent` - a model-free check that a range did not change by more than
  the vehicle (and the landmark) can have moved.
* :class:`NoiseModel` - the sensor noise an estimator assumes (gating, Kalman weights).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import asdict, dataclass, field
from typing import Any, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import ParameterError
from ..params import DockingParams
from .base import Estimator, EstimatorUpdate
from .paper import regression_target

__all__ = [
    "biased_regression",
    "range_step_consistent",
    "project_biased",
    "InnovationGate",
    "GateDecision",
    "NoiseModel",
    "RobustEstimator",
    "Prepared",
]


def biased_regression(
    distance: float, previous_distance: float, displacement: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """The parametric model (5) with a constant range bias: zeta = h' [q_i; b].

    With readings r = ||q|| + b (a UWB range that reads b long) and q_j = q_i + Phi:

        ||q_j||^2 - ||q_i||^2 = (r_j - b)^2 - (r_i - b)^2 = r_j^2 - r_i^2 - 2 b (r_j - r_i)
        ||q_j||^2 - ||q_i||^2 = ||q_i + Phi||^2 - ||q_i||^2 = 2 Phi' q_i + ||Phi||^2

    so zeta = (r_j^2 - r_i^2 - ||Phi||^2) / 2 = Phi' q_i + (r_j - r_i) b exactly: the b^2 terms
    cancel and the model stays linear in (q_i, b), with regressor h = [Phi; r_j - r_i].
    With b = 0 it is (5).

    Parameters
    ----------
    distance, previous_distance : float
        r_j and r_i, measured [m].
    displacement : ndarray, shape (m,)
        Phi = p_j - p_i [m].

    Returns
    -------
    zeta : float
        [m^2].
    regressor : ndarray, shape (m + 1,)
        h = [Phi; r_j - r_i] [m].
    """
    zeta = 0.5 * (distance * distance - previous_distance * previous_distance - float(displacement @ displacement))
    return zeta, np.append(displacement, distance - previous_distance)


def range_step_consistent(
    distance: float,
    previous_distance: float,
    displacement: NDArray[np.float64],
    tolerance: float,
) -> bool:
    """| |r_j - r_i| - ... | test: a range cannot change by more than ||Phi|| + tolerance.

    By the triangle inequality | ||q_j|| - ||q_i|| | <= ||q_j - q_i|| = ||Phi|| (static landmark);
    ``tolerance`` [m] covers noise, odometry error and landmark motion. Needs no estimate, so it
    also works before the estimator has converged.
    """
    return abs(distance - previous_distance) <= math.sqrt(float(displacement @ displacement)) + tolerance


def project_biased(q: NDArray[np.float64], distance: float, bias: float = 0.0) -> NDArray[np.float64]:
    """The journal's projection onto ||q|| <= d - b (section 2 of the journal notes).

    With a bias estimate the true distance is d - b; a radius below 0 is taken as 0.
    """
    radius = max(distance - bias, 0.0)
    norm = math.sqrt(float(q @ q))
    if norm <= radius:
        return q
    return q * (radius / norm) if norm > 0 else q


@dataclass(frozen=True)
class GateDecision:
    """The outcome of one :meth:`InnovationGate.check`."""

    accept: bool
    #: The reading was refused so many times in a row that the gate let it through to re-anchor.
    forced: bool
    #: |innovation| / predicted standard deviation.
    score: float


class InnovationGate:
    """Reject an update whose innovation is implausible for the configured noise.

    A reading passes when |innovation| <= ``sigmas`` * std, std being the standard deviation
    the estimator predicts for that innovation (from its noise model, and for a Kalman filter
    from its covariance): a normalised-innovation (chi-square, 1 dof) test. A gross outlier
    (a range hundreds of metres off) scores thousands and is refused; the navigator counts it
    in ``rejections`` and keeps the displacement, so the next reading is paired with the last
    accepted one.

    A gate can lock shut when the estimate (or the range it is paired with) is itself wrong:
    then every reading looks implausible. After ``max_consecutive`` refusals in a row the next
    reading is let through with ``forced=True`` and the estimator re-anchors on it (it resets
    its pairing, and a Kalman filter inflates its covariance) instead of trusting it as an update.

    Parameters
    ----------
    sigmas : float
        Threshold in standard deviations (> 0). 4 keeps 99.99 % of Gaussian readings.
    max_consecutive : int
        Refusals in a row before the gate forces a re-anchor (>= 1). Keep it below the
        navigator's ``max_rejections`` (50) so that a locked gate never causes a FAULT.
    """

    def __init__(self, sigmas: float = 4.0, max_consecutive: int = 10) -> None:
        self.sigmas = check.real(sigmas, "gate sigmas", minimum=0.0, strict=True, hint="; 4 is typical")
        self.max_consecutive = check.count(max_consecutive, "gate max_consecutive", minimum=1, hint="; try 10")
        self.consecutive = 0
        self.refused = 0
        self.forced = 0

    def reset(self) -> None:
        self.consecutive = 0
        self.refused = 0
        self.forced = 0

    def check(self, innovation: float, std: float) -> GateDecision:
        """Decide on one reading; updates the counters."""
        score = abs(innovation) / std if std > 0 else (0.0 if innovation == 0 else math.inf)
        if not math.isfinite(innovation):
            score = math.inf
        if score <= self.sigmas:
            self.consecutive = 0
            return GateDecision(True, False, score)
        if self.consecutive >= self.max_consecutive:
            self.consecutive = 0
            self.forced += 1
            return GateDecision(True, True, score)
        self.consecutive += 1
        self.refused += 1
        return GateDecision(False, False, score)

    def to_dict(self) -> dict[str, Any]:
        return {"sigmas": self.sigmas, "max_consecutive": self.max_consecutive}

    def __repr__(self) -> str:
        return f"InnovationGate(sigmas={self.sigmas}, max_consecutive={self.max_consecutive})"


@dataclass(frozen=True)
class NoiseModel:
    """The sensor noise an estimator assumes (for gating and Kalman weights).

    Attributes
    ----------
    range_std : float
        Standard deviation of a range reading [m] (> 0).
    odometry_std : float
        Standard deviation of one step's displacement, per axis [m] (>= 0).
    """

    range_std: float = 0.1
    odometry_std: float = 0.01

    def __post_init__(self) -> None:
        check.real(self.range_std, "range_std", minimum=0.0, strict=True, hint=" [m]; UWB is typically 0.1")
        check.real(self.odometry_std, "odometry_std", minimum=0.0, hint=" [m]")

    def zeta_std(self, distance: float, previous_distance: float, distance_scale: float, steps: int) -> float:
        """Predicted std of the innovation of (5) from noise alone [m^2].

        dzeta/dr_j = r_j, dzeta/dr_i = -r_i; an odometry error delta moves zeta by ~delta' q.
        """
        var = self.range_std**2 * (distance * distance + previous_distance * previous_distance + 2 * self.range_std**2)
        var += self.odometry_std**2 * max(steps, 1) * distance_scale * distance_scale
        return math.sqrt(var)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _forgetting(value: Any, hint: str) -> float:
    """A forgetting factor in (0, 1]."""
    f = check.real(value, "forgetting", hint=hint)
    if not 0.0 < f <= 1.0:
        raise ParameterError(f"forgetting must be in (0, 1], got {value!r}{hint}")
    return f


def _initial_std(value: Any) -> float | None:
    """An initial standard deviation [m] > 0, or None (the estimator's default)."""
    if value is None:
        return None
    return check.real(value, "initial_std", minimum=0.0, strict=True, hint=" (a std in m, or None)")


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


class RobustOptions(TypedDict, total=False):
    """The keywords every :class:`RobustEstimator` takes (see there): a subclass's ``__init__``
    ends with ``**options: Unpack[RobustOptions]`` and hands them to ``super().__init__``."""

    gate: InnovationGate | None
    estimate_bias: bool
    project: bool | None
    noise: NoiseModel | None
    initial_bias: float


class RobustEstimator(Estimator):
    """Base of the estimators in :mod:`rangedock.estimators` (not the faithful (6)).

    Options every subclass takes (all keyword-only, :class:`RobustOptions`):

    gate : InnovationGate or None
        Innovation gating; None (default) accepts every reading.
    estimate_bias : bool
        Add the range bias b (r = ||q|| + b) as an unknown.
    project : bool or None
        The journal's projection onto ||q|| <= d - b after each update; None uses
        ``params.project_estimate``.
    noise : NoiseModel
        The noise the estimator assumes (gating, Kalman weights).
    initial_bias : float
        b_hat at the start and after a reset [m] (with ``estimate_bias``; default 0).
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
        self.initial_bias = check.real(initial_bias, "initial_bias", hint=" [m]")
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
