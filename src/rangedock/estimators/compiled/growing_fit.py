"""The compiled twin of :class:`~rangedock.estimators.growing_fit.GrowingFit`.

The stored readings, the recursive information update between solves, the exact re-solve with
its model selection (bias or not, by the information criterion), the drift test and the
planar-ambiguity test, on the slots of :mod:`.slots`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..constants import HUBER, OUTLIER_THRESHOLD, RESOLUTION
from .linalg import _damped_inverse, _householder, _jacobi_svd
from .lsq import _finite, _gn, _information, _linear_start, _start_bias
from .slots import (
    _AMBIG,
    _BB,
    _BBB,
    _BOFF,
    _CENTRE,
    _EQ,
    _FBINT,
    _HASP,
    _HASPB,
    _HASPNB,
    _I_BSTD,
    _I_CRIT,
    _I_DATA,
    _I_EBIAS,
    _I_FB,
    _I_FLOOR,
    _I_MAXR,
    _I_ROWS,
    _I_RSTD,
    _I_TDRIFT,
    _K,
    _MODEL,
    _MOVING,
    _N,
    _NEFF,
    _NORMAL,
    _NRESTART,
    _NSOLVED,
    _OFF,
    _PB,
    _PM,
    _PNB,
    _PP,
    _PYCAP,
    _S,
    _SOLVED,
    _TAU,
    _WITHB,
    _WORST,
    _WOTHER,
    _XLAST,
)
from .stats import _bic, _effective_count, _truncated_huber, _weights


@njit(cache=True)
def _data(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
]:
    rows = int(se[_I_ROWS])
    X = st[_I_DATA : _I_DATA + rows * m].reshape((rows, m))
    R = st[_I_DATA + rows * m : _I_DATA + rows * (m + 1)]
    T = st[_I_DATA + rows * (m + 1) : _I_DATA + rows * (m + 2)]
    return X, R, T


@njit(cache=True)
def _info_inverse(X: NDArray[np.float64], n: int, m: int, k: int, p: NDArray[np.float64],
                  w: NDArray[np.float64], prior: float, out: NDArray[np.float64]) -> bool:
    """(J'WJ + prior e_b e_b' + 1e-9 trace I)^-1 at p (k = m or m + 1); False if singular or not finite."""
    H = np.zeros((k, k))
    _information(X, X[:0, 0], n, m, p, p, False, k > m, w, H)
    if k > m:
        H[m, m] += prior
    Pi = np.empty((k, k))
    if not _damped_inverse(H, k, Pi):
        return False
    for a in range(k):
        for c in range(k):
            if not math.isfinite(Pi[a, c]):
                return False
    for a in range(k):
        for c in range(k):
            out[a * 4 + c] = Pi[a, c]
    return True


@njit(cache=True)
def _landmark_cov(st: NDArray[np.float64], m: int, plane_only: bool, cov: NDArray[np.float64]) -> bool:
    """cov = the published landmark's covariance; False (cov = inf) without a P."""
    if st[_HASP] == 0.0:
        for i in range(m):
            for j in range(m):
                cov[i, j] = math.inf
        return False
    inflate = st[_N] / max(st[_NEFF], 1.0)
    s2 = st[_S] * st[_S]
    c0 = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            c0[i, j] = s2 * inflate * st[_PM + i * 4 + j]
    for i in range(m):
        for j in range(m):
            cov[i, j] = 0.5 * (c0[i, j] + c0[j, i])
    if st[_AMBIG] != 0.0:
        nrm = st[_NORMAL : _NORMAL + m]
        if plane_only:
            proj = np.empty((m, m))
            for i in range(m):
                for j in range(m):
                    proj[i, j] = (1.0 if i == j else 0.0) - nrm[i] * nrm[j]
            t = np.empty((m, m))
            for i in range(m):
                for j in range(m):
                    acc = 0.0
                    for a in range(m):
                        acc += proj[i, a] * cov[a, j]
                    t[i, j] = acc
            for i in range(m):
                for j in range(m):
                    acc = 0.0
                    for a in range(m):
                        acc += t[i, a] * proj[a, j]
                    cov[i, j] = acc
        else:
            h = 0.0
            for j in range(m):
                h += (st[_PP + j] - st[_CENTRE + j]) * nrm[j]
            for i in range(m):
                for j in range(m):
                    cov[i, j] = cov[i, j] + h * h * (nrm[i] * nrm[j])
    return True


