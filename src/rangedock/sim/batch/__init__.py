"""The batch engine: B independent worlds of one scenario at once, the vectorised twin of
:func:`rangedock.simulate` (compiled with numba, or vectorised with numpy).

See docs/batch-engine.md; the modules are laid out in :mod:`.engine`'s docstring.
"""

from __future__ import annotations

from .engine import BLOCK, KERNELS, compile_estimate, compile_kernels, on_compile, simulate_batch
from .problem import OVERRIDABLE, unsupported_reason
from .result import BatchResult, FiniteMedian, concatenate

__all__ = [
    "BLOCK",
    "KERNELS",
    "OVERRIDABLE",
    "BatchResult",
    "FiniteMedian",
    "compile_estimate",
    "compile_kernels",
    "concatenate",
    "on_compile",
    "simulate_batch",
    "unsupported_reason",
]
