"""Local frames: a global position in the local NED frame about an origin, a body-frame vector in NED."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ned_from_global", "body_to_ned"]

#: Metres per 1e-7 degree of latitude, as ArduPilot's Location class (and its EKF) uses.
_LOCATION_SCALE = 0.011131884502145034


def ned_from_global(
    lat_e7: float, lon_e7: float, alt_m: float, origin: tuple[float, float, float]
) -> NDArray[np.float64]:
    """North, east, down [m] of a point (latitude, longitude in 1e-7 degree, altitude [m]) about
    ``origin`` (same units), by ArduPilot's flat-earth scaling (exact to millimetres over the
    hundreds of metres of a docking flight)."""
    lat0, lon0, alt0 = origin
    north = (lat_e7 - lat0) * _LOCATION_SCALE
    scale = max(math.cos(math.radians(lat0 * 1e-7)), 0.01)
    east = (lon_e7 - lon0) * _LOCATION_SCALE * scale
    return np.array([north, east, -(alt_m - alt0)])


def body_to_ned(q: Sequence[float], v: ArrayLike) -> NDArray[np.float64]:
    """``v`` (body FRD axes) in NED axes, by the attitude quaternion ``q`` = (w, x, y, z) that
    rotates NED into the body (ODOMETRY's ``q``); nan for a zero quaternion."""
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        return np.full(3, math.nan)
    w, x, y, z = w / n, x / n, y / n, z / n
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r @ np.asarray(v, dtype=float)
