"""The flight loop: Algorithm 1 on board a real flight stack, with its failsafes and its log.

:func:`fly` takes an open :class:`~rangedock.vehicle.contract.VehicleLink` with its
:class:`~rangedock.vehicle.autopilot.Autopilot`, a range source and the docking parameters,
takes off (:meth:`~rangedock.vehicle.autopilot.Autopilot.launch`, unless told the vehicle is
already flying in the commanding mode), and then, once per control period T on the vehicle's
clock (the first period, started by the first sample, included):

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
zero velocity, hover), at the time limit (hover), on Ctrl-C, SIGTERM or SIGHUP (zero velocity,
then a clean end: what systemd, docker, a companion computer's supervisor and a dropped ssh
session send), on a send that fails twice in a row (the hold, if the link still takes it), on
any other error inside the loop (the hold, the log flushed, ``stop_reason`` "error" with the
message), or when the heartbeat is lost (no more commands: ArduPilot's GUID_TIMEOUT brings the
vehicle to a hover). Corrupted bytes on the link are dropped by the parser and counted.

Every range goes through the navigator's physics gate (:mod:`rangedock.gate`, by default made
from the scenario's UWB model by the CLI) before any estimator sees it.
"""

from __future__ import annotations

import math
import signal
import threading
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
from ..gate import RangeGate
from ..io.logs import FORMAT_LINE
from ..navigator import DEFAULT_GATE, DockingNavigator, NavigatorStatus
from ..onboard import AltitudeBand, PlanarDockingLoop, SpatialDockingLoop, SpeedTracker, planar_reading, steering_time
from ..params import DockingParams
from .autopilot import Autopilot
from .contract import HeartbeatLost, Sample, VehicleLink
from .link import ControlClock, Odometer
from .linkquality import describe_link, link_report
from .sources import RangeReading, RangeSource

__all__ = ["fly", "FlightResult", "FlightLog", "FlightSignal", "STOP_REASONS", "LOG_COLUMNS"]

#: Why a flight ended, as ``FlightResult.stop_reason`` says it.
STOP_REASONS = ("docked", "fault", "geofence", "mode change", "heartbeat lost", "time limit", "interrupted",
                "link error", "error")

#: The signals that end a flight as Ctrl-C does (zero velocity, then a clean end).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class FlightSignal(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a flight: handled as Ctrl-C (a KeyboardInterrupt), remembering
    which signal it was (the exit code is 128 + its number)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def _raise_signal(signum: int, frame: Any) -> None:
    raise FlightSignal(signum)


class _handlers:
    """While active (main thread only), ``handler`` handles ``signals``; the previous handlers
    come back on exit. Elsewhere it does nothing."""

    def __init__(self, signals: tuple[int, ...], handler: Any) -> None:
        self._signals, self._handler = signals, handler

    def __enter__(self) -> Any:
        self._old: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for sig in self._signals:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


class stop_signals(_handlers):
    """While active (main thread only), SIGTERM and SIGHUP raise :class:`FlightSignal`."""

    def __init__(self) -> None:
        super().__init__(STOP_SIGNALS, _raise_signal)


class held_signals(_handlers):
    """While active (main thread only), Ctrl-C, SIGTERM and SIGHUP are noted, not raised: the hold
    that ends a flight is sent whole even when the user presses Ctrl-C again or a supervisor
    repeats its SIGTERM. ``arrived`` lists what came meanwhile."""

    def __init__(self) -> None:
        self.arrived: list[int] = []
        super().__init__((signal.SIGINT, *STOP_SIGNALS), lambda signum, frame: self.arrived.append(signum))


