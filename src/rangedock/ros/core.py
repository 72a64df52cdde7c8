"""What the ROS 2 docking node does, without ROS: parameters, message checks, one tick.

:class:`NodeConfig` turns the node's parameters (a flat mapping, as ROS parameters are) into a
validated configuration, refusing a bad one with a :class:`~rangedock.errors.ParameterError`
that names the parameter and the rule. :class:`DockingCore` is the node's state: it takes the
messages as plain numbers (:meth:`~DockingCore.on_range`, :meth:`~DockingCore.on_odometry`,
:meth:`~DockingCore.on_relative_height`), refuses and counts bad ones by reason, and on each
timer tick (:meth:`~DockingCore.tick`) feeds the navigator the newest usable range and the
odometry displacement since the previous tick, returning what to publish. The rclpy node
(:mod:`rangedock.ros.node`) only converts messages to and from these calls.

Why a tick and not a callback per range: Algorithm 1 runs at the period T. A range arrives
when the sensor has one (often faster than 1/T, sometimes not at all); the tick uses the newest
one received since the previous tick, if it is not older than ``max_range_age``, and gives the
navigator ``None`` (no new range) otherwise, so the range timeout counts periods without a
usable range.

Where the vehicle was: a range was measured at its header stamp, not at the tick, and at
3 m/s the 50 ms between the two are 15 cm. So the displacement given with a range is taken
to the odometry position *at the range's stamp* (interpolated in the last second of odometry),
and without a range to the newest odometry; the displacements of successive ticks then add up
to the move between the two ranges they pair, whatever the delays.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as check
from .. import excitation as _excitation
from ..errors import ParameterError, ParameterWarning, ScenarioError
from ..gate import VEHICLE_RADIUS, RangeGate, flight_safety_problem
from ..navigator import DEFAULT_GATE, DEFAULT_MAX_REJECTIONS, DEFAULT_RANGE_TIMEOUT, DockingNavigator, NavigatorStatus
from ..onboard import AltitudeBand, PlanarDockingLoop, planar_reading
from ..params import DockingParams, unproven_notes
from ..planar import DEFAULT_HEIGHT_TOLERANCE

__all__ = [
    "PARAMETERS",
    "GAIN_PARAMETERS",
    "REASONS",
    "INPUT_LABELS",
    "NodeConfig",
    "DockingCore",
    "Tick",
    "diagnostic_level",
]

_NAN = math.nan

#: Odometry positions kept to find where the vehicle was at a range's stamp (1 s at 200 Hz).
_HISTORY = 200

#: The gains that may be given one by one (each overrides the scenario's value).
GAIN_PARAMETERS: tuple[str, ...] = (
    "period", "max_speed", "estimator_gain", "control_gain", "excitation_gain", "terminal_distance",
)

#: The node's parameters: name -> (default, description). A float default of nan, an int of 0
#: and a string of "" mean "not set": the scenario's value, or the stated default.
PARAMETERS: dict[str, tuple[Any, str]] = {
    "scenario": ("", "a shipped scenario name or a TOML file: its gains, planar flag, range timeout, "
                     "max rejections and initial estimate (each gain parameter overrides one value)"),
    "period": (_NAN, "T, the control period and the timer's [s]"),
    "max_speed": (_NAN, "U, the speed limit [m/s]"),
    "estimator_gain": (_NAN, "Gamma = g I of the estimator (6) [1/m^2]"),
    "control_gain": (_NAN, "beta of the controller (7) [1/s]"),
    "excitation_gain": (_NAN, "C of the controller (7) [1/s]"),
    "terminal_distance": (_NAN, "d_eps: hover once the distance is below it [m] (default 0)"),
    "dims": (0, "2 (planar excitation, the default) or 3 (the journal's spatial scheme: all three velocity "
                "components, the landmark's height unknown) without a scenario; with one, it must agree"),
    "floor": (_NAN, "3D: the lowest odometry height z the command may take the vehicle to [m] (nan: the "
                    "scenario's altitude band, else no floor)"),
    "ceiling": (_NAN, "3D: the highest odometry height z the command may take the vehicle to [m] (nan: the "
                      "scenario's altitude band, else no ceiling)"),
    "excitation_steps": (0, "steps of one excitation period (default 36 in 2D, 96 in 3D)"),
    "estimator": ("paper", "estimator name for rangedock.estimators.by_name (paper, recommended, rls, ...)"),
    "planar": (False, "Section VI: a 2D navigator on a vehicle that ranges in 3D, with the relative height"),
    "relative_height": (_NAN, "q_z = vehicle height - landmark height [m] in planar mode; nan: from the "
                              "relative_height topic (std_msgs/Float64)"),
    "height_tolerance": (DEFAULT_HEIGHT_TOLERANCE, "a range shorter than |q_z| by up to this is noise [m]"),
    "max_range_age": (0.5, "a range older than this at the tick (by its header stamp) is not used [s]"),
    "range_timeout": (_NAN, f"no usable range for this long: FAULT [s] (default {DEFAULT_RANGE_TIMEOUT:g}; "
                            "inf: never)"),
    "max_rejections": (0, f"consecutive rejected readings before FAULT (default {DEFAULT_MAX_REJECTIONS})"),
    "odom_frame": ("odom", "frame of the odometry, of cmd_vel and of ~/landmark; other frames are refused"),
    "range_frame": ("", "frame_id a Range must carry (\"\": any)"),
    "range_noise": (_NAN, "1-sigma UWB range noise of the physics gate and the terminal distance's safety minimum "
                          "[m] (nan: the scenario's UWB model, else 0.1)"),
    "vehicle_radius": (VEHICLE_RADIUS, "the vehicle's radius, part of the terminal distance's safety minimum [m]"),
    "allow_unproven": (False, "fly gains outside the proven region (9)-(10) (refused otherwise)"),
}

#: Why the node refused a message, in the order the status lists them.
REASONS: tuple[str, ...] = (
    "range non-finite", "range negative", "range outside min/max", "range stale", "range from the future",
    "range wrong frame", "odometry non-finite", "odometry wrong frame", "odometry out of order",
    "height non-finite",
)

#: ``layout.dim[0].label`` of ``~/input`` for a 2D and a 3D navigator.
INPUT_LABELS: dict[int, str] = {2: "t_s,distance_m,dx_m,dy_m", 3: "t_s,distance_m,dx_m,dy_m,dz_m"}


#: Flips z between the odometry frame (z up, REP 103) and the NED of :class:`AltitudeBand`.
_NED = np.array([1.0, 1.0, -1.0])


def _unset(value: Any) -> bool:
    if isinstance(value, float):
        return math.isnan(value)
    return value is None or value == "" or (isinstance(value, int) and not isinstance(value, bool) and value == 0)


def _altitude_band(floor: Any, ceiling: Any, scenario: tuple[float, float] | None,
                   spatial: bool) -> AltitudeBand | None:
    """The node's altitude band: ``floor`` and ``ceiling`` (nan: the scenario's edge, else none) in
    the odometry frame's z [m, up]; only a 3D navigator has one."""
    given = {name: check.real(v, f"parameter {name} [m]", error=ParameterError)
             for name, v in (("floor", floor), ("ceiling", ceiling)) if not (isinstance(v, float) and math.isnan(v))}
    if not spatial:
        if given:
            raise ParameterError(f"parameter {' and '.join(given)} is for a 3D navigator (dims:=3): a 2D or planar "
                                 "one holds its height")
        return None
    lo = given.get("floor", scenario[0] if scenario else -math.inf)
    hi = given.get("ceiling", scenario[1] if scenario else math.inf)
    if lo == -math.inf and hi == math.inf:
        return None
    return AltitudeBand(lo, hi)


