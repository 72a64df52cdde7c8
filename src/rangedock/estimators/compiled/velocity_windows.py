"""The compiled twin of :class:`~rangedock.estimators.velocity_windows.VelocityWindows`.

The constant-velocity fits over the last 1, 2 and 4 ``compare_time`` of ``recommended``: their
prequential errors, their solves and schedules, and the choice among them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..constants import CV_EVERY, CV_STATIC_EVERY, CV_WINDOWS, RESOLUTION
from . import slots
from .growing_fit import _bias_precision, _data
from .linalg import _damped_inverse
from .lsq import _finite, _gn, _information
from .stats import _effective_count


@njit(cache=True)
def _cv_reset(st: NDArray[np.float64]) -> None:
    for i in range(slots.NCV):
        base = slots.CV + i * slots.CVW
        st[base + slots.CVHAS] = 0.0
        st[base + slots.CVERR] = 0.0
        st[base + slots.CVWORST] = math.inf
        st[base + slots.CVRDY] = 0.0
        st[base + slots.CVTRY] = -math.inf
    st[slots.CVDUE] = -math.inf
    st[slots.CVBEST] = slots.NCV - 1
    st[slots.CVPUB] = 0.0


@njit(cache=True)
def _cv_prequential(se: NDArray[np.float64], st: NDArray[np.float64], m: int, x: NDArray[np.float64], d: float,
                    t: float, dt: float) -> float:
    """VelocityWindows.prequential."""
    a0 = 1.0 - math.exp(-dt / se[slots.I_CTIME])
    out = math.inf
    best = int(st[slots.CVBEST])
    clip = se[slots.I_CLIP]
    for i in range(slots.NCV):
        base = slots.CV + i * slots.CVW
        if st[base + slots.CVHAS] == 0.0:
            continue
        dtc = t - st[base + slots.CVT]
        acc = 0.0
        for j in range(m):
            dj = x[j] - (st[base + slots.CVP + j] + st[base + slots.CVV + j] * dtc)
            acc += dj * dj
        e = abs(d - math.sqrt(acc) - st[base + slots.CVB])
        if math.isfinite(e):
            a = a0 if st[base + slots.CVRDY] != 0.0 else 1.0
            st[base + slots.CVRDY] = 1.0
            st[base + slots.CVERR] += a * (min(e, clip) - st[base + slots.CVERR])
        if i == best:
            out = e
    return out


@njit(cache=True)
def _cv_worst(X: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int, p: NDArray[np.float64],
              v: NDArray[np.float64], with_bias: bool, res: NDArray[np.float64], w: NDArray[np.float64],
              scale: float, floor: float, bstd: float, scr: NDArray[np.float64]) -> float:
    """VelocityWindows._covariance's worst std: sqrt of the largest diagonal of s^2 tau (J'WJ + prior)^-1[:m, :m]."""
    k = 2 * m + (1 if with_bias else 0)
    H = np.zeros((k, k))
    _information(X, tc, n, m, p, v, True, with_bias, w, H)
    n_eff = _effective_count(res, w, n, RESOLUTION * floor, scr)
    tau = n / max(n_eff, 1.0)
    s = max(scale, floor)
    if with_bias:
        H[k - 1, k - 1] += s * s * tau / (bstd * bstd)
    Pi = np.empty((k, k))
    if not _damped_inverse(H, k, Pi):
        return math.inf
    worst = -math.inf
    for a in range(m):
        for c in range(m):
            if not math.isfinite(Pi[a, c]):
                return math.inf
        worst = max(worst, s * s * tau * Pi[a, a])
    return math.sqrt(max(worst, 0.0))


@njit(cache=True)
def _cv_solve(se: NDArray[np.float64], st: NDArray[np.float64], m: int, i: int, from_fallback: bool) -> None:
    """VelocityWindows._solve."""
    ct = se[slots.I_CTIME]
    Xa, Ra, Ta = _data(se, st, m)
    n = int(st[slots.N])
    floor = se[slots.I_FLOOR]
    with_bias = st[slots.WITHB] != 0.0
    tl = st[slots.TLAST]
    est = st[slots.I_FB:]
    base = slots.CV + i * slots.CVW
    lim = tl - CV_WINDOWS[i] * ct
    lo = n
    while lo > 0 and Ta[lo - 1] > lim:
        lo -= 1
    k = n - lo
    # a window that cannot be re-solved is dropped, not extrapolated on
    was = st[base + slots.CVHAS] != 0.0
    err = st[base + slots.CVERR]
    rdy = st[base + slots.CVRDY]
    st[base + slots.CVHAS] = 0.0
    st[base + slots.CVRDY] = 0.0
    st[base + slots.CVERR] = 0.0
    if k < 2 * m + 3:
        return
    p0 = np.empty(m)
    v0 = np.empty(m)
    X = Xa[lo:n]
    R = Ra[lo:n]
    tc = np.empty(k)
    for r in range(k):
        tc[r] = Ta[lo + r] - tl
    if was:
        dtc = tl - st[base + slots.CVT]
        for j in range(m):
            p0[j] = st[base + slots.CVP + j] + st[base + slots.CVV + j] * dtc
            v0[j] = st[base + slots.CVV + j]
        b0 = st[base + slots.CVB]
        iters = 3
    elif from_fallback:
        for j in range(m):
            p0[j] = st[slots.XLAST + j] - (est[slots.EQ + j] + st[slots.FBDISP + j])
            v0[j] = est[slots.EV + j] if se[slots.I_EKF + slots.E_DRIFT] != 0.0 else 0.0
        b0 = st[slots.BB]
        iters = 8
    else:
        for j in range(m):
            p0[j] = st[slots.PP + j] + st[slots.OFF + j]
            v0[j] = 0.0
        b0 = st[slots.BB]
        iters = 8
    if not (_finite(p0, m) and _finite(v0, m)):
        return
    sol = np.empty((2, m))  # the fit's landmark and velocity
    p, v = sol[0], sol[1]
    work = np.empty((4, k))  # its residuals, trial residuals, weights, scratch
    res, res_n, w, scr = work[0], work[1], work[2], work[3]
    b, sc = _gn(X, R, tc, k, m, p0, v0, b0 if with_bias else 0.0, with_bias, True, iters, floor, 1e-4,
                _bias_precision(se, st), p, v, res, res_n, w, scr)
    if not (_finite(p, m) and _finite(v, m) and math.isfinite(b)):
        return
    vmax = se[slots.I_EKF + slots.E_MAXV]  # nan: no bound
    if vmax == vmax:
        v2 = 0.0
        for j in range(m):
            v2 += v[j] * v[j]
        if v2 > vmax * vmax:
            return
    worst = _cv_worst(X, tc, k, m, p, v, with_bias, res, w, sc, floor, se[slots.I_BSTD], scr)
    for j in range(m):
        st[base + slots.CVP + j] = p[j]
        st[base + slots.CVV + j] = v[j]
    st[base + slots.CVB] = b if with_bias else 0.0
    st[base + slots.CVT] = tl
    st[base + slots.CVWORST] = worst
    st[base + slots.CVHAS] = 1.0
    if was:
        st[base + slots.CVERR] = err
        st[base + slots.CVRDY] = rdy


@njit(cache=True)
def _cv_choose(st: NDArray[np.float64]) -> None:
    """VelocityWindows._choose."""
    best = -1
    last = -1
    be = math.inf
    for i in range(slots.NCV):
        base = slots.CV + i * slots.CVW
        if st[base + slots.CVHAS] == 0.0:
            continue
        last = i
        if st[base + slots.CVRDY] == 0.0:
            continue
        e = st[base + slots.CVERR]
        wst = st[base + slots.CVWORST]
        val = e * e + wst * wst
        if best < 0 or val <= be:
            best = i
            be = val
    if best < 0:
        best = last
    if best >= 0:
        st[slots.CVBEST] = best


@njit(cache=True)
def _cv_schedule(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> None:
    """VelocityWindows.schedule."""
    if st[slots.TLAST] < st[slots.CVDUE]:
        return
    st[slots.CVDUE] = st[slots.TLAST] + CV_EVERY * se[slots.I_CTIME]
    for i in range(slots.NCV):
        _cv_solve(se, st, m, i, np.bool_(True))
    _cv_choose(st)


@njit(cache=True)
def _cv_static_schedule(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> None:
    """VelocityWindows.static_schedule (its plan, VelocityWindows._plan, made afresh at every call)."""
    best = int(st[slots.CVBEST])
    pub = st[slots.CVPUB] != 0.0
    nxt = math.inf
    win = np.int64(0)
    for j in range(slots.NCV):
        every = CV_EVERY if (pub and j == best) else CV_STATIC_EVERY * CV_WINDOWS[j]
        due = st[slots.CV + j * slots.CVW + slots.CVTRY] + every * se[slots.I_CTIME]
        if due < nxt:
            nxt = due
            win = j
    if st[slots.TLAST] < nxt:
        return
    st[slots.CV + win * slots.CVW + slots.CVTRY] = st[slots.TLAST]
    _cv_solve(se, st, m, win, np.bool_(False))
    _cv_choose(st)

