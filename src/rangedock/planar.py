"""Section VI: reduce a 3D range and 3D odometry to the planar quantities a 2D navigator needs.

The experiments flew a 2D navigator on a quadcopter: with the relative height
q_z = p_z - p*_z known (the landmark transmits its height), the planar distance is
d = sqrt(r^2 - q_z^2) and the planar odometry is the horizontal part of the displacement.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["planar_distance", "planar_displacement"]


def planar_distance(range_: float, relative_height: float) -> float:
    """d_k = sqrt(r_k^2 - q_{k,z}^2) [m] (Section VI).

    A noisy range shorter than |q_z| has no real planar distance; it gives 0 (the UAV is as
    close horizontally as the range can tell). A non-finite range gives nan, which the
    navigator rejects.
    """
    r = float(range_)
    if not math.isfinite(r) or r < 0.0:
        return math.nan
    return math.sqrt(max(r * r - float(relative_height) ** 2, 0.0))


def planar_displacement(displacement: ArrayLike) -> NDArray[np.float64]:
    """The horizontal part (x, y) of a 3D displacement [m]."""
    phi = np.asarray(displacement, dtype=float).reshape(-1)
    if phi.shape[0] < 2:
        raise ValueError(f"a displacement needs at least x and y, got shape {phi.shape}")
    return phi[:2].copy()