#: Columns of the flight log, in order (the first ones are the native log layout of
#: docs/log-format.md: ``range_m`` is the planar distance the navigator got).
LOG_COLUMNS: tuple[str, ...] = (
    "t_s", "range_m", "dx_m", "dy_m",
    "true_x_m", "true_y_m", "true_z_m", "landmark_x_m", "landmark_y_m", "landmark_z_m",
    "range_3d_m", "relative_height_m", "ekf_north_m", "ekf_east_m", "ekf_down_m",
    "cmd_north_mps", "cmd_east_mps", "qhat_x_m", "qhat_y_m", "true_planar_distance_m",
    "status", "accepted", "vehicle_time_s",
)
#: Columns of a 3D flight's log: ``range_m`` is the 3D range, the odometry and the command have
#: their vertical part, ``true_distance_m`` is the true 3D distance; the setpoint sent (the
#: command after speed tracking) closes both layouts.
LOG_COLUMNS_3D = (
    "t_s", "range_m", "dx_m", "dy_m", "dz_m",
    "true_x_m", "true_y_m", "true_z_m", "landmark_x_m", "landmark_y_m", "landmark_z_m",
    "ekf_north_m", "ekf_east_m", "ekf_down_m",
    "cmd_north_mps", "cmd_east_mps", "cmd_down_mps", "qhat_x_m", "qhat_y_m", "qhat_z_m", "true_distance_m",
    "status", "accepted", "vehicle_time_s", "sp_north_mps", "sp_east_mps", "sp_down_mps",
)
LOG_COLUMNS = LOG_COLUMNS + ("sp_north_mps", "sp_east_mps", "sp_down_mps")
_STATUS_CODE = {NavigatorStatus.WAITING: 0, NavigatorStatus.RUNNING: 1, NavigatorStatus.DOCKED: 2,
                NavigatorStatus.FAULT: 3}


