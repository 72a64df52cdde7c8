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
from . import slots
from .linalg import _damped_inverse, _matmul, _qr_svd
from .lsq import _finite, _gn, _information, _linear_start, _start_bias
from .stats import _bic, _effective_count, _truncated_huber, _weights


@njit(cache=True)
def _data(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
]:
    rows = int(se[slots.I_ROWS])
    X = st[slots.I_DATA : slots.I_DATA + rows * m].reshape((rows, m))
    R = st[slots.I_DATA + rows * m : slots.I_DATA + rows * (m + 1)]
    T = st[slots.I_DATA + rows * (m + 1) : slots.I_DATA + rows * (m + 2)]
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
    if st[slots.HASP] == 0.0:
        for i in range(m):
            for j in range(m):
                cov[i, j] = math.inf
        return False
    inflate = st[slots.N] / max(st[slots.NEFF], 1.0)
    s2 = st[slots.S] * st[slots.S]
    c0 = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            c0[i, j] = s2 * inflate * st[slots.PM + i * 4 + j]
    for i in range(m):
        for j in range(m):
            cov[i, j] = 0.5 * (c0[i, j] + c0[j, i])
    if st[slots.AMBIG] != 0.0:
        nrm = st[slots.NORMAL : slots.NORMAL + m]
        if plane_only:
            proj = np.empty((m, m))
            for i in range(m):
                for j in range(m):
                    proj[i, j] = (1.0 if i == j else 0.0) - nrm[i] * nrm[j]
            t = np.empty((m, m))
            _matmul(proj, cov, m, t)
            _matmul(t, proj, m, cov)
        else:
            h = 0.0
            for j in range(m):
                h += (st[slots.PP + j] - st[slots.CENTRE + j]) * nrm[j]
            for i in range(m):
                for j in range(m):
                    cov[i, j] = cov[i, j] + h * h * (nrm[i] * nrm[j])
    return True


@njit(cache=True)
def _store(se: NDArray[np.float64], st: NDArray[np.float64], m: int, x: NDArray[np.float64], r: float,
           t: float) -> None:
    X, R, T = _data(se, st, m)
    rows = X.shape[0]
    n = int(st[slots.N])
    maxr = int(se[slots.I_MAXR])
    halve = False
    if n == int(st[slots.PYCAP]):
        if n >= maxr:
            halve = True
        else:
            st[slots.PYCAP] = min(2 * n, maxr)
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
        st[slots.NSOLVED] = min(st[slots.NSOLVED], keep)
        st[slots.NRESTART] = min(st[slots.NRESTART], keep)
    for j in range(m):
        X[n, j] = x[j]
    R[n] = r
    T[n] = t
    st[slots.N] = n + 1


@njit(cache=True)
def _recursive(st: NDArray[np.float64], m: int, x: NDArray[np.float64], r: float) -> None:
    """GrowingFit.recursive: one RLS step of (p, b) at the current linearisation."""
    if st[slots.HASP] == 0.0:
        return
    diff = np.empty(3)
    acc = 0.0
    for i in range(m):
        diff[i] = x[i] - st[slots.PP + i]
    for i in range(m):
        acc += diff[i] * diff[i]
    dist = math.sqrt(acc)
    if dist < 1e-9:
        return
    b = st[slots.BB]
    e = r - dist - b
    a = abs(e) / st[slots.S]
    if a > OUTLIER_THRESHOLD:
        return
    w = 1.0 if a <= HUBER else HUBER / a
    with_bias = st[slots.WITHB] != 0.0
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
            acc += st[slots.PM + i * 4 + j] * h[j]
        Ph[i] = acc
    acc = 0.0
    for i in range(k):
        acc += h[i] * Ph[i]
    denom = 1.0 / w + acc
    K = np.empty(4)
    for i in range(k):
        K[i] = Ph[i] / denom
    for i in range(m):
        st[slots.PP + i] += K[i] * e
    if with_bias:
        st[slots.BB] = b + K[m] * e
    for i in range(k):
        for j in range(k):
            st[slots.PM + i * 4 + j] -= K[i] * Ph[j]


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
    _, s, V = _qr_svd(A, n, m, np.zeros(n))
    lo = 0
    for j in range(1, m):
        if s[j] < s[lo]:
            lo = j
    for j in range(m):
        normal[j] = V[j, lo]


