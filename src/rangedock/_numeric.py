"""Small numerical helpers shared by the result types."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["row_norms"]


def row_norms(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norm of each row, without overflow or warnings (a diverged estimate may be
    near 1e300, whose square is not a float64); inf where a row holds inf, nan where nan."""
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.max(np.abs(x), axis=1)
        safe = np.where((scale > 0) & np.isfinite(scale), scale, 1.0)
        out = safe * np.sqrt(np.sum((x / safe[:, None]) ** 2, axis=1))
    return np.where(np.isinf(scale), np.inf, out)
