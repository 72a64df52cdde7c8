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

__all__ = ["real", "seed", "flag", "count", "vector"]

_Err = type[ValueError]


def real(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
    error: _Err = ParameterError,
    hint: str = "",
) -> float:
    """A finite real number; with ``minimum``, >= it (> it when ``strict``).

    ``hint`` is appended to the message (e.g. "; 0.25 is the default").
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f"{name} must be a real number, got {value!r}{hint}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {v}{hint}")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        raise error(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {v}{hint}")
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


def vector(value: Any, size: int, name: str, *, error: _Err = ParameterError, hint: str = "") -> NDArray[np.float64]:
    """A finite float vector of ``size`` numbers (read-only copy)."""
    try:
        v = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else None
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (size,) or not np.all(np.isfinite(v)):
        raise error(f"{name} must be {size} finite numbers{hint}, got {value!r}")
    v.setflags(write=False)
    return v
