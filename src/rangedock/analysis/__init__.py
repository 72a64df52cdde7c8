"""Many runs: Monte Carlo (:mod:`.montecarlo`), parameter sweeps (:mod:`.sweep`), and where
they execute (:mod:`.executor`: in this process, a process pool, Dask).

The batch engine they use lives beside the one-world simulator, in :mod:`rangedock.sim.batch`;
``rangedock.analysis.simulate_batch`` and the other batch names still resolve there for one
release, with a DeprecationWarning.
"""

from __future__ import annotations

from typing import Any

from .._deprecated import forward

__all__: list[str] = []

_MOVED = {
    name: f"rangedock.sim.batch:{name}"
    for name in ("OVERRIDABLE", "BatchResult", "compile_kernels", "concatenate", "simulate_batch")
}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        return forward(__name__, _MOVED, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
