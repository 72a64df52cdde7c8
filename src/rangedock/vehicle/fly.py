"""The flight loop: Algorithm 1 on board a real flight stack, with its failsafes and its log.

:func:`fly` takes an open :class:`~rangedock.vehicle.link.VehicleLink` with its
:class:`~rangedock.vehicle.autopilot.Autopilot`, a range source and the docking parameters,
takes off (unless told the vehicle is already flying in the commanding mode), and then, once per
control period T on the vehicle's clock:

1. waits for the vehicle's odometry sample at the tick (its EKF local position);
2. stops at once, without another command, if the autopilot says we may no longer command
   (the pilot switched mode: LOITER, LAND...; we never switch back);
3. reads the range source, differences the odometry into the period's displacement, and steps
   the :class:`~rangedock.onboard.PlanarDockingLoop` (the range reduced to the plane by the
   relative height, Section VI);
4. if the vehicle's own position estimate is outside the geofence radius around its start,
   commands zero (hover) and stops;
5. sends the velocity command (horizontal, zero vertical: the autopilot holds the height) and
   writes one log row, flushed.

It ends at DOCKED (hover), at FAULT (the navigator's range timeout or too many rejections:
zero velocity, hover), at the time limit (hover), on Ctrl-C (zero velocity, then a clean end),
or when the heartbeat is lost (no more commands: ArduPilot's GUID_TIMEOUT brings the vehicle to
a hover). Corrupted bytes on the link are dropped by the parser and counted.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from .._outputs import open_stream
from ..errors import LinkError, ParameterError
from ..navigator import DockingNavigator, NavigatorStatus
from ..onboard import PlanarDockingLoop, planar_reading
from ..params import DockingParams
from .autopilot import Autopilot
from .link import ControlClock, HeartbeatLost, Odometer, Sample, VehicleLink
from .sources import RangeReading, RangeSource

__all__ = ["fly", "FlightResult", "FlightLog", "STOP_REASONS", "LOG_COLUMNS"]

#: Why a flight ended, as ``FlightResult.stop_reason`` says it.
STOP_REASONS = ("docked", "fault", "geofence", "mode change", "heartbeat lost", "time limit", "interrupted")

#: Columns of the flight log, in order (the first ones are the native log layout of
#: docs/log-format.md: ``range_m`` is the planar distance the navigator got).
LOG_COLUMNS = (
    "t_s", "range_m", "dx_m", "dy_m",
    "true_x_m", "true_y_m", "true_z_m", "landmark_x_m", "landmark_y_m", "landmark_z_m",
    "range_3d_m", "relative_height_m", "ekf_north_m", "ekf_east_m", "ekf_down_m",
    "cmd_north_mps", "cmd_east_mps", "qhat_x_m", "qhat_y_m", "true_planar_distance_m",
    "status", "accepted", "vehicle_time_s",
)
_STATUS_CODE = {NavigatorStatus.WAITING: 0, NavigatorStatus.RUNNING: 1, NavigatorStatus.DOCKED: 2,
                NavigatorStatus.FAULT: 3}


class FlightLog:
    """The flight log, one row per control period, flushed as it is written (a kill leaves a
    readable log up to the last period). Truth columns are nan on a real vehicle."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: IO[str] | None = open_stream(self.path, "--log")  # a link's target, a FIFO written through
        self._file.write("# rangedock range log v1 (docs/log-format.md); flight log of rangedock fly "
                         "(docs/flight.md): range_m is the planar distance\n")
        self._file.write(",".join(LOG_COLUMNS) + "\n")
        self._file.flush()
        self.rows = 0

    def write(self, values: dict[str, float]) -> None:
        if self._file is None:
            return
        self._file.write(",".join(_fmt(values.get(c, math.nan)) for c in LOG_COLUMNS) + "\n")
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _fmt(x: float) -> str:
    x = float(x)
    return "" if not math.isfinite(x) else f"{x:.10g}"


