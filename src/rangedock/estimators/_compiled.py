"""Compiled (numba) cores of the ``paper``, ``ekf`` and ``recommended`` estimators.

The twins, for a compiled kernel, of :class:`~rangedock.estimators.paper.PaperEstimator`,
:class:`~rangedock.estimators.ekf.KalmanEstimator` and
:class:`~rangedock.estimators.info.InformationEstimator` (with its EKF fallback): the same
operations in the same order on scalars, one world at a time, no Python objects. The Python
classes stay the reference (numba is an optional extra, the library's only core dependency is
numpy); ``tests/estimators/test_compiled.py`` holds the two to 1e-9 after every update on
simulated and recorded inputs. docs/estimators.md ("Compiled cores") says why there are two.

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

``capacity`` is the most readings one world stores (``recommended`` keeps every range: the
growing window); a kernel of ``steps`` control periods passes ``steps + 1``. Beyond it (or
beyond the estimator's ``max_readings``) the oldest half is dropped, as ``max_readings`` does
in Python. :class:`CompiledEstimator` wraps a core as an :class:`Estimator` (a fast replay,
and the equality tests).

Linear algebra is written out (numba's ``np.linalg`` needs SciPy): Gaussian elimination with
partial pivoting for the small solves and inverses (LAPACK's getrf/getrs, unblocked), least
squares by Householder QR and a one-sided Jacobi SVD of R (the minimum-norm solution with
numpy's ``rcond``, as ``np.linalg.lstsq``), the trajectory's normal by the same SVD. Sums
follow numpy's order where numpy's is defined (pairwise for ``np.sum``/``mean``, sequential
for ``cumsum``); BLAS products are summed in order. The autocorrelation of
:func:`~rangedock.estimators.info.effective_count` is a direct sum up to Sokal's window (numba
has no FFT), equal to the FFT's to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from .base import Estimator, EstimatorUpdate
from .ekf import KalmanEstimator
from .info import _CV_EVERY, _CV_STATIC_EVERY, _CV_WINDOWS, _RESOLUTION, InformationEstimator
from .paper import PaperEstimator

try:
    from numba import njit
except ImportError as exc:  # pragma: no cover - numba is in the [fast] and [test] extras
    raise ImportError(
        "the compiled estimator cores need numba: pip install 'rangedock[fast]'"
    ) from exc

__all__ = [
    "CODES",
    "layout",
    "est_reset",
    "est_initialize",
    "est_update",
    "est_estimate",
    "est_bias",
    "CompiledEstimator",
]

#: The estimator codes of :func:`layout` (the dispatch of the ``est_*`` functions).
CODES = {"paper": 0, "ekf": 1, "recommended": 2}

_HUBER = 1.345
_THRESHOLD = 4.0
_MAX_REFUSED = 10
_MAD = 1.4826
_EPS = 2.220446049250313e-16


# -- paper: settings ------------------------------------------------------------------------
_P_MATRIX = 0  # 1: Gamma is a matrix (at _P_G, m x m row-major); 0: scalar at _P_GAIN
_P_GAIN = 1
_P_STEP2 = 2
_P_PROJECT = 3
_P_G = 4
_P_SETTINGS = _P_G + 9
# paper state: q_hat at 0..m-1
_P_STATE = 3

# -- ekf: settings (offsets from the ekf block) ---------------------------------------------
_E_PERIOD = 0
_E_DRIFT = 1
_E_DRIFT_STD = 2
_E_IVS = 3
_E_BIAS_STD = 4
_E_IBS = 5
_E_INIT_STD = 6  # nan: None
_E_SWITCH = 7
_E_BMIN = 8
_E_MAXV = 9  # nan: None
_E_GATE = 10
_E_SIGMAS = 11
_E_MAXC = 12
_E_EBIAS = 13
_E_PROJECT = 14
_E_RSTD = 15
_E_OSTD = 16
_E_IBIAS = 17
_E_SETTINGS = 18
# ekf state
_NX = 7  # the largest n = 2 m + 1; P is stored _NX x _NX
_EQ = 0
_EB = 3
_EV = 4
_EP = 7
_ELIN = _EP + _NX * _NX
_EGCONS = _ELIN + 1
_EGREF = _ELIN + 2
_EGFORCED = _ELIN + 3
_EREANCH = _ELIN + 4
_E_STATE = _ELIN + 5

# -- recommended: settings ----------------------------------------------------------------
_I_PERIOD = 0
_I_RSTD = 1
_I_REFIT = 2
_I_RESTART = 3
_I_CTIME = 4
_I_CLIP = 5
_I_EBIAS = 6
_I_TDRIFT = 7
_I_MAXR = 8
_I_FLOOR = 9
_I_CRIT = 10  # 0 aic, 1 bic
_I_BSTD = 11
_I_ROWS = 12
_I_EKF = 13  # the fallback's settings start here
_I_SETTINGS = _I_EKF + _E_SETTINGS
# recommended state: scalars, then the fallback's state, then X (rows x m), R, T
_N = 0
_XLAST = 1
_TLAST = 4
_PP = 5
_BB = 8
_OFF = 9
_BOFF = 12
_WOTHER = 13
_HASPB = 14
_PB = 15
_BBB = 18
_HASPNB = 19
_PNB = 20
_K = 23
_HASP = 24
_PM = 25  # (J'WJ + bias prior)^-1, 4 x 4
_S = 41
_WITHB = 42
_MODEL = 43  # 0 static, 1 static+bias, 2 moving
_AMBIG = 44
_NORMAL = 45
_CENTRE = 48
_MOVING = 51
_NEFF = 52
_NSOLVED = 53
_NRESTART = 54
_USEFIT = 55
_SOLVED = 56
_WORST = 57
_ERRFIT = 58
_ERRFB = 59
_CMPREADY = 60
_FBDISP = 61
_FBSTEPS = 64
_FBPREV = 65
_FBSINCE = 66
_FBINT = 67
_REFUSED = 68
_PYCAP = 69
_TAU = 70  # n / n_eff of the last solve (the bias prior's weight)
# the constant-velocity fits, one block of _CVW per window of info._CV_WINDOWS
_CVDUE = 71
_CVBEST = 72
_CVPUB = 73  # the published estimate is the chosen window's
_CV = 74
_CVP = 0  # landmark at the solve time (3)
_CVV = 3  # velocity (3)
_CVB = 6
_CVT = 7  # solve time
_CVWORST = 8
_CVHAS = 9
_CVERR = 10
_CVRDY = 11  # has predicted a reading since it was first fitted
_CVTRY = 12  # while static: when it was last solved or tried
_CVW = 13
_NCV = 3
_I_FB = _CV + _NCV * _CVW  # the fallback's state
_I_DATA = _I_FB + _E_STATE


# ============================================================================================
# numerics
# ============================================================================================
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
    return max(_MAD * mad, floor)


@njit(cache=True)
def _weights(res: NDArray[np.float64], n: int, floor: float, w: NDArray[np.float64],
             scr: NDArray[np.float64]) -> float:
    """info.lean_gauss_newton's weights: Huber, 0 beyond 4 scales; returns the scale."""
    sc = _robust_scale(res, n, floor, scr)
    inv = 1.0 / sc
    for i in range(n):
        a = abs(res[i]) * inv
        wi = min(1.0, _HUBER / max(a, 1e-12))
        w[i] = 0.0 if a > _THRESHOLD else wi
    return sc


