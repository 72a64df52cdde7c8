"""Compiled (numba) twins of the ``paper``, ``ekf`` and ``recommended`` estimators, one module each.

The twins, for a compiled kernel, of :class:`~rangedock.estimators.paper.PaperEstimator`
(:mod:`.paper`), :class:`~rangedock.estimators.ekf.KalmanEstimator` (:mod:`.ekf`) and
:class:`~rangedock.estimators.info.InformationEstimator` with its EKF fallback (:mod:`.info`,
with its collaborators :mod:`.growing_fit` and :mod:`.velocity_windows`, the twins of
:class:`~rangedock.estimators.growing_fit.GrowingFit` and
:class:`~rangedock.estimators.velocity_windows.VelocityWindows`): the same operations in the
same order on scalars, one world at a time, no Python objects. The Python classes stay the
reference (numba is an optional extra, the library's only core dependency is numpy);
``tests/estimators/test_compiled.py`` holds the two to 1e-9 after every update on simulated and
recorded inputs. docs/estimators.md ("Compiled cores") says why there are two. The shared
numerics are :mod:`.stats` (robust scale, weights, loss, criterion, n_eff), :mod:`.linalg` and
:mod:`.lsq` (the Gauss-Newton fits); :mod:`.slots` names the slots of the flat arrays. The
constants both sides use are those of :mod:`rangedock.estimators.constants`.

Python side::

    code, settings, size = layout(by_name("recommended", params), m, capacity)
    state = np.empty(size)                      # one per world, owned by the caller

Compiled side (``@njit``; call them from another ``@njit`` function)::

    est_reset(code, settings, state, m, initial_estimate)          # = Estimator.reset
    est_initialize(code, settings, state, m, distance)             # = Estimator.initialize
    accepted, innovation = est_update(code, settings, state, m, distance, previous_distance,
                                      displacement, steps)         # = Estimator.update
    est_estimate(code, settings, state, m, out)                    # out[:] = Estimator.estimate
    est_bias(code, settings, state)                                # = Estimator.bias

A recorded sequence of those calls, replayed in one compiled loop (from Python or numba)::

    est_replay(code, settings, state, m, kind, distance, previous_distance, vector, steps, out)

``capacity`` is the most readings one world stores (``recommended`` keeps every range: the
growing window); a kernel of ``steps`` control periods passes ``steps + 1``. Beyond it (or
beyond the estimator's ``max_readings``) the oldest half is dropped, as ``max_readings`` does
in Python. :class:`CompiledEstimator` wraps a core as an :class:`Estimator` (a fast replay,
and the equality tests).

Sums follow numpy's order where numpy's is defined (pairwise for ``np.sum``/``mean``,
sequential for ``cumsum``); BLAS products are summed in order. The autocorrelation of
:func:`~rangedock.estimators.criteria.effective_count` is a direct sum up to Sokal's window
(numba has no FFT), equal to the FFT's to rounding.

numba compiles a function once per combination of its arguments' types, and a bare constant
(``0``, ``False``, ``8``) is typed as its literal value: passed to another core it makes one
more compile of that core per value, and so does a counter that starts at a constant (numba
types the call with the counter's first type, then again with the widened one). A core passes
such values as ``np.int64(...)`` or ``np.bool_(...)``, leaving literals only where a branch is
meant to be compiled out (the static or constant-velocity model of the fits, ``cv``): each
core compiles once per model (``tests/estimators/test_compiled_literals.py`` reads the call
sites; ``benchmarks/compiled_cost.py`` times the cold compile).

numba caches each function on its own file's source, and a caller's cache holds the code of
the functions it calls: after an edit of one module of this package the others would keep
running the old code. On import the package hashes its sources (and the constants) and, when
they changed since the cache was written, drops every cached dispatcher of the package
(:func:`._cache.refresh`).
"""

from __future__ import annotations

try:
    import numba  # noqa: F401
except ImportError as exc:  # pragma: no cover - numba is in the [fast] and [test] extras
    raise ImportError(
        "the compiled estimator cores need numba: pip install 'rangedock[fast]'"
    ) from exc

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import ParameterError
from ..base import Estimator, EstimatorUpdate
from . import _cache
from .dispatch import (
    CODES,
    INITIALIZE,
    RESET,
    UPDATE,
    est_bias,
    est_estimate,
    est_initialize,
    est_replay,
    est_reset,
    est_update,
    layout,
)

__all__ = [
    "CODES",
    "layout",
    "est_reset",
    "est_initialize",
    "est_update",
    "est_estimate",
    "est_bias",
    "est_replay",
    "RESET",
    "INITIALIZE",
    "UPDATE",
    "CompiledEstimator",
]

_cache.refresh()


class CompiledEstimator(Estimator):
    """An :class:`Estimator` backed by a compiled core (the twin of the estimator it is built from).

    ``CompiledEstimator(by_name("recommended", params))`` behaves as the estimator it was built
    from (equal to 1e-9) at the cost of the compiled code plus one Python call per method.
    ``capacity`` (default: the estimator's ``max_readings``, so the twin is exact however long
    the run) sizes the stored readings. It starts from the estimator's
    :attr:`~rangedock.estimators.base.Estimator.initial_estimate`.
    """

    def __init__(self, estimator: Estimator, capacity: int | None = None) -> None:
        params = getattr(estimator, "params", None)
        if params is None:
            raise ParameterError("the estimator has no params")
        self.m = params.dimension
        if capacity is None:
            capacity = max(256, int(getattr(estimator, "max_readings", 256)))
        self.code, self.settings, size = layout(estimator, self.m, capacity)
        self.name = estimator.name
        self.state = np.zeros(size)
        self._source = estimator
        initial = estimator.initial_estimate
        self.reset(np.zeros(self.m) if initial is None else np.array(initial, dtype=float))

    @property
    def estimate(self) -> NDArray[np.float64]:
        out = np.empty(self.m)
        est_estimate(self.code, self.settings, self.state, self.m, out)
        return out

    @property
    def bias(self) -> float:
        return float(est_bias(self.code, self.settings, self.state))

    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        est_reset(self.code, self.settings, self.state, self.m, np.asarray(initial_estimate, dtype=float))

    def initialize(self, distance: float) -> None:
        est_initialize(self.code, self.settings, self.state, self.m, float(distance))

    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        ok, innov = est_update(self.code, self.settings, self.state, self.m, float(distance),
                               float(previous_distance), np.asarray(displacement, dtype=float), int(steps))
        return EstimatorUpdate(bool(ok), float(innov), "" if ok else "refused by the compiled core")

    def options(self) -> dict[str, Any]:
        return {"compiled": True, **self._source.options()}
