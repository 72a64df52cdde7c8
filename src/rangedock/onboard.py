"""The on-board loop of Section VI: a 2D navigator on a vehicle that flies and ranges in 3D.

The quadcopter holds its height with its own altitude controller; the landmark transmits its
height p*_z, so the relative height q_z = p_z - p*_z is known. Each control period the UWB range
r_k is reduced to the planar distance d_k = sqrt(r_k^2 - q_z^2) and the odometry (optical flow
fused with the altimeter and IMU) to its horizontal part, and the 2D navigator's command is
flown horizontally with zero vertical velocity.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import MeasurementError, ParameterError
from .navigator import DockingNavigator
from .planar import planar_distance

__all__ = ["PlanarDockingLoop"]


class PlanarDockingLoop:
    """Wrap a 2D :class:`DockingNavigator` for a vehicle that reports 3D quantities.

    Parameters
    ----------
    navigator : DockingNavigator
        A navigator whose params are planar (m = 2).

    Examples
    --------
    >>> loop = PlanarDockingLoop(DockingNavigator(params))          # doctest: +SKIP
    >>> v = loop.start(range_m, relative_height_m)                  # doctest: +SKIP
    >>> v = loop.step(range_m, displacement_xyz_m, relative_height_m)  # doctest: +SKIP
    """

    def __init__(self, navigator: DockingNavigator) -> None:
        if navigator.params.dimension != 2:
            raise ParameterError(
                f"the planar loop needs a 2D navigator (planar excitation), got m = {navigator.params.dimension}"
            )
        self.navigator = navigator

    def start(self, range_: float, relative_height: float) -> NDArray[np.float64]:
        """First command, shape (3,) [m/s] (vertical component 0)."""
        return self._lift(self.navigator.start(self._planar(range_, relative_height)))

    def step(self, range_: float, displacement: ArrayLike, relative_height: float) -> NDArray[np.float64]:
        """One period: 3D range [m], displacement (x, y) or (x, y, z) [m], relative height [m].

        Returns the next velocity command, shape (3,) [m/s], vertical component 0.
        """
        phi = np.asarray(displacement)
        if phi.ndim != 1 or phi.shape[0] not in (2, 3):
            raise MeasurementError(f"displacement must have shape (2,) or (3,) [m], got {phi.shape}")
        return self._lift(self.navigator.step(self._planar(range_, relative_height), phi[:2]))

    @staticmethod
    def _planar(range_: float, relative_height: float) -> float:
        try:
            r, h = float(range_), float(relative_height)
        except (TypeError, ValueError):
            raise MeasurementError(
                f"range and relative height must be real numbers, got {range_!r}, {relative_height!r}"
            ) from None
        if not math.isfinite(h):
            return math.nan  # the height link dropped: the navigator rejects the reading
        return planar_distance(r, h)

    @staticmethod
    def _lift(u: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([u[0], u[1], 0.0])
