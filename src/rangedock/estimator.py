"""Deprecated: moved to :mod:`rangedock.estimators` (``estimators.base`` and ``estimators.paper``).

Kept for one release so that ``from rangedock.estimator import PaperEstimator`` still works;
it warns at import. Import from ``rangedock.estimators`` (or ``rangedock``) instead.
"""

from __future__ import annotations

__deprecated_alias__ = "rangedock.estimators"

import warnings

from .estimators.base import Estimator, EstimatorUpdate
from .estimators.paper import (
    PaperEstimator,
    estimator_update,
    lyapunov,
    lyapunov_series,
    project_onto_ball,
    regression_target,
)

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

warnings.warn(
    "rangedock.estimator moved to rangedock.estimators; import Estimator and EstimatorUpdate from "
    "rangedock.estimators (or rangedock.estimators.base) and the paper's estimator (6) from "
    "rangedock.estimators (or rangedock.estimators.paper). The old path goes in the next release.",
    DeprecationWarning,
    stacklevel=2,
)
