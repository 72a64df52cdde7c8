"""One docking flight against PX4 SITL (SIH), over the vehicle link and the PX4 autopilot.

Used by the PX4 tests (run as a script inside a private network namespace) and by the PX4 table
of ``benchmarks/flight.py``. It flies :func:`rangedock.vehicle.fly.fly` (what ``rangedock fly``
runs: Section VI's planar on-board loop) through :class:`rangedock.vehicle.px4.Px4`, with the
scenario's simulated UWB range from SIH's true position to a landmark fixed in the EKF's local
frame; PX4 logs every range (DISTANCE_SENSOR) in its ULog, and ``--log`` writes rangedock's own
flight log of the same flight.

``--event`` provokes one failure part way (``--event-after`` vehicle seconds of docking) and
records what follows:

``loss``       the uplink dies (nothing rangedock sends arrives): PX4's setpoint-loss failsafe
               (COM_OF_LOSS_T, COM_OBL_RC_ACT) takes over, and the loop sees the mode change.
``pilot``      a ground station (a second MAVLink system on the same link) switches to Hold:
               the loop must stop commanding within one period of seeing it.
``range``      the range source goes silent: the navigator's range timeout gives FAULT, zero
               velocity, a hover.
``heartbeat``  PX4 is frozen (SIGSTOP) for 6 wall seconds: the link reports the heartbeat lost
               and the loop stops; PX4, resumed, meets a dead setpoint stream.

Prints (and with ``--json`` writes) the flight's summary (``FlightResult``), the mode changes,
and what the vehicle did in the ``--watch`` vehicle seconds after the loop ended.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

EVENTS = ("none", "loss", "pilot", "range", "heartbeat")


def fly(
    *,
    landmark: tuple[float, float, float],
    sitl: str | None = None,
    speed_factor: float = 8.0,
    params: dict[str, float] | None = None,
    scenario: str = "section6_experiment",
    takeoff: float = 3.0,
    max_time: float = 120.0,
    seed: int | None = None,
    event: str = "none",
    event_after: float = 5.0,
    watch: float = 15.0,
    log: str | None = None,
    ulog: str | None = None,
    of_loss_t: float | None = 3.0,
    geofence: float | None = None,
    feedforward: bool = True,
    sih_sensor_params: bool = True,
    estimator: str = "paper",
    speed_tracking: bool = True,
) -> dict[str, Any]:
    """Fly one docking with :func:`rangedock.vehicle.fly.fly` against a fresh PX4 SITL; the summary."""
    from rangedock.errors import LinkError
    from rangedock.sim.scenario import load_scenario
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly as fly_loop
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.px4 import AUTO, AUTO_LOITER, MAV_CMD_DO_SET_MODE
    from rangedock.vehicle.px4_sitl import Px4Sitl
    from rangedock.vehicle.sources import RangeReading, RangeSource, SimRange

    if event not in EVENTS:
        raise ValueError(f"event must be one of {', '.join(EVENTS)}, got {event!r}")
    sc = load_scenario(scenario)
    p = sc.params
    T = p.period
    lm = np.asarray(landmark, dtype=float)
    out: dict[str, Any] = {"event": event, "landmark_ned": lm.tolist(), "speed_factor": speed_factor,
                           "scenario": scenario, "period_s": T, "max_speed": p.max_speed}

    class Silenceable(RangeSource):
        """The scenario's simulated UWB range, which the "range" event silences."""

        name = "sim"

        def __init__(self) -> None:
            self.inner = SimRange(lm, sc.range_sensor, seed=sc.seed if seed is None else seed)
            self.silent = False

        def read(self, sample: Any, k: int) -> RangeReading:
            reading = self.inner.read(sample, k)
            return RangeReading(None, reading.relative_height, reading.landmark) if self.silent else reading

    wall0 = time.monotonic()
    out["sih_sensor_params"] = sih_sensor_params
    with Px4Sitl(sitl, speed_factor=speed_factor, params={"COM_OBL_RC_ACT": 5, **(params or {})},
                 sih_sensor_params=sih_sensor_params) as px4:
        link = MavlinkLink(px4.connection_string)
        try:
            ap = detect(link)
            out["autopilot"] = ap.name
            if hasattr(ap, "feedforward"):
                ap.feedforward = feedforward  # the command's acceleration sent with it (PX4)
            # PX4 streams some 2000 messages a wall second at 8x; on a loaded machine the link's
            # socket overflows and a PARAM_VALUE may be lost among them (fly() turns the unused
            # streams off first too): turn them off before setting parameters
            ap.request_streams(2.0 / T)
            if of_loss_t is not None:
                # PX4's start-up script scales COM_OF_LOSS_T by the speed factor (8 s of vehicle time
                # at 8x); for that long PX4 would fly a dead stream's fallback (zero velocity, no
                # height hold) before its failsafe. Set it back near the real-time default.
                out["COM_OF_LOSS_T"] = ap.set_parameter("COM_OF_LOSS_T", of_loss_t)
            transitions: list[tuple[float, str]] = []
            sent: list[float] = []  # vehicle time of each velocity command
            sent_wall: list[float] = []  # and its wall time

            heartbeats: list[float] = []  # vehicle time of each heartbeat read
            polls: list[float] = []  # and of each heartbeat rangedock asked for (MAV_CMD_REQUEST_MESSAGE)
            ticks: list[float] = []  # the sample time of each control period that went on to command

            def on_message(msg: Any) -> None:
                if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == link.target_system:
                    heartbeats.append(link.vehicle_time)
                    name = ap.mode_name(msg)
                    if not transitions or name != transitions[-1][1]:
                        transitions.append((link.vehicle_time, name))

            link.add_listener(on_message)
            request_heartbeat = ap._request_heartbeat

            def poll() -> None:
                before = ap._last_request
                request_heartbeat()
                if ap._last_request != before:  # sent, not throttled
                    polls.append(link.vehicle_time)

            ap._request_heartbeat = poll  # type: ignore[method-assign]
            send = link.send_velocity

            def send_velocity(v: Any) -> None:
                sent.append(link.vehicle_time)
                sent_wall.append(time.monotonic())
                send(v)

            link.send_velocity = send_velocity  # type: ignore[method-assign]
            source = Silenceable()
            state: dict[str, Any] = {"event_t": math.nan, "event_k": -1, "event_wall": math.nan}
            resume: list[threading.Timer] = []

            def provoke(k: int, sample: Any) -> bool:
                ticks.append(sample.t)
                if event == "none" or state["event_k"] >= 0 or k * T < event_after:
                    return False
                state.update(event_t=sample.t, event_k=k, event_wall=time.monotonic())
                truth = link.true_state()
                # the true altitude (SIH's, in the EKF's frame) and the EKF's when the failure came
                state.update(event_true_z=float(truth[0][2]) if truth is not None else math.nan,
                             event_ekf_z=float(link._pos[1][2]) if link._pos is not None else math.nan)
                if event == "pilot":  # a ground station (system 254) on the same link switches to Hold
                    mav = link._conn.mav
                    mav.srcSystem = 254
                    mav.command_long_send(link.target_system, link.target_component, MAV_CMD_DO_SET_MODE, 0,
                                          1, AUTO, AUTO_LOITER, 0, 0, 0, 0)
                    mav.srcSystem = 255
                elif event == "range":
                    source.silent = True
                elif event == "loss":  # the radio's uplink dies: nothing rangedock sends arrives
                    link._send = lambda write: None  # type: ignore[method-assign]
                elif event == "heartbeat":
                    os.kill(px4.process.pid, signal.SIGSTOP)
                    timer = threading.Timer(6.0, os.kill, (px4.process.pid, signal.SIGCONT))
                    timer.start()
                    resume.append(timer)
                return False

            try:
                result = fly_loop(link, ap, p, source, takeoff=takeoff, max_time=max_time, geofence=geofence,
                                  initial_estimate=sc.initial_estimate, log=log, stop=provoke, stream_rate=2.0 / T,
                                  altitude_band=sc.altitude_band if p.dimension == 3 else None, estimator=estimator,
                                  speed_tracking=speed_tracking)
            except LinkError as exc:
                out.update(refused=str(exc), docked=False)
            else:  # flown: its summary (a refusal keeps its ULog too, below, to say why)
                end_wall = time.monotonic()
                # the last vehicle time any message carried: after a SIGSTOP, PX4's clock when it froze
                # (the messages it had sent before are still read, and commanded on, after the event)
                out["frozen_t"] = link.vehicle_time
                out["truth_height_shift_m"] = getattr(ap, "truth_height_shift", None)
                out["lost_after_wall_s"] = end_wall - state["event_wall"]
                out["silent_before_end_wall_s"] = end_wall - sent_wall[-1] if sent_wall else math.nan
                out.update(result.to_dict(series=True))
                out.update(event_t=state["event_t"], event_k=state["event_k"],
                           event_true_z=state.get("event_true_z", math.nan),
                           event_ekf_z=state.get("event_ekf_z", math.nan),
                           last_command_t=sent[-1] if sent else math.nan, transitions=transitions)
                if math.isfinite(state["event_t"]):
                    after = [t_ for t_, name in transitions if t_ >= state["event_t"] and name != "OFFBOARD"]
                    out["mode_change_seen_t"] = after[0] if after else math.nan
                    out["periods_after_event"] = result.periods - state["event_k"]
                    # the heartbeats read, and asked for, from 1 vehicle second before the event to 1 after
                    out.update({f"{name}_near_event": [t_ for t_ in ts if abs(t_ - state["event_t"]) <= 1.0]
                                for name, ts in (("heartbeats", heartbeats), ("polls", polls), ("ticks", ticks))})
                for timer in resume:
                    timer.join()
                    link._last_heartbeat_wall = time.monotonic()
                # watch what the vehicle does next, without commanding
                rows: list[tuple[float, ...]] = []
                modes: list[tuple[float, str]] = []
                t0 = link.vehicle_time
                while link.vehicle_time - t0 < watch:
                    link.pump(0.02)
                    if link._pos is not None:
                        truth = link.true_state()
                        tp, tv = (truth if truth is not None else (link._pos[1], link._pos[2]))
                        name = ap.mode_name()
                        if not modes or modes[-1][1] != name:
                            modes.append((link.vehicle_time, name))
                        rows.append((link.vehicle_time, float(tp[2]), float(np.hypot(tv[0], tv[1])),
                                     float(link._pos[1][2]), float(np.hypot(*link._pos[2][:2])), float(ap.armed()),
                                     float(tp[0]), float(tp[1])))
                out["watch"] = {
                    "t0": t0,
                    "modes": modes,
                    "armed_end": bool(rows[-1][5]) if rows else False,
                    # the true horizontal distance flown over the last 3 vehicle seconds of the watch
                    "moved_last_3s_m": _moved(rows, 3.0),
                    # (vehicle time, true z, true speed, EKF z, EKF speed)
                    "samples": [tuple(round(x, 3) for x in r_[:5]) for r_ in rows[::10]],
                }
                out["mode_end"] = ap.mode_name()
        finally:
            link.close()
        px4.stop()
        if ulog is not None and px4.ulog_path is not None:
            shutil.copyfile(px4.ulog_path, ulog)
            out["ulog"] = ulog
        out["log"] = log
        out["px4_returncode"] = px4.returncode
        out["lock_left"] = px4.lock_file.exists() or px4.socket_file.exists()
    out["total_wall_s"] = time.monotonic() - wall0
    return out


