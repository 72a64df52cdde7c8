"""Section VI: reduce a 3D range and 3D odometry to the planar quantities a 2D navigator needs.

The experiments flew a 2D navigator on a quadcopter: with the relative height
q_z = p_z - p*_z known (the landmark transmits its height), the planar distance is
d = sqrt(r^2 - q_z^2) and the planar odometry is the horizontal part of the displacement.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import MeasurementError

__all__ = ["planar_distance", "planar_displacement", "DEFAULT_HEIGHT_TOLERANCE"]

#: How far a range may fall short of |q_z| and still be read as noise [m]: 3 sigma of the
#: 0.1 m UWB range noise (``rangedock.sim.sensors.UWB_DEFAULTS["std"]``, the median real-data
#: spread; Section VI reports "a few centimetres"). A shortfall up to it gives d = 0; a larger
#: one is geometrically impossible (no point at that height is that close) and gives nan.
DEFAULT_HEIGHT_TOLERANCE = 0.3


def _real(value: object, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        if not (isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf"):
            raise MeasurementError(f"{name} must be a real number [m], got {type(value).__name__} {value!r}")
    return float(value)  # type: ignore[arg-type]


def planar_distance(range_: float, relative_height: float, *, tolerance: float = DEFAULT_HEIGHT_TOLERANCE) -> float:
    """d_k = sqrt(r_k^2 - q_{k,z}^2) [m] (Section VI).

    A noisy range shorter than |q_z| by at most ``tolerance`` [m] gives 0 (the UAV is as close
    horizontally as the range can tell). A range shorter by more is impossible geometry and
    gives nan, as does a non-finite or negative range or a non-finite height: the navigator
    rejects nan. Inputs that are not real numbers raise :class:`MeasurementError`.
    """
    r = _real(range_, "range")
    h = _real(relative_height, "relative height")
    if not math.isfinite(r) or r < 0.0 or not math.isfinite(h):
        return math.nan
    if abs(h) - r > tolerance:
        return math.nan
    return math.sqrt(max(r * r - h * h, 0.0))


def planar_displacement(displacement: ArrayLike) -> NDArray[np.float64]:
    """The horizontal part (x, y) of a displacement of 2 or 3 components [m]."""
    phi = np.asarray(displacement)
    if phi.dtype.kind not in "iuf":
        raise MeasurementError(f"a displacement must hold real numbers, got dtype {phi.dtype}")
    if phi.ndim != 1 or phi.shape[0] not in (2, 3):
        raise MeasurementError(f"a displacement must have 2 or 3 components (x, y[, z]) [m], got shape {phi.shape}")
    return phi[:2].astype(float)
