"""Many runs: Monte Carlo, parameter sweeps, the compiled batch engine, distributed back ends."""

from __future__ import annotations

from .batch import OVERRIDABLE, BatchResult, compile_kernels, concatenate, simulate_batch

__all__: list[str] = ["OVERRIDABLE", "BatchResult", "compile_kernels", "concatenate", "simulate_batch"]