@njit(cache=True)
def _store(se: NDArray[np.float64], st: NDArray[np.float64], m: int, x: NDArray[np.float64], r: float,
           t: float) -> None:
    X, R, T = _data(se, st, m)
    rows = X.shape[0]
    n = int(st[_N])
    maxr = int(se[_I_MAXR])
    halve = False
    if n == int(st[_PYCAP]):
        if n >= maxr:
            halve = True
        else:
            st[_PYCAP] = min(2 * n, maxr)
    if n >= rows:
        halve = True  # beyond the capacity promised: drop the oldest half, as max_readings does
    if halve:
        keep = n // 2
        for i in range(keep):
            for j in range(m):
                X[i, j] = X[n - keep + i, j]
            R[i] = R[n - keep + i]
            T[i] = T[n - keep + i]
        n = keep
        st[_NSOLVED] = min(st[_NSOLVED], keep)
        st[_NRESTART] = min(st[_NRESTART], keep)
    for j in range(m):
        X[n, j] = x[j]
    R[n] = r
    T[n] = t
    st[_N] = n + 1


@njit(cache=True)
def _recursive(st: NDArray[np.float64], m: int, x: NDArray[np.float64], r: float) -> None:
    """GrowingFit.recursive: one RLS step of (p, b) at the current linearisation."""
    if st[_HASP] == 0.0:
        return
    diff = np.empty(3)
    acc = 0.0
    for i in range(m):
        diff[i] = x[i] - st[_PP + i]
    for i in range(m):
        acc += diff[i] * diff[i]
    dist = math.sqrt(acc)
    if dist < 1e-9:
        return
    b = st[_BB]
    e = r - dist - b
    a = abs(e) / st[_S]
    if a > OUTLIER_THRESHOLD:
        return
    w = 1.0 if a <= HUBER else HUBER / a
    with_bias = st[_WITHB] != 0.0
    k = m + 1 if with_bias else m
    h = np.empty(4)
    for i in range(m):
        h[i] = -diff[i] / dist
    if with_bias:
        h[m] = 1.0
    Ph = np.empty(4)
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += st[_PM + i * 4 + j] * h[j]
        Ph[i] = acc
    acc = 0.0
    for i in range(k):
        acc += h[i] * Ph[i]
    denom = 1.0 / w + acc
    K = np.empty(4)
    for i in range(k):
        K[i] = Ph[i] / denom
    for i in range(m):
        st[_PP + i] += K[i] * e
    if with_bias:
        st[_BB] = b + K[m] * e
    for i in range(k):
        for j in range(k):
            st[_PM + i * 4 + j] -= K[i] * Ph[j]


@njit(cache=True)
def _normal(X: NDArray[np.float64], n: int, m: int, centre: NDArray[np.float64],
            normal: NDArray[np.float64]) -> None:
    """centre = X.mean(axis=0), normal = the right singular vector of X - centre of least value."""
    for j in range(m):
        acc = 0.0
        for i in range(n):
            acc += X[i, j]
        centre[j] = acc / n
    A = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            A[i, j] = X[i, j] - centre[j]
    y = np.zeros(n)
    _householder(A, n, m, y)
    W = np.zeros((m, m))
    for i in range(m):
        for j in range(i, m):
            W[i, j] = A[i, j]
    s = np.empty(m)
    V = np.empty((m, m))
    _jacobi_svd(W, m, s, V)
    lo = 0
    for j in range(1, m):
        if s[j] < s[lo]:
            lo = j
    for j in range(m):
        normal[j] = V[j, lo]