@dataclass
class FlightResult:
    """What a flight did (``rangedock fly --json`` writes :meth:`to_dict`)."""

    docked: bool
    status: str
    stop_reason: str
    docking_time_s: float | None
    initial_distance_m: float | None
    final_distance_m: float | None
    final_planar_distance_m: float | None
    path_length_m: float
    ekf_path_length_m: float
    rejections: int
    vehicle_time_s: float
    wall_time_s: float
    commands_sent: int
    periods: int
    missed_periods: int
    max_command_mps: float
    max_speed_mps: float
    max_fence_distance_m: float
    geofence_m: float | None
    fault_reason: str
    bad_bytes: int
    bad_messages: int
    link_ms_per_period: float
    navigator_ms_per_period: float
    mode: str
    message: str = ""
    log: str | None = None
    estimate: list[float] = field(default_factory=list)
    start_true_position_m: list[float] | None = None
    true_distance_series: list[tuple[float, float]] = field(default_factory=list, repr=False)

    def to_dict(self, *, series: bool = False) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k != "true_distance_series"}
        if series:
            out["true_distance_series"] = self.true_distance_series
        return out

    @property
    def exit_code(self) -> int:
        """0 docked, 130 interrupted (Ctrl-C), 1 any other end."""
        return 0 if self.docked else (130 if self.stop_reason == "interrupted" else 1)


def fly(
    link: VehicleLink,
    autopilot: Autopilot | None,
    params: DockingParams,
    source: RangeSource,
    *,
    takeoff: float | None = 5.0,
    origin: tuple[float, float, float] | None = None,
    geofence: float | None = None,
    max_time: float = 300.0,
    range_timeout: float | None = None,
    initial_estimate: ArrayLike | None = None,
    estimator: Any = None,
    stream_rate: float = 50.0,
    land: bool = False,
    log: str | Path | None = None,
    progress: Callable[[float, float, str], None] | None = None,
    stop: Callable[[int, Sample], bool] | None = None,
) -> FlightResult:
    """Fly one docking; see the module docstring.

    Parameters
    ----------
    link : VehicleLink
        The open link (a :class:`MavlinkLink` for the autopilot steps).
    autopilot : Autopilot or None
        The stack (:func:`rangedock.vehicle.autopilot.detect`); None: the vehicle is already
        airborne in a mode that obeys velocity commands, and no mode test is made.
    params : DockingParams
        Planar (m = 2) parameters: gains, period T, speed limit U, terminal distance.
    source : RangeSource
    takeoff : float or None
        Take-off height [m]; None skips the start sequence (already flying in the commanding mode).
    origin : (lat, lon, alt) or None
        EKF origin to send (no GPS).
    geofence : float or None
        Radius [m] around the start (the vehicle's own position estimate) that the vehicle may
        not leave: outside it, it hovers and the flight stops.
    max_time : float
        Vehicle seconds of docking after which the flight stops (hovering).
    range_timeout : float or None
        The navigator's range timeout [s] (None: its default, 5 s).
    initial_estimate, estimator
        As :class:`~rangedock.navigator.DockingNavigator`.
    stream_rate : float
        Rate of the odometry messages asked for [Hz of vehicle time]; at least 2/T.
    land : bool
        Land after docking.
    log : path, optional
        The flight log (CSV, native layout).
    progress : callable, optional
        ``progress(vehicle_time_s, distance_m, status_name)`` once a period (distance: the true
        planar distance where known, else the navigator's estimate).
    stop : callable, optional
        ``stop(k, sample) -> bool``, asked each period: True ends the flight as "interrupted"
        (what Ctrl-C does).
    """
    if not isinstance(params, DockingParams):
        raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
    if params.dimension != 2:
        raise ParameterError(f"the flight loop flies the planar navigator (m = 2), got m = {params.dimension}")
    if not isinstance(source, RangeSource):
        raise ParameterError(f"source must be a RangeSource, got {type(source).__name__}")
    if geofence is not None:
        geofence = check.real(geofence, "geofence radius [m]", minimum=0.0, strict=True)
    max_time = check.real(max_time, "max_time [s]", minimum=0.0, strict=True)
    T = params.period
    stream_rate = check.real(stream_rate, "stream rate [Hz]", minimum=0.0, strict=True)
    if stream_rate < 2.0 / T:
        raise ParameterError(f"stream rate {stream_rate:g} Hz is below two samples per period (2/T = {2 / T:g} Hz)")
    nav = DockingNavigator(params, initial_estimate, estimator=estimator)
    loop = PlanarDockingLoop(nav, range_timeout=range_timeout)
    wall0 = time.perf_counter()

    if autopilot is not None:
        autopilot.request_streams(stream_rate)
        if takeoff is not None:
            autopilot.prepare(origin=origin)
            autopilot.enter_command_mode()
            autopilot.arm()
            autopilot.takeoff(takeoff)
        elif not autopilot.commanding_allowed():
            raise LinkError(f"the vehicle is in {autopilot.mode_name()}, not in a mode that takes velocity commands")

    flight = _Flight(link, autopilot, loop, source, T, geofence, log)
    try:
        flight.run(max_time, progress, stop)
    finally:
        flight.close()
    if flight.stop_reason == "docked" and land and autopilot is not None:
        autopilot.land()
    return flight.result(wall0)