def _moved(rows: list[tuple[float, ...]], seconds: float) -> float:
    last = [r for r in rows if r[0] >= rows[-1][0] - seconds] if rows else []
    if len(last) < 2:
        return math.nan
    return float(np.hypot(last[-1][6] - last[0][6], last[-1][7] - last[0][7]))


def _floats(text: str, n: int, name: str) -> tuple[float, ...]:
    values = tuple(float(v) for v in text.split(","))
    if len(values) != n:
        raise SystemExit(f"{name} takes {n} comma-separated numbers, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--landmark-ned", default="8,-6,-3")
    ap.add_argument("--sitl", default=None, help="PX4 SITL folder (default ../shared/tools/px4-sitl)")
    ap.add_argument("--speed-factor", type=float, default=8.0)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--scenario", default="section6_experiment")
    ap.add_argument("--takeoff", type=float, default=3.0)
    ap.add_argument("--max-time", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--event", choices=EVENTS, default="none")
    ap.add_argument("--event-after", type=float, default=5.0)
    ap.add_argument("--watch", type=float, default=15.0)
    ap.add_argument("--log", default=None)
    ap.add_argument("--ulog", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-feedforward", action="store_true", help="send the velocity without its acceleration")
    ap.add_argument("--px4-ekf2-defaults", action="store_true",
                    help="fly PX4's EKF2 defaults, not rangedock.vehicle.px4_sitl.SIH_SENSOR_PARAMS")
    ap.add_argument("--of-loss-t", type=float, default=3.0, help="COM_OF_LOSS_T to set [vehicle s]; <= 0 keeps PX4's")
    args = ap.parse_args(argv)
    params = {}
    for item in args.param:
        name, _, value = item.partition("=")
        params[name] = float(value) if "." in value else int(value)
    result = fly(landmark=_floats(args.landmark_ned, 3, "--landmark-ned"), sitl=args.sitl,  # type: ignore[arg-type]
                 speed_factor=args.speed_factor, params=params, scenario=args.scenario, takeoff=args.takeoff,
                 max_time=args.max_time, seed=args.seed, event=args.event,
                 event_after=args.event_after, watch=args.watch, log=args.log, ulog=args.ulog,
                 of_loss_t=args.of_loss_t if args.of_loss_t > 0 else None, feedforward=not args.no_feedforward,
                 sih_sensor_params=not args.px4_ekf2_defaults)
    text = json.dumps(result, indent=1, default=float)
    if args.json:
        Path(args.json).write_text(text + "\n", "utf-8")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    raise SystemExit(main())