@njit(cache=True)
def _truncated_huber(res: NDArray[np.float64], n: int, scale: float, scr: NDArray[np.float64]) -> float:
    for i in range(n):
        a = min(abs(res[i] / scale), _THRESHOLD)
        scr[i] = 0.5 * a * a if a <= _HUBER else _HUBER * (a - 0.5 * _HUBER)
    return _pairwise(scr, 0, n)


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
    """info.effective_count with a direct autocorrelation sum (stopping at Sokal's window)."""
    ne = 0
    for i in range(n):
        if w[i] > 0:
            scr[ne] = res[i]
            ne += 1
    if ne < 3:
        return float(max(ne, 1))
    mean = _pairwise(scr, 0, ne) / ne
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


@njit(cache=True)
def _solve_lin(A: NDArray[np.float64], rhs: NDArray[np.float64], k: int, out: NDArray[np.float64]) -> bool:
    """Solve A out = rhs (A k x k, destroyed) by Gaussian elimination with partial pivoting.

    False when a pivot is exactly 0 (LAPACK's singular case, numpy's LinAlgError)."""
    for i in range(k):
        out[i] = rhs[i]
    for c in range(k):
        piv = c
        big = abs(A[c, c])
        for r in range(c + 1, k):
            if abs(A[r, c]) > big:
                big = abs(A[r, c])
                piv = r
        if A[piv, c] == 0.0:
            return False
        if piv != c:
            for j in range(k):
                t = A[c, j]
                A[c, j] = A[piv, j]
                A[piv, j] = t
            t = out[c]
            out[c] = out[piv]
            out[piv] = t
        inv = 1.0 / A[c, c]
        for r in range(c + 1, k):
            f = A[r, c] * inv
            A[r, c] = f
            for j in range(c + 1, k):
                A[r, j] -= f * A[c, j]
            out[r] -= f * out[c]
    for c in range(k - 1, -1, -1):
        s = out[c]
        for j in range(c + 1, k):
            s -= A[c, j] * out[j]
        out[c] = s / A[c, c]
    return True


@njit(cache=True)
def _inverse(A: NDArray[np.float64], k: int, out: NDArray[np.float64]) -> bool:
    """out = A^-1 (A destroyed); False when singular."""
    e = np.zeros(k)
    col = np.empty(k)
    LU = np.empty((k, k))
    for j in range(k):
        for i in range(k):
            LU[i, :k] = A[i, :k]
        for i in range(k):
            e[i] = 1.0 if i == j else 0.0
        if not _solve_lin(LU, e, k, col):
            return False
        for i in range(k):
            out[i, j] = col[i]
    return True


@njit(cache=True)
def _householder(A: NDArray[np.float64], n: int, k: int, y: NDArray[np.float64]) -> None:
    """In place: A[:n, :k] -> R in its upper k x k triangle, y -> Q' y."""
    for c in range(k):
        norm2 = 0.0
        for i in range(c, n):
            norm2 += A[i, c] * A[i, c]
        norm = math.sqrt(norm2)
        if norm == 0.0:
            continue
        alpha = -norm if A[c, c] >= 0 else norm
        # v = x - alpha e1, stored in A[c:, c]
        v0 = A[c, c] - alpha
        vnorm2 = norm2 - A[c, c] * A[c, c] + v0 * v0
        A[c, c] = v0
        if vnorm2 == 0.0:
            A[c, c] = alpha
            continue
        for j in range(c + 1, k):
            s = 0.0
            for i in range(c, n):
                s += A[i, c] * A[i, j]
            f = 2.0 * s / vnorm2
            for i in range(c, n):
                A[i, j] -= f * A[i, c]
        s = 0.0
        for i in range(c, n):
            s += A[i, c] * y[i]
        f = 2.0 * s / vnorm2
        for i in range(c, n):
            y[i] -= f * A[i, c]
        A[c, c] = alpha
        for i in range(c + 1, n):
            A[i, c] = 0.0


@njit(cache=True)
def _jacobi_svd(W: NDArray[np.float64], k: int, s: NDArray[np.float64], V: NDArray[np.float64]) -> None:
    """One-sided Jacobi SVD of a k x k matrix: W -> U S (columns), V, s = column norms."""
    for i in range(k):
        for j in range(k):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        rotated = False
        for p in range(k - 1):
            for q in range(p + 1, k):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(k):
                    alpha += W[i, p] * W[i, p]
                    beta += W[i, q] * W[i, q]
                    gamma += W[i, p] * W[i, q]
                if gamma == 0.0 or abs(gamma) <= _EPS * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(k):
                    wp = W[i, p]
                    wq = W[i, q]
                    W[i, p] = c * wp - sn * wq
                    W[i, q] = sn * wp + c * wq
                    vp = V[i, p]
                    vq = V[i, q]
                    V[i, p] = c * vp - sn * vq
                    V[i, q] = sn * vp + c * vq
        if not rotated:
            break
    for j in range(k):
        acc = 0.0
        for i in range(k):
            acc += W[i, j] * W[i, j]
        s[j] = math.sqrt(acc)