@njit(cache=True)
def _solve(se: NDArray[np.float64], st: NDArray[np.float64], m: int, full: bool) -> bool:
    """GrowingFit.solve: the exact robust re-solve, model selection, drift and planar tests.

    True when the drift test has just declared the landmark moving (the windows start afresh)."""
    X, R, T = _data(se, st, m)
    n = int(st[_N])
    floor = se[_I_FLOOR]
    aic = se[_I_CRIT] == 0.0
    st[_NSOLVED] = n
    first = se[_I_EBIAS] != 0.0
    NS = 8
    cp = np.empty((NS, m))
    cb = np.empty(NS)
    chas = np.zeros(NS, dtype=np.bool_)
    nc = 0
    solved = st[_SOLVED] != 0.0
    with_bias_prev = st[_WITHB] != 0.0
    if st[_HASPB] != 0.0 and first:
        for j in range(m):
            cp[nc, j] = st[_PB + j]
        cb[nc] = st[_BBB]
        chas[nc] = True
        nc += 1
    if solved:
        for j in range(m):
            cp[nc, j] = st[_PP + j]
        cb[nc] = st[_BB]
        chas[nc] = with_bias_prev
        nc += 1
    scr = np.empty(n)
    tmp = np.empty(n)
    if full:
        st[_NRESTART] = n
        ls = np.empty(m)
        _linear_start(X, R, n, m, 10, ls, scr)
        if not _finite(ls, m):
            for j in range(m):
                acc = 0.0
                for i in range(n):
                    acc += X[i, j]
                ls[j] = acc / n
        for j in range(m):
            cp[nc, j] = ls[j]
        chas[nc] = False
        nc += 1
        fbq = st[_I_FB + _EQ : _I_FB + _EQ + m]
        fin = True
        for j in range(m):
            cp[nc, j] = st[_XLAST + j] - fbq[j]
            if not math.isfinite(cp[nc, j]):
                fin = False
        if fin:
            chas[nc] = False
            nc += 1
    elif nc > 1:
        nc = 1
    # (a start that repeats an earlier one to within 1 mm adds nothing)
    nu = 0
    for c in range(nc):
        keep = True
        for u in range(nu):
            mx = 0.0
            for j in range(m):
                mx = max(mx, abs(cp[c, j] - cp[u, j]))
            if not mx > 1e-3:
                keep = False
                break
        if keep:
            if nu != c:
                for j in range(m):
                    cp[nu, j] = cp[c, j]
                cb[nu] = cb[c]
                chas[nu] = chas[c]
            nu += 1
    nc = nu
    iters = 8 if full else 3
    bstd = se[_I_BSTD]
    bprec = _bias_precision(se, st)
    # fit slots: trials of the first model 0..3, of the unbiased one 4..5, mirror 6, moving 7
    fres = np.empty((NS, n))
    fp = np.empty((NS, m))
    fv = np.empty((NS, m))
    fb = np.empty(NS)
    fs = np.empty(NS)
    res_n = np.empty(n)
    w = np.empty(n)
    zero = np.zeros(m)
    tc = np.empty(0)
    ok_slot = np.zeros(NS, dtype=np.bool_)
    for c in range(nc):
        if first:
            b0 = cb[c] if chas[c] else _start_bias(X, R, n, m, cp[c], tmp, scr)
        else:
            b0 = 0.0
        b0 = b0 if first else 0.0
        bb, sc = _gn(X, R, tc, n, m, cp[c], zero, b0, first, False, iters, floor, 1e-4, bprec, fp[c], fv[c],
                     fres[c], res_n, w, scr)
        fb[c] = bb
        fs[c] = sc
        ok_slot[c] = _finite(fp[c], m) and math.isfinite(bb)
    best_first = -1
    s_ref = math.inf
    for c in range(nc):
        if ok_slot[c]:
            s_ref = min(s_ref, fs[c])
    best_loss = math.inf
    for c in range(nc):
        if ok_slot[c]:
            loss = _truncated_huber(fres[c], n, s_ref, scr)
            if first:
                loss = loss + 0.5 * st[_TAU] * (fb[c] / bstd) ** 2
            if best_first < 0 or loss < best_loss:
                best_first = c
                best_loss = loss
    fit_t = -1  # slot of fits[True]
    fit_f = -1  # slot of fits[False]
    if best_first >= 0:
        if first:
            fit_t = best_first
            for j in range(m):
                st[_PB + j] = fp[best_first, j]
            st[_BBB] = fb[best_first]
            st[_HASPB] = 1.0
        else:
            fit_f = best_first
    if first:
        nb = 0
        sp = np.empty((2, m))
        if st[_HASPNB] != 0.0:
            for j in range(m):
                sp[nb, j] = st[_PNB + j]
            nb += 1
        if (full or nb == 0) and fit_t >= 0:
            for j in range(m):
                sp[nb, j] = fp[fit_t, j]
            nb += 1
        for c in range(nb):
            slot = 4 + c
            bb, sc = _gn(X, R, tc, n, m, sp[c], zero, 0.0, False, False, iters, floor, 1e-4, bprec, fp[slot],
                         fv[slot], fres[slot], res_n, w, scr)
            fb[slot] = bb
            fs[slot] = sc
            ok_slot[slot] = _finite(fp[slot], m)
        s2 = math.inf
        for c in range(nb):
            if ok_slot[4 + c]:
                s2 = min(s2, fs[4 + c])
        bl = math.inf
        for c in range(nb):
            slot = 4 + c
            if ok_slot[slot]:
                loss = _truncated_huber(fres[slot], n, s2, scr)
                if fit_f < 0 or loss < bl:
                    fit_f = slot
                    bl = loss
        if fit_f >= 0:
            for j in range(m):
                st[_PNB + j] = fp[fit_f, j]
            st[_HASPNB] = 1.0
    if fit_t < 0 and fit_f < 0:
        st[_SOLVED] = 0.0
        return False
    s_ref = math.inf
    if fit_t >= 0:
        s_ref = min(s_ref, fs[fit_t])
    if fit_f >= 0:
        s_ref = min(s_ref, fs[fit_f])
    richest = fit_t if fit_t >= 0 else fit_f
    _weights(fres[richest], n, floor, w, scr)
    n_eff = _effective_count(fres[richest], w, n, RESOLUTION * floor, scr)
    crit_t = math.inf
    crit_f = math.inf
    if fit_t >= 0:
        crit_t = _bic(fres[fit_t], n, s_ref, m + 1, n_eff, aic, scr)
        crit_t += (fb[fit_t] / se[_I_BSTD]) ** 2
    if fit_f >= 0:
        crit_f = _bic(fres[fit_f], n, s_ref, m, n_eff, aic, scr)
    if fit_f >= 0 and fit_t >= 0:
        with_bias = crit_t < crit_f
    else:
        with_bias = fit_t >= 0
    fit = fit_t if with_bias else fit_f
    st[_WITHB] = 1.0 if with_bias else 0.0
    for j in range(m):
        st[_PP + j] = fp[fit, j]
    st[_BB] = fb[fit] if with_bias else 0.0
    st[_S] = max(fs[fit], floor)
    st[_NEFF] = n_eff
    st[_TAU] = n / max(n_eff, 1.0)
    st[_FBINT] = (T[n - 1] - T[0]) / max(n_eff, 1.0)
    st[_MODEL] = 1.0 if with_bias else 0.0
    for j in range(m):
        st[_OFF + j] = 0.0
    st[_BOFF] = 0.0
    other = fit_f if with_bias else fit_t
    if other >= 0:
        c_other = crit_f if with_bias else crit_t
        c_with = crit_t if with_bias else crit_f
        w_other = 1.0 / (1.0 + math.exp(min(0.5 * (c_other - c_with), 700.0)))
        for j in range(m):
            st[_OFF + j] = w_other * (fp[other, j] - fp[fit, j])
        ob = fb[other] if not with_bias else 0.0
        st[_BOFF] = w_other * (ob - st[_BB])
        st[_WOTHER] = w_other
    became_moving = False
    if full and se[_I_TDRIFT] != 0.0 and n >= 2 * m + 4:
        was = st[_MOVING] != 0.0
        st[_MOVING] = 1.0 if _drift_test(se, st, X, R, T, n, m, fit, fres, fp, fv, fb, fs, s_ref, res_n, w,
                                         scr) else 0.0
        became_moving = st[_MOVING] != 0.0 and not was
    if st[_MOVING] != 0.0:
        st[_MODEL] = 2.0
    k = m + (1 if with_bias else 0)
    st[_K] = k
    _weights(fres[fit], n, floor, w, scr)
    prior_b = st[_S] ** 2 * st[_TAU] / (bstd * bstd)  # the bias prior in unit-weight units
    has_p = _info_inverse(X, n, m, k, st[_PP : _PP + m], w, prior_b, st[_PM : _PM + 16])
    st[_HASP] = 1.0 if has_p else 0.0
    if full and has_p and _planar_test(se, st, X, R, n, m, fit, fres, fp, fv, fb, fs, s_ref, n_eff, res_n, w,
                                       scr, aic):
        _weights(fres[fit], n, floor, w, scr)
        has_p = _info_inverse(X, n, m, k, st[_PP : _PP + m], w, prior_b, st[_PM : _PM + 16])
        st[_HASP] = 1.0 if has_p else 0.0
    st[_SOLVED] = 1.0 if has_p else 0.0
    if has_p:
        cov = np.empty((m, m))
        _landmark_cov(st, m, True, cov)
        fin = True
        dmax = -math.inf
        for i in range(m):
            for j in range(m):
                if not math.isfinite(cov[i, j]):
                    fin = False
            dmax = max(dmax, cov[i, i])
        st[_WORST] = math.sqrt(max(dmax, 0.0)) if fin else math.inf
    return became_moving