@njit(cache=True)
def _push_start(st: NDArray[np.float64], at: int, m: int, bias: float, has_bias: bool, cp: NDArray[np.float64],
                cb: NDArray[np.float64], chas: NDArray[np.bool_], nc: int) -> int:
    """Start nc: the landmark at st[at:at + m] with its bias (if has_bias); returns nc + 1."""
    for j in range(m):
        cp[nc, j] = st[at + j]
    cb[nc] = bias
    chas[nc] = has_bias
    return nc + 1


@njit(cache=True)
def _starts(st: NDArray[np.float64], X: NDArray[np.float64], R: NDArray[np.float64], n: int, m: int, full: bool,
            first: bool, cp: NDArray[np.float64], cb: NDArray[np.float64], chas: NDArray[np.bool_],
            scr: NDArray[np.float64]) -> int:
    """GrowingFit._starts: the solve's starts in cp (with their bias in cb where chas), their number."""
    nc = np.int64(0)
    solved = st[slots.SOLVED] != 0.0
    with_bias_prev = st[slots.WITHB] != 0.0
    if st[slots.HASPB] != 0.0 and first:  # the biased model's last solution
        nc = _push_start(st, slots.PB, m, st[slots.BBB], np.bool_(True), cp, cb, chas, nc)
    if solved:  # the selected model's
        nc = _push_start(st, slots.PP, m, st[slots.BB], with_bias_prev, cp, cb, chas, nc)
    if full:
        st[slots.NRESTART] = n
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
        fbq = st[slots.I_FB + slots.EQ : slots.I_FB + slots.EQ + m]
        fin = True
        for j in range(m):
            cp[nc, j] = st[slots.XLAST + j] - fbq[j]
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
    return nu