@njit(cache=True)
def _lstsq(A: NDArray[np.float64], y: NDArray[np.float64], n: int, k: int, out: NDArray[np.float64]) -> None:
    """np.linalg.lstsq(A, y, rcond=None): the minimum-norm least-squares solution (A, y destroyed)."""
    _householder(A, n, k, y)
    W = np.zeros((k, k))
    for i in range(k):
        for j in range(i, k):
            W[i, j] = A[i, j]
    s = np.empty(k)
    V = np.empty((k, k))
    _jacobi_svd(W, k, s, V)
    smax = 0.0
    for j in range(k):
        smax = max(smax, s[j])
    cut = _EPS * max(n, k) * smax
    for i in range(k):
        out[i] = 0.0
    for j in range(k):
        if s[j] > cut:
            uc = 0.0
            for i in range(k):
                uc += W[i, j] * y[i]
            f = uc / (s[j] * s[j])
            for i in range(k):
                out[i] += V[i, j] * f


# ============================================================================================
# paper (6)
# ============================================================================================
@njit(cache=True)
def _paper_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                  phi: NDArray[np.float64]) -> tuple[bool, float]:
    phi2 = 0.0
    for i in range(m):
        phi2 += phi[i] * phi[i]
    scale = 1.0
    if phi2 > se[_P_STEP2]:
        scale = se[_P_STEP2] / phi2
    pq = 0.0
    for i in range(m):
        pq += phi[i] * st[i]
    eps = 0.5 * (d * d - pd * pd - phi2) - pq
    corr = np.empty(3)
    if se[_P_MATRIX] == 0.0:
        ge = (se[_P_GAIN] * scale) * eps
        for i in range(m):
            corr[i] = ge * phi[i]
    else:
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += (se[_P_G + i * m + j] * scale) * phi[j]
            corr[i] = acc * eps
    for i in range(m):
        st[i] = st[i] + phi[i] + corr[i]
    if se[_P_PROJECT] != 0.0:
        nq = 0.0
        for i in range(m):
            nq += st[i] * st[i]
        norm = math.sqrt(nq)
        if norm > d:
            f = d / norm
            for i in range(m):
                st[i] = f * st[i]
    return True, eps


# ============================================================================================
# ekf
# ============================================================================================
@njit(cache=True)
def _ekf_dims(se: NDArray[np.float64], m: int) -> tuple[bool, bool, int, int, int]:
    bias = se[_E_EBIAS] != 0.0
    drift = se[_E_DRIFT] != 0.0
    ib = m if bias else -1
    iv = m + (1 if bias else 0)
    n = iv + (m if drift else 0)
    return bias, drift, ib, iv, n


@njit(cache=True)
def _ekf_set_prior(se: NDArray[np.float64], st: NDArray[np.float64], m: int, s: float) -> None:
    bias, drift, ib, iv, n = _ekf_dims(se, m)
    for i in range(_NX * _NX):
        st[_EP + i] = 0.0
    for i in range(m):
        st[_EP + i * _NX + i] = s * s
    if bias:
        st[_EP + ib * _NX + ib] = se[_E_IBS] * se[_E_IBS]
    if drift:
        vv = se[_E_IVS] * se[_E_IVS]
        for i in range(m):
            st[_EP + (iv + i) * _NX + iv + i] = vv


@njit(cache=True)
def _ekf_reset(se: NDArray[np.float64], st: NDArray[np.float64], m: int, q0: NDArray[np.float64]) -> None:
    for i in range(3):
        st[_EQ + i] = q0[i] if i < m else 0.0
        st[_EV + i] = 0.0
    st[_EB] = se[_E_IBIAS] if se[_E_EBIAS] != 0.0 else 0.0
    st[_EREANCH] = 0.0
    st[_EGCONS] = 0.0
    st[_EGREF] = 0.0
    st[_EGFORCED] = 0.0
    st[_ELIN] = 1.0
    s0 = se[_E_INIT_STD]
    _ekf_set_prior(se, st, m, 1.0 if math.isnan(s0) else s0)


@njit(cache=True)
def _ekf_initialize(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float) -> None:
    if math.isnan(se[_E_INIT_STD]):
        qq = 0.0
        for i in range(m):
            qq += st[_EQ + i] * st[_EQ + i]
        _ekf_set_prior(se, st, m, max(d + math.sqrt(qq), 1.0))
    st[_ELIN] = 1.0