def _string(values: Mapping[str, Any], name: str) -> str:
    v = values.get(name, PARAMETERS[name][0])
    if not isinstance(v, str):
        raise ParameterError(f"parameter {name} must be a string, got {v!r}")
    return v


@dataclass(frozen=True, eq=False)
class NodeConfig:
    """The node's validated configuration (see :data:`PARAMETERS` for each parameter's meaning).

    Build it with :meth:`from_parameters`.
    """

    params: DockingParams
    estimator: str = "paper"
    planar: bool = False
    relative_height: float | None = None
    height_tolerance: float = DEFAULT_HEIGHT_TOLERANCE
    max_range_age: float = 0.5
    range_timeout: float = DEFAULT_RANGE_TIMEOUT
    max_rejections: int = DEFAULT_MAX_REJECTIONS
    odom_frame: str = "odom"
    range_frame: str = ""
    initial_estimate: NDArray[np.float64] | None = None
    scenario: str = ""
    gate: RangeGate = DEFAULT_GATE
    vehicle_radius: float = VEHICLE_RADIUS
    allow_unproven: bool = False
    unproven: str = ""
    band: AltitudeBand | None = None

    @property
    def dimension(self) -> int:
        return self.params.dimension

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> NodeConfig:
        """Validate the node's parameters (names of :data:`PARAMETERS`; missing ones take their
        defaults).

        Raises
        ------
        ParameterError
            Naming the parameter and the rule it breaks: an unknown name, a wrong type, a value
            out of range, gains missing without a scenario, gains that break (9) or (10), an
            unknown estimator, planar mode with a 3D navigator.
        ScenarioError
            If ``scenario`` is neither a shipped name nor a readable scenario file.
        """
        unknown = sorted(set(values) - set(PARAMETERS))
        if unknown:
            raise ParameterError(
                f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; the node's "
                f"parameters are {', '.join(PARAMETERS)} (docs/ros.md)"
            )

        def get(name: str) -> Any:
            return values.get(name, PARAMETERS[name][0])

        scenario_name = _string(values, "scenario")
        gains: dict[str, float] = {}
        for name in GAIN_PARAMETERS:
            v = get(name)
            if isinstance(v, float) and math.isnan(v):
                continue
            gains[name] = check.real(v, f"parameter {name}", minimum=0.0, error=ParameterError)
        dimension = get("dims")
        steps = get("excitation_steps")
        for name, v in (("dims", dimension), ("excitation_steps", steps)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(f"parameter {name} must be a whole number >= 0 (0: not set), got {v!r}")
        if dimension not in (0, 2, 3):
            raise ParameterError(f"parameter dims must be 2 or 3 (0: not set), got {dimension}")
        planar = check.flag(get("planar"), "parameter planar")
        initial: NDArray[np.float64] | None = None
        range_timeout: float = DEFAULT_RANGE_TIMEOUT
        max_rejections = DEFAULT_MAX_REJECTIONS
        allow_unproven = check.flag(get("allow_unproven"), "parameter allow_unproven")
        unproven = ""
        range_sensor = None
        band: tuple[float, float] | None = None
        if scenario_name:
            from ..sim.scenario import load_scenario

            with unproven_notes() as notes:
                scenario = load_scenario(scenario_name)
            unproven = "; ".join(notes)
            if unproven and not allow_unproven:
                raise ParameterError(f"scenario {scenario_name}: {unproven} (conditions (9)-(10); parameter "
                                     "allow_unproven:=true flies it anyway)")
            range_sensor = scenario.range_sensor
            base = scenario.params
            if dimension and dimension != base.dimension:
                raise ParameterError(
                    f"parameter dims = {dimension} but scenario {scenario_name} is {base.dimension}D"
                )
            if steps:
                raise ParameterError("parameter excitation_steps is for gains given one by one; the scenario "
                                     f"{scenario_name} sets its own excitation")
            planar = planar or scenario.planar
            band = scenario.altitude_band
            initial = scenario.initial_estimate
            range_timeout = scenario.range_timeout
            max_rejections = scenario.max_rejections
            try:
                params = dataclasses.replace(base, **gains) if gains else base
            except ParameterWarning as exc:  # pragma: no cover - enforce_conditions=False scenarios only
                raise ParameterError(str(exc)) from None
        else:
            missing = [n for n in GAIN_PARAMETERS[:5] if n not in gains]
            if missing:
                raise ParameterError(
                    "without a scenario the gains are given one by one: parameter"
                    f"{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                    f"{'are' if len(missing) > 1 else 'is'} missing (or set scenario:=NAME)"
                )
            m = dimension or 2
            if m == 2:
                exc_signal = _excitation.planar(steps or 36)
            else:
                exc_signal = _excitation.spatial(steps or 96)
            if allow_unproven:
                with unproven_notes() as notes:
                    params = DockingParams(excitation=exc_signal, enforce_conditions=False, **gains)
                unproven = "; ".join(notes)
            else:
                params = DockingParams(excitation=exc_signal, **gains)  # raises on (9), (10), ranges
        if planar and params.dimension != 2:
            raise ParameterError(
                f"planar mode needs a 2D navigator (planar excitation), got a {params.dimension}D one"
            )
        estimator = _string(values, "estimator") or "paper"
        height = get("relative_height")
        if planar:
            height_f = check.real(height, "parameter relative_height [m]", error=ParameterError) if not (
                isinstance(height, float) and math.isnan(height)) else None
        else:
            height_f = None
        tolerance = check.real(get("height_tolerance"), "parameter height_tolerance [m]", minimum=0.0)
        age = check.real(get("max_range_age"), "parameter max_range_age [s]", minimum=0.0, strict=True)
        timeout = get("range_timeout")
        if isinstance(timeout, float) and math.isnan(timeout):
            timeout = range_timeout
        elif not (isinstance(timeout, float) and timeout == math.inf):
            timeout = check.real(timeout, "parameter range_timeout [s] (or inf: never)", minimum=0.0, strict=True)
        rejections = get("max_rejections")
        if not _unset(rejections):
            max_rejections = check.count(rejections, "parameter max_rejections")
        elif isinstance(rejections, bool) or not isinstance(rejections, int):
            raise ParameterError(f"parameter max_rejections must be an integer >= 1, got {rejections!r}")
        noise = get("range_noise")
        over = {} if isinstance(noise, float) and math.isnan(noise) else {
            "range_noise": check.real(noise, "parameter range_noise [m]", minimum=0.0)}
        gate = RangeGate.from_sensors(range_sensor, None, **over)
        radius = check.real(get("vehicle_radius"), "parameter vehicle_radius [m]", minimum=0.0)
        odom_frame = _string(values, "odom_frame")
        if not odom_frame:
            raise ParameterError("parameter odom_frame must name the odometry frame (such as 'odom'), got ''")
        altitude = _altitude_band(get("floor"), get("ceiling"), band, params.dimension == 3 and not planar)
        config = cls(params=params, estimator=estimator, planar=planar, relative_height=height_f,
                     height_tolerance=tolerance, max_range_age=age, range_timeout=float(timeout),
                     max_rejections=max_rejections, odom_frame=odom_frame, range_frame=_string(values, "range_frame"),
                     initial_estimate=initial, scenario=scenario_name, gate=gate, vehicle_radius=radius,
                     allow_unproven=allow_unproven, unproven=unproven, band=altitude)
        config.navigator()  # an unknown estimator name is refused here, at start
        return config

    def safety_problem(self) -> str | None:
        """Why this configuration may not command a vehicle (None: it may): a terminal distance
        not above the safety minimum, or gains outside (9)-(10) without ``allow_unproven``
        (:func:`rangedock.gate.flight_safety_problem`). The node refuses to start on it."""
        return flight_safety_problem(self.params, self.gate.range_noise, unproven=self.unproven,
                                     allow_unproven=self.allow_unproven, vehicle_radius=self.vehicle_radius)

    def navigator(self) -> DockingNavigator:
        """A fresh navigator with this configuration."""
        try:
            return DockingNavigator(self.params, self.initial_estimate, estimator=self.estimator, gate=self.gate,
                                    max_rejections=self.max_rejections, range_timeout=self.range_timeout)
        except ParameterError as exc:
            raise ParameterError(f"parameter estimator: {exc}") from None
        except ScenarioError:  # pragma: no cover - the scenario was loaded already
            raise


@dataclass(frozen=True, eq=False)
class Tick:
    """What one timer tick produced (the node publishes each field).

    Attributes
    ----------
    t : float
        The tick's time [s] (the node's clock).
    fed : bool
        Whether the navigator was given this tick (False before the first odometry and once
        DOCKED: then nothing is published on ``~/input``).
    distance : float
        The distance the navigator was given [m] (the planar distance in planar mode); nan
        when none (no usable range, or a reading the reduction refused).
    displacement : ndarray, shape (m,)
        The odometry displacement given with it [m] (zero on the first tick).
    command : ndarray, shape (3,)
        The velocity command in the odometry frame [m/s] (zero when not fed).
    landmark : ndarray, shape (3,)
        The landmark estimate in the odometry frame, odometry position minus q_hat [m]; in planar
        mode its height is the vehicle's minus the relative height (nan without one); all nan
        before the first tick.
    """

    t: float
    fed: bool
    distance: float
    displacement: NDArray[np.float64]
    command: NDArray[np.float64]
    landmark: NDArray[np.float64]

    def input_row(self) -> list[float]:
        """``~/input``'s data: [t_s, distance_m, dx_m, dy_m(, dz_m)]."""
        return [self.t, self.distance, *(float(v) for v in self.displacement)]


def diagnostic_level(status: NavigatorStatus) -> int:
    """diagnostic_msgs/DiagnosticStatus level: 0 OK (running, docked), 1 WARN (waiting), 2 ERROR (fault)."""
    if status is NavigatorStatus.FAULT:
        return 2
    if status is NavigatorStatus.WAITING:
        return 1
    return 0


class DockingCore:
    """The node's state and its tick, fed plain numbers (times in seconds of the node's clock).

    Parameters
    ----------
    config : NodeConfig
    """

    def __init__(self, config: NodeConfig) -> None:
        if not isinstance(config, NodeConfig):
            raise ParameterError(f"config must be a NodeConfig, got {type(config).__name__}")
        self.config = config
        self.navigator = config.navigator()
        self.loop = PlanarDockingLoop(self.navigator, height_tolerance=config.height_tolerance) if config.planar \
            else None
        self.refused: dict[str, int] = dict.fromkeys(REASONS, 0)
        self.last_reason = ""
        self.ticks = 0
        self.ranges_used = 0
        self._m = config.dimension
        self._range: tuple[float, float] | None = None  # (value, stamp)
        self._pose: NDArray[np.float64] | None = None  # the newest odometry position
        self._pose_stamp = -math.inf
        self._history: deque[tuple[float, NDArray[np.float64]]] = deque(maxlen=_HISTORY)
        self._previous: NDArray[np.float64] | None = None
        self._height: float | None = config.relative_height
        self._landmark = np.full(3, _NAN)
        self._zero3 = np.zeros(3)

    # -- messages ---------------------------------------------------------------------------
    def _refuse(self, reason: str) -> bool:
        self.refused[reason] += 1
        self.last_reason = reason
        return False

    def on_range(
        self, value: float, stamp: float, now: float, *, frame_id: str = "", min_range: float = 0.0,
        max_range: float = 0.0,
    ) -> bool:
        """A sensor_msgs/Range reading: ``value`` [m], its header stamp and the node's time [s],
        its frame and its own limits (``max_range <= min_range`` or 0: no limits). Returns
        whether it was kept as the newest range; a refused one is counted by reason."""
        want = self.config.range_frame
        if want and frame_id != want:
            return self._refuse("range wrong frame")
        r = float(value)
        if not math.isfinite(r):
            return self._refuse("range non-finite")
        if r < 0.0:
            return self._refuse("range negative")
        lo, hi = float(min_range), float(max_range)
        if math.isfinite(hi) and hi > lo and hi > 0.0 and not lo <= r <= hi:
            return self._refuse("range outside min/max")
        age = now - stamp
        if age > self.config.max_range_age:
            return self._refuse("range stale")
        if -age > self.config.max_range_age:
            return self._refuse("range from the future")
        self._range = (r, float(stamp))
        return True

    def on_odometry(self, position: Any, stamp: float, *, frame_id: str = "") -> bool:
        """A nav_msgs/Odometry pose position (x, y, z) [m] in ``frame_id`` with its header stamp
        [s]; returns whether kept (a stamp older than the newest kept one is refused)."""
        if frame_id != self.config.odom_frame:
            return self._refuse("odometry wrong frame")
        p = np.array(position, dtype=float).reshape(3)
        if not np.isfinite(p).all():
            return self._refuse("odometry non-finite")
        t = float(stamp)
        if t < self._pose_stamp:
            return self._refuse("odometry out of order")
        self._pose = p
        self._pose_stamp = t
        self._history.append((t, p))
        return True

    def _position_at(self, t: float) -> NDArray[np.float64]:
        """The odometry position at time ``t``: interpolated between the two kept positions
        around it, the newest after the newest, the oldest kept before the oldest."""
        hist = self._history
        t1, p1 = hist[-1]
        if t >= t1:
            return p1
        for i in range(len(hist) - 2, -1, -1):
            t0, p0 = hist[i]
            if t0 <= t:
                w = (t - t0) / (t1 - t0)  # t0 <= t < t1: t1 > t0
                return p0 + w * (p1 - p0)
            t1, p1 = t0, p0
        return p1

    def on_relative_height(self, value: float) -> bool:
        """The relative height q_z [m] from its topic (ignored when the parameter sets it)."""
        h = float(value)
        if not math.isfinite(h):
            return self._refuse("height non-finite")
        if self.config.relative_height is None:
            self._height = h
        return True

    # -- the tick -------------------------------------------------------------------------
    def tick(self, now: float) -> Tick:
        """One control period at time ``now`` [s]: feed the navigator and return what to publish."""
        nav = self.navigator
        pose = self._pose
        if pose is None or nav.docked:
            # No odometry yet (no displacement can be formed), or docked (Algorithm 1 has left
            # its loop): command zero and feed nothing.
            return Tick(now, False, _NAN, np.zeros(self._m), self._zero3.copy(), self._landmark.copy())
        r: float | None = None
        if self._range is not None:
            value, stamp = self._range
            self._range = None
            if now - stamp > self.config.max_range_age:
                self._refuse("range stale")
            else:
                r = value
                pose = self._position_at(stamp)
        if self._previous is None:
            displacement = np.zeros(3)
        else:
            displacement = pose - self._previous
        self._previous = pose
        height = self._height
        if self.loop is not None:
            h = _NAN if height is None else height
            if r is None:
                distance = _NAN
            else:
                reading = planar_reading(r, h, self.config.height_tolerance)
                distance = reading if isinstance(reading, float) else _NAN
            if self.ticks == 0:
                command = self.loop.start(r, h)
            else:
                command = self.loop.step(r, displacement, h)
            fed_displacement = displacement[:2]
        else:
            distance = _NAN if r is None else r
            fed_displacement = displacement[: self._m]
            if self.ticks == 0:
                u = nav.start(r)
            else:
                u = nav.step(r, fed_displacement)
            command = np.zeros(3)
            command[: self._m] = u
            if self.config.band is not None:  # the band's clip is NED; the odometry frame is z-up (REP 103)
                up = self.config.band.clip(command * _NED, float(pose[2]), self.config.params.max_speed)
                command = up * _NED
        if r is not None:
            self.ranges_used += 1
        self.ticks += 1
        if nav.last.reason and not nav.last.accepted:
            self.last_reason = nav.last.reason
        q_hat = nav.estimate
        landmark = pose.copy()
        landmark[: self._m] -= q_hat
        if self.loop is not None:
            landmark[2] = pose[2] - (_NAN if height is None else height)
        self._landmark = landmark
        return Tick(now, True, float(distance), fed_displacement.copy(), command, landmark.copy())

    # -- the status -------------------------------------------------------------------------
    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())

    def status_values(self) -> list[tuple[str, str]]:
        """The key-value pairs of ``~/status`` (diagnostic_msgs/KeyValue), in order."""
        nav = self.navigator
        values = [
            ("status", nav.status.name),
            ("fault_reason", nav.fault_reason),
            ("ticks", str(self.ticks)),
            ("ranges_used", str(self.ranges_used)),
            ("navigator_rejections", str(nav.rejections)),
            ("refused_messages", str(self.refused_total)),
        ]
        values += [(f"refused: {reason}", str(n)) for reason, n in self.refused.items()]
        values.append(("last_reason", self.last_reason))
        values += [(f"landmark_{a}_m", repr(float(v))) for a, v in zip("xyz", self._landmark, strict=True)]
        return values
