"""``rangedock fly``: fly Algorithm 1 on a real autopilot (ArduPilot Copter or PX4, SITL or a vehicle) over MAVLink.

Connect to a vehicle over MAVLink, take off in the mode that obeys velocity commands (ArduPilot
GUIDED), and dock onto the landmark with the navigator of a scenario, one velocity command per
control period on the vehicle's clock, odometry from the vehicle's own local position (EKF). The
range comes from --range-source: 'sim' (the simulator's true position to --landmark-ned, through
the scenario's UWB sensor model), 'mavlink' (DISTANCE_SENSOR of --sensor-id from a UWB bridge,
taken only from --sensor-system/--sensor-component with --sensor-orientation, never the
autopilot's own rangefinder), or a second vehicle as the target (--landmark-connect). Failsafes:
heartbeat lost (stop commanding), range lost past the range timeout (FAULT, hover), the pilot
switching mode (stop commanding, never switch back), --geofence (hover), Ctrl-C, SIGTERM or
SIGHUP (zero velocity, then exit), a send failing twice or any error in the loop (zero velocity,
the JSON says why). Every range passes a physics gate (triangle inequality over the measured
displacement, the sensor's floor) before the estimator sees it. Refused before connecting: a
terminal distance not above the safety minimum, gains outside (9)-(10) without --allow-unproven,
and a connection string that is not one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
import warnings
from pathlib import Path
from typing import Any

from .._jsonutil import jsonable
from .._outputs import write_file
from ..errors import ParameterError, ParameterWarning
from ..estimators import available as available_estimators
from ..gate import VEHICLE_RADIUS, RangeGate, flight_safety_problem
from ..onboard import SpeedTracker
from ..params import unproven_notes
from ..sim.scenario import load_scenario
from ..vehicle.linkquality import describe_link
from ._common import CLIError, check_flight_outputs, command, exit_codes
from ._interrupt import Terminated

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(
        subparsers, "fly", __doc__,
        epilog="--json FILE keys: docked, status, stop_reason, docking_time_s, initial_distance_m, "
        "final_distance_m, final_planar_distance_m, path_length_m, rejections, vehicle_time_s, wall_time_s, "
        "commands_sent, estimator, gate, rejection_counts, bad_bytes, console_bytes, unknown_messages, "
        "range_intake_rejections, odometry_rejections, link, link_warnings, launch, ... (docs/flight.md). "
        "Exit code 0 docked, 1 the flight ended without docking (fault, geofence, mode change, heartbeat lost, "
        "time limit, link error), 3 an error "
        "inside the loop (after the hold), 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP; "
        + exit_codes().replace("0 success, ", ""))
    p.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink connection string: tcp:127.0.0.1:5760, udpin:0.0.0.0:14550, /dev/ttyACM0,921600")
    p.add_argument("--scenario", default=None, metavar="NAME|FILE",
                   help="the gains, period, speed limit, terminal distance and UWB sensor model "
                   "(default section6_experiment; with --dims 3 journal_3d_flight)")
    p.add_argument("--dims", type=int, choices=(2, 3), default=None,
                   help="2: Section VI (planar, the height held, the relative height known); 3: the journal's 3D "
                   "scheme (all three velocity components, the landmark's height unknown, inside the altitude band) "
                   "(default: the scenario's dimension)")
    p.add_argument("--floor", type=float, default=None, metavar="M",
                   help="3D: lowest height above the take-off ground [m] (default: the scenario's band, else "
                   "min(2, takeoff / 2))")
    p.add_argument("--ceiling", type=float, default=None, metavar="M",
                   help="3D: highest height [m] (default: the scenario's band, else takeoff + 20)")
    p.add_argument("--speed-tracking", action=argparse.BooleanOptionalAction, default=True,
                   help="scale the setpoint so that the measured speed matches the commanded one, from the "
                   "vehicle's speed gain measured over each excitation cycle, and steer it towards the measured path "
                   "(default on; --no-speed-tracking "
                   "flies the navigator's command as it is: docs/flight.md)")
    p.add_argument("--estimator", default="paper", choices=available_estimators(), metavar="NAME",
                   help="the navigator's estimator: " + ", ".join(available_estimators()) + " (default paper, the "
                   "paper's (6); on real UWB fly recommended: docs/flight.md)")
    p.add_argument("--allow-unproven", action="store_true",
                   help="fly gains outside the proven region (9)-(10) (refused otherwise)")
    p.add_argument("--range-noise", type=float, default=None, metavar="SIGMA",
                   help="1-sigma noise of the UWB range for the physics gate and the safety minimum [m] "
                   "(default: the scenario's UWB model; 0.1 for an ideal one)")
    p.add_argument("--vehicle-radius", type=float, default=VEHICLE_RADIUS, metavar="M",
                   help=f"the vehicle's radius, part of the terminal distance's safety minimum [m] "
                   f"(default {VEHICLE_RADIUS:g})")
    p.add_argument("--range-source", choices=("sim", "mavlink", "uwb"), default="sim",
                   help="where the range comes from (default sim; uwb: a UWB module on this computer's serial port, "
                   "docs/uwb.md; ignored with --landmark-connect)")
    p.add_argument("--uwb-port", default=None, metavar="DEVICE", help="uwb: the module's serial device (/dev/ttyUSB0)")
    p.add_argument("--uwb-protocol", choices=("nlink", "dwm1001"), default=None, help="uwb: the module's protocol")
    p.add_argument("--uwb-baud", type=int, default=None,
                   help="uwb: baud rate (default: the module's factory rate, nlink 921600, dwm1001 115200)")
    p.add_argument("--anchor", type=lambda s: int(s, 0), default=None, metavar="ID",
                   help="uwb: the landmark's anchor id (NLink node id, DWM1001 UWB address such as 0x1a2b)")
    p.add_argument("--landmark-ned", default=None, metavar="N,E,D",
                   help="the landmark in the local NED frame [m] (sim: needed; mavlink: for scoring)")
    p.add_argument("--landmark-connect", default=None, metavar="URL",
                   help="the landmark is a second vehicle (the target UAV, e.g. SITL -I 1 on tcp:127.0.0.1:5770): "
                   "its position gives the range and its altitude the relative height")
    p.add_argument("--sensor-id", type=int, default=0, help="DISTANCE_SENSOR id of the UWB range (mavlink; default 0)")
    p.add_argument("--sensor-system", type=int, default=None, metavar="SYSID",
                   help="MAVLink system id the UWB bridge sends DISTANCE_SENSOR from (mavlink; default: the vehicle's "
                   "own, from its heartbeat)")
    p.add_argument("--sensor-component", type=int, default=191, metavar="COMPID",
                   help="MAVLink component id of the UWB bridge (mavlink; default 191, MAV_COMP_ID_ONBOARD_COMPUTER: "
                   "a bridge on the companion computer; the autopilot's own rangefinder is component 1 and is "
                   "never read as the UWB range)")
    p.add_argument("--sensor-orientation", type=int, default=100, metavar="ORIENT",
                   help="MAV_SENSOR_ORIENTATION of the UWB range's DISTANCE_SENSOR (mavlink; default 100, "
                   "MAV_SENSOR_ROTATION_CUSTOM: neither ArduPilot nor PX4 takes it for a height or an obstacle)")
    p.add_argument("--odometry", choices=("local_position", "odometry"), default="local_position",
                   help="where the odometry comes from: LOCAL_POSITION_NED (default; ArduPilot and PX4) or ODOMETRY "
                   "(PX4; frame_id MAV_FRAME_LOCAL_NED only)")
    p.add_argument("--landmark-height", type=float, default=None, metavar="M",
                   help="the landmark's height above the origin [m] (mavlink, uwb; default -D of --landmark-ned, "
                   "else 0)")
    p.add_argument("--airborne", action="store_true",
                   help="the vehicle is already flying in the commanding mode: no take-off sequence")
    p.add_argument("--origin", default=None, metavar="LAT,LON,ALT",
                   help="EKF origin to send before arming (no GPS: optical flow); degrees, degrees, metres")
    from ..vehicle.autopilot import autopilots

    p.add_argument("--autopilot", default="auto", choices=("auto", *autopilots()),
                   help="the flight stack: auto (default) detects it from the heartbeat (ArduPilot Copter in "
                   "GUIDED, PX4 in OFFBOARD: docs/flight.md, docs/px4.md)")
    for flag, default, metavar, text in _POSITIVE_OPTIONS:
        p.add_argument(flag, type=float, default=default, metavar=metavar, help=text)
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated UWB model (default: the scenario's)")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing: the passphrase file of the vehicle's key (its SHA-256 is the key, as "
                   "MAVProxy derives it; readable by its owner only): our messages signed, the vehicle's unsigned or "
                   "badly signed ones refused (rangedock signing setup installs a key)")
    p.add_argument("--land", action="store_true", help="land after docking")
    p.add_argument("--log", type=Path, default=None, metavar="FILE",
                   help="flight log (CSV, rangedock's log format, one row per period, flushed as it flies)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the flight summary as JSON here")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show the progress line (default: when stderr is a terminal)")
    p.set_defaults(func=run)


#: The options that take a positive number (refused otherwise before connecting): flag, default, metavar, help.
_POSITIVE_OPTIONS: tuple[tuple[str, float | None, str, str], ...] = (
    ("--takeoff", 5.0, "M", "take-off height [m] (default 5)"),
    ("--landmark-takeoff", None, "M", "take the target vehicle (--landmark-connect) off to this height first and "
     "hover it there"),
    ("--geofence", None, "M", "radius around the start the vehicle may not leave [m] (it hovers and the flight "
     "stops)"),
    ("--max-time", None, "S", "vehicle seconds of docking before giving up (hover) (default: the scenario's "
     "duration)"),
    ("--range-timeout", None, "S", "seconds without an accepted range before FAULT (default: the navigator's, 5 s)"),
    ("--connect-timeout", 30.0, "S", "wall seconds to wait for the connection and the first heartbeat (default 30)"),
    ("--heartbeat-timeout", 3.0, "S", "wall seconds without a heartbeat before the link counts as lost (default 3)"),
)


def _triple(text: str | None, what: str) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CLIError(f"{what} must be three numbers separated by commas, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CLIError(f"{what} must be three finite numbers separated by commas, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(value: float | None, what: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise CLIError(f"{what} must be a positive number, got {value:g}")


def check_arguments(args: argparse.Namespace) -> dict[str, Any]:
    """Validate the arguments that need no vehicle (exit 2 with one line before connecting)."""
    landmark = _triple(args.landmark_ned, "--landmark-ned")
    origin = _triple(args.origin, "--origin")
    if origin is not None and not (-90 <= origin[0] <= 90 and -180 <= origin[1] <= 180):
        raise CLIError(f"--origin latitude must be in [-90, 90] and longitude in [-180, 180], got {args.origin!r}")
    for flag, *_ in _POSITIVE_OPTIONS:
        _positive(getattr(args, flag[2:].replace("-", "_")), flag)
    if args.landmark_connect is None and args.range_source == "sim" and landmark is None:
        raise CLIError("--range-source sim needs --landmark-ned N,E,D (or --landmark-connect for a target vehicle)")
    if args.landmark_connect is None and args.range_source == "uwb" and (
            args.uwb_port is None or args.uwb_protocol is None or args.anchor is None):
        raise CLIError("--range-source uwb needs --uwb-port DEVICE, --uwb-protocol nlink|dwm1001 and --anchor ID")
    if args.uwb_baud is not None and args.uwb_baud <= 0:
        raise CLIError(f"--uwb-baud must be a positive baud rate, got {args.uwb_baud}")
    for value, what, low in ((args.sensor_id, "--sensor-id", 0), (args.sensor_system, "--sensor-system", 1),
                             (args.sensor_component, "--sensor-component", 1),
                             (args.sensor_orientation, "--sensor-orientation", 0)):
        if value is not None and not low <= value <= 255:
            raise CLIError(f"{what} must be in {low}-255 (one byte of the MAVLink message), got {value}")
    if args.sensor_component == 1:
        print("fly: note: --sensor-component 1 is the autopilot itself; its own rangefinder is told apart only by "
              "--sensor-id and --sensor-orientation", file=sys.stderr)
    from ..vehicle.connection import parse_connection

    for url, what in ((args.connect, "--connect"), (args.landmark_connect, "--landmark-connect")):
        if url is not None:
            try:
                parse_connection(url)
            except ParameterError as exc:
                raise CLIError(f"{what}: {exc}") from None
    if args.range_noise is not None and not (math.isfinite(args.range_noise) and args.range_noise >= 0):
        raise CLIError(f"--range-noise must be a number >= 0 [m], got {args.range_noise:g}")
    if not (math.isfinite(args.vehicle_radius) and args.vehicle_radius >= 0):
        raise CLIError(f"--vehicle-radius must be a number >= 0 [m], got {args.vehicle_radius:g}")
    signing_key = None
    if args.signing_key is not None:
        from ..vehicle.signing import SigningKey

        try:
            signing_key = SigningKey.from_file(args.signing_key)
        except ParameterError as exc:
            raise CLIError(f"--signing-key: {exc}") from None
    name = args.scenario or ("journal_3d_flight" if args.dims == 3 else "section6_experiment")
    check_flight_outputs(args.log, args.json, name)  # before connecting: exit 2 naming both
    with unproven_notes() as notes:
        scenario = load_scenario(name)
    unproven = "; ".join(notes)
    dims = scenario.params.dimension
    if args.dims is not None and args.dims != dims:
        other = "journal_3d_flight" if args.dims == 3 else "section6_experiment"
        raise CLIError(f"--dims {args.dims} but scenario {scenario.name!r} is {dims}D; use a {args.dims}D scenario "
                       f"such as {other}")
    band = None
    if dims == 3:
        h = args.takeoff
        floor, ceiling = scenario.altitude_band or (min(2.0, h / 2.0), h + 20.0)
        floor = floor if args.floor is None else args.floor
        ceiling = ceiling if args.ceiling is None else args.ceiling
        if not (math.isfinite(floor) and math.isfinite(ceiling) and 0.0 <= floor < ceiling):
            raise CLIError(f"the altitude band needs 0 <= --floor < --ceiling [m], got {floor:g} and {ceiling:g}")
        if not args.airborne and not floor <= h <= ceiling:
            raise CLIError(f"--takeoff {h:g} m is outside the altitude band {floor:g}-{ceiling:g} m")
        band = (floor, ceiling)
    elif args.floor is not None or args.ceiling is not None:
        raise CLIError("--floor and --ceiling are for 3D flights (--dims 3); a planar flight holds its height")
    gate = flight_gate(scenario, args.range_noise)
    params = scenario.params
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        if args.speed_tracking:  # the setpoint may reach SpeedTracker's bound: the braking is judged from there
            params = dataclasses.replace(params, max_speed=SpeedTracker(params.period, params.max_speed).boost
                                         * params.max_speed, enforce_conditions=False)
        problem = flight_safety_problem(params, gate.range_noise, unproven=unproven,
                                        allow_unproven=args.allow_unproven, vehicle_radius=args.vehicle_radius)
    if problem:
        raise CLIError(f"scenario {scenario.name!r}: {problem}")
    if unproven:
        print(f"note: scenario {scenario.name!r} is {unproven} (flown: --allow-unproven)", file=sys.stderr)
    return {"landmark": landmark, "origin": origin, "scenario": scenario, "gate": gate, "band": band,
            "signing_key": signing_key}


def flight_gate(scenario: Any, range_noise: float | None = None) -> RangeGate:
    """The physics gate a flight of ``scenario`` gets: from its UWB model (the odometry is the
    vehicle's own, so the gate keeps its optical-flow defaults), ``range_noise`` overriding."""
    over = {} if range_noise is None else {"range_noise": range_noise}
    return RangeGate.from_sensors(scenario.range_sensor, None, **over)


class _ProgressLine:
    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._last = -math.inf
        self._shown = False

    def __call__(self, t: float, d: float, status: str) -> None:
        if not self.enabled or t - self._last < 0.5:
            return
        self._last = t
        self._shown = True
        sys.stderr.write(f"\rfly: vehicle time {t:7.1f} s   distance {d:7.2f} m   {status:<8}")
        sys.stderr.flush()

    def close(self) -> None:
        if self._shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    checked = check_arguments(args)
    from ..vehicle.autopilot import detect
    from ..vehicle.fly import fly
    from ..vehicle.link import MavlinkLink
    from ..vehicle.sources import MavlinkRange, RangeSource, SimRange, TargetVehicleRange

    scenario = checked["scenario"]
    seed = scenario.seed if args.seed is None else args.seed
    link = MavlinkLink(args.connect, heartbeat_timeout=args.heartbeat_timeout, connect_timeout=args.connect_timeout,
                       odometry=args.odometry, signing_key=checked["signing_key"])
    target = None
    source: RangeSource | None = None
    bar = _ProgressLine(sys.stderr.isatty() if args.progress is None else args.progress)
    try:
        autopilot = detect(link, None if args.autopilot == "auto" else args.autopilot)
        if args.landmark_connect is not None:
            target = MavlinkLink(args.landmark_connect, heartbeat_timeout=args.heartbeat_timeout,
                                 connect_timeout=args.connect_timeout)
            target_ap = detect(target, None if args.autopilot == "auto" else args.autopilot)
            target_ap.request_streams(10.0)
            if args.landmark_takeoff is not None:  # the same take-off sequence as the docking vehicle's
                target_ap.launch(args.landmark_takeoff)
            source = TargetVehicleRange(target, link, scenario.range_sensor, seed=seed)
        elif args.range_source == "sim":
            source = SimRange(checked["landmark"], scenario.range_sensor, seed=seed)
        else:
            lm = checked["landmark"]
            height = args.landmark_height if args.landmark_height is not None else (-lm[2] if lm else 0.0)
            if args.range_source == "uwb":
                from ..vehicle.uwb import UwbPort, UwbRangeSource

                source = UwbRangeSource(UwbPort(args.uwb_port, args.uwb_protocol, args.uwb_baud), args.anchor,
                                        landmark_height=height, landmark_ned=lm)
            else:
                source = MavlinkRange(link, args.sensor_id, landmark_height=height, landmark_ned=lm,
                                      system=args.sensor_system, component=args.sensor_component,
                                      orientation=args.sensor_orientation)
        try:
            result = fly(
                link, autopilot, scenario.params, source,
                takeoff=None if args.airborne else args.takeoff, origin=checked["origin"], geofence=args.geofence,
                max_time=scenario.duration if args.max_time is None else args.max_time,
                range_timeout=args.range_timeout, initial_estimate=scenario.initial_estimate, land=args.land,
                log=args.log, progress=bar, estimator=args.estimator, gate=checked["gate"],
                altitude_band=checked["band"], speed_tracking=args.speed_tracking,
            )
        finally:
            bar.close()
    except KeyboardInterrupt as exc:  # before the docking loop (take-off): nothing is commanded yet but the climb
        signum = getattr(exc, "signum", signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
        name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        print(f"fly: interrupted ({name}) before docking started; the autopilot finishes its take-off and hovers",
              file=sys.stderr)
        return 128 + signum
    finally:
        link.close()
        if target is not None:
            target.close()
        if source is not None:
            source.close()
    lost = getattr(source, "lost", None)  # a UWB port that disappeared in flight
    if lost:
        print(f"fly: {lost}; no range from then on", file=sys.stderr)
    if args.json is not None:
        text = json.dumps(jsonable(result.to_dict()), indent=2, allow_nan=False) + "\n"
        write_file(args.json, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    _print(result)
    for warning in result.link_warnings:
        print(f"fly: warning: {warning}", file=sys.stderr)
    if result.stop_reason in ("error", "link error"):
        print(f"fly: {result.stop_reason}: {result.message}", file=sys.stderr)
    return result.exit_code


def _print(r: Any) -> None:
    def f(x: float | None, unit: str) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{x:.2f} {unit}"

    rows = [
        ("ended", f"{r.stop_reason} ({r.status})" + (f": {r.message}" if r.message else "")),
        ("docking time", f(r.docking_time_s, "s")),
        ("distance start -> end", f"{f(r.initial_distance_m, 'm')} -> {f(r.final_distance_m, 'm')} "
                                  f"(planar {f(r.final_planar_distance_m, 'm')})"),
        ("path length", f(r.path_length_m, "m")),
        ("commands / periods", f"{r.commands_sent} / {r.periods} ({r.missed_periods} missed)"),
        ("max command", f"{r.max_command_mps:.3f} m/s (U = {r.max_speed_mps:g})"),
        ("estimator", r.estimator + f" ({r.dims}D" + (", speed tracking" if r.speed_tracking else "") + ")"),
        ("mean speed true / measured", f"{f(r.mean_true_speed_mps, 'm/s')} / {f(r.mean_measured_speed_mps, 'm/s')}"),
        ("rejections, bad bytes", f"{r.rejections}, {r.bad_bytes}"
                                  + (f" ({', '.join(f'{k} {v}' for k, v in r.rejection_counts.items())})"
                                     if r.rejection_counts else "")),
        *([("true altitude min / max", f"{f(r.min_true_altitude_m, 'm')} / {f(r.max_true_altitude_m, 'm')} "
                                       f"(band {r.altitude_band_m[0]:g}-{r.altitude_band_m[1]:g} m)")]
          if r.altitude_band_m else []),
        ("range intake rejected", ", ".join(f"{n} {why}" for why, n in r.range_intake_rejections.items()) or "none"),
        ("vehicle / wall time", f"{r.vehicle_time_s:.1f} s / {r.wall_time_s:.1f} s"),
        *([("link", describe_link(r.link))] if r.link else []),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
