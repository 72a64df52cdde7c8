"""Deprecated: moved to :mod:`rangedock.replay` (one log through one navigator is not analysis).

Kept for one release; it warns at import. Import from ``rangedock.replay`` instead.
"""

from __future__ import annotations

__deprecated_alias__ = "rangedock.replay"

import warnings

from ..replay import (
    BATCH_FIT_NAME,
    DIVERGENCE_THRESHOLD_M,
    ReplayInputs,
    ReplayResult,
    ReplaySummary,
    prepare_replay,
    replay,
    replay_batch_fit,
    replay_params,
    result_from_estimates,
)

__all__ = [
    "ReplayInputs",
    "ReplayResult",
    "ReplaySummary",
    "prepare_replay",
    "replay",
    "replay_batch_fit",
    "result_from_estimates",
    "replay_params",
    "DIVERGENCE_THRESHOLD_M",
    "BATCH_FIT_NAME",
]

warnings.warn(
    "rangedock.analysis.replay moved to rangedock.replay; import from there. "
    "The old path goes in the next release.",
    DeprecationWarning,
    stacklevel=2,
)
