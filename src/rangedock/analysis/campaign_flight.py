"""One flight of a campaign, in a process of its own: ``python -m rangedock.analysis.campaign_flight TASK``.

:func:`rangedock.analysis.campaign.run_campaign` starts this module once per flight, inside a
private network namespace where it can (``unshare -n``, the loopback up: the SITL binds every
interface and each flight has its own ports), else on instance ports of its own. It reads the
task (a JSON file written by the campaign: the campaign, the flight's drawn conditions, its
folder), starts a fresh SITL with the conditions (wind, airframe, GPS), flies the docking with
:func:`rangedock.vehicle.fly.fly` on the scenario's simulated UWB chain seeded for this flight,
writes ``flight.csv`` (the flight log) and ``flight.json`` (the flight's summary) in its folder,
compares the docking time with the ideal-sensor single integrator's from the flight's true
start, and writes ``result.json`` last (atomically): a flight without one did not end.

This process asks for SIGTERM when the one that started it dies (Linux ``PR_SET_PDEATHSIG``): a
campaign worker killed mid-flight ends its flight in the hover, as Ctrl-C does. The SITL gets
SIGKILL when this process dies (the launchers' own death signal), and the namespace goes with
its last process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["fly_conditions", "ideal_docking_time", "main"]


def ideal_docking_time(scenario: Any, start_ned: list[float], landmark_ned: list[float]) -> float | None:
    """The docking time [s] of the ideal-sensor single integrator of ``scenario`` from the
    flight's true start to its landmark (both NED, metres): what the flight is compared with."""
    from ..sim.landmark import StaticLandmark
    from ..sim.sensors import SensorChain
    from ..sim.simulate import simulate

    q0 = np.array([start_ned[0] - landmark_ned[0], start_ned[1] - landmark_ned[1], -start_ned[2]])
    sc = dataclasses.replace(scenario, uav_start=q0, landmark=StaticLandmark(np.array([0.0, 0.0, -landmark_ned[2]])),
                             range_sensor=SensorChain(), odometry_sensor=SensorChain(), duration=600.0)
    tr = simulate(sc, stop_when_docked=True)
    return float(tr.t[-1]) if int(tr.status[-1]) == 2 else None


def _ardupilot_params(c: dict[str, Any]) -> dict[str, float]:
    params = {k: float(v) for k, v in c["airframe"].items()}
    if c["wind_speed_mps"] is not None:
        # SIM_WIND_T 1: the wind as drawn at every height (the default scales it by sqrt(h / 60 m)
        # below 60 m, a quarter of it at 4 m)
        params.update(SIM_WIND_SPD=c["wind_speed_mps"], SIM_WIND_DIR=c["wind_direction_deg"],
                      SIM_WIND_TURB=c["wind_turbulence_mps"], SIM_WIND_T=1.0)
    return params


def fly_conditions(task: dict[str, Any]) -> dict[str, Any]:
    """Fly the task's flight; the flight's summary (``flight.json``'s content)."""
    from ..gate import RangeGate
    from ..sim.scenario import load_scenario
    from ..vehicle.autopilot import detect
    from ..vehicle.fly import fly
    from ..vehicle.link import MavlinkLink
    from ..vehicle.sources import SimRange

    camp, c, folder = task["campaign"], task["conditions"], Path(task["folder"])
    from ..sim.sensors import chain_from_list

    sc = load_scenario(camp["scenario"])
    chain = chain_from_list(camp["uwb"], False) if camp["uwb"] else sc.range_sensor
    landmark = [float(x) for x in c["landmark_ned"]]
    fence = math.hypot(landmark[0], landmark[1]) + 10.0
    source = SimRange(tuple(landmark), chain, seed=int(c["uwb_seed"]))
    kwargs: dict[str, Any] = dict(takeoff=camp["takeoff_m"], geofence=fence, max_time=camp["max_time_s"],
                                  estimator=camp["estimator"], gate=RangeGate.from_sensors(chain),
                                  initial_estimate=sc.initial_estimate, log=folder / "flight.csv")
    wall0 = time.perf_counter()
    if camp["stack"] == "ardupilot":
        from ..vehicle.sitl import DEFAULT_HOME, ArduCopterSitl

        with ArduCopterSitl(task.get("sitl"), instance=int(task.get("instance", 0)), speedup=camp["speedup"],
                            gps=bool(c["gps"]), serial1=False, params=_ardupilot_params(c)) as sitl:
            link = MavlinkLink(sitl.connection)
            try:
                result = fly(link, detect(link), sc.params, source,
                             origin=None if c["gps"] else DEFAULT_HOME[:3], **kwargs)
            finally:
                link.close()
    else:
        from ..vehicle.px4_sitl import Px4Sitl

        params = {"COM_OBL_RC_ACT": 5, **{k: float(v) for k, v in c["airframe"].items()}}
        with Px4Sitl(task.get("sitl"), instance=task.get("instance"), speed_factor=camp["speedup"],
                     params=params) as px4:
            link = MavlinkLink(px4.connection_string)
            try:
                ap = detect(link)
                ap.request_streams(2.0 / sc.params.period)
                # PX4 scales COM_OF_LOSS_T by the speed factor: back near its real-time default
                ap.set_parameter("COM_OF_LOSS_T", 3.0)
                result = fly(link, ap, sc.params, source, **kwargs)
            finally:
                link.close()
    f = result.to_dict()
    start = f["start_true_position_m"]
    ideal = ideal_docking_time(sc, start, landmark) if start is not None else None
    f.update(ideal_docking_time_s=ideal, time_ratio=(f["docking_time_s"] / ideal
                                                      if f["docking_time_s"] is not None and ideal else None),
             flight_wall_time_s=time.perf_counter() - wall0)
    return f


def _write_json(path: Path, data: Any) -> None:
    from .._jsonutil import jsonable

    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m rangedock.analysis.campaign_flight TASK.json", file=sys.stderr)
        return 2
    # SIGTERM (the campaign stopping, or the worker that started us gone) as Ctrl-C: fly() ends in
    # its hover, the SITL is stopped
    signal.signal(signal.SIGTERM, lambda *_: signal.raise_signal(signal.SIGINT))
    parent = os.getppid()
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the request: nobody to fly for
        return 130
    task = json.loads(Path(argv[0]).read_text(encoding="utf-8"))
    folder = Path(task["folder"])
    try:
        summary = fly_conditions(task)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - any failure is this flight's outcome, recorded for the report
        _write_json(folder / "result.json", {"ended": True, "error": f"{type(exc).__name__}: {exc}"})
        return 1
    _write_json(folder / "flight.json", summary)
    if summary["stop_reason"] == "interrupted":  # stopped from outside: not an outcome, flown again
        return 130
    _write_json(folder / "result.json", {"ended": True, "error": None})
    return 0


if __name__ == "__main__":
    sys.exit(main())