@njit(cache=True)
def _drift_test(se: NDArray[np.float64], st: NDArray[np.float64], X: NDArray[np.float64], R: NDArray[np.float64],
                T: NDArray[np.float64], n: int, m: int, fit: int, fres: NDArray[np.float64],
                fp: NDArray[np.float64], fv: NDArray[np.float64], fb: NDArray[np.float64],
                fs: NDArray[np.float64], s_ref: float, res_n: NDArray[np.float64], w: NDArray[np.float64],
                scr: NDArray[np.float64]) -> bool:
    rstd = se[_I_RSTD]
    if fs[fit] <= rstd:
        return False
    tc = np.empty(n)
    for i in range(n):
        tc[i] = T[i] - T[n - 1]
    with_bias = st[_WITHB] != 0.0
    slot = 7
    zero = np.zeros(m)
    b0 = fb[fit] if with_bias else 0.0
    bprec = _bias_precision(se, st)
    bb, sc = _gn(X, R, tc, n, m, fp[fit], zero, b0, with_bias, True, 8, se[_I_FLOOR], 1e-4, bprec, fp[slot],
                 fv[slot], fres[slot], res_n, w, scr)
    if not (_finite(fp[slot], m) and _finite(fv[slot], m)):
        return False
    n_eff = _effective_count(fres[slot], w, n, RESOLUTION * se[_I_FLOOR], scr)
    scale = min(s_ref, sc)
    k = m + (1 if with_bias else 0)
    if fs[fit] ** 2 <= sc**2 + rstd**2:
        return False
    return _bic(fres[slot], n, scale, k + m, n_eff, False, scr) < _bic(fres[fit], n, scale, k, n_eff, False, scr)


