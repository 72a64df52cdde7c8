"""The paper's estimator (6) as a compiled core with the dispatch of ``rangedock.estimators._compiled``.

A stand-in used by the per-world kernel (:mod:`._worlds`) only when that module is not
installed: the same functions, code 0 (``"paper"``) alone. ``PaperEstimator`` is the reference;
tests/sim/batch/test_worlds.py holds the kernel equal to ``rangedock.simulate`` to 1e-9.

Settings: [matrix (0 scalar Gamma, 1 matrix), g, (T U)^2, project, Gamma row-major (9)];
state: q_hat (m).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...errors import ParameterError

__all__ = ["CODES", "layout", "est_reset", "est_initialize", "est_update", "est_estimate", "est_bias"]

CODES = {"paper": 0}


def layout(estimator: object, m: int, capacity: int) -> tuple[int, np.ndarray, int]:
    """(code, settings, state_size) of a built estimator; only :class:`PaperEstimator` here."""
    from ...estimators import PaperEstimator

    if type(estimator) is not PaperEstimator:
        name = getattr(estimator, "name", type(estimator).__name__)
        raise ParameterError(f"the compiled engine has no core for estimator {name!r} (it has: paper)")
    p = estimator.params  # type: ignore[attr-defined]
    settings = np.zeros(13)
    gain = np.asarray(p.estimator_gain, dtype=float)
    if gain.ndim == 0:
        settings[1] = float(gain)
    else:
        settings[0] = 1.0
        settings[4 : 4 + m * m] = gain.ravel()
    settings[2] = p.step_length**2
    settings[3] = 1.0 if p.project_estimate else 0.0
    return 0, settings, m


@njit(cache=True)
def est_reset(code, settings, state, m, initial_estimate):  # pragma: no cover - compiled
    for j in range(m):
        state[j] = initial_estimate[j]


@njit(cache=True)
def est_initialize(code, settings, state, m, distance):  # pragma: no cover - compiled
    pass


@njit(cache=True)
def est_update(code, settings, state, m, distance, previous_distance, displacement, steps):  # pragma: no cover
    phi2 = 0.0
    pq = 0.0
    for j in range(m):
        phi2 += displacement[j] * displacement[j]
        pq += displacement[j] * state[j]
    scale = 1.0
    if phi2 > settings[2]:
        scale = settings[2] / phi2
    eps = 0.5 * (distance * distance - previous_distance * previous_distance - phi2) - pq
    q = np.empty(3)
    if settings[0] == 0.0:
        ge = (settings[1] * scale) * eps
        for j in range(m):
            q[j] = state[j] + displacement[j] + ge * displacement[j]
    else:
        for j in range(m):
            gp = 0.0
            for c in range(m):
                gp += (settings[4 + j * m + c] * scale) * displacement[c]
            q[j] = state[j] + displacement[j] + gp * eps
    if settings[3] != 0.0:
        n2 = 0.0
        for j in range(m):
            n2 += q[j] * q[j]
        norm = math.sqrt(n2)
        if norm > distance:
            for j in range(m):
                q[j] = (distance / norm) * q[j]
    for j in range(m):
        state[j] = q[j]
    return True, eps


@njit(cache=True)
def est_estimate(code, settings, state, m, out):  # pragma: no cover - compiled
    for j in range(m):
        out[j] = state[j]


@njit(cache=True)
def est_bias(code, settings, state):  # pragma: no cover - compiled
    return 0.0
