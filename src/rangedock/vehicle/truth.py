"""The simulator's truth on a link: where the vehicle really is, for scoring and the simulated range only.

ArduPilot SITL sends SIM_STATE, PX4's SIH HIL_STATE_QUATERNION (when asked for): a global position
(latitude, longitude, altitude) and a NED velocity. :class:`SimTruth` keeps the latest and puts it
in the EKF's local NED frame about the EKF origin (GPS_GLOBAL_ORIGIN); the on-board loop never
steers by it. A real vehicle has none: every member then says None.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .frames import ned_from_global

if TYPE_CHECKING:
    from .contract import MessageLink

__all__ = ["SimTruth"]


class SimTruth:
    """The simulator's latest true state, and the altitude it is put in the local frame about.

    Attributes
    ----------
    latest : (lat_e7, lon_e7, alt_m, velocity NED [m/s]) or None
        The latest true state received.
    origin_altitude : float or None
        The altitude [m] the truth is put in the local frame about when it is not the EKF
        origin's (None: the origin's); set by :meth:`anchor_height`.
    """

    def __init__(self) -> None:
        self.latest: tuple[float, float, float, NDArray[np.float64]] | None = None
        self.origin_altitude: float | None = None

    def set(self, lat_e7: float, lon_e7: float, alt_m: float, velocity_ned: NDArray[np.float64]) -> None:
        self.latest = (float(lat_e7), float(lon_e7), float(alt_m), velocity_ned)

    def position(self) -> tuple[float, float, float] | None:
        """The latest true (lat_e7, lon_e7, alt_m), or None."""
        return None if self.latest is None else self.latest[:3]

    def state(self, origin: tuple[float, float, float] | None,
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The latest true position and velocity in the local NED frame about ``origin`` (its
        altitude replaced by :attr:`origin_altitude` when set) [m, m/s], or None (no truth, no origin)."""
        if self.latest is None or origin is None:
            return None
        lat, lon, alt, vel = self.latest
        about = origin if self.origin_altitude is None else (*origin[:2], self.origin_altitude)
        return ned_from_global(lat, lon, alt, about), vel

    def anchor_height(self, link: MessageLink, ekf_height: Callable[[], tuple[float, float] | None],
                      seconds: float = 1.0, *, timeout: float = 10.0) -> float | None:
        """Put the truth at the EKF's height: over ``seconds`` of the vehicle's time (on the
        ground, before take-off), the truth's local z is made to equal the EKF's on average
        (``ekf_height()``: the time and local z of the EKF's latest position, or None) by moving
        the altitude it is taken about (:attr:`origin_altitude`); returns the shift [m] from the
        EKF origin's altitude, or None without truth (a real vehicle: after ``seconds`` of
        vehicle time). ``timeout`` [s of wall time] bounds the wait if the vehicle's clock
        stalls; a lost heartbeat raises :class:`~rangedock.errors.LinkError`.

        Why: the EKF's local z is zero where its height reference reads zero (PX4 with the baro as
        reference: the take-off point), but the altitude of its origin (GPS_GLOBAL_ORIGIN) comes
        from one GPS sample, whose noise (half a metre in SIH) would otherwise offset the truth's
        heights (the simulated range's geometry and the scoring) from the vehicle's own for the
        whole flight. A landmark given in the local frame is then where the vehicle's own height
        estimate puts it relative to the take-off point, as it would be on a real vehicle.
        """
        origin = link.origin
        if origin is None:
            return None
        self.origin_altitude = None
        sums: list[float] = []
        link.pump(0.0)
        t0 = link.vehicle_time
        deadline = time.monotonic() + timeout
        last = math.nan
        # ``seconds`` of vehicle time (a real vehicle, with no truth, is done after it, with
        # None); ``timeout`` of wall time bounds the wait should the vehicle clock stall
        while time.monotonic() < deadline:
            link.check_heartbeat()
            link.pump(0.02)
            now = link.vehicle_time
            if not math.isfinite(t0):
                t0 = now
            elif math.isfinite(now) and now - t0 >= seconds:
                break
            truth = self.state(origin)
            ekf = ekf_height()
            if truth is None or ekf is None or ekf[0] == last:
                continue
            last = ekf[0]
            sums.append(ekf[1] - float(truth[0][2]))
        if not sums:
            return None
        # truth z = -(alt - origin alt): raising the origin altitude by dz raises truth z by dz
        shift = float(np.mean(sums))
        self.origin_altitude = origin[2] + shift
        return shift
