"""Many runs: Monte Carlo, parameter sweeps, the compiled batch engine, distributed back ends."""

from __future__ import annotations

__all__: list[str] = []