@njit(cache=True)
def _ekf_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                phi: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    bias, drift, ib, iv, n = _ekf_dims(se, m)
    tau = max(steps, 1) * se[_E_PERIOD]
    # -- predict
    x = np.zeros(_NX)
    for i in range(m):
        x[i] = st[_EQ + i]
    if bias:
        x[ib] = st[_EB]
    if drift:
        for i in range(m):
            x[iv + i] = st[_EV + i]
    P = np.empty((_NX, _NX))
    for i in range(n):
        for j in range(n):
            P[i, j] = st[_EP + i * _NX + j]
    if drift:
        for i in range(m):
            x[i] += phi[i] - tau * x[iv + i]
        # F P F' with F = [I, -tau I] on the (q, v) blocks
        FP = np.empty((_NX, _NX))
        for i in range(n):
            for j in range(n):
                FP[i, j] = P[i, j] - tau * P[iv + i, j] if i < m else P[i, j]
        for i in range(n):
            for j in range(n):
                P[i, j] = FP[i, j] - tau * FP[i, iv + j] if j < m else FP[i, j]
        s = se[_E_DRIFT_STD] * se[_E_DRIFT_STD]
        qqq = s * math.pow(tau, 3.0) / 3
        qqv = -s * math.pow(tau, 2.0) / 2
        qvv = s * tau
        for i in range(m):
            P[i, i] = P[i, i] + qqq
            P[i, iv + i] = P[i, iv + i] + qqv
            P[iv + i, i] = P[iv + i, i] + qqv
            P[iv + i, iv + i] = P[iv + i, iv + i] + qvv
    else:
        for i in range(m):
            x[i] += phi[i]
    od = se[_E_OSTD] * se[_E_OSTD] * max(steps, 1)
    for i in range(m):
        P[i, i] += od
    if bias and se[_E_BIAS_STD] > 0:
        P[ib, ib] += se[_E_BIAS_STD] * se[_E_BIAS_STD] * tau
    # -- prepare
    b = x[ib] if bias else 0.0
    tr = 0.0
    for i in range(m):
        tr += P[i, i]
    spread = math.sqrt(tr)
    qq = 0.0
    for i in range(m):
        qq += x[i] * x[i]
    rq = math.sqrt(qq)
    linear = st[_ELIN] != 0.0
    sw = se[_E_SWITCH]
    if linear and spread < sw * max(d - b, 1e-9):
        linear = False
    elif not linear and spread > 2 * sw * max(d - b, 1e-9):
        linear = True
    if rq < 1e-9:
        linear = True
    H = np.zeros(_NX)
    sr2 = se[_E_RSTD] * se[_E_RSTD]
    if linear:
        D = np.empty(3)
        for i in range(m):
            D[i] = phi[i] - tau * x[iv + i] if drift else phi[i]
        y = 0.5 * (d * d - pd * pd)
        qi = np.empty(3)
        for i in range(m):
            qi[i] = x[i] - D[i]
        a = 0.0
        for i in range(m):
            a += qi[i] * qi[i]
        rqi = math.sqrt(a)
        dq = 0.0
        dd = 0.0
        for i in range(m):
            dq += D[i] * x[i]
            dd += D[i] * D[i]
        pred = dq - 0.5 * dd + (rq - rqi) * b
        for i in range(m):
            H[i] = D[i]
        learn = bias and min(rq, rqi) >= se[_E_BMIN]
        if learn:
            H[ib] = rq - rqi
            if rqi > 1e-9:
                for i in range(m):
                    H[i] += b * (x[i] / rq - qi[i] / rqi)
        if drift:
            for i in range(m):
                H[iv + i] = -tau * qi[i]
            if learn and rqi > 1e-9:
                f = b * tau / rqi
                for i in range(m):
                    H[iv + i] -= f * qi[i]
        Rn = sr2 * (d * d + pd * pd + 2 * sr2)
    else:
        y = d
        pred = rq + b
        for i in range(m):
            H[i] = x[i] / rq
        if bias:
            H[ib] = 1.0
        Rn = sr2
    PH = np.empty(_NX)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * H[j]
        PH[i] = acc
    hph = 0.0
    for i in range(n):
        hph += H[i] * PH[i]
    S = hph + Rn
    innov = y - pred
    # -- gate
    if se[_E_GATE] != 0.0:
        std = math.sqrt(S)
        excess = abs(innov) if math.isfinite(innov) else math.inf
        if std > 0:
            score = excess / std
        else:
            score = 0.0 if excess == 0 else math.inf
        if not math.isfinite(excess):
            score = math.inf
        if score <= se[_E_SIGMAS]:
            st[_EGCONS] = 0.0
        elif st[_EGCONS] >= se[_E_MAXC]:
            st[_EGCONS] = 0.0
            st[_EGFORCED] += 1.0
            st[_EREANCH] += 1.0
            # re-anchor: keep the prediction, inflate P_qq by d^2
            d2 = d * d
            for i in range(m):
                P[i, i] += d2
            for i in range(n):
                for j in range(n):
                    st[_EP + i * _NX + j] = P[i, j]
            st[_ELIN] = 1.0
            _ekf_set_x(st, m, bias, drift, ib, iv, x)
            return True, innov
        else:
            st[_EGCONS] += 1.0
            st[_EGREF] += 1.0
            return False, innov
    # -- commit
    for i in range(n):
        K = PH[i] / S
        x[i] = x[i] + K * innov
    for i in range(n):
        Ki = PH[i] / S
        for j in range(n):
            P[i, j] = P[i, j] - Ki * PH[j]
    for i in range(n):
        for j in range(n):
            st[_EP + i * _NX + j] = 0.5 * (P[i, j] + P[j, i])
    st[_ELIN] = 1.0 if linear else 0.0
    _ekf_set_x(st, m, bias, drift, ib, iv, x)
    if drift and not math.isnan(se[_E_MAXV]):
        vv = 0.0
        for i in range(m):
            vv += st[_EV + i] * st[_EV + i]
        speed = math.sqrt(vv)
        if speed > se[_E_MAXV]:
            f = se[_E_MAXV] / speed
            for i in range(m):
                st[_EV + i] = st[_EV + i] * f
    if se[_E_PROJECT] != 0.0:
        _project_biased(st, m, d, st[_EB])
    return True, innov


@njit(cache=True)
def _ekf_set_x(st: NDArray[np.float64], m: int, bias: bool, drift: bool, ib: int, iv: int,
               x: NDArray[np.float64]) -> None:
    for i in range(m):
        st[_EQ + i] = x[i]
    if bias:
        st[_EB] = x[ib]
    if drift:
        for i in range(m):
            st[_EV + i] = x[iv + i]


@njit(cache=True)
def _project_biased(st: NDArray[np.float64], m: int, d: float, b: float) -> None:
    radius = max(d - b, 0.0)
    nq = 0.0
    for i in range(m):
        nq += st[_EQ + i] * st[_EQ + i]
    norm = math.sqrt(nq)
    if norm <= radius or not norm > 0:
        return
    f = radius / norm
    for i in range(m):
        st[_EQ + i] = st[_EQ + i] * f


# ============================================================================================
# recommended: the growing-window fit
# ============================================================================================
@njit(cache=True)
def _residuals(X: NDArray[np.float64], R: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int,
               p: NDArray[np.float64], v: NDArray[np.float64], b: float, cv: bool,
               out: NDArray[np.float64]) -> None:
    for i in range(n):
        acc = 0.0
        for j in range(m):
            dj = X[i, j] - p[j]
            if cv:
                dj = dj - tc[i] * v[j]
            acc += dj * dj
        dist = max(math.sqrt(acc), 1e-9)
        out[i] = R[i] - dist - b


@njit(cache=True)
def _gn(X: NDArray[np.float64], R: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int,
        p0: NDArray[np.float64], v0: NDArray[np.float64], b0: float, with_bias: bool, cv: bool,
        iterations: int, floor: float, tol: float, bprec: float, p: NDArray[np.float64],
        v: NDArray[np.float64], res: NDArray[np.float64], res_n: NDArray[np.float64], w: NDArray[np.float64],
        scr: NDArray[np.float64]) -> tuple[float, float]:
    """info.lean_gauss_newton (bprec its bias_precision): writes p, v, res (and w); returns (b, scale)."""
    halvings = 8
    for j in range(m):
        p[j] = p0[j]
        v[j] = v0[j] if cv else 0.0
    b = b0
    k = (2 * m if cv else m) + (1 if with_bias else 0)
    _residuals(X, R, tc, n, m, p, v, b, cv, res)
    H = np.empty((k, k))
    g = np.empty(k)
    step = np.empty(k)
    jr = np.empty(k)
    pn = np.empty(m)
    vn = np.empty(m)
    diff = np.empty(m)
    prior = bprec if with_bias else 0.0
    for _it in range(iterations):
        sc = _weights(res, n, floor, w, scr)
        lam = prior * sc * sc
        H[:, :] = 0.0
        g[:] = 0.0
        for i in range(n):
            acc = 0.0
            for j in range(m):
                dj = X[i, j] - p[j]
                if cv:
                    dj = dj - tc[i] * v[j]
                diff[j] = dj
                acc += dj * dj
            dist = max(math.sqrt(acc), 1e-9)
            for j in range(m):
                u = diff[j] / dist
                jr[j] = u
                if cv:
                    jr[m + j] = u * tc[i]
            if with_bias:
                jr[k - 1] = -1.0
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
            _residuals(X, R, tc, n, m, pn, vn, bn, cv, res_n)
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
def _data(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
]:
    rows = int(se[_I_ROWS])
    X = st[_I_DATA : _I_DATA + rows * m].reshape((rows, m))
    R = st[_I_DATA + rows * m : _I_DATA + rows * (m + 1)]
    T = st[_I_DATA + rows * (m + 1) : _I_DATA + rows * (m + 2)]
    return X, R, T


