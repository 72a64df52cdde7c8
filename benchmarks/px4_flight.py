"""One docking flight against PX4 SITL (SIH), over the vehicle link and the PX4 autopilot.

Used by the PX4 tests (run as a script inside a private network namespace) and by
``benchmarks/flight_px4.py``. It flies Section VI's on-board loop (the planar navigator with the
relative height known) through :class:`rangedock.vehicle.px4.Px4`, with a simulated UWB range
from SIH's true position to a landmark fixed in the EKF's local frame, sends every range to PX4
as DISTANCE_SENSOR (so its ULog holds it) and writes rangedock's own log of the same flight.

``--event`` provokes one failure part way (``--event-after`` vehicle seconds of docking) and
records what follows:

``loss``       rangedock stops sending anything (setpoints, heartbeat requests): PX4's setpoint
               loss failsafe (COM_OF_LOSS_T, COM_OBL_RC_ACT) takes over.
``pilot``      a ground station (a second MAVLink system on the same link) switches to Hold:
               the loop must stop commanding within one period of seeing it.
``range``      the range source goes silent: the navigator's range timeout gives FAULT, zero
               velocity, a hover.
``heartbeat``  PX4 is frozen (SIGSTOP) for 6 wall seconds: the link reports the heartbeat lost
               and the loop stops; PX4, resumed, meets a dead setpoint stream.

Prints (and with ``--json`` writes) a summary; ``--log`` writes the flight log (rangedock's
native layout: the planar distance, x, y of the EKF, the true position and the landmark).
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
    range_noise: float = 0.0,
    seed: int = 0,
    event: str = "none",
    event_after: float = 5.0,
    watch: float = 15.0,
    log: str | None = None,
    ulog: str | None = None,
    range_id: int = 7,
    of_loss_t: float | None = 3.0,
) -> dict[str, Any]:
    """Fly one docking flight against a fresh PX4 SITL; the summary (see the module doc)."""
    from rangedock.errors import LinkError
    from rangedock.io.logs import RangeLog, write_log
    from rangedock.navigator import DockingNavigator, NavigatorStatus
    from rangedock.onboard import PlanarDockingLoop
    from rangedock.sim.scenario import load_scenario
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.link import HeartbeatLost, MavlinkLink, Odometer
    from rangedock.vehicle.px4 import AUTO, AUTO_LOITER, MAV_CMD_DO_SET_MODE
    from rangedock.vehicle.px4_sitl import Px4Sitl

    if event not in EVENTS:
        raise ValueError(f"event must be one of {', '.join(EVENTS)}, got {event!r}")
    params_px4 = {"COM_OBL_RC_ACT": 5, **(params or {})}
    sc = load_scenario(scenario)
    p = sc.params
    T = p.period
    lm = np.asarray(landmark, dtype=float)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"event": event, "landmark_ned": lm.tolist(), "speed_factor": speed_factor,
                           "scenario": scenario, "period_s": T, "max_speed": p.max_speed}
    wall0 = time.monotonic()
    with Px4Sitl(sitl, speed_factor=speed_factor, params=params_px4) as px4:
        link = MavlinkLink(px4.connection_string)
        try:
            ap = detect(link)
            out["autopilot"] = ap.name
            ap.request_streams(1.0 / T * 2)
            if of_loss_t is not None:
                # PX4's start-up script scales COM_OF_LOSS_T by the speed factor (8 s of vehicle time
                # at 8x); for that long PX4 would fly the dead stream's fallback (zero velocity, no
                # height hold) before its failsafe. Set it back near the real-time default.
                out["COM_OF_LOSS_T"] = ap.set_parameter("COM_OF_LOSS_T", of_loss_t)
            try:
                ap.prepare()
            except LinkError as exc:
                out.update(refused=str(exc), docked=False)
                return out
            ap.enter_command_mode()
            ap.arm()
            ap.takeoff(takeoff)
            nav = DockingNavigator(p)
            loop = PlanarDockingLoop(nav)
            odo = Odometer()
            rows: list[tuple[float, ...]] = []
            cmds: list[float] = []
            modes: list[tuple[float, str]] = []

            def true_range(s: Any) -> float:
                noise = rng.normal(0.0, range_noise) if range_noise else 0.0
                return float(np.linalg.norm(s.true_position - lm)) + noise

            # PX4's logger subscribes to a new distance_sensor instance within about 0.4 s of its
            # first message: range for one vehicle second before the docking starts, so that the
            # ULog holds every range of the flight
            t_pre = link.vehicle_time
            while link.vehicle_time - t_pre < 1.0:
                s = link.next_sample(link.vehicle_time + T)
                ap.send_velocity((0.0, 0.0, 0.0))
                ap.send_range(true_range(s), sensor_id=range_id)

            s = link.next_sample(link.vehicle_time)
            odo.update(s.position)
            r = true_range(s)
            qz = -(s.position[2] - lm[2])
            v = loop.start(r, qz)
            t_start = s.t
            out["initial_distance_m"] = float(np.linalg.norm(s.true_position - lm))
            out["initial_planar_distance_m"] = float(np.linalg.norm((s.true_position - lm)[:2]))
            t_next = s.t
            k = 0
            event_t = math.nan
            seen_t = math.nan
            last_cmd_t = math.nan
            status = "RUNNING"
            stop_reason = ""
            path = 0.0
            prev_true = s.true_position.copy()
            resume: threading.Timer | None = None
            event_wall = math.nan
            event_k = 0
            transitions: list[tuple[float, str]] = [(link.vehicle_time, ap.mode_name())]

            def on_message(msg: Any) -> None:
                if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == link.target_system:
                    name = ap.mode_name(msg)
                    if name != transitions[-1][1]:
                        transitions.append((link.vehicle_time, name))

            link.add_listener(on_message)
            while True:
                # command for this period, then wait for the next sample
                if event == "loss" and math.isfinite(event_t):
                    break
                if not ap.commanding_allowed():
                    seen_t = link.vehicle_time
                    stop_reason = f"mode {ap.mode_name()}"
                    break
                link.send_velocity((float(v[0]), float(v[1]), 0.0))
                last_cmd_t = link.vehicle_time
                cmds.append(float(np.hypot(v[0], v[1])))
                t_next += T
                k += 1
                try:
                    s = link.next_sample(t_next)
                except HeartbeatLost as exc:
                    stop_reason = "heartbeat lost"
                    seen_t = link.vehicle_time
                    out["heartbeat_error"] = str(exc)
                    out["heartbeat_lost_wall_s"] = time.monotonic() - event_wall
                    break
                path += float(np.linalg.norm((s.true_position - prev_true)[:2]))
                prev_true = s.true_position.copy()
                disp = odo.update(s.position)
                elapsed = s.t - t_start
                if event != "none" and not math.isfinite(event_t) and elapsed >= event_after:
                    event_t = s.t
                    event_k = k
                    event_wall = time.monotonic()
                    if event == "pilot":
                        link._conn.mav.srcSystem = 254  # a ground station on the same link
                        link.send(lambda mav: mav.command_long_send(link.target_system, link.target_component,
                                                                    MAV_CMD_DO_SET_MODE, 0, 1, AUTO, AUTO_LOITER,
                                                                    0, 0, 0, 0))
                        link._conn.mav.srcSystem = 255
                    elif event == "heartbeat":
                        os.kill(px4.process.pid, signal.SIGSTOP)
                        resume = threading.Timer(6.0, os.kill, (px4.process.pid, signal.SIGCONT))
                        resume.start()
                    if event == "loss":
                        continue
                silent = event == "range" and math.isfinite(event_t)
                r = None if silent else true_range(s)
                qz = -(s.position[2] - lm[2])
                v = loop.step(r, disp, qz)
                if r is not None:
                    ap.send_range(r, sensor_id=range_id)
                d_true = float(np.linalg.norm((s.true_position - lm)[:2]))
                d_planar = math.nan if r is None else math.sqrt(max(r * r - qz * qz, 0.0))
                rows.append((s.t, d_planar, s.position[0], s.position[1], *s.true_position, *lm, d_true))
                if nav.status is NavigatorStatus.FAULT and "fault_t" not in out:
                    out["fault_t"] = s.t
                    out["fault_after_s"] = s.t - event_t if math.isfinite(event_t) else math.nan
                    out["fault_after_periods"] = k - event_k + 1 if math.isfinite(event_t) else -1
                    out["fault_reason"] = nav.fault_reason
                if nav.status is NavigatorStatus.DOCKED:
                    status = "DOCKED"
                    out["docking_time_s"] = s.t - t_start
                    break
                if nav.status is NavigatorStatus.FAULT and event == "range" and s.t - out["fault_t"] >= watch:
                    status = "FAULT"
                    break
                if elapsed > max_time:
                    status = "TIMEOUT"
                    break
            status = nav.status.name if status == "RUNNING" else status
            out.update(status=status, docked=status == "DOCKED", periods=k, stop_reason=stop_reason,
                       event_t=event_t, seen_t=seen_t, last_command_t=last_cmd_t, max_command=max(cmds or [0.0]),
                       commands_sent=link.stats.commands_sent, path_length_m=path, rejections=nav.rejections)
            if math.isfinite(event_t):
                after = [t_ for t_, name in transitions if t_ >= event_t and name != "OFFBOARD"]
                out["mode_change_seen_t"] = after[0] if after else math.nan
            # watch what the vehicle does next (failsafe, hover) without commanding
            watch_rows: list[tuple[float, float, float, float, float, str, bool, float, float]] = []
            if event in ("loss", "heartbeat", "pilot", "range") or status != "DOCKED":
                if resume is not None:
                    resume.join()
                    link._last_heartbeat_wall = time.monotonic()
                t0 = link.vehicle_time
                while link.vehicle_time - t0 < watch:
                    link.pump(0.02)
                    if link._pos is not None:
                        tp = link.true_state()
                        tpos = tp[0] if tp is not None else link._pos[1]
                        tvel = tp[1] if tp is not None else link._pos[2]
                        watch_rows.append((link.vehicle_time, float(tpos[2]), float(np.hypot(tvel[0], tvel[1])),
                                           float(tpos[0]), float(tpos[1]), ap.mode_name(), ap.armed(),
                                           float(link._pos[1][2]), float(np.hypot(*link._pos[2][:2]))))
                    if event == "range" and ap.commanding_allowed():
                        # the loop is still in charge while FAULT: it keeps commanding zero
                        link.send_velocity((0.0, 0.0, 0.0))
                modes = []
                for row in watch_rows:
                    if not modes or modes[-1][1] != row[5]:
                        modes.append((row[0], row[5]))
                out["watch"] = {
                    "t0": t0,
                    "modes": modes,
                    "z_start": watch_rows[0][1] if watch_rows else math.nan,
                    "z_min": min(r_[1] for r_ in watch_rows) if watch_rows else math.nan,
                    "z_max": max(r_[1] for r_ in watch_rows) if watch_rows else math.nan,
                    "speed_end": watch_rows[-1][2] if watch_rows else math.nan,
                    "armed_end": watch_rows[-1][6] if watch_rows else False,
                    # (vehicle time, true z, true speed, EKF z, EKF speed)
                    "samples": [(round(a, 2), round(b, 3), round(c, 3), round(z_, 3), round(v_, 3))
                                for a, b, c, *_, z_, v_ in watch_rows[::10]],
                }
            elif status == "DOCKED":
                ap.hold()
                out["mode_after"] = ap.mode_name()
            final = link.true_state()
            if final is not None:
                out["final_planar_distance_m"] = float(np.linalg.norm((final[0] - lm)[:2]))
                out["final_distance_m"] = float(np.linalg.norm(final[0] - lm))
            out["vehicle_time_s"] = link.vehicle_time - t_start
            out["mode_end"] = ap.mode_name()
            out["modes_seen"] = modes
            out["transitions"] = transitions
            if log is not None and rows:
                a = np.array(rows, dtype=float)
                write_log(RangeLog(t=a[:, 0], range=a[:, 1], odometry=a[:, 2:4], odometry_kind="position",
                                   true_position=a[:, 4:7], landmark_position=a[:, 7:10]), log)
                out["log"] = log
                out["distance_series"] = [(round(t_ - t_start, 2), round(d, 3)) for t_, d in a[::10, [0, 10]]]
        finally:
            link.close()
        px4.stop()
        if ulog is not None and px4.ulog_path is not None:
            shutil.copyfile(px4.ulog_path, ulog)
            out["ulog"] = ulog
        out["px4_returncode"] = px4.returncode
        out["lock_left"] = px4.lock_file.exists() or px4.socket_file.exists()
    out["wall_time_s"] = time.monotonic() - wall0
    return out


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
    ap.add_argument("--range-noise", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--event", choices=EVENTS, default="none")
    ap.add_argument("--event-after", type=float, default=5.0)
    ap.add_argument("--watch", type=float, default=15.0)
    ap.add_argument("--log", default=None)
    ap.add_argument("--ulog", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--of-loss-t", type=float, default=3.0, help="COM_OF_LOSS_T to set [vehicle s]; <= 0 keeps PX4's")
    args = ap.parse_args(argv)
    params = {}
    for item in args.param:
        name, _, value = item.partition("=")
        params[name] = float(value) if "." in value else int(value)
    result = fly(landmark=_floats(args.landmark_ned, 3, "--landmark-ned"), sitl=args.sitl,  # type: ignore[arg-type]
                 speed_factor=args.speed_factor, params=params, scenario=args.scenario, takeoff=args.takeoff,
                 max_time=args.max_time, range_noise=args.range_noise, seed=args.seed, event=args.event,
                 event_after=args.event_after, watch=args.watch, log=args.log, ulog=args.ulog,
                 of_loss_t=args.of_loss_t if args.of_loss_t > 0 else None)
    text = json.dumps(result, indent=1, default=float)
    if args.json:
        Path(args.json).write_text(text + "\n", "utf-8")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    raise SystemExit(main())
