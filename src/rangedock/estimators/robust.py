"""Robust building blocks shared by the estimators: the biased linear model, the gate, projection.

* :func:`biased_regression` - the model (5) with a constant range bias b as an extra unknown.
* :class:`InnovationGate` - reject a reading whose innovation is implausible for the configured
  noise, with an escape so that a wrong estimate cannot lock the gate shut.
* :func:`project_biased` - the journal's projection onto ||q|| <= d - b.
* :func:`range_step_consistent` - a model-free check that a range did not change by more than
  the vehicle (and the landmark) can have moved.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = [
    "biased_regression",
    "range_step_consistent",
    "project_biased",
    "InnovationGate",
    "GateDecision",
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
        if not (isinstance(sigmas, (int, float)) and math.isfinite(sigmas) and sigmas > 0):
            raise ParameterError(f"gate sigmas must be a finite number > 0, got {sigmas!r}; 4 is typical")
        if isinstance(max_consecutive, bool) or not isinstance(max_consecutive, int) or max_consecutive < 1:
            raise ParameterError(f"gate max_consecutive must be an integer >= 1, got {max_consecutive!r}; try 10")
        self.sigmas = float(sigmas)
        self.max_consecutive = int(max_consecutive)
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
        if not (math.isfinite(self.range_std) and self.range_std > 0):
            raise ParameterError(f"range_std must be > 0 m, got {self.range_std!r}; UWB is typically 0.1")
        if not (math.isfinite(self.odometry_std) and self.odometry_std >= 0):
            raise ParameterError(f"odometry_std must be >= 0 m, got {self.odometry_std!r}")

    def zeta_std(self, distance: float, previous_distance: float, distance_scale: float, steps: int) -> float:
        """Predicted std of the innovation of (5) from noise alone [m^2].

        dzeta/dr_j = r_j, dzeta/dr_i = -r_i; an odometry error delta moves zeta by ~delta' q.
        """
        var = self.range_std**2 * (distance * distance + previous_distance * previous_distance + 2 * self.range_std**2)
        var += self.odometry_std**2 * max(steps, 1) * distance_scale * distance_scale
        return math.sqrt(var)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


__all__ += ["NoiseModel"]