@njit(cache=True)
def _solve(se: NDArray[np.float64], st: NDArray[np.float64], m: int, full: bool) -> bool:
    """GrowingFit.solve: the exact robust re-solve, model selection, drift and planar tests.

    True when the drift test has just declared the landmark moving (the windows start afresh)."""
    X, R, T = _data(se, st, m)
    n = int(st[slots.N])
    floor = se[slots.I_FLOOR]
    aic = se[slots.I_CRIT] == 0.0
    st[slots.NSOLVED] = n
    first = se[slots.I_EBIAS] != 0.0
    NS = 8
    cp = np.empty((NS, m))
    cb = np.empty(NS)
    chas = np.zeros(NS, dtype=np.bool_)
    scr = np.empty(n)
    tmp = np.empty(n)
    nc = _starts(st, X, R, n, m, full, first, cp, cb, chas, scr)
    iters = 8 if full else 3
    bstd = se[slots.I_BSTD]
    bprec = _bias_precision(se, st)
    # fit slots: trials of the first model 0..3, of the unbiased one 4..5, mirror 6, moving 7; per
    # slot its residuals, landmark, velocity, bias and scale
    fres = np.empty((NS, n))
    fp = np.empty((NS, m))
    fv = np.empty((NS, m))
    bias_scale = np.empty((2, NS))
    fb, fs = bias_scale[0], bias_scale[1]
    work = np.empty((2, n))  # trial residuals, weights
    res_n, w = work[0], work[1]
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
    best_first = np.int64(-1)
    s_ref = math.inf
    for c in range(nc):
        if ok_slot[c]:
            s_ref = min(s_ref, fs[c])
    best_loss = math.inf
    for c in range(nc):
        if ok_slot[c]:
            loss = _truncated_huber(fres[c], n, s_ref, scr)
            if first:
                loss = loss + 0.5 * st[slots.TAU] * (fb[c] / bstd) ** 2
            if best_first < 0 or loss < best_loss:
                best_first = c
                best_loss = loss
    fit_t = np.int64(-1)  # slot of fits[True]
    fit_f = np.int64(-1)  # slot of fits[False]
    if best_first >= 0:
        if first:
            fit_t = best_first
            for j in range(m):
                st[slots.PB + j] = fp[best_first, j]
            st[slots.BBB] = fb[best_first]
            st[slots.HASPB] = 1.0
        else:
            fit_f = best_first
    if first:
        nb = 0
        sp = np.empty((2, m))
        if st[slots.HASPNB] != 0.0:
            for j in range(m):
                sp[nb, j] = st[slots.PNB + j]
            nb += 1
        if (full or nb == 0) and fit_t >= 0:
            for j in range(m):
                sp[nb, j] = fp[fit_t, j]
            nb += 1
        for c in range(nb):
            slot = 4 + c
            bb, sc = _gn(X, R, tc, n, m, sp[c], zero, 0.0, np.bool_(False), False, iters, floor, 1e-4, bprec,
                         fp[slot], fv[slot], fres[slot], res_n, w, scr)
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
                st[slots.PNB + j] = fp[fit_f, j]
            st[slots.HASPNB] = 1.0
    if fit_t < 0 and fit_f < 0:
        st[slots.SOLVED] = 0.0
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
        crit_t += (fb[fit_t] / se[slots.I_BSTD]) ** 2
    if fit_f >= 0:
        crit_f = _bic(fres[fit_f], n, s_ref, m, n_eff, aic, scr)
    if fit_f >= 0 and fit_t >= 0:
        with_bias = crit_t < crit_f
    else:
        with_bias = fit_t >= 0
    fit = fit_t if with_bias else fit_f
    st[slots.WITHB] = 1.0 if with_bias else 0.0
    for j in range(m):
        st[slots.PP + j] = fp[fit, j]
    st[slots.BB] = fb[fit] if with_bias else 0.0
    st[slots.S] = max(fs[fit], floor)
    st[slots.NEFF] = n_eff
    st[slots.TAU] = n / max(n_eff, 1.0)
    st[slots.FBINT] = (T[n - 1] - T[0]) / max(n_eff, 1.0)
    st[slots.MODEL] = 1.0 if with_bias else 0.0
    for j in range(m):
        st[slots.OFF + j] = 0.0
    st[slots.BOFF] = 0.0
    other = fit_f if with_bias else fit_t
    if other >= 0:
        c_other = crit_f if with_bias else crit_t
        c_with = crit_t if with_bias else crit_f
        w_other = 1.0 / (1.0 + math.exp(min(0.5 * (c_other - c_with), 700.0)))
        for j in range(m):
            st[slots.OFF + j] = w_other * (fp[other, j] - fp[fit, j])
        ob = fb[other] if not with_bias else 0.0
        st[slots.BOFF] = w_other * (ob - st[slots.BB])
        st[slots.WOTHER] = w_other
    became_moving = False
    if full and se[slots.I_TDRIFT] != 0.0 and n >= 2 * m + 4:
        was = st[slots.MOVING] != 0.0
        st[slots.MOVING] = 1.0 if _drift_test(se, st, X, R, T, n, m, fit, fres, fp, fv, fb, fs, s_ref, res_n, w,
                                         scr) else 0.0
        became_moving = st[slots.MOVING] != 0.0 and not was
    if st[slots.MOVING] != 0.0:
        st[slots.MODEL] = 2.0
    k = m + (1 if with_bias else 0)
    st[slots.K] = k
    _weights(fres[fit], n, floor, w, scr)
    prior_b = st[slots.S] ** 2 * st[slots.TAU] / (bstd * bstd)  # the bias prior in unit-weight units
    has_p = _info_inverse(X, n, m, k, st[slots.PP : slots.PP + m], w, prior_b, st[slots.PM : slots.PM + 16])
    st[slots.HASP] = 1.0 if has_p else 0.0
    if full and has_p and _planar_test(se, st, X, R, n, m, fit, fres, fp, fv, fb, fs, s_ref, n_eff, res_n, w,
                                       scr, aic):
        _weights(fres[fit], n, floor, w, scr)
        has_p = _info_inverse(X, n, m, k, st[slots.PP : slots.PP + m], w, prior_b, st[slots.PM : slots.PM + 16])
        st[slots.HASP] = 1.0 if has_p else 0.0
    st[slots.SOLVED] = 1.0 if has_p else 0.0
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
        st[slots.WORST] = math.sqrt(max(dmax, 0.0)) if fin else math.inf
    return became_moving