class _Flight:
    """The state of one flight's loop (kept apart from :func:`fly` for the failsafe paths)."""

    def __init__(self, link: VehicleLink, autopilot: Autopilot | None, loop: PlanarDockingLoop,
                 source: RangeSource, period: float, geofence: float | None, log: str | Path | None) -> None:
        self.link, self.autopilot, self.loop, self.source = link, autopilot, loop, source
        self.nav = loop.navigator
        self.T = period
        self.geofence = geofence
        self.log = FlightLog(log) if log is not None else None
        self.stop_reason = "time limit"
        self.message = ""
        self.commanding = True
        self.periods = 0
        self.missed = 0
        self.commands = 0
        self.max_cmd = 0.0
        self.max_fence = 0.0
        self.path = 0.0
        self.ekf_path = 0.0
        self.t_first = math.nan
        self.t_last = math.nan
        self.t_docked: float | None = None
        self.d_initial: float | None = None
        self.d_final: float | None = None
        self.d_final_planar: float | None = None
        self.series: list[tuple[float, float]] = []
        self.link_cpu = 0.0
        self.nav_cpu = 0.0
        self._last_true: NDArray[np.float64] | None = None
        self._start_true: NDArray[np.float64] | None = None
        self._u = np.zeros(3)

    # -- pieces ---------------------------------------------------------------------------
    def _allowed(self) -> bool:
        ap = self.autopilot
        if ap is None:
            return True
        # the heartbeat as of the sample: next_sample has just handled every message waiting
        # (pumping again here could bring a newer sample in, and the tick would command on a
        # stale one)
        return ap.commanding_allowed()

    def _send(self, u: NDArray[np.float64]) -> None:
        if not self.commanding:
            return
        c0 = time.process_time()
        self.link.send_velocity(u)
        self.link_cpu += time.process_time() - c0
        self.commands += 1
        self.max_cmd = max(self.max_cmd, float(np.hypot(u[0], u[1])))
        self._u = u

    def _hover(self) -> bool:
        """Hover, if we may still command: the autopilot's hold (ArduPilot: a zero-velocity
        command in GUIDED; a stack that leaves its commanding mode when setpoints stop switches
        to its hold mode), or a zero-velocity command without an autopilot. Returns whether it
        was sent."""
        if not self.commanding:
            return False
        if not self._allowed():
            # the pilot (or a failsafe) took over since the tick's check (a Ctrl-C can come at any
            # moment, say while waiting for a sample): a hold now would command in their mode, and
            # a stack whose hold is a mode switch (PX4) would take the vehicle back from them
            self.commanding = False
            return False
        try:
            if self.autopilot is None:
                self._send(np.zeros(3))
            else:
                sent = self.autopilot.hold()
                self.commands += 1 if sent is None else sent
                self._u = np.zeros(3)
        except LinkError:
            self.commanding = False
            return False
        return True

    def _record(self, s: Sample, reading: RangeReading, disp: NDArray[np.float64]) -> float:
        t = s.t - self.t_first
        self.t_last = s.t
        lm = reading.landmark
        truth = s.true_position
        d_true = math.nan
        d3 = math.nan
        if truth is not None:
            if self._start_true is None:
                self._start_true = truth.copy()
            if self._last_true is not None:
                self.path += float(np.hypot(*(truth[:2] - self._last_true[:2])))
            self._last_true = truth
            if lm is not None:
                d_true = float(np.hypot(*(truth[:2] - lm[:2])))
                d3 = float(np.linalg.norm(truth - lm))
                if self.d_initial is None:
                    self.d_initial = d3
                self.d_final, self.d_final_planar = d3, d_true
                self.series.append((round(t, 4), round(d_true, 4)))
        if self._last_pos is not None:
            step = float(np.hypot(*(s.position[:2] - self._last_pos[:2])))
            self.ekf_path += step
            if truth is None:
                self.path += step
        self._last_pos = s.position
        if self.log is not None:
            r = reading.range
            nan3 = (math.nan,) * 3
            tx, ty, tz = truth if truth is not None else nan3
            lx, ly, lz = lm if lm is not None else nan3
            q = self.nav.estimate
            self.log.write({
                "t_s": t, "range_m": self._planar(r, reading.relative_height),
                "dx_m": disp[0], "dy_m": disp[1],
                "true_x_m": tx, "true_y_m": ty, "true_z_m": tz, "landmark_x_m": lx, "landmark_y_m": ly,
                "landmark_z_m": lz, "range_3d_m": math.nan if r is None else r,
                "relative_height_m": reading.relative_height,
                "ekf_north_m": s.position[0], "ekf_east_m": s.position[1], "ekf_down_m": s.position[2],
                "cmd_north_mps": self._u[0], "cmd_east_mps": self._u[1], "qhat_x_m": q[0], "qhat_y_m": q[1],
                "true_planar_distance_m": d_true, "status": _STATUS_CODE[self.nav.status],
                "accepted": float(self.nav.last.accepted),
                "vehicle_time_s": s.t,
            })
        return d_true

    def _planar(self, r: float | None, h: float) -> float:
        """The planar distance the navigator got (nan: none, or refused geometry)."""
        if r is None:
            return math.nan
        d = planar_reading(r, h, self.loop.height_tolerance)
        return d if isinstance(d, float) else math.nan

    # -- the loop -------------------------------------------------------------------------
    def run(self, max_time: float, progress: Callable[[float, float, str], None] | None,
            stop: Callable[[int, Sample], bool] | None) -> None:
        link = self.link
        self._last_pos: NDArray[np.float64] | None = None
        odo = Odometer()
        try:
            c0 = time.process_time()
            s = link.next_sample(link.vehicle_time if math.isfinite(link.vehicle_time) else 0.0)
            self.link_cpu += time.process_time() - c0
            self.t_first = s.t
            clock = ControlClock(self.T, s.t)
            clock.advance(s.t)
            odo.update(s.position)
            start = s.position[:2].copy()
            if not self._allowed():
                self.commanding = False
                self.stop_reason = "mode change"
                self.message = f"the vehicle left the commanding mode ({self.autopilot.mode_name()})"  # type: ignore[union-attr]
                return
            reading = self.source.read(s, 0)
            if self.autopilot is not None:
                self.autopilot.record_range(reading.range, self.source.name)
            c0 = time.process_time()
            u = self.loop.start(reading.range, reading.relative_height)
            self.nav_cpu += time.process_time() - c0
            self._send(u)
            d = self._record(s, reading, np.zeros(3))
            self.periods = 1
            while True:
                c0 = time.process_time()
                s = link.next_sample(clock.next_time)
                self.missed += clock.advance(s.t)
                self.link_cpu += time.process_time() - c0
                disp = odo.update(s.position)
                if not self._allowed():
                    self.commanding = False
                    self.stop_reason = "mode change"
                    self.message = (f"the pilot (or a failsafe) switched to {self.autopilot.mode_name()}: "  # type: ignore[union-attr]
                                    "commanding stopped")
                    self._record(s, RangeReading(None, math.nan, None), disp)
                    return
                if stop is not None and stop(self.periods, s):
                    raise KeyboardInterrupt
                reading = self.source.read(s, self.periods)
                if self.autopilot is not None:
                    self.autopilot.record_range(reading.range, self.source.name)
                c0 = time.process_time()
                u = self.loop.step(reading.range, disp, reading.relative_height)
                self.nav_cpu += time.process_time() - c0
                fence = float(np.hypot(*(s.position[:2] - start)))
                self.max_fence = max(self.max_fence, fence)
                if self.geofence is not None and fence > self.geofence:
                    self._hover()
                    self.stop_reason = "geofence"
                    self.message = f"left the geofence: {fence:.2f} m from the start > {self.geofence:g} m; hovering"
                    self._record(s, reading, disp)
                    return
                self._send(u)
                self.periods += 1
                d = self._record(s, reading, disp)
                if progress is not None:
                    dist = d if math.isfinite(d) else float(np.linalg.norm(self.nav.estimate))
                    progress(s.t - self.t_first, dist, self.nav.status.name)
                status = self.nav.status
                if status is NavigatorStatus.DOCKED:
                    self.t_docked = s.t - self.t_first
                    self.stop_reason = "docked"
                    self._hover()
                    return
                if status is NavigatorStatus.FAULT:
                    self.stop_reason = "fault"
                    self.message = f"navigator FAULT ({self.nav.fault_reason}); hovering"
                    self._hover()
                    return
                if s.t - self.t_first >= max_time:
                    self.stop_reason = "time limit"
                    self.message = f"not docked after {max_time:g} s; hovering"
                    self._hover()
                    return
        except HeartbeatLost as exc:
            self.commanding = False
            self.stop_reason = "heartbeat lost"
            self.message = f"{exc}; commanding stopped (the autopilot's own failsafe takes over)"
        except KeyboardInterrupt:
            self.stop_reason = "interrupted"
            if self._hover():
                self.message = "interrupted: zero velocity sent, commanding stopped"
            else:
                mode = self.autopilot.mode_name() if self.autopilot is not None else "?"
                self.message = f"interrupted; the vehicle is no longer ours ({mode}): nothing sent"

    def close(self) -> None:
        if self.log is not None:
            self.log.close()

    def result(self, wall0: float) -> FlightResult:
        stats = self.link.stats
        n = max(self.periods, 1)
        mode = self.autopilot.mode_name() if self.autopilot is not None else ""
        return FlightResult(
            docked=self.stop_reason == "docked",
            status=self.nav.status.name,
            stop_reason=self.stop_reason,
            docking_time_s=self.t_docked,
            initial_distance_m=self.d_initial,
            final_distance_m=self.d_final,
            final_planar_distance_m=self.d_final_planar,
            path_length_m=self.path,
            ekf_path_length_m=self.ekf_path,
            rejections=int(self.nav.rejections),
            vehicle_time_s=0.0 if not math.isfinite(self.t_last) else self.t_last - self.t_first,
            wall_time_s=time.perf_counter() - wall0,
            commands_sent=self.commands,
            periods=self.periods,
            missed_periods=self.missed,
            max_command_mps=self.max_cmd,
            max_speed_mps=self.nav.params.max_speed,
            max_fence_distance_m=self.max_fence,
            geofence_m=self.geofence,
            fault_reason=self.nav.fault_reason,
            bad_bytes=stats.bad_bytes,
            bad_messages=stats.bad_messages,
            link_ms_per_period=1000.0 * self.link_cpu / n,
            navigator_ms_per_period=1000.0 * self.nav_cpu / n,
            mode=mode,
            message=self.message,
            log=None if self.log is None else str(self.log.path),
            estimate=[float(x) for x in self.nav.estimate],
            start_true_position_m=None if self._start_true is None else [float(x) for x in self._start_true],
            true_distance_series=self.series,
        )
