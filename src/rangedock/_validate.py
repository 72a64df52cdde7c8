"""Checks of user-supplied values shared by params, scenarios and the many-run layers.

Each raises the error class it is given (ParameterError for parameters, ScenarioError for
scenario files) with a message naming the value, the rule and what would satisfy it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError

__all__ = ["real", "seed", "flag", "count", "vector", "real_array", "MAX_LENGTH"]

#: Largest position, estimate or offset accepted anywhere [m]: 1000 km. Farther than this is a
#: typo or a unit error, and squares of it stay far from overflow.
MAX_LENGTH = 1e6

_Err = type[ValueError]


def real(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
    maximum: float | None = None,
    error: _Err = ParameterError,
    hint: str = "",
) -> float:
    """A finite real number; with ``minimum``, >= it (> it when ``strict``); with ``maximum``, <= it.

    ``hint`` is appended to the message (e.g. "; 0.25 is the default").
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f"{name} must be a real number, got {value!r}{hint}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {v}{hint}")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        raise error(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {v}{hint}")
    if maximum is not None and v > maximum:
        raise error(f"{name} must be <= {maximum:g}, got {v:.6g}{hint}")
    return v


def seed(value: Any, name: str = "seed", *, error: _Err = ParameterError) -> int:
    """A seed: an integer >= 0 (what ``np.random.SeedSequence`` accepts)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
        raise error(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def flag(value: Any, name: str, *, error: _Err = ParameterError) -> bool:
    """True or False, nothing else (a TOML string "yes" is a mistake, not a truth)."""
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be true or false, got {value!r}")
    return bool(value)


def count(value: Any, name: str, *, minimum: int = 1, error: _Err = ParameterError, hint: str = "") -> int:
    """An integer >= ``minimum`` (``hint`` is appended to the message)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise error(f"{name} must be an integer >= {minimum}, got {value!r}{hint}")
    return int(value)


def real_array(value: Any, name: str, *, error: _Err = ParameterError) -> NDArray[np.float64] | None:
    """``value`` as a float array if it holds real numbers only (ints or floats), else None.

    Booleans, complex numbers, strings and ragged nestings are not real numbers: numpy would
    turn True into 1, drop an imaginary part or parse "1.5", so they are refused here.
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if arr.dtype.kind not in "iuf":
        return None
    with np.errstate(over="ignore"):
        return arr.astype(float)


def vector(
    value: Any,
    size: int,
    name: str,
    *,
    error: _Err = ParameterError,
    hint: str = "",
    max_norm: float | None = None,
) -> NDArray[np.float64]:
    """A finite float vector of ``size`` real numbers (read-only copy); with ``max_norm``, no
    component larger than it in magnitude [m]."""
    v = real_array(value, name, error=error) if _ndim_ok(value) and np.ndim(value) else None
    if v is not None:
        v = v.reshape(-1).copy()
    if v is None or v.shape != (size,) or not np.all(np.isfinite(v)):
        raise error(f"{name} must be {size} finite numbers{hint}, got {_short(value)}")
    if max_norm is not None and float(np.max(np.abs(v))) > max_norm:
        raise error(f"{name} must lie within {max_norm:g} m of the origin on every axis, got {_short(v)}")
    v.setflags(write=False)
    return v


def _ndim_ok(value: Any) -> bool:
    try:
        np.ndim(value)
    except (TypeError, ValueError):
        return False
    return True


def _short(value: Any) -> str:
    """repr for messages, numbers to 6 digits, cut to 120 characters."""
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        text = np.array2string(value, precision=6, separator=", ", threshold=10)
    else:
        text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."