@njit(cache=True)
def _drift_test(se: NDArray[np.float64], st: NDArray[np.float64], X: NDArray[np.float64], R: NDArray[np.float64],
                T: NDArray[np.float64], n: int, m: int, fit: int, fres: NDArray[np.float64],
                fp: NDArray[np.float64], fv: NDArray[np.float64], fb: NDArray[np.float64],
                fs: NDArray[np.float64], s_ref: float, res_n: NDArray[np.float64], w: NDArray[np.float64],
                scr: NDArray[np.float64]) -> bool:
    rstd = se[slots.I_RSTD]
    if fs[fit] <= rstd:
        return False
    tc = np.empty(n)
    for i in range(n):
        tc[i] = T[i] - T[n - 1]
    with_bias = st[slots.WITHB] != 0.0
    slot = 7
    zero = np.zeros(m)
    b0 = fb[fit] if with_bias else 0.0
    bprec = _bias_precision(se, st)
    bb, sc = _gn(X, R, tc, n, m, fp[fit], zero, b0, with_bias, True, np.int64(8), se[slots.I_FLOOR], 1e-4, bprec,
                 fp[slot], fv[slot], fres[slot], res_n, w, scr)
    if not (_finite(fp[slot], m) and _finite(fv[slot], m)):
        return False
    n_eff = _effective_count(fres[slot], w, n, RESOLUTION * se[slots.I_FLOOR], scr)
    scale = min(s_ref, sc)
    k = m + (1 if with_bias else 0)
    if fs[fit] ** 2 <= sc**2 + rstd**2:
        return False
    aic = np.bool_(False)  # the BIC
    return _bic(fres[slot], n, scale, k + m, n_eff, aic, scr) < _bic(fres[fit], n, scale, k, n_eff, aic, scr)


@njit(cache=True)
def _planar_test(se: NDArray[np.float64], st: NDArray[np.float64], X: NDArray[np.float64], R: NDArray[np.float64],
                 n: int, m: int, fit: int, fres: NDArray[np.float64], fp: NDArray[np.float64],
                 fv: NDArray[np.float64], fb: NDArray[np.float64], fs: NDArray[np.float64], s_ref: float,
                 n_eff: float, res_n: NDArray[np.float64], w: NDArray[np.float64], scr: NDArray[np.float64],
                 aic: bool) -> bool:
    st[slots.AMBIG] = 0.0
    if m < 3:
        return False
    centre = np.empty(m)
    normal = np.empty(m)
    _normal(X, n, m, centre, normal)
    h = 0.0
    for j in range(m):
        h += (st[slots.PP + j] - centre[j]) * normal[j]
    for j in range(m):
        st[slots.NORMAL + j] = normal[j]
        st[slots.CENTRE + j] = centre[j]
    # normal' P_pp normal
    quad = 0.0
    for j in range(m):
        acc = 0.0
        for i in range(m):
            acc += normal[i] * st[slots.PM + i * 4 + j]
        quad += acc * normal[j]
    var_h = st[slots.S] ** 2 * (st[slots.N] / max(n_eff, 1.0)) * quad
    if not math.isfinite(var_h) or var_h >= h * h:
        st[slots.AMBIG] = 1.0
        return False
    mirror = np.empty(m)
    for j in range(m):
        mirror[j] = st[slots.PP + j] - 2.0 * h * normal[j]
    with_bias = st[slots.WITHB] != 0.0
    slot = 6
    zero = np.zeros(m)
    tc = np.empty(0)
    b0 = st[slots.BB] if with_bias else 0.0
    bprec = _bias_precision(se, st)
    bb, sc = _gn(X, R, tc, n, m, mirror, zero, b0, with_bias, False, np.int64(4), se[slots.I_FLOOR], 1e-4, bprec,
                 fp[slot], fv[slot], fres[slot], res_n, w, scr)
    if not _finite(fp[slot], m):
        return False
    dd = 0.0
    for j in range(m):
        dj = fp[slot, j] - st[slots.PP + j]
        dd += dj * dj
    if math.sqrt(dd) < abs(h):
        return False
    k = m + (1 if with_bias else 0)
    gap = _bic(fres[slot], n, s_ref, k, n_eff, aic, scr) - _bic(fres[fit], n, s_ref, k, n_eff, aic, scr)
    decisive = math.log(max(n_eff, 1.0))
    if gap < -decisive:
        for j in range(m):
            st[slots.OFF + j] = 0.0
            st[slots.PP + j] = fp[slot, j]
        st[slots.BOFF] = 0.0
        st[slots.BB] = bb if with_bias else 0.0
        return True
    st[slots.AMBIG] = 1.0 if abs(gap) < decisive else 0.0
    return False


@njit(cache=True)
def _bias_precision(se: NDArray[np.float64], st: NDArray[np.float64]) -> float:
    """GrowingFit.gn's bias_precision: tau / bias_std^2."""
    return st[slots.TAU] / se[slots.I_BSTD] ** 2

