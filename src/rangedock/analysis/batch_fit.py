"""Deprecated: the offline batch fit moved to :mod:`rangedock.estimators.lsq`, its replay to
:mod:`rangedock.replay`.

Kept for one release; it warns at import. Import ``fit_landmark`` and ``BatchFit`` from
``rangedock.estimators`` (or ``rangedock.estimators.lsq``) and ``replay_batch_fit`` from
``rangedock.replay`` instead.
"""

from __future__ import annotations

__deprecated_alias__ = "rangedock.estimators.lsq"

import warnings

from ..estimators.lsq import BatchFit, fit_landmark
from ..replay import replay_batch_fit

__all__ = ["BatchFit", "fit_landmark", "replay_batch_fit"]

warnings.warn(
    "rangedock.analysis.batch_fit moved: fit_landmark and BatchFit to rangedock.estimators.lsq "
    "(also in rangedock.estimators), replay_batch_fit to rangedock.replay. "
    "The old path goes in the next release.",
    DeprecationWarning,
    stacklevel=2,
)
