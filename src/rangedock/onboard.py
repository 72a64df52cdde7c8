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

from . import _validate as check
from .errors import MeasurementError, ParameterError
from .navigator import DockingNavigator, RejectedRange
from .planar import DEFAULT_HEIGHT_TOLERANCE, planar_distance

__all__ = ["PlanarDockingLoop", "planar_reading"]


class PlanarDockingLoop:
    """Wrap a 2D :class:`DockingNavigator` for a vehicle that reports 3D quantities.

    Parameters
    ----------
    navigator : DockingNavigator
        A navigator whose params are planar (m = 2).
    height_tolerance : float
        How far a range may fall short of the relative height |q_z| and still count as noise
        (planar distance 0) [m]. Default :data:`~rangedock.planar.DEFAULT_HEIGHT_TOLERANCE`,
        0.3 m (3 sigma of the 0.1 m UWB noise). A range shorter by more is impossible geometry:
        it is rejected (counted like any rejection, ``last.reason`` = "impossible geometry:
        ..."), never read as docked.
    range_timeout : float, optional
        Sets the navigator's ``range_timeout`` [s] (see :class:`DockingNavigator`); None
        (default) keeps the navigator's own.

    Notes
    -----
    The navigator's physics gate (``DockingNavigator(gate=...)``) judges the planar distances
    it is given, but its sensor floor applies here to the 3D range: a range at or below the
    floor is rejected (reason "at or below the sensor's floor"), while a planar distance of 0
    (the vehicle above the landmark, within the height tolerance) is a distance.

    Examples
    --------
    >>> loop = PlanarDockingLoop(DockingNavigator(params))          # doctest: +SKIP
    >>> v = loop.start(range_m, relative_height_m)                  # doctest: +SKIP
    >>> v = loop.step(range_m, displacement_xyz_m, relative_height_m)  # doctest: +SKIP
    """

    def __init__(
        self,
        navigator: DockingNavigator,
        *,
        height_tolerance: float = DEFAULT_HEIGHT_TOLERANCE,
        range_timeout: float | None = None,
    ) -> None:
        if not isinstance(navigator, DockingNavigator):
            raise ParameterError(f"navigator must be a DockingNavigator, got {type(navigator).__name__}")
        if navigator.params.dimension != 2:
            raise ParameterError(
                f"the planar loop needs a 2D navigator (planar excitation), got m = {navigator.params.dimension}"
            )
        self.navigator = navigator
        navigator._reduced = True  # the gate's floor applies to the 3D range, in _planar
        self.height_tolerance = check.real(height_tolerance, "height_tolerance [m]", minimum=0.0)
        if range_timeout is not None:
            navigator.range_timeout = range_timeout

    def start(self, range_: float | None, relative_height: float) -> NDArray[np.float64]:
        """First command, shape (3,) [m/s] (vertical component 0). ``range_=None``: no reading yet."""
        return self._lift(self.navigator.start(self._planar(range_, relative_height)))

    def step(self, range_: float | None, displacement: ArrayLike, relative_height: float) -> NDArray[np.float64]:
        """One period: 3D range [m] (None: no new range this period), displacement (x, y) or
        (x, y, z) [m], relative height [m].

        Returns the next velocity command, shape (3,) [m/s], vertical component 0.
        """
        phi = np.asarray(displacement)
        if phi.ndim != 1 or phi.shape[0] not in (2, 3):
            raise MeasurementError(f"displacement must have shape (2,) or (3,) [m], got {phi.shape}")
        return self._lift(self.navigator.step(self._planar(range_, relative_height), phi[:2]))

    def _planar(self, range_: float | None, relative_height: float) -> float | RejectedRange | None:
        if range_ is None:
            return None
        try:
            r, h = _real(range_), _real(relative_height)
        except (TypeError, ValueError):
            raise MeasurementError(
                f"range and relative height must be real numbers, got {range_!r}, {relative_height!r}"
            ) from None
        gate = self.navigator.gate
        if gate is not None and r <= gate.floor:
            return _floor_rejection(r, gate.floor)
        return planar_reading(r, h, self.height_tolerance)

    @staticmethod
    def _lift(u: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([u[0], u[1], 0.0])


def planar_reading(range_: float, relative_height: float, tolerance: float) -> float | RejectedRange:
    """The planar distance the navigator is given for a 3D range and the relative height
    (Section VI), or why the reading is refused.

    A non-finite height (the height link dropped) or a non-finite or negative range gives nan,
    which the navigator rejects as an invalid distance; a range shorter than |q_z| by more
    than ``tolerance`` [m] is impossible geometry (a :class:`RejectedRange` saying so); a
    smaller shortfall is noise and gives 0. Used by :class:`PlanarDockingLoop` and by the
    simulator's planar scenarios, so both refuse the same readings for the same reason.
    """
    r, h = float(range_), float(relative_height)
    if not math.isfinite(h) or not math.isfinite(r) or r < 0.0:
        return math.nan
    if abs(h) - r > tolerance:
        return RejectedRange(
            f"impossible geometry: range {r:.6g} m is shorter than the relative height "
            f"|q_z| = {abs(h):.6g} m by more than height_tolerance = {tolerance:g} m"
        )
    return planar_distance(r, h, tolerance=tolerance)


def _floor_rejection(r: float, floor: float) -> RejectedRange:
    return RejectedRange(f"invalid distance {r!r}: at or below the sensor's floor ({floor:g} m)", "floor")


def _real(value: object) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(value)
    return float(value)  # type: ignore[arg-type]
