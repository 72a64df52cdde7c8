"""Small dense linear algebra, written out (numba's ``np.linalg`` needs SciPy).

Gaussian elimination with partial pivoting for the small solves and inverses (LAPACK's
getrf/getrs, unblocked), least squares by Householder QR and a one-sided Jacobi SVD of R (the
minimum-norm solution with numpy's ``rcond``, as ``np.linalg.lstsq``), and the damping of the
Python fits' normal equations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

_EPS = 2.220446049250313e-16  # float64 machine epsilon, numpy's rcond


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
def _qr_svd(A: NDArray[np.float64], n: int, k: int, y: NDArray[np.float64]) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
]:
    """The SVD of A[:n, :k] through its QR: A -> R (Householder, y -> Q' y), R = U S V' (one-sided Jacobi).
    Returns (U S, s, V): the columns of U S, the singular values (unsorted), V."""
    _householder(A, n, k, y)
    W = np.zeros((k, k))
    for i in range(k):
        for j in range(i, k):
            W[i, j] = A[i, j]
    s = np.empty(k)
    V = np.empty((k, k))
    _jacobi_svd(W, k, s, V)
    return W, s, V


@njit(cache=True)
def _matmul(A: NDArray[np.float64], B: NDArray[np.float64], m: int, out: NDArray[np.float64]) -> None:
    """out = A B for m x m matrices, each entry summed in index order (out must not be A or B)."""
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for a in range(m):
                acc += A[i, a] * B[a, j]
            out[i, j] = acc


@njit(cache=True)
def _lstsq(A: NDArray[np.float64], y: NDArray[np.float64], n: int, k: int, out: NDArray[np.float64]) -> None:
    """np.linalg.lstsq(A, y, rcond=None): the minimum-norm least-squares solution (A, y destroyed)."""
    W, s, V = _qr_svd(A, n, k, y)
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