@njit(cache=True)
def _linear_start(X: NDArray[np.float64], R: NDArray[np.float64], n: int, m: int, iterations: int,
                  out: NDArray[np.float64], scr: NDArray[np.float64]) -> None:
    """lsq.linear_start: p* from r^2 = ||x||^2 - 2 x'p* + c by IRLS-L1."""
    k = m + 1
    A = np.empty((n, k))
    yw = np.empty(n)
    y = np.empty(n)
    w = np.ones(n)
    res = np.empty(n)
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
    ``with_bias``), J the derivative of the range, as info._information_inverse and
    info._cv_covariance build it."""
    k = H.shape[0]
    jr = np.empty(k)
    for i in range(n):
        acc = 0.0
        for j in range(m):
            dj = X[i, j] - p[j]
            if cv:
                dj = dj - tc[i] * v[j]
            jr[j] = dj
            acc += dj * dj
        dist = max(math.sqrt(acc), 1e-9)
        for j in range(m):
            jr[j] = -jr[j] / dist
            if cv:
                jr[m + j] = jr[j] * tc[i]
        if with_bias:
            jr[k - 1] = 1.0
        wi = w[i]
        for a in range(k):
            ja = jr[a] * wi
            for c in range(k):
                H[a, c] += ja * jr[c]


@njit(cache=True)
def _damp(H: NDArray[np.float64], k: int) -> None:
    """H += 1e-9 trace(H) I, the damping of the Python fits' normal equations."""
    tr = 0.0
    for a in range(k):
        tr += H[a, a]
    damp = 1e-9 * max(tr, 1e-12)
    for a in range(k):
        H[a, a] = H[a, a] + damp


@njit(cache=True)
def _damped_inverse(H: NDArray[np.float64], k: int, out: NDArray[np.float64]) -> bool:
    """out = (H + 1e-9 trace(H) I)^-1 (H damped in place); False if singular."""
    _damp(H, k)
    return _inverse(H, k, out)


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
    """info._recursive: one RLS step of (p, b) at the current linearisation."""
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
    if a > _THRESHOLD:
        return
    w = 1.0 if a <= _HUBER else _HUBER / a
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
def _solve(se: NDArray[np.float64], st: NDArray[np.float64], m: int, full: bool) -> None:
    """info._solve: the exact robust re-solve, model selection, drift and planar tests."""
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
        return
    s_ref = math.inf
    if fit_t >= 0:
        s_ref = min(s_ref, fs[fit_t])
    if fit_f >= 0:
        s_ref = min(s_ref, fs[fit_f])
    richest = fit_t if fit_t >= 0 else fit_f
    _weights(fres[richest], n, floor, w, scr)
    n_eff = _effective_count(fres[richest], w, n, _RESOLUTION * floor, scr)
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
    if full and se[_I_TDRIFT] != 0.0 and n >= 2 * m + 4:
        was = st[_MOVING] != 0.0
        st[_MOVING] = 1.0 if _drift_test(se, st, X, R, T, n, m, fit, fres, fp, fv, fb, fs, s_ref, res_n, w,
                                         scr) else 0.0
        if st[_MOVING] != 0.0 and not was:
            _cv_reset(st)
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
    n_eff = _effective_count(fres[slot], w, n, _RESOLUTION * se[_I_FLOOR], scr)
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
    """info.InformationEstimator._gn's bias_precision: tau / bias_std^2."""
    return st[_TAU] / se[_I_BSTD] ** 2


@njit(cache=True)
def _window_published(st: NDArray[np.float64]) -> bool:
    """info._window_published: solved, a window published, and the chosen window fitted."""
    return (st[_SOLVED] != 0.0 and st[_CVPUB] != 0.0
            and st[_CV + int(st[_CVBEST]) * _CVW + _CVHAS] != 0.0)


@njit(cache=True)
def _cv_reset(st: NDArray[np.float64]) -> None:
    for i in range(_NCV):
        base = _CV + i * _CVW
        st[base + _CVHAS] = 0.0
        st[base + _CVERR] = 0.0
        st[base + _CVWORST] = math.inf
        st[base + _CVRDY] = 0.0
        st[base + _CVTRY] = -math.inf
    st[_CVDUE] = -math.inf
    st[_CVBEST] = _NCV - 1
    st[_CVPUB] = 0.0


@njit(cache=True)
def _cv_prequential(se: NDArray[np.float64], st: NDArray[np.float64], m: int, x: NDArray[np.float64], d: float,
                    t: float, dt: float) -> float:
    """info._cv_prequential."""
    a0 = 1.0 - math.exp(-dt / se[_I_CTIME])
    out = math.inf
    best = int(st[_CVBEST])
    clip = se[_I_CLIP]
    for i in range(_NCV):
        base = _CV + i * _CVW
        if st[base + _CVHAS] == 0.0:
            continue
        dtc = t - st[base + _CVT]
        acc = 0.0
        for j in range(m):
            dj = x[j] - (st[base + _CVP + j] + st[base + _CVV + j] * dtc)
            acc += dj * dj
        e = abs(d - math.sqrt(acc) - st[base + _CVB])
        if math.isfinite(e):
            a = a0 if st[base + _CVRDY] != 0.0 else 1.0
            st[base + _CVRDY] = 1.0
            st[base + _CVERR] += a * (min(e, clip) - st[base + _CVERR])
        if i == best:
            out = e
    return out


