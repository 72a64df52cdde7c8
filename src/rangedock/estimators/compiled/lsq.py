"""The robust fits of the compiled ``recommended`` core.

Twins of :func:`~rangedock.estimators.lsq.lean_gauss_newton` (IRLS Gauss-Newton, static or
constant-velocity landmark, with the bias prior), of :func:`~rangedock.estimators.lsq.linear_start`
and :func:`~rangedock.estimators.lsq.start_bias`, and the information matrix J'WJ both the
growing-window fit and the constant-velocity windows take their covariance from.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .linalg import _damp, _lstsq, _solve_lin
from .stats import _exact_median, _weights


@njit(cache=True, inline="always")  # a call per reading: inlined, as the loop it replaces
def _offset(X: NDArray[np.float64], tc: NDArray[np.float64], i: int, m: int, p: NDArray[np.float64],
            v: NDArray[np.float64], cv: bool, diff: NDArray[np.float64]) -> float:
    """diff = x_i - p*(t_i) (p*(t) = p, or p + t v when ``cv``); returns its norm, at least 1e-9."""
    acc = 0.0
    for j in range(m):
        dj = X[i, j] - p[j]
        if cv:
            dj = dj - tc[i] * v[j]
        diff[j] = dj
        acc += dj * dj
    return max(math.sqrt(acc), 1e-9)


@njit(cache=True, inline="always")  # a call per reading: inlined, as the loop it replaces
def _jacobian_row(X: NDArray[np.float64], tc: NDArray[np.float64], i: int, m: int, p: NDArray[np.float64],
                  v: NDArray[np.float64], cv: bool, with_bias: bool, diff: NDArray[np.float64],
                  jr: NDArray[np.float64]) -> None:
    """jr = d res_i / d (p, v, b): the unit vector u = diff / ||diff||, u t_i, and -1 for the bias (the
    range's derivative is its negative, the same J'WJ)."""
    dist = _offset(X, tc, i, m, p, v, cv, diff)
    for j in range(m):
        u = diff[j] / dist
        jr[j] = u
        if cv:
            jr[m + j] = u * tc[i]
    if with_bias:
        jr[jr.shape[0] - 1] = -1.0


@njit(cache=True)
def _residuals(X: NDArray[np.float64], R: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int,
               p: NDArray[np.float64], v: NDArray[np.float64], b: float, cv: bool,
               out: NDArray[np.float64], diff: NDArray[np.float64]) -> None:
    """out = R - ||x - p*(t)|| - b (diff: scratch of m)."""
    for i in range(n):
        out[i] = R[i] - _offset(X, tc, i, m, p, v, cv, diff) - b


@njit(cache=True)
def _gn(X: NDArray[np.float64], R: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int,
        p0: NDArray[np.float64], v0: NDArray[np.float64], b0: float, with_bias: bool, cv: bool,
        iterations: int, floor: float, tol: float, bprec: float, p: NDArray[np.float64],
        v: NDArray[np.float64], res: NDArray[np.float64], res_n: NDArray[np.float64], w: NDArray[np.float64],
        scr: NDArray[np.float64]) -> tuple[float, float]:
    """lsq.lean_gauss_newton (bprec its bias_precision): writes p, v, res (and w); returns (b, scale)."""
    halvings = 8
    for j in range(m):
        p[j] = p0[j]
        v[j] = v0[j] if cv else 0.0
    b = b0
    k = (2 * m if cv else m) + (1 if with_bias else 0)
    # (separate allocations, not rows of one: LLVM then knows the inner loops' arrays apart)
    H = np.empty((k, k))
    g, step, jr = np.empty(k), np.empty(k), np.empty(k)  # the gradient, the step, a row of J
    pn, vn, diff = np.empty(m), np.empty(m), np.empty(m)  # the trial p and v; x_i - p*(t_i)
    _residuals(X, R, tc, n, m, p, v, b, cv, res, diff)
    prior = bprec if with_bias else 0.0
    for _it in range(iterations):
        sc = _weights(res, n, floor, w, scr)
        lam = prior * sc * sc
        H[:, :] = 0.0
        g[:] = 0.0
        for i in range(n):
            _jacobian_row(X, tc, i, m, p, v, cv, with_bias, diff, jr)
            wi = w[i]
            ri = res[i]
            for a in range(k):
                ja = jr[a] * wi
                g[a] += ja * ri
                for c in range(k):
                    H[a, c] += ja * jr[c]
        if lam > 0.0:
            H[k - 1, k - 1] += lam
            g[k - 1] += lam * b
        _damp(H, k)
        if not _solve_lin(H, g, k, step):
            break
        finite = True
        for a in range(k):
            step[a] = -step[a]
            if not math.isfinite(step[a]):
                finite = False
        if not finite:
            break
        cost = 0.0
        for i in range(n):
            cost += w[i] * (res[i] * res[i])
        cost += lam * b * b
        ok = False
        bn = b
        for _h in range(halvings):
            for j in range(m):
                pn[j] = p[j] + step[j]
                vn[j] = v[j] + step[m + j] if cv else v[j]
            bn = b + step[k - 1] if with_bias else b
            _residuals(X, R, tc, n, m, pn, vn, bn, cv, res_n, diff)
            c2 = 0.0
            for i in range(n):
                c2 += w[i] * (res_n[i] * res_n[i])
            c2 += lam * bn * bn
            if c2 <= cost:
                ok = True
                break
            for a in range(k):
                step[a] = 0.5 * step[a]
        if not ok:
            break
        for j in range(m):
            p[j] = pn[j]
            v[j] = vn[j]
        b = bn
        for i in range(n):
            res[i] = res_n[i]
        ss = 0.0
        for a in range(k):
            ss += step[a] * step[a]
        if math.sqrt(ss) < tol:
            break
    sc = _weights(res, n, floor, w, scr)
    return b, sc


@njit(cache=True)
def _finite(v: NDArray[np.float64], m: int) -> bool:
    for j in range(m):
        if not math.isfinite(v[j]):
            return False
    return True


@njit(cache=True)
def _linear_start(X: NDArray[np.float64], R: NDArray[np.float64], n: int, m: int, iterations: int,
                  out: NDArray[np.float64], scr: NDArray[np.float64]) -> None:
    """lsq.linear_start: p* from r^2 = ||x||^2 - 2 x'p* + c by IRLS-L1."""
    k = m + 1
    A = np.empty((n, k))
    y, yw, res = np.empty(n), np.empty(n), np.empty(n)  # r^2 - ||x||^2, weighted; |residuals|
    w = np.ones(n)
    sol = np.zeros(k)
    for i in range(n):
        xx = 0.0
        for j in range(m):
            xx += X[i, j] * X[i, j]
        y[i] = R[i] * R[i] - xx
    for _ in range(iterations):
        for i in range(n):
            sw = math.sqrt(w[i])
            for j in range(m):
                A[i, j] = (-2.0 * X[i, j]) * sw
            A[i, m] = sw
            yw[i] = y[i] * sw
        _lstsq(A, yw, n, k, sol)
        for i in range(n):
            acc = 0.0
            for j in range(m):
                acc += (-2.0 * X[i, j]) * sol[j]
            acc += sol[m]
            res[i] = abs(acc - y[i])
        med = _exact_median(res, n, scr)
        lo = 1e-6 * max(med, 1e-12)
        for i in range(n):
            w[i] = 1.0 / max(res[i], lo)
    for j in range(m):
        out[j] = sol[j]


@njit(cache=True)
def _start_bias(X: NDArray[np.float64], R: NDArray[np.float64], n: int, m: int, c: NDArray[np.float64],
                tmp: NDArray[np.float64], scr: NDArray[np.float64]) -> float:
    for i in range(n):
        acc = 0.0
        for j in range(m):
            dj = X[i, j] - c[j]
            acc += dj * dj
        tmp[i] = R[i] - math.sqrt(acc)
    return _exact_median(tmp, n, scr)


@njit(cache=True)
def _information(X: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int, p: NDArray[np.float64],
                 v: NDArray[np.float64], cv: bool, with_bias: bool, w: NDArray[np.float64],
                 H: NDArray[np.float64]) -> None:
    """H += J'WJ of the landmark p (and velocity v at times tc when ``cv``; a last bias column when
    ``with_bias``), J the derivative of the range, as GrowingFit._information_inverse and
    VelocityWindows._covariance build it."""
    k = H.shape[0]
    jr = np.empty(k)
    diff = np.empty(m)
    for i in range(n):
        _jacobian_row(X, tc, i, m, p, v, cv, with_bias, diff, jr)
        wi = w[i]
        for a in range(k):
            ja = jr[a] * wi
            for c in range(k):
                H[a, c] += ja * jr[c]