@njit(cache=True)
def _planar_test(se: NDArray[np.float64], st: NDArray[np.float64], X: NDArray[np.float64], R: NDArray[np.float64],
                 n: int, m: int, fit: int, fres: NDArray[np.float64], fp: NDArray[np.float64],
                 fv: NDArray[np.float64], fb: NDArray[np.float64], fs: NDArray[np.float64], s_ref: float,
                 n_eff: float, res_n: NDArray[np.float64], w: NDArray[np.float64], scr: NDArray[np.float64],
                 aic: bool) -> bool:
    st[_AMBIG] = 0.0
    if m < 3:
        return False
    centre = np.empty(m)
    normal = np.empty(m)
    _normal(X, n, m, centre, normal)
    h = 0.0
    for j in range(m):
        h += (st[_PP + j] - centre[j]) * normal[j]
    for j in range(m):
        st[_NORMAL + j] = normal[j]
        st[_CENTRE + j] = centre[j]
    # normal' P_pp normal
    quad = 0.0
    for j in range(m):
        acc = 0.0
        for i in range(m):
            acc += normal[i] * st[_PM + i * 4 + j]
        quad += acc * normal[j]
    var_h = st[_S] ** 2 * (st[_N] / max(n_eff, 1.0)) * quad
    if not math.isfinite(var_h) or var_h >= h * h:
        st[_AMBIG] = 1.0
        return False
    mirror = np.empty(m)
    for j in range(m):
        mirror[j] = st[_PP + j] - 2.0 * h * normal[j]
    with_bias = st[_WITHB] != 0.0
    slot = 6
    zero = np.zeros(m)
    tc = np.empty(0)
    b0 = st[_BB] if with_bias else 0.0
    bprec = _bias_precision(se, st)
    bb, sc = _gn(X, R, tc, n, m, mirror, zero, b0, with_bias, False, 4, se[_I_FLOOR], 1e-4, bprec, fp[slot],
                 fv[slot], fres[slot], res_n, w, scr)
    if not _finite(fp[slot], m):
        return False
    dd = 0.0
    for j in range(m):
        dj = fp[slot, j] - st[_PP + j]
        dd += dj * dj
    if math.sqrt(dd) < abs(h):
        return False
    k = m + (1 if with_bias else 0)
    gap = _bic(fres[slot], n, s_ref, k, n_eff, aic, scr) - _bic(fres[fit], n, s_ref, k, n_eff, aic, scr)
    decisive = math.log(max(n_eff, 1.0))
    if gap < -decisive:
        for j in range(m):
            st[_OFF + j] = 0.0
            st[_PP + j] = fp[slot, j]
        st[_BOFF] = 0.0
        st[_BB] = bb if with_bias else 0.0
        return True
    st[_AMBIG] = 1.0 if abs(gap) < decisive else 0.0
    return False


@njit(cache=True)
def _bias_precision(se: NDArray[np.float64], st: NDArray[np.float64]) -> float:
    """GrowingFit.gn's bias_precision: tau / bias_std^2."""
    return st[_TAU] / se[_I_BSTD] ** 2