@njit(cache=True)
def _cv_worst(X: NDArray[np.float64], tc: NDArray[np.float64], n: int, m: int, p: NDArray[np.float64],
              v: NDArray[np.float64], with_bias: bool, res: NDArray[np.float64], w: NDArray[np.float64],
              scale: float, floor: float, bstd: float, scr: NDArray[np.float64]) -> float:
    """info._cv_covariance's worst std: sqrt of the largest diagonal of s^2 tau (J'WJ + prior)^-1[:m, :m]."""
    k = 2 * m + (1 if with_bias else 0)
    H = np.zeros((k, k))
    _information(X, tc, n, m, p, v, True, with_bias, w, H)
    n_eff = _effective_count(res, w, n, _RESOLUTION * floor, scr)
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
    """info._cv_solve."""
    ct = se[_I_CTIME]
    Xa, Ra, Ta = _data(se, st, m)
    n = int(st[_N])
    floor = se[_I_FLOOR]
    with_bias = st[_WITHB] != 0.0
    tl = st[_TLAST]
    est = st[_I_FB:]
    base = _CV + i * _CVW
    lim = tl - _CV_WINDOWS[i] * ct
    lo = n
    while lo > 0 and Ta[lo - 1] > lim:
        lo -= 1
    k = n - lo
    # a window that cannot be re-solved is dropped, not extrapolated on
    was = st[base + _CVHAS] != 0.0
    err = st[base + _CVERR]
    rdy = st[base + _CVRDY]
    st[base + _CVHAS] = 0.0
    st[base + _CVRDY] = 0.0
    st[base + _CVERR] = 0.0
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
        dtc = tl - st[base + _CVT]
        for j in range(m):
            p0[j] = st[base + _CVP + j] + st[base + _CVV + j] * dtc
            v0[j] = st[base + _CVV + j]
        b0 = st[base + _CVB]
        iters = 3
    elif from_fallback:
        for j in range(m):
            p0[j] = st[_XLAST + j] - (est[_EQ + j] + st[_FBDISP + j])
            v0[j] = est[_EV + j] if se[_I_EKF + _E_DRIFT] != 0.0 else 0.0
        b0 = st[_BB]
        iters = 8
    else:
        for j in range(m):
            p0[j] = st[_PP + j] + st[_OFF + j]
            v0[j] = 0.0
        b0 = st[_BB]
        iters = 8
    if not (_finite(p0, m) and _finite(v0, m)):
        return
    p = np.empty(m)
    v = np.empty(m)
    res = np.empty(k)
    res_n = np.empty(k)
    w = np.empty(k)
    scr = np.empty(k)
    b, sc = _gn(X, R, tc, k, m, p0, v0, b0 if with_bias else 0.0, with_bias, True, iters, floor, 1e-4,
                _bias_precision(se, st), p, v, res, res_n, w, scr)
    if not (_finite(p, m) and _finite(v, m) and math.isfinite(b)):
        return
    worst = _cv_worst(X, tc, k, m, p, v, with_bias, res, w, sc, floor, se[_I_BSTD], scr)
    for j in range(m):
        st[base + _CVP + j] = p[j]
        st[base + _CVV + j] = v[j]
    st[base + _CVB] = b if with_bias else 0.0
    st[base + _CVT] = tl
    st[base + _CVWORST] = worst
    st[base + _CVHAS] = 1.0
    if was:
        st[base + _CVERR] = err
        st[base + _CVRDY] = rdy


@njit(cache=True)
def _cv_choose(st: NDArray[np.float64]) -> None:
    """info._cv_choose."""
    best = -1
    last = -1
    be = math.inf
    for i in range(_NCV):
        base = _CV + i * _CVW
        if st[base + _CVHAS] == 0.0:
            continue
        last = i
        if st[base + _CVRDY] == 0.0:
            continue
        e = st[base + _CVERR]
        wst = st[base + _CVWORST]
        val = e * e + wst * wst
        if best < 0 or val <= be:
            best = i
            be = val
    if best < 0:
        best = last
    if best >= 0:
        st[_CVBEST] = best