class FlightLog:
    """The flight log, one row per control period, flushed as it is written (a kill leaves a
    readable log up to the last period). Truth columns are nan on a real vehicle."""

    def __init__(self, path: str | Path, *, about: str = "", columns: tuple[str, ...] = LOG_COLUMNS) -> None:
        self.path = Path(path)
        self.columns = columns
        self._file: IO[str] | None = open_stream(self.path, "--log")  # a link's target, a FIFO written through
        self._file.write(f"{FORMAT_LINE}; flight log of rangedock fly (docs/flight.md): range_m is the planar "
                         "distance\n")
        if about:
            self._file.write(f"# {about}\n")
        self._file.write(",".join(columns) + "\n")
        self._file.flush()
        self.rows = 0

    def write(self, values: dict[str, float]) -> None:
        if self._file is None:
            return
        self._file.write(",".join(_fmt(values.get(c, math.nan)) for c in self.columns) + "\n")
        self._file.flush()
        self.rows += 1

    def comment(self, text: str) -> None:
        """A comment line (readers skip lines that start with '#')."""
        if self._file is not None:
            self._file.write(f"# {text}\n")
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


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
    console_bytes: int
    unknown_messages: int
    range_intake_rejections: dict[str, int]
    odometry_rejections: dict[str, int]
    link_ms_per_period: float
    navigator_ms_per_period: float
    mode: str
    message: str = ""
    estimator: str = "paper"
    gate: dict[str, Any] | None = None
    rejection_counts: dict[str, int] = field(default_factory=dict)
    anchor_replacements: int = 0
    signal: str | None = None
    dims: int = 2
    speed_tracking: bool = False
    max_setpoint_mps: float = 0.0
    mean_true_speed_mps: float | None = None
    mean_measured_speed_mps: float | None = None
    altitude_band_m: list[float] | None = None
    min_true_altitude_m: float | None = None
    max_true_altitude_m: float | None = None
    min_ekf_altitude_m: float | None = None
    max_ekf_altitude_m: float | None = None
    log: str | None = None
    estimate: list[float] = field(default_factory=list)
    start_true_position_m: list[float] | None = None
    link: dict[str, Any] | None = None
    launch: dict[str, int] = field(default_factory=dict)
    link_warnings: list[str] = field(default_factory=list)
    true_distance_series: list[tuple[float, float]] = field(default_factory=list, repr=False)

    def to_dict(self, *, series: bool = False) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k != "true_distance_series"}
        if series:
            out["true_distance_series"] = self.true_distance_series
        return out

    @property
    def exit_code(self) -> int:
        """0 docked; 128 + the signal when interrupted (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP);
        3 an error inside the loop; 1 any other end."""
        if self.docked:
            return 0
        if self.stop_reason == "interrupted":
            return 128 + (signal.Signals[self.signal].value if self.signal else signal.SIGINT.value)
        return 3 if self.stop_reason == "error" else 1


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
    gate: RangeGate | None = DEFAULT_GATE,
    stream_rate: float = 50.0,
    land: bool = False,
    log: str | Path | None = None,
    progress: Callable[[float, float, str], None] | None = None,
    stop: Callable[[int, Sample], bool] | None = None,
    altitude_band: tuple[float, float] | None = None,
    speed_tracking: bool = True,
    dims: int | None = None,
) -> FlightResult:
    """Fly one docking; see the module docstring.

    Parameters
    ----------
    link : VehicleLink
        The open link (a :class:`~rangedock.vehicle.contract.MessageLink`, such as a
        :class:`~rangedock.vehicle.link.MavlinkLink`, for the autopilot steps).
    autopilot : Autopilot or None
        The stack (:func:`rangedock.vehicle.autopilot.detect`); None: the vehicle is already
        airborne in a mode that obeys velocity commands, and no mode test is made.
    params : DockingParams
        Gains, period T, speed limit U, terminal distance. Planar (m = 2): Section VI, the
        range reduced by the relative height, the height held by the autopilot. Spatial (m = 3):
        the journal's 3D scheme, the 3D range and displacement, all three velocity components
        commanded, the landmark's height unknown, inside ``altitude_band``.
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
        As :class:`~rangedock.navigator.DockingNavigator` (an estimator name or object;
        default the paper's (6); docs/flight.md says which to fly on real UWB).
    gate : RangeGate or None
        The navigator's physics gate (default :data:`~rangedock.navigator.DEFAULT_GATE`;
        ``RangeGate.from_sensors`` makes one from a UWB model). None flies without it, which
        trusts every reading: for comparison only.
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
    altitude_band : (floor, ceiling) or None
        3D only: heights above the take-off point's ground [m] the command keeps the vehicle
        within (:class:`~rangedock.onboard.AltitudeBand`: the vertical command is limited so
        that the vehicle stops at an edge). Default: floor min(2, h/2), ceiling h + 20 m, h the
        take-off height (5 m when already airborne).
    dims : int or None
        2 or 3, checked against ``params`` (None: theirs).
    speed_tracking : bool
        Scale the setpoint so that the measured speed matches the commanded one
        (:class:`~rangedock.onboard.SpeedTracker`: the vehicle's speed gain measured over each
        cycle of the excitation; default on; False flies the navigator's command as it is), and
        steer the horizontal setpoint towards the measured path's error (tau from
        :func:`~rangedock.onboard.steering_time`). In 3D the horizontal and the vertical part
        are scaled apart (a multicopter's climb
        answers through thrust, its horizontal speed through tilt: two loops, two lags), the
        whole kept within 2 U, and the altitude band is applied to the scaled setpoint.

    In the main thread, SIGTERM and SIGHUP end the docking loop as Ctrl-C does (zero velocity,
    ``stop_reason`` "interrupted", :attr:`FlightResult.signal` naming the signal); before the
    loop (take-off) they raise :class:`FlightSignal`, a KeyboardInterrupt.
    """
    if not isinstance(params, DockingParams):
        raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
    if dims is not None and dims != params.dimension:
        raise ParameterError(f"dims = {dims} but the params are {params.dimension}D (their excitation is "
                             f"{params.excitation.kind}); use {dims}D params, such as scenario "
                             f"{'journal_3d_flight' if dims == 3 else 'section6_experiment'}'s")
    if not isinstance(source, RangeSource):
        raise ParameterError(f"source must be a RangeSource, got {type(source).__name__}")
    if geofence is not None:
        geofence = check.real(geofence, "geofence radius [m]", minimum=0.0, strict=True)
    max_time = check.real(max_time, "max_time [s]", minimum=0.0, strict=True)
    T = params.period
    stream_rate = check.real(stream_rate, "stream rate [Hz]", minimum=0.0, strict=True)
    if stream_rate < 2.0 / T:
        raise ParameterError(f"stream rate {stream_rate:g} Hz is below two samples per period (2/T = {2 / T:g} Hz)")
    nav = DockingNavigator(params, initial_estimate, estimator=estimator, gate=gate)
    loop: PlanarDockingLoop | SpatialDockingLoop
    if params.dimension == 3:
        h = 5.0 if takeoff is None else float(takeoff)
        floor, ceiling = altitude_band if altitude_band is not None else (min(2.0, h / 2.0), h + 20.0)
        loop = SpatialDockingLoop(nav, band=AltitudeBand(floor, ceiling), range_timeout=range_timeout)
    else:
        if altitude_band is not None:
            raise ParameterError("altitude_band is for 3D flights (a spatial navigator); a planar one holds its height")
        loop = PlanarDockingLoop(nav, range_timeout=range_timeout)
    tracker = (SpeedTracker(T, params.max_speed, window=params.excitation.period,
                            steering_time=steering_time(params.excitation, T)) if speed_tracking else None)
    wall0 = time.perf_counter()
    with stop_signals():
        if autopilot is not None:
            autopilot.request_streams(stream_rate)
            flyable = getattr(autopilot.link, "check_flyable", None)
            if flyable is not None:
                flyable()  # one line when the link loses too much to fly
            if takeoff is not None:
                autopilot.launch(takeoff, origin=origin)
            elif not autopilot.commanding_allowed():
                raise LinkError(f"the vehicle is in {autopilot.mode_name()}, "
                                "not in a mode that takes velocity commands")
            if takeoff is None:  # no take-off sequence asked for the EKF origin, and the simulator's truth needs it
                autopilot.locate_origin()

        flight = _Flight(link, autopilot, loop, source, T, geofence, log, tracker)
        try:
            flight.run(max_time, progress, stop)
        finally:
            flight.link_report = link_report(link, T, stream_rate)
            flight.close()
        if flight.stop_reason == "docked" and land and autopilot is not None:
            try:
                autopilot.land()
            except KeyboardInterrupt as exc:  # the docking is done and reported; the landing was cut short
                name = exc.args[0] if isinstance(exc, FlightSignal) else "Ctrl-C"
                flight.message = f"docked; the landing was interrupted ({name}): the autopilot's LAND goes on"
        with held_signals():
            return flight.result(wall0)


