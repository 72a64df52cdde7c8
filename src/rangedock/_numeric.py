"""Small numerical helpers shared by the result types and the estimators."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["row_norms", "solve", "lstsq"]

try:  # numpy >= 2: the gufunc and the error state np.linalg.solve itself uses
    from numpy._core._ufunc_config import _extobj_contextvar
    from numpy._core.umath import _make_extobj
    from numpy.linalg import _umath_linalg
    from numpy.linalg._linalg import _raise_linalgerror_lstsq, _raise_linalgerror_singular

    _SOLVE_ERRORS = _make_extobj(call=_raise_linalgerror_singular, invalid="call", over="ignore",
                                 divide="ignore", under="ignore")
    _LSTSQ_ERRORS = _make_extobj(call=_raise_linalgerror_lstsq, invalid="call", over="ignore",
                                 divide="ignore", under="ignore")
    _solve1 = _umath_linalg.solve1
    _lstsq = _umath_linalg.lstsq
except (ImportError, AttributeError, TypeError):  # pragma: no cover - other numpy versions
    _SOLVE_ERRORS = None


def row_norms(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norm of each row, without overflow or warnings (a diverged estimate may be
    near 1e300, whose square is not a float64); inf where a row holds inf, nan where nan."""
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.max(np.abs(x), axis=1)
        safe = np.where((scale > 0) & np.isfinite(scale), scale, 1.0)
        out = safe * np.sqrt(np.sum((x / safe[:, None]) ** 2, axis=1))
    return np.where(np.isinf(scale), np.inf, out)


def solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.linalg.solve(a, b)`` for a float64 (k, k) matrix and a float64 (k,) vector.

    The same LAPACK call (numpy's ``solve1`` gufunc), under the same error state (a singular
    matrix raises ``LinAlgError``), so the same numbers to the last bit; without the wrapper's
    checks and conversions, which are most of the cost of a small system (about 4.4 us of a
    call against 1.5 us here). The caller guarantees the dtypes and shapes. Falls back to
    ``np.linalg.solve`` where numpy's internals differ.
    """
    if _SOLVE_ERRORS is None:  # pragma: no cover - other numpy versions
        return np.linalg.solve(a, b)
    token = _extobj_contextvar.set(_SOLVE_ERRORS)
    try:
        return _solve1(a, b, signature="dd->d")  # type: ignore[no-any-return]
    finally:
        _extobj_contextvar.reset(token)


_EPS = float(np.finfo(np.float64).eps)


def lstsq(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The solution of ``np.linalg.lstsq(a, b, rcond=None)`` for a float64 (n, k) matrix and a
    float64 (n,) vector: numpy's own gufunc (LAPACK's gelsd), its rcond and its
    error state, so the same numbers to the last bit, without the wrapper (residuals, rank and
    singular values are not returned). Falls back to ``np.linalg.lstsq`` where numpy's
    internals differ.
    """
    if _SOLVE_ERRORS is None or a.shape[0] == 0:  # (no rows: numpy's zeros)
        return np.linalg.lstsq(a, b, rcond=None)[0]  # type: ignore[no-any-return]
    rcond = _EPS * max(a.shape)
    token = _extobj_contextvar.set(_LSTSQ_ERRORS)
    try:
        x = _lstsq(a, b[:, None], rcond, signature="ddd->ddid")[0]
    finally:
        _extobj_contextvar.reset(token)
    return x[:, 0].copy()  # type: ignore[no-any-return]
