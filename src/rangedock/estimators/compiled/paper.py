"""The compiled twin of :class:`~rangedock.estimators.paper.PaperEstimator`: the paper's (6)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..paper import PaperEstimator
from . import slots


@njit(cache=True)
def _paper_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                  phi: NDArray[np.float64]) -> tuple[bool, float]:
    phi2 = 0.0
    for i in range(m):
        phi2 += phi[i] * phi[i]
    scale = 1.0
    if phi2 > se[slots.P_STEP2]:
        scale = se[slots.P_STEP2] / phi2
    pq = 0.0
    for i in range(m):
        pq += phi[i] * st[i]
    eps = 0.5 * (d * d - pd * pd - phi2) - pq
    corr = np.empty(3)
    if se[slots.P_MATRIX] == 0.0:
        ge = (se[slots.P_GAIN] * scale) * eps
        for i in range(m):
            corr[i] = ge * phi[i]
    else:
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += (se[slots.P_G + i * m + j] * scale) * phi[j]
            corr[i] = acc * eps
    for i in range(m):
        st[i] = st[i] + phi[i] + corr[i]
    if se[slots.P_PROJECT] != 0.0:
        nq = 0.0
        for i in range(m):
            nq += st[i] * st[i]
        norm = math.sqrt(nq)
        if norm > d:
            f = d / norm
            for i in range(m):
                st[i] = f * st[i]
    return True, eps





def paper_layout(estimator: PaperEstimator, m: int) -> tuple[NDArray[np.float64], int]:
    """(settings, state size) of the paper's core, from the estimator's ``params``."""
    s = np.zeros(slots.P_SETTINGS)
    g = np.asarray(estimator.params.estimator_gain, dtype=float)
    if g.ndim == 0:
        s[slots.P_GAIN] = float(g)
    else:
        s[slots.P_MATRIX] = 1.0
        s[slots.P_G : slots.P_G + m * m] = g.reshape(-1)
    s[slots.P_STEP2] = estimator.params.step_length ** 2
    s[slots.P_PROJECT] = float(estimator.params.project_estimate)
    return s, slots.P_STATE