class _Flight:
    """The state of one flight's loop (kept apart from :func:`fly` for the failsafe paths)."""

    def __init__(self, link: VehicleLink, autopilot: Autopilot | None, loop: PlanarDockingLoop | SpatialDockingLoop,
                 source: RangeSource, period: float, geofence: float | None, log: str | Path | None,
                 tracker: SpeedTracker | None = None) -> None:
        self.link, self.autopilot, self.loop, self.source = link, autopilot, loop, source
        self.nav = loop.navigator
        self.dims = self.nav.params.dimension
        self.tracker = tracker
        self.vertical = (None if tracker is None or self.dims != 3 else
                         SpeedTracker(tracker.period, tracker.max_speed, window=tracker.window, boost=tracker.boost))
        self.alt_true = [math.inf, -math.inf]  # lowest, highest true altitude [m, up]
        self.alt_ekf = [math.inf, -math.inf]
        self.max_setpoint = 0.0
        self._altitude = math.nan
        self.T = period
        self.geofence = geofence
        gate = self.nav.gate
        about = f"estimator {self.nav.estimator.name}; physics gate " + (
            "off" if gate is None else ", ".join(f"{k} {v:g}" for k, v in gate.to_dict().items()))
        about += f"; {self.dims}D" + ("" if tracker is None else "; speed tracking")
        if isinstance(loop, SpatialDockingLoop) and loop.band is not None:
            about += f"; altitude band {loop.band.floor:g}-{loop.band.ceiling:g} m"
        columns = LOG_COLUMNS_3D if self.dims == 3 else LOG_COLUMNS
        self.log = FlightLog(log, about=about, columns=columns) if log is not None else None
        self._sp = np.zeros(3)
        self.stop_reason = "time limit"
        self.message = ""
        self.signal: str | None = None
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
        self._last_pos: NDArray[np.float64] | None = None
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
        try:
            self.link.send_velocity(u)
        except HeartbeatLost:
            raise
        except LinkError:
            self.link.send_velocity(u)  # once more: a second failure ends the flight (the hold)
        self.link_cpu += time.process_time() - c0
        self.commands += 1
        self._sp = u
        self.max_setpoint = max(self.max_setpoint, float(np.linalg.norm(u[: self.dims])))

    def _hover(self) -> bool:
        """Hover, if we may still command: the autopilot's hold (ArduPilot: a zero-velocity
        command in GUIDED; a stack that leaves its commanding mode when setpoints stop switches
        to its hold mode), or a zero-velocity command without an autopilot. Returns whether it
        was sent."""
        with held_signals():
            return self._hold()

    def _hold(self) -> bool:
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
                self._sp = np.zeros(3)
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
                self.path += float(np.linalg.norm(truth[: self.dims] - self._last_true[: self.dims]))
            self._last_true = truth
            alt = -float(truth[2])
            self.alt_true = [min(self.alt_true[0], alt), max(self.alt_true[1], alt)]
            if lm is not None:
                d_true = float(np.hypot(*(truth[:2] - lm[:2])))
                d3 = float(np.linalg.norm(truth - lm))
                if self.d_initial is None:
                    self.d_initial = d3
                self.d_final, self.d_final_planar = d3, d_true
                self.series.append((round(t, 4), round(d3 if self.dims == 3 else d_true, 4)))
        alt = -float(s.position[2])
        self.alt_ekf = [min(self.alt_ekf[0], alt), max(self.alt_ekf[1], alt)]
        if self._last_pos is not None:
            step = float(np.linalg.norm(s.position[: self.dims] - self._last_pos[: self.dims]))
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
            spatial = self.dims == 3
            self.log.write({
                "t_s": t,
                "range_m": (math.nan if r is None else r) if spatial else self._planar(r, reading.relative_height),
                "dx_m": disp[0], "dy_m": disp[1], "dz_m": disp[2],
                "cmd_down_mps": self._u[2], "qhat_z_m": q[-1], "true_distance_m": d3,
                "sp_north_mps": self._sp[0], "sp_east_mps": self._sp[1], "sp_down_mps": self._sp[2],
                "true_x_m": tx, "true_y_m": ty, "true_z_m": tz, "landmark_x_m": lx, "landmark_y_m": ly,
                "landmark_z_m": lz, "range_3d_m": math.nan if r is None else r,
                "relative_height_m": reading.relative_height,
                "ekf_north_m": s.position[0], "ekf_east_m": s.position[1], "ekf_down_m": s.position[2],
                "cmd_north_mps": self._u[0], "cmd_east_mps": self._u[1], "qhat_x_m": q[0], "qhat_y_m": q[1],
                "true_planar_distance_m": d_true, "status": _STATUS_CODE[self.nav.status],
                "accepted": float(self.nav.last.accepted),
                "vehicle_time_s": s.t,
            })
        return d3 if self.dims == 3 else d_true

    def _command(self, u: NDArray[np.float64], disp: NDArray[np.float64] | None,
                 elapsed: float = math.nan) -> NDArray[np.float64]:
        """The navigator's command ``u`` (recorded), and the setpoint to send for it (``disp``
        the period's displacement, over ``elapsed`` seconds of vehicle time)."""
        self._u = u
        self.max_cmd = max(self.max_cmd, float(np.linalg.norm(u[: self.dims])))
        if self.tracker is None:
            return u
        out = u.copy()  # the planar loop's vertical 0 stays 0: the autopilot holds the height
        dt = elapsed if elapsed > 0.0 else None
        out[:2] = self.tracker.setpoint(u[:2], None if disp is None else disp[:2], dt)
        limit = self.tracker.boost * self.nav.params.max_speed
        if self.vertical is not None:  # 3D: the vertical speed loop (thrust) is not the horizontal one (tilt)
            out[2:] = self.vertical.setpoint(u[2:], None if disp is None else disp[2:], dt)
            norm = float(np.linalg.norm(out))
            if norm > limit:
                out *= limit / norm
        band = getattr(self.loop, "band", None)
        if band is not None:  # the corrected setpoint, too, stops at the band's edges
            out = band.clip(out, self._altitude, limit)
        return out

    def _planar(self, r: float | None, h: float) -> float:
        """The planar distance the navigator got (nan: none, or refused geometry)."""
        if r is None:
            return math.nan
        d = planar_reading(r, h, self.loop.height_tolerance)
        return d if isinstance(d, float) else math.nan

    # -- the loop -------------------------------------------------------------------------
    def run(self, max_time: float, progress: Callable[[float, float, str], None] | None,
            stop: Callable[[int, Sample], bool] | None) -> None:
        """One pass per control period until the flight ends; the first sample starts the clock
        (and the navigator: ``start`` with its range, ``step`` from then on)."""
        link = self.link
        self._last_pos = None
        odo = Odometer()
        clock: ControlClock | None = None
        start = np.zeros(2)
        try:
            while True:
                c0 = time.process_time()
                if clock is None:
                    s = link.next_sample(link.vehicle_time if math.isfinite(link.vehicle_time) else 0.0)
                    clock, self.t_first, start = ControlClock(self.T, s.t), s.t, s.position[:2].copy()
                else:
                    s = link.next_sample(clock.next_time)
                self.missed += clock.advance(s.t)
                self.link_cpu += time.process_time() - c0
                first = self.periods == 0
                disp = odo.update(s.position)  # zeros for the first sample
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
                self._altitude = -float(s.position[2])
                if first:
                    u = self.loop.start(reading.range, reading.relative_height, altitude=self._altitude)
                else:
                    u = self.loop.step(reading.range, disp, reading.relative_height, altitude=self._altitude)
                self.nav_cpu += time.process_time() - c0
                fence = float(np.hypot(*(s.position[:2] - start)))
                self.max_fence = max(self.max_fence, fence)
                if self.geofence is not None and fence > self.geofence:
                    self._hover()
                    self.stop_reason = "geofence"
                    self.message = f"left the geofence: {fence:.2f} m from the start > {self.geofence:g} m; hovering"
                    self._record(s, reading, disp)
                    return
                command = self._command(u, None if first else disp, s.t - self.t_last)
                # A period is sent, counted and logged whole: a signal in between would leave a
                # command flown but not in the log (or a period counted without its row). One
                # that came meanwhile is raised again now, to the flight's own handlers.
                with held_signals() as held:
                    self._send(command)
                    self.periods += 1
                    d = self._record(s, reading, disp)
                for signum in held.arrived[:1]:
                    signal.raise_signal(signum)
                if progress is not None:
                    dist = d if math.isfinite(d) else float(np.linalg.norm(self.nav.estimate))
                    progress(s.t - self.t_first, dist, self.nav.status.name)
                if self._ended(s.t - self.t_first, max_time):
                    return
        except HeartbeatLost as exc:
            self.commanding = False
            self.stop_reason = "heartbeat lost"
            self.message = f"{exc}; commanding stopped (the autopilot's own failsafe takes over)"
        except KeyboardInterrupt as exc:
            self.stop_reason = "interrupted"
            self.signal = exc.args[0] if isinstance(exc, FlightSignal) else None
            what = f"interrupted ({self.signal})" if self.signal else "interrupted"
            if self._hover():
                self.message = f"{what}: zero velocity sent, commanding stopped"
            else:
                self.message = f"{what}; the vehicle is no longer ours ({self._mode()}): nothing sent"
        except LinkError as exc:
            self.stop_reason = "link error"
            self.message = f"{exc}; " + self._hover_note()
        except Exception as exc:  # noqa: BLE001 - every ending is a hover: see the module docstring
            self.stop_reason = "error"
            self.message = f"{type(exc).__name__}: {exc}; " + self._hover_note()

    def _ended(self, t: float, max_time: float) -> bool:
        """Whether the flight ends after this period (docked, FAULT, the time limit), hovering."""
        status = self.nav.status
        if status is NavigatorStatus.DOCKED:
            self.t_docked = t
            self.stop_reason = "docked"
        elif status is NavigatorStatus.FAULT:
            self.stop_reason = "fault"
            self.message = f"navigator FAULT ({self.nav.fault_reason}); hovering"
        elif t >= max_time:
            self.stop_reason = "time limit"
            self.message = f"not docked after {max_time:g} s; hovering"
        else:
            return False
        self._hover()
        return True

    def _mode(self) -> str:
        try:
            return self.autopilot.mode_name() if self.autopilot is not None else "?"
        except Exception:  # noqa: BLE001 - only for the message
            return "?"

    def _hover_note(self) -> str:
        try:
            held = self._hover()
        except BaseException:  # noqa: BLE001 - the flight is ending already; the message says so
            held = False
        if held:
            return "zero velocity sent (hovering), commanding stopped"
        return f"no hold could be sent ({self._mode()}): the autopilot's own failsafe takes over"

    def close(self) -> None:
        if self.log is not None:
            quality, warnings = getattr(self, "link_report", (None, []))
            if quality is not None:
                self.log.comment("link: " + describe_link(quality) + "".join(f"; warning: {w}" for w in warnings))
            self.log.close()

    def result(self, wall0: float) -> FlightResult:
        stats = self.link.stats
        nav = self.nav
        n = max(self.periods, 1)
        duration = 0.0 if not math.isfinite(self.t_last) else self.t_last - self.t_first
        band = getattr(self.loop, "band", None)
        return FlightResult(
            # how it ended
            docked=self.stop_reason == "docked", status=nav.status.name, stop_reason=self.stop_reason,
            docking_time_s=self.t_docked, mode=self.autopilot.mode_name() if self.autopilot is not None else "",
            message=self.message, signal=self.signal, fault_reason=nav.fault_reason,
            # where it went
            initial_distance_m=self.d_initial, final_distance_m=self.d_final,
            final_planar_distance_m=self.d_final_planar, path_length_m=self.path, ekf_path_length_m=self.ekf_path,
            max_fence_distance_m=self.max_fence, geofence_m=self.geofence,
            start_true_position_m=None if self._start_true is None else [float(x) for x in self._start_true],
            true_distance_series=self.series,
            mean_true_speed_mps=self.path / duration if duration > 0 and self._start_true is not None else None,
            mean_measured_speed_mps=self.ekf_path / duration if duration > 0 else None,
            altitude_band_m=None if band is None else [band.floor, band.ceiling],
            min_true_altitude_m=_finite_or_none(self.alt_true[0]),
            max_true_altitude_m=_finite_or_none(self.alt_true[1]),
            min_ekf_altitude_m=_finite_or_none(self.alt_ekf[0]), max_ekf_altitude_m=_finite_or_none(self.alt_ekf[1]),
            # the time it took, and what was sent
            vehicle_time_s=duration, wall_time_s=time.perf_counter() - wall0, periods=self.periods,
            missed_periods=self.missed, commands_sent=self.commands, max_command_mps=self.max_cmd,
            max_speed_mps=nav.params.max_speed, max_setpoint_mps=self.max_setpoint,
            link_ms_per_period=1000.0 * self.link_cpu / n, navigator_ms_per_period=1000.0 * self.nav_cpu / n,
            # the link's and the sources' counters
            bad_bytes=stats.bad_bytes, bad_messages=stats.bad_messages, console_bytes=stats.console_bytes,
            unknown_messages=stats.unknown_messages, range_intake_rejections=dict(self.source.intake_rejections),
            odometry_rejections=dict(getattr(self.link, "odometry_rejections", {})),
            # the navigator
            rejections=int(nav.rejections), estimator=nav.estimator.name,
            gate=None if nav.gate is None else nav.gate.to_dict(),
            rejection_counts={k: v for k, v in nav.rejection_counts.items() if v},
            anchor_replacements=nav.anchor_replacements, dims=self.dims, speed_tracking=self.tracker is not None,
            estimate=[float(x) for x in nav.estimate], log=None if self.log is None else str(self.log.path),
            link=getattr(self, "link_report", (None, []))[0], link_warnings=getattr(self, "link_report", (None, []))[1],
            launch=dict(getattr(self.autopilot, "launch_report", {})),
        )
