"""The on-board loop of Section VI: a 2D navigator on a vehicle that flies and ranges in 3D.

The quadcopter holds its height with its own altitude controller; the landmark transmits its
height p*_z, so the relative height q_z = p_z - p*_z is known. Each control period the UWB range
r_k is reduced to the planar distance d_k = sqrt(r_k^2 - q_z^2) and the odometry (optical flow
fused with the altimeter and IMU) to its horizontal part, and the 2D navigator's command is
flown horizontally with zero vertical velocity.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validate as check
from .errors import MeasurementError, ParameterError
from .navigator import DockingNavigator, RejectedRange
from .planar import DEFAULT_HEIGHT_TOLERANCE, planar_distance

if TYPE_CHECKING:
    from .excitation import Excitation

#: The largest widening of the gate's range noise for a planar distance (r / d at d = r / 10).
MAX_NOISE_GAIN = 10.0

__all__ = ["PlanarDockingLoop", "SpatialDockingLoop", "AltitudeBand", "SpeedTracker", "planar_reading",
           "steering_time"]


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
        navigator.reduced = True  # the gate's floor applies to the 3D range, in _planar
        self.height_tolerance = check.real(height_tolerance, "height_tolerance [m]", minimum=0.0)
        if range_timeout is not None:
            navigator.range_timeout = range_timeout

    def start(self, range_: float | None, relative_height: float, *, altitude: float = math.nan) -> NDArray[np.float64]:
        """First command, shape (3,) [m/s] (vertical component 0). ``range_=None``: no reading yet.
        (``altitude`` is for the 3D loop's band; unused here.)"""
        distance, gain = self._planar(range_, relative_height)
        return self._lift(self.navigator.start(distance, noise_gain=gain))

    def step(self, range_: float | None, displacement: ArrayLike, relative_height: float, *,
             altitude: float = math.nan) -> NDArray[np.float64]:
        """One period: 3D range [m] (None: no new range this period), displacement (x, y) or
        (x, y, z) [m], relative height [m].

        Returns the next velocity command, shape (3,) [m/s], vertical component 0.
        """
        phi = np.asarray(displacement)
        if phi.ndim != 1 or phi.shape[0] not in (2, 3):
            raise MeasurementError(f"displacement must have shape (2,) or (3,) [m], got {phi.shape}")
        distance, gain = self._planar(range_, relative_height)
        return self._lift(self.navigator.step(distance, phi[:2], noise_gain=gain))

    def _planar(self, range_: float | None, relative_height: float) -> tuple[float | RejectedRange | None, float]:
        """The planar distance for the navigator and its noise gain dd/dr."""
        if range_ is None:
            return None, 1.0
        try:
            r, h = _real(range_), _real(relative_height)
        except (TypeError, ValueError):
            raise MeasurementError(
                f"range and relative height must be real numbers, got {range_!r}, {relative_height!r}"
            ) from None
        gate = self.navigator.gate
        if gate is not None and r <= gate.floor:
            return _floor_rejection(r, gate.floor), 1.0
        d = planar_reading(r, h, self.height_tolerance)
        if isinstance(d, float) and math.isfinite(d):
            # the planar distance carries the range's noise times dd/dr = r / d: the gate widens by it
            # (capped: right above the landmark d -> 0, inside any terminal distance)
            return d, max(1.0, min(r / d, MAX_NOISE_GAIN)) if d > 0.0 else MAX_NOISE_GAIN
        return d, 1.0

    @staticmethod
    def _lift(u: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([u[0], u[1], 0.0])


class AltitudeBand:
    """The heights [m, up] a 3D flight may use, and the clip that keeps the command inside them.

    The journal's spatial excitation moves the vehicle up and down as much as sideways. Near an
    edge of the band the vertical part of the command is limited to the speed that would reach
    the edge in ``time`` seconds (so the vehicle slows to zero at the edge instead of crossing
    it); outside the band it is turned back towards it (the horizontal part shortened if need
    be). Inside the band the horizontal part is left alone; ||u|| <= U always holds. The navigator sees the measured
    displacement, so the estimate is unaffected; only the excitation's vertical share is lost
    while the vehicle rides an edge.

    Parameters
    ----------
    floor, ceiling : float
        Lowest and highest height above the take-off point's ground [m], floor < ceiling; -inf
        or inf leaves that side open (a floor only, or a ceiling only).
    time : float
        The braking time constant [s] (default 1).
    """

    def __init__(self, floor: float, ceiling: float, *, time: float = 1.0) -> None:
        self.floor = -math.inf if floor == -math.inf else check.real(floor, "altitude band floor [m]")
        self.ceiling = math.inf if ceiling == math.inf else check.real(ceiling, "altitude band ceiling [m]")
        if not self.floor < self.ceiling:
            raise ParameterError(f"the altitude band's floor must be below its ceiling, got {floor:g} and {ceiling:g}")
        self.time = check.real(time, "altitude band time [s]", minimum=0.0, strict=True)

    def clip(self, u_ned: NDArray[np.float64], altitude: float, max_speed: float) -> NDArray[np.float64]:
        """``u_ned`` (NED velocity [m/s]) with its down component limited at ``altitude`` [m, up]."""
        if not math.isfinite(altitude):
            return u_ned
        lo = -(self.ceiling - altitude) / self.time  # the fastest climb (negative down)
        hi = (altitude - self.floor) / self.time    # the fastest descent
        down = min(max(float(u_ned[2]), lo), hi)
        down = min(max(down, -max_speed), max_speed)
        if down == u_ned[2]:
            return u_ned
        out = u_ned.copy()
        out[2] = down
        horizontal = math.hypot(out[0], out[1])
        room = math.sqrt(max(max_speed * max_speed - down * down, 0.0))
        if horizontal > room:  # turned back outside the band: the climb first, ||u|| <= U still
            out[:2] *= room / horizontal
        return out

    def __repr__(self) -> str:
        return f"AltitudeBand({self.floor:g}, {self.ceiling:g}, time={self.time:g})"


class SpatialDockingLoop:
    """The journal's 3D scheme on a vehicle: a 3D navigator fed the 3D range and the 3D
    displacement (NED), its command flown in all three axes, kept inside an altitude band.

    The landmark's height is unknown, as its horizontal position: no relative height is used.

    Parameters
    ----------
    navigator : DockingNavigator
        A navigator whose params are spatial (m = 3).
    band : AltitudeBand or None
        Heights the command may not leave (None: no limit).
    range_timeout : float, optional
        As :class:`PlanarDockingLoop`.
    """

    def __init__(self, navigator: DockingNavigator, *, band: AltitudeBand | None = None,
                 range_timeout: float | None = None) -> None:
        if not isinstance(navigator, DockingNavigator):
            raise ParameterError(f"navigator must be a DockingNavigator, got {type(navigator).__name__}")
        if navigator.params.dimension != 3:
            raise ParameterError(f"the spatial loop needs a 3D navigator (spatial excitation), got m = "
                                 f"{navigator.params.dimension}")
        if band is not None and not isinstance(band, AltitudeBand):
            raise ParameterError(f"band must be an AltitudeBand or None, got {type(band).__name__}")
        self.navigator = navigator
        self.band = band
        self.height_tolerance = DEFAULT_HEIGHT_TOLERANCE  # (unused in 3D; the flight log reads it)
        if range_timeout is not None:
            navigator.range_timeout = range_timeout

    def start(self, range_: float | None, relative_height: float = math.nan, *,
              altitude: float = math.nan) -> NDArray[np.float64]:
        """First command, NED [m/s]; ``altitude`` [m, up] for the band."""
        return self._band(self.navigator.start(range_), altitude)

    def step(self, range_: float | None, displacement: ArrayLike, relative_height: float = math.nan, *,
             altitude: float = math.nan) -> NDArray[np.float64]:
        """One period: 3D range [m] (None: none), 3D displacement NED [m], the altitude [m, up]."""
        phi = np.asarray(displacement, dtype=float)
        if phi.shape != (3,):
            raise MeasurementError(f"displacement must have shape (3,) [m] in 3D, got {phi.shape}")
        return self._band(self.navigator.step(range_, phi), altitude)

    def _band(self, u: NDArray[np.float64], altitude: float) -> NDArray[np.float64]:
        if self.band is None:
            return u
        return self.band.clip(u, altitude, self.navigator.params.max_speed)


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


def steering_time(excitation: Excitation, period: float) -> float | None:
    """The speed tracker's steering time for a navigator's excitation: tau = 2 / omega, omega
    the fastest turn of the signal's horizontal part (its first two components) [rad/s]; None
    when that part never turns (a one-axis signal).

    The planar excitation turns 2 pi / 2K a period (omega = 1.75 rad/s at 2K = 36 and T = 0.1 s:
    tau = 1.15 s); the spatial one's horizontal part three times as fast per sample, over a
    cycle of 96 (1.96 rad/s, tau = 1.02 s). Half the turn rate: a path error is steered out within
    the excitation's swing, and slowly beside a multicopter's velocity loop (a few tenths of a
    second), so the steering does not ring against its lag. On SITL tau = 1 / omega steered too
    hard for GPS-less ArduCopter (docs/flight.md).
    """
    period = check.real(period, "period [s]", minimum=0.0, strict=True)
    h = np.asarray(excitation.samples, dtype=float)[:, :2]
    if h.shape[1] < 2:
        return None
    nxt = np.roll(h, -1, axis=0)
    norms = np.linalg.norm(h, axis=1) * np.linalg.norm(nxt, axis=1)
    ok = norms > 1e-12
    if not np.any(ok):
        return None
    cross = h[ok, 0] * nxt[ok, 1] - h[ok, 1] * nxt[ok, 0]
    turn = float(np.max(np.abs(np.arctan2(cross, np.einsum("ij,ij->i", h[ok], nxt[ok])))))
    return 2.0 * period / turn if turn > 1e-12 else None


def _floor_rejection(r: float, floor: float) -> RejectedRange:
    return RejectedRange(f"invalid distance {r!r}: at or below the sensor's floor ({floor:g} m)", "floor")


def _real(value: object) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(value)
    return float(value)  # type: ignore[arg-type]


class SpeedTracker:
    """An outer correction on the setpoint, so that the vehicle flies the commanded speed.

    A multicopter's velocity loop answers its setpoint after a dead time and with a first-order
    lag (some tenths of a second each on ArduCopter SITL), and drag slows it; the excitation swings the command's
    direction over its cycle of 2K periods, so the vehicle, rounding the swings off, flies short
    of the commanded speed (on SITL 83-92 % of U on ArduCopter, 68 % on PX4 with three times
    the drag). The tracker measures the vehicle's speed gain on line, over the last full cycle
    of the excitation (``window`` periods, the measured path over the setpoint's path, each
    period over the vehicle time it really lasted),

        G = sum |phi_j| / sum |c_{j-1}| dt_j,

    and sends c_k = s_k u_k with s_k = 1 / G, clipped to [1 / boost, boost]: the navigator's
    command scaled so that the measured path over a cycle is the commanded one. A whole cycle,
    because the speed a lagging vehicle loses depends on where in the swing it is; over one
    cycle it is the vehicle's attenuation of the excitation. Nothing is tuned: a vehicle that
    flies its setpoints has G = 1 and gets u unchanged. The bound: at s = 1 / G the measured
    speed is the navigator's commanded speed, at most U; when the vehicle's gain changes faster
    than a cycle (the swing narrows as the estimate converges) and the last cycle was measured
    above U, s is cut by U / that speed (relative to 1 / G, so cuts do not compound); once the
    flight's mean measured speed (its path over its time) is above U, the vehicle may fly no
    faster than brings it back to U by a deadline one window later (zero, a hover, if it must);
    and ||c_k|| <= boost U. The clip bounds the correction, not the bound: a vehicle flying more
    than ``boost`` times its setpoint gets s = U / (G u_mean) below 1 / boost (u_mean: the
    window's mean command), while a gain mismeasured on a small setpoint (the odometry's noise
    as large as the motion) cannot shrink s below 1 / boost. In 3D, ``fly`` runs one tracker for
    the horizontal and one for the vertical part: U bounds each part's mean measured speed.

    The scale acts on the whole command, not on each period's error vector: a per-period
    correction (the previous period's shortfall u_{k-1} - phi_k / T added to the setpoint, as
    this class did first) is driven by the vehicle's lag, which the excitation's turn makes
    point where the command no longer points, and by the sample-timing jitter of the period
    (a period whose sample comes a message interval early or late reads as much slow or fast:
    most of SITL's periods on a loaded machine), and it lengthened
    the docking on SITL (docs/flight.md). The navigator and its guarantees are untouched: (7)
    still gives u_k with ||u_k|| <= U, and the estimator still sees the measured displacement
    phi_k. A zero command (waiting, docked, FAULT: the hold) is sent as zero. The start from a
    hover, whose acceleration is not a lag of the swing, teaches nothing: the gain is measured
    from the period after the first in which the vehicle moved half its setpoint (or after one
    window, for a vehicle too slow ever to), and s = 1 until half a window (the excitation's
    half-cycle K) has been measured; from then on over the last window, at most a whole one.

    Steering (``steering_time`` tau, off by default; :func:`~rangedock.vehicle.fly.fly` turns it
    on with tau from the excitation, :func:`steering_time`): the scale sets the speed, the
    steering the direction. The tracker keeps the path error e, the scaled setpoints' path less
    the measured one (e += s u_{k-1} dt_k - phi_k, on the periods' true lengths, so a sample's
    jitter does not enter it; |e| <= U tau), and turns the scaled setpoint towards it,
    c_k = |s u_k| (s u_k + e / tau) / |s u_k + e / tau|: a vector offset of the vehicle's
    response (PX4 SIH's EKF2 velocity off the position it reports by decimetres per second, a
    crosswind the velocity loop leaves) is steered out within tau, which a speed scale cannot do,
    and the magnitude, hence the U bound above, stays the scale's. The reference is the scaled
    setpoint, not u: a vehicle the scale speeds up along the homing direction is not pulled back
    to u's slower path. A zero command resets e (a hold is a hold, and what follows starts
    afresh). Only for commands of two or more components: a direction of one is a sign.
    Limits, as flown: the magnitude kept, the along-track part of e (which the turn itself
    makes) is never taken out and fills e to its cap, after which a steady cross-track offset is
    held only in part; with |e / tau| near U and e pointing back, the setpoint can turn by more
    than 90 degrees from u (some setpoints of a 3D SITL test flight did); and a period whose
    displacement is not finite is not counted, so the next one's, which covers both, leaves one
    period's path in e. Counting only the direction error was flown and lost on GPS-less
    ArduCopter (docs/flight.md).

    Parameters
    ----------
    period : float
        The control period T [s], the navigator's.
    max_speed : float
        The navigator's speed bound U [m/s]: the flight's mean measured speed is brought back
        under it by a deadline a window after it went above.
    window : int
        Periods over which the speed gain is measured: the excitation's cycle 2K (the
        ``Excitation.period`` of the navigator's params; default 36, the planar excitation's).
    boost : float
        Bound of the scale and of the setpoint, ||c|| <= boost U (default 2).
    steering_time : float or None
        tau [s] of the steering (None: no steering, the default).
    """

    def __init__(self, period: float, max_speed: float, *, window: int = 36, boost: float = 2.0,
                 steering_time: float | None = None) -> None:
        self.period = check.real(period, "period [s]", minimum=0.0, strict=True)
        self.max_speed = check.real(max_speed, "max_speed [m/s]", minimum=0.0, strict=True)
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ParameterError(f"speed tracking window must be a whole number of periods >= 1, got {window!r}")
        self.window = int(window)
        self.boost = check.real(boost, "speed tracking boost", minimum=1.0)
        self.steering_time = (None if steering_time is None else
                              check.real(steering_time, "speed tracking steering_time [s]", minimum=0.0, strict=True))
        self.reset()

    def reset(self) -> None:
        self._last: NDArray[np.float64] | None = None
        self._sent: NDArray[np.float64] | None = None
        self._rows: deque[tuple[float, float, float, float]] = deque()  # (|phi|, |c| dt, dt, |u| dt)
        self._sums = [0.0, 0.0, 0.0, 0.0]
        self._seen = 0
        self._moving = False
        self._ready = max(1, self.window // 2)
        self._deadline: float | None = None  # [s] of measured time: the mean back under U by then
        self.scale = 1.0
        self.measured_path = 0.0  # [m] and [s] over the commanded periods
        self.measured_time = 0.0
        self.commanded_speed_sum = 0.0
        self.periods = 0
        self._base: NDArray[np.float64] | None = None  # the scaled setpoint s u of the period under way
        #: the steering's path error e, the scaled setpoints' path less the measured one [m]
        #: (None: not steering, or nothing measured since the last hold)
        self.path_error: NDArray[np.float64] | None = None

    @property
    def gain(self) -> float:
        """The vehicle's measured speed gain G over the window (nan until half a window is measured)."""
        if len(self._rows) < self._ready or not self._sums[1] > 0.0:
            return math.nan
        return self._sums[0] / self._sums[1]

    def setpoint(self, u: NDArray[np.float64], displacement: ArrayLike | None,
                 elapsed: float | None = None) -> NDArray[np.float64]:
        """The setpoint for command ``u`` [m/s], given the displacement [m] measured over the
        period that just ended (None: not known, as at the first tick) and the vehicle time it
        lasted [s] (None: T)."""
        u = np.asarray(u, dtype=float)
        last, self._last = self._last, u.copy()
        sent = self._sent
        self._sent = u.copy()
        if displacement is None or last is None or sent is None:
            self._base = None  # sent as it is: no scaled setpoint to measure the period against
            return u
        phi = np.asarray(displacement, dtype=float)
        dt = self.period if elapsed is None else float(elapsed)
        if phi.shape != u.shape or not np.all(np.isfinite(phi)) or not (math.isfinite(dt) and dt > 0.0):
            return self._scaled(u)
        asked = float(np.sqrt(last @ last))
        self._steer(phi, dt)
        if asked > 0.0:  # a period we commanded: it counts, and it teaches the gain
            moved = float(np.sqrt(phi @ phi))
            self.measured_path += moved
            self.measured_time += dt
            self.commanded_speed_sum += asked
            self.periods += 1
            self._seen += 1
            setpoint = float(np.sqrt(sent @ sent))
            if not self._moving:  # the start from a hover left out
                self._moving = self._seen >= self.window or moved >= 0.5 * setpoint * dt
            elif setpoint > 0.0:  # a period sent as zero (the budget's pause) teaches no gain
                self._push(moved, setpoint * dt, dt, asked * dt)
            if len(self._rows) >= self._ready:
                self._update_scale()
        return self._scaled(u)

    def _steer(self, phi: NDArray[np.float64], dt: float) -> None:
        """The path error after a period that lasted ``dt`` and measured ``phi``."""
        tau, base = self.steering_time, self._base
        if tau is None or base is None or base.shape != phi.shape or base.shape[0] < 2:
            return
        e = base * dt - phi if self.path_error is None else self.path_error + base * dt - phi
        cap = self.max_speed * tau  # the correction e / tau is at most U
        norm = float(np.sqrt(e @ e))
        self.path_error = e * (cap / norm) if norm > cap else e

    def _push(self, moved: float, asked: float, dt: float, commanded: float) -> None:
        self._rows.append((moved, asked, dt, commanded))
        if len(self._rows) > self.window:
            self._rows.popleft()
        # summed afresh (a window is a few dozen rows): a running sum's rounding residue, once the
        # rows it added are gone, is a gain from nothing
        self._sums = [math.fsum(col) for col in zip(*self._rows, strict=True)]

    def _update_scale(self) -> None:
        moved, asked, time_, commanded = self._sums
        if not (moved > 0.0 and asked > 0.0 and time_ > 0.0 and commanded > 0.0):
            return
        U = self.max_speed
        inverse = asked / moved  # 1 / G
        # the correction 1 / G is clipped to [1 / boost, boost] (a gain measured on a small setpoint
        # is mostly the odometry's noise: unclipped, 1 / G shrinks the setpoint, which shrinks it
        # further); the U bound is not a correction and has no floor: the scale at which the
        # window's mean command, at the window's gain, measures U (a vehicle flying 2.5 times its
        # setpoint gets 1 / 2.5)
        bound = inverse * U / (commanded / time_)
        scale = min(max(inverse, 1.0 / self.boost), self.boost, bound)
        # a window measured above U scales the next one down by as much (its gain changed within
        # it); and the flight's budget: once the mean measured speed of the flight (path over
        # time) is above U, the vehicle may fly at most the speed that brings it back to U a
        # window later (a vehicle whose speed swings from cycle to cycle, as PX4 SIH's does,
        # overshoots in some, and 1 / G of the last window is then, on average, too much for
        # the next); at a budget of zero the setpoint is zero until the mean is back at U
        factor = min(1.0, U / (moved / time_))
        t, path = self.measured_time, self.measured_path
        if path <= U * t:
            self._deadline = None  # the mean is at most U: no budget to keep (it would allow >= U)
        else:  # back to U by a fixed deadline a window ahead (a receding one is only approached)
            if self._deadline is None or t >= self._deadline:
                self._deadline = t + self.window * self.period
            budget = (U * self._deadline - path) / max(self._deadline - t, self.period)
            factor = min(factor, max(budget, 0.0) / U)
        self.scale = scale * factor

    def _scaled(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        if not float(u @ u) > 0.0:
            self._sent = u.copy()
            self._base = self.path_error = None  # a hold is a hold; what follows starts afresh
            return u  # the hold stays a hold
        c = self.scale * u
        self._base = c.copy()
        e = self.path_error
        if e is not None and self.steering_time is not None:
            turned = c + e / self.steering_time
            n, n_turned = float(np.sqrt(c @ c)), float(np.sqrt(turned @ turned))
            if n_turned > 0.0:  # (c and e / tau opposite and equal: no direction to keep but c's)
                c = turned * (n / n_turned)
        limit = self.boost * self.max_speed
        norm = float(np.sqrt(c @ c))
        if norm > limit:
            c = c * (limit / norm)
        self._sent = c.copy()
        return c

    @property
    def mean_measured_speed(self) -> float:
        """Mean measured speed over the commanded periods, their path over their time [m/s] (nan
        before any)."""
        return self.measured_path / self.measured_time if self.measured_time > 0.0 else math.nan
