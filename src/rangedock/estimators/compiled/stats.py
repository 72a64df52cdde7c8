"""Robust statistics of the compiled cores, in numpy's order of operations.

Twins of :func:`~rangedock.estimators.lsq.robust_scale`, of the Huber weights and truncated loss
of the fits, of :func:`~rangedock.estimators.criteria.bic` and
:func:`~rangedock.estimators.criteria.effective_count`, and numpy's pairwise summation and
(upper or exact) median they rest on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..constants import HUBER, MAD_TO_SIGMA, OUTLIER_THRESHOLD


@njit(cache=True)
def _block_sum(a: NDArray[np.float64], lo: int, n: int) -> float:
    """numpy's pairwise_sum for n <= 128 (8 accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a: NDArray[np.float64], lo: int, n: int) -> float:
    """numpy's pairwise summation of a[lo:lo+n] (``np.add.reduce`` on a contiguous array).

    Its recursion (halves rounded down to a multiple of 8, blocks of at most 128) walked with
    an explicit stack: a cached recursive numba function crashes on loading."""
    if n <= 128:
        return _block_sum(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_stage = np.empty(64, dtype=np.int64)
    vals = np.empty(64)
    top = 0
    nv = 0
    s_lo[0] = lo
    s_n[0] = n
    s_stage[0] = 0
    top = 1
    while top > 0:
        i = top - 1
        cn = s_n[i]
        if cn <= 128:
            vals[nv] = _block_sum(a, s_lo[i], cn)
            nv += 1
            top -= 1
            continue
        n2 = cn // 2
        n2 -= n2 % 8
        if s_stage[i] == 0:
            s_stage[i] = 1
            s_lo[top] = s_lo[i]
            s_n[top] = n2
            s_stage[top] = 0
            top += 1
        elif s_stage[i] == 1:
            s_stage[i] = 2
            s_lo[top] = s_lo[i] + n2
            s_n[top] = cn - n2
            s_stage[top] = 0
            top += 1
        else:
            right = vals[nv - 1]
            left = vals[nv - 2]
            nv -= 2
            vals[nv] = left + right
            nv += 1
            top -= 1
    return vals[0]


@njit(cache=True)
def _select(a: NDArray[np.float64], n: int, k: int) -> float:
    """The k-th smallest of a[:n] (0-based), reordering a (quickselect)."""
    lo = 0
    hi = n - 1
    while hi > lo:
        mid = (lo + hi) >> 1
        # median of three as the pivot
        x, y, z = a[lo], a[mid], a[hi]
        if x > y:
            x, y = y, x
        if y > z:
            y = z
            if x > y:
                y = x
        pivot = y
        i = lo
        j = hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                t = a[i]
                a[i] = a[j]
                a[j] = t
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@njit(cache=True)
def _upper_median(src: NDArray[np.float64], n: int, scr: NDArray[np.float64]) -> float:
    for i in range(n):
        scr[i] = src[i]
    return _select(scr, n, n // 2)


@njit(cache=True)
def _exact_median(src: NDArray[np.float64], n: int, scr: NDArray[np.float64]) -> float:
    """``np.median``: the middle value, or the mean of the two middle ones."""
    for i in range(n):
        scr[i] = src[i]
    k = n // 2
    if n % 2 == 1:
        return _select(scr, n, k)
    a = _select(scr, n, k - 1)
    b = scr[k]
    for i in range(k + 1, n):
        if scr[i] < b:
            b = scr[i]
    return (a + b) / 2.0


@njit(cache=True)
def _robust_scale(res: NDArray[np.float64], n: int, floor: float, scr: NDArray[np.float64]) -> float:
    """lsq.robust_scale (one-partition upper median)."""
    med = _upper_median(res, n, scr)
    for i in range(n):
        scr[i] = abs(res[i] - med)
    mad = _select(scr, n, n // 2)
    return max(MAD_TO_SIGMA * mad, floor)


@njit(cache=True)
def _weights(res: NDArray[np.float64], n: int, floor: float, w: NDArray[np.float64],
             scr: NDArray[np.float64]) -> float:
    """lsq.lean_gauss_newton's weights: Huber, 0 beyond 4 scales; returns the scale."""
    sc = _robust_scale(res, n, floor, scr)
    inv = 1.0 / sc
    for i in range(n):
        a = abs(res[i]) * inv
        wi = min(1.0, HUBER / max(a, 1e-12))
        w[i] = 0.0 if a > OUTLIER_THRESHOLD else wi
    return sc


@njit(cache=True)
def _truncated_huber(res: NDArray[np.float64], n: int, scale: float, scr: NDArray[np.float64]) -> float:
    for i in range(n):
        a = min(abs(res[i] / scale), OUTLIER_THRESHOLD)
        scr[i] = 0.5 * a * a if a <= HUBER else HUBER * (a - 0.5 * HUBER)
    return _pairwise(scr, np.int64(0), n)


@njit(cache=True)
def _bic(res: NDArray[np.float64], n: int, scale: float, parameters: int, n_eff: float, aic: bool,
         scr: NDArray[np.float64]) -> float:
    nn = max(n, 1)
    loss = _truncated_huber(res, n, scale, scr)
    per = 2.0 if aic else math.log(max(n_eff, 1.0))
    return 2.0 * loss * (n_eff / nn) + parameters * per


@njit(cache=True)
def _effective_count(res: NDArray[np.float64], w: NDArray[np.float64], n: int, resolution: float,
                     scr: NDArray[np.float64]) -> float:
    """criteria.effective_count with a direct autocorrelation sum (stopping at Sokal's window)."""
    ne = np.int64(0)
    for i in range(n):
        if w[i] > 0:
            scr[ne] = res[i]
            ne += 1
    if ne < 3:
        return float(max(ne, 1))
    mean = _pairwise(scr, np.int64(0), ne) / ne
    for i in range(ne):
        scr[i] = scr[i] - mean
    a0 = 0.0
    for i in range(ne):
        a0 += scr[i] * scr[i]
    if resolution > 0 and math.sqrt(a0 / ne) < resolution:
        return float(ne)
    if a0 <= 0.0:
        return float(ne)
    cum = 0.0
    tau = 1.0
    for lag in range(1, ne):
        acc = 0.0
        for i in range(ne - lag):
            acc += scr[i] * scr[i + lag]
        cum += acc / a0
        tau = 1.0 + 2.0 * cum
        if lag >= 5.0 * tau:
            break
    return float(min(max(ne / max(tau, 1.0), 1.0), ne))