@njit(cache=True)
def _cv_schedule(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> None:
    """info._cv_schedule."""
    if st[_TLAST] < st[_CVDUE]:
        return
    st[_CVDUE] = st[_TLAST] + _CV_EVERY * se[_I_CTIME]
    for i in range(_NCV):
        _cv_solve(se, st, m, i, True)
    _cv_choose(st)


@njit(cache=True)
def _cv_static_schedule(se: NDArray[np.float64], st: NDArray[np.float64], m: int) -> None:
    """info._cv_static_schedule (its plan, info._cv_plan, made afresh at every call)."""
    best = int(st[_CVBEST])
    pub = st[_CVPUB] != 0.0
    nxt = math.inf
    win = 0
    for j in range(_NCV):
        every = _CV_EVERY if (pub and j == best) else _CV_STATIC_EVERY * _CV_WINDOWS[j]
        due = st[_CV + j * _CVW + _CVTRY] + every * se[_I_CTIME]
        if due < nxt:
            nxt = due
            win = j
    if st[_TLAST] < nxt:
        return
    st[_CV + win * _CVW + _CVTRY] = st[_TLAST]
    _cv_solve(se, st, m, win, False)
    _cv_choose(st)


@njit(cache=True)
def _info_reset(se: NDArray[np.float64], st: NDArray[np.float64], m: int, q0: NDArray[np.float64]) -> None:
    _ekf_reset(se[_I_EKF:], st[_I_FB:], m, q0)
    for i in range(_I_FB):
        st[i] = 0.0
    for j in range(m):
        st[_PP + j] = -q0[j]
    st[_K] = m + 1
    st[_S] = se[_I_RSTD]
    st[_WORST] = math.inf
    st[_FBPREV] = math.nan
    st[_PYCAP] = 256.0
    st[_TAU] = 1.0
    _cv_reset(st)


@njit(cache=True)
def _info_initialize(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float) -> None:
    _ekf_initialize(se[_I_EKF:], st[_I_FB:], m, d)
    st[_FBPREV] = d
    if math.isfinite(d) and d > 0:
        _store(se, st, m, st[_XLAST : _XLAST + m], d, st[_TLAST])


@njit(cache=True)
def _info_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                 phi: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    ese = se[_I_EKF:]
    est = st[_I_FB:]
    x = np.empty(m)
    good = math.isfinite(d) and d > 0
    for j in range(m):
        x[j] = st[_XLAST + j] + phi[j]
        if not math.isfinite(x[j]):
            good = False
    steps = max(steps, 1)
    dt = steps * se[_I_PERIOD]
    t = st[_TLAST] + dt
    fb_phi = np.empty(m)
    for j in range(m):
        fb_phi[j] = st[_FBDISP + j] + phi[j]
    e_fit = math.inf
    e_win = math.inf
    solved = st[_SOLVED] != 0.0
    moving = st[_MODEL] == 2.0 and _window_published(st)
    any_cv = False
    for i in range(_NCV):
        if st[_CV + i * _CVW + _CVHAS] != 0.0:
            any_cv = True
    if good and solved:
        acc = 0.0
        for j in range(m):
            qj = est[_EQ + j] + fb_phi[j]
            acc += qj * qj
        e_fb = abs(d - math.sqrt(acc) - est[_EB])
        e_win = _cv_prequential(se, st, m, x, d, t, dt) if any_cv else math.inf
        if moving:
            e_fit = e_win
        else:
            acc = 0.0
            for j in range(m):
                dj = x[j] - (st[_PP + j] + st[_OFF + j])
                acc += dj * dj
            e_fit = abs(d - math.sqrt(acc) - st[_BB] - st[_BOFF])
        if math.isfinite(e_fb) and math.isfinite(e_fit):
            a = 1.0 - math.exp(-dt / se[_I_CTIME])
            if st[_CMPREADY] == 0.0:
                a = 1.0
                st[_CMPREADY] = 1.0
            clip = se[_I_CLIP]
            st[_ERRFB] += a * (min(e_fb, clip) - st[_ERRFB])
            st[_ERRFIT] += a * (min(e_fit, clip) - st[_ERRFIT])
    st[_FBSINCE] += dt
    use_fit = st[_USEFIT] != 0.0
    if not use_fit or st[_FBSINCE] >= st[_FBINT] or not good or st[_MODEL] == 2.0:
        st[_FBSINCE] = 0.0
        accepted, innov = _ekf_update(ese, est, m, d, st[_FBPREV], fb_phi, int(st[_FBSTEPS]) + steps)
        fed = True
    else:
        e_pub = e_win if _window_published(st) else e_fit
        outlier = use_fit and e_pub > _THRESHOLD * st[_S] and st[_REFUSED] < _MAX_REFUSED
        accepted = not outlier
        innov = e_pub
        fed = False
    st[_REFUSED] = 0.0 if accepted else st[_REFUSED] + 1.0
    if good:
        _store(se, st, m, x, d, t)
        if solved:
            _recursive(st, m, x, d)
    if accepted:
        for j in range(m):
            st[_XLAST + j] = x[j]
        st[_TLAST] = t
        if fed:
            for j in range(m):
                st[_FBDISP + j] = 0.0
            st[_FBSTEPS] = 0.0
            st[_FBPREV] = d
        else:
            for j in range(m):
                st[_FBDISP + j] = fb_phi[j]
            st[_FBSTEPS] += steps
    if good:
        n = int(st[_N])
        if n >= m + 3:
            if st[_SOLVED] == 0.0 or n >= st[_NSOLVED] * (1.0 + se[_I_REFIT]):
                _solve(se, st, m, st[_SOLVED] == 0.0 or n >= se[_I_RESTART] * st[_NRESTART])
        if st[_SOLVED] != 0.0:
            if st[_MODEL] == 2.0:
                _cv_schedule(se, st, m)
            else:
                _cv_static_schedule(se, st, m)
    # decide
    limit = d if (math.isfinite(d) and d > 0) else math.inf
    if st[_SOLVED] == 0.0:
        st[_USEFIT] = 0.0
    else:
        base = _CV + int(st[_CVBEST]) * _CVW
        ready = st[base + _CVHAS] != 0.0 and st[base + _CVRDY] != 0.0
        e = st[base + _CVERR]
        wst = st[base + _CVWORST]
        if st[_MODEL] == 2.0:
            st[_CVPUB] = 1.0
            ok = ready and wst < limit and e <= st[_ERRFB]
            st[_USEFIT] = 1.0 if ok else 0.0
        else:
            ef = st[_ERRFIT]
            wf = st[_WORST]
            pub = ready and e * e + wst * wst < ef * ef + wf * wf
            st[_CVPUB] = 1.0 if pub else 0.0
            if pub:
                st[_USEFIT] = 1.0 if (wst < limit and e <= st[_ERRFB]) else 0.0
            else:
                st[_USEFIT] = 1.0 if (wf < limit and ef <= st[_ERRFB]) else 0.0
    return accepted, innov


# ============================================================================================
# dispatch
# ============================================================================================
@njit(cache=True)
def est_reset(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
              initial_estimate: NDArray[np.float64]) -> None:
    """Estimator.reset(initial_estimate)."""
    if code == 0:
        for j in range(m):
            state[j] = initial_estimate[j]
    elif code == 1:
        _ekf_reset(settings, state, m, initial_estimate)
    else:
        _info_reset(settings, state, m, initial_estimate)


@njit(cache=True)
def est_initialize(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
                   distance: float) -> None:
    """Estimator.initialize(distance): the first accepted range."""
    if code == 1:
        _ekf_initialize(settings, state, m, distance)
    elif code == 2:
        _info_initialize(settings, state, m, distance)


@njit(cache=True)
def est_update(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int, distance: float,
               previous_distance: float, displacement: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    """Estimator.update: (accepted, innovation)."""
    if code == 0:
        return _paper_update(settings, state, m, distance, previous_distance, displacement)
    if code == 1:
        return _ekf_update(settings, state, m, distance, previous_distance, displacement, steps)
    return _info_update(settings, state, m, distance, previous_distance, displacement, steps)


@njit(cache=True)
def est_estimate(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
                 out: NDArray[np.float64]) -> None:
    """out[:m] = Estimator.estimate (q_hat at the last accepted range)."""
    if code == 0:
        for j in range(m):
            out[j] = state[j]
    elif code == 1:
        for j in range(m):
            out[j] = state[_EQ + j]
    else:
        if state[_USEFIT] != 0.0 and _window_published(state):
            base = _CV + int(state[_CVBEST]) * _CVW
            dt = state[_TLAST] - state[base + _CVT]
            for j in range(m):
                out[j] = state[_XLAST + j] - (state[base + _CVP + j] + state[base + _CVV + j] * dt)
        elif state[_USEFIT] != 0.0:
            for j in range(m):
                out[j] = state[_XLAST + j] - (state[_PP + j] + state[_OFF + j])
        else:
            for j in range(m):
                out[j] = state[_I_FB + _EQ + j] + state[_FBDISP + j]


@njit(cache=True)
def est_bias(code: int, settings: NDArray[np.float64], state: NDArray[np.float64]) -> float:
    """Estimator.bias."""
    if code == 0:
        return 0.0
    if code == 1:
        return state[_EB]
    if state[_USEFIT] != 0.0 and _window_published(state):
        return state[_CV + int(state[_CVBEST]) * _CVW + _CVB]
    if state[_USEFIT] != 0.0:
        return state[_BB] + state[_BOFF]
    return state[_I_FB + _EB]


# ============================================================================================
# Python side
# ============================================================================================
def _ekf_settings(est: KalmanEstimator) -> NDArray[np.float64]:
    if type(est) is not KalmanEstimator:
        raise ParameterError(f"the compiled ekf core takes a KalmanEstimator, got {type(est).__name__}")
    s = np.zeros(_E_SETTINGS)
    s[_E_PERIOD] = est.params.period
    s[_E_DRIFT] = float(est.drift)
    s[_E_DRIFT_STD] = est.drift_std
    s[_E_IVS] = est.initial_velocity_std
    s[_E_BIAS_STD] = est.bias_std
    s[_E_IBS] = est.initial_bias_std
    s[_E_INIT_STD] = math.nan if est.initial_std is None else est.initial_std
    s[_E_SWITCH] = est.switch_ratio
    s[_E_BMIN] = est.bias_min_distance
    s[_E_MAXV] = math.nan if est.max_drift_speed is None else est.max_drift_speed
    s[_E_GATE] = 0.0 if est.gate is None else 1.0
    s[_E_SIGMAS] = math.inf if est.gate is None else est.gate.sigmas
    s[_E_MAXC] = 0.0 if est.gate is None else est.gate.max_consecutive
    s[_E_EBIAS] = float(est.estimate_bias)
    s[_E_PROJECT] = float(est.project)
    s[_E_RSTD] = est.noise.range_std
    s[_E_OSTD] = est.noise.odometry_std
    s[_E_IBIAS] = est.initial_bias
    return s


def layout(estimator: Estimator, m: int, capacity: int) -> tuple[int, NDArray[np.float64], int]:
    """(code, settings, state_size) of a built estimator for the compiled core.

    Parameters
    ----------
    estimator : Estimator
        From ``rangedock.estimators.by_name`` ("paper", "ekf" or "recommended"): a
        :class:`PaperEstimator`, a :class:`KalmanEstimator`, or an :class:`InformationEstimator`
        whose fallback is a KalmanEstimator.
    m : int
        2 or 3, the estimator's dimension.
    capacity : int
        The most ranges one world can get (a kernel of ``steps`` periods passes ``steps + 1``);
        sizes ``recommended``'s stored readings.

    Raises
    ------
    ParameterError
        For an estimator or a configuration the compiled cores do not have (the message names
        it), a wrong m or capacity.
    """
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or int(m) not in (2, 3):
        raise ParameterError(f"m must be 2 or 3, got {m!r}")
    m = int(m)
    if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) or capacity < 1:
        raise ParameterError(f"capacity must be an integer >= 1 (the most ranges of one world), got {capacity!r}")
    dim = getattr(estimator, "params", None)
    if dim is not None and dim.dimension != m:
        raise ParameterError(f"the estimator is {dim.dimension}-dimensional, m = {m} was given")
    if type(estimator) is PaperEstimator:
        s = np.zeros(_P_SETTINGS)
        g = np.asarray(estimator.params.estimator_gain, dtype=float)
        if g.ndim == 0:
            s[_P_GAIN] = float(g)
        else:
            s[_P_MATRIX] = 1.0
            s[_P_G : _P_G + m * m] = g.reshape(-1)
        s[_P_STEP2] = estimator.params.step_length ** 2
        s[_P_PROJECT] = float(estimator.params.project_estimate)
        return CODES["paper"], s, _P_STATE
    if type(estimator) is KalmanEstimator:
        return CODES["ekf"], _ekf_settings(estimator), _E_STATE
    if type(estimator) is InformationEstimator:
        fb = estimator.fallback
        if type(fb) is not KalmanEstimator:
            raise ParameterError(
                f"the compiled recommended core needs a KalmanEstimator fallback, got {type(fb).__name__}"
            )
        rows = int(min(int(capacity), max(256, estimator.max_readings)))
        s = np.zeros(_I_SETTINGS)
        s[_I_PERIOD] = estimator.params.period
        s[_I_RSTD] = estimator.range_std
        s[_I_REFIT] = estimator.refit_growth
        s[_I_RESTART] = estimator.restart_growth
        s[_I_CTIME] = estimator.compare_time
        s[_I_CLIP] = estimator.compare_clip
        s[_I_EBIAS] = float(estimator.estimate_bias)
        s[_I_TDRIFT] = float(estimator.test_drift)
        s[_I_MAXR] = estimator.max_readings
        s[_I_FLOOR] = estimator.scale_floor
        s[_I_CRIT] = 0.0 if estimator.criterion == "aic" else 1.0
        s[_I_BSTD] = estimator.bias_std
        s[_I_ROWS] = rows
        s[_I_EKF:] = _ekf_settings(fb)
        return CODES["recommended"], s, _I_DATA + rows * (m + 2)
    name = getattr(estimator, "name", type(estimator).__name__)
    raise ParameterError(
        f"estimator {name!r} ({type(estimator).__name__}) has no compiled core; compiled: {', '.join(CODES)}"
    )


class CompiledEstimator(Estimator):
    """An :class:`Estimator` backed by a compiled core (the twin of the estimator it is built from).

    ``CompiledEstimator(by_name("recommended", params))`` behaves as the estimator it was built
    from (equal to 1e-9) at the cost of the compiled code plus one Python call per method.
    ``capacity`` (default: the estimator's ``max_readings``, so the twin is exact however long
    the run) sizes the stored readings.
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
        self._out = np.zeros(self.m)
        self._source = estimator
        initial = getattr(estimator, "_initial", None)
        q0 = np.zeros(self.m) if initial is None else np.array(initial, dtype=float)
        if isinstance(estimator, InformationEstimator):
            q0 = -np.array(estimator._p, dtype=float) if estimator._n == 0 else q0
        self.reset(q0)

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
