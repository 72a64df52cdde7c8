"""The batch engine: B independent worlds of one scenario at once, the vectorised twin of
:func:`rangedock.simulate` (compiled with numba, or vectorised with numpy).

See docs/batch-engine.md; the modules are laid out in :mod:`.engine`'s docstring.
"""

from __future__ import annotations

from .engine import BLOCK, KERNELS, compile_kernels, simulate_batch
from .problem import OVERRIDABLE, unsupported_reason
from .result import BatchResult, FiniteMedian, concatenate

__all__ = [
    "BLOCK",
    "KERNELS",
    "OVERRIDABLE",
    "BatchResult",
    "FiniteMedian",
    "compile_kernels",
    "concatenate",
    "simulate_batch",
    "unsupported_reason",
]
