"""Where PX4 docking flights lose time: PX4's velocity tracking against its own EKF2, from the ULog.

    PYTHONPATH=src python benchmarks/px4_tracking.py               # flies, writes results/px4_tracking.json
    PYTHONPATH=src python benchmarks/px4_tracking.py --update-doc     # and the block of docs/px4.md
    PYTHONPATH=src python benchmarks/px4_tracking.py --from-json --update-doc

Flies flights 3 (landmark due east) and 8 (due west) of the PX4 table (``benchmarks/flight_px4.py``:
same landmark, seed, take-off, gains) with ``benchmarks/px4_flight.py`` and reads each flight's
ULog: over the docking (the OFFBOARD setpoints with a horizontal speed above 0.3 m/s), the mean
of the setpoint velocity (``trajectory_setpoint``), of EKF2's velocity estimate
(``vehicle_local_position``), of SIH's true velocity (``vehicle_local_position_groundtruth``) and
of the simulated GPS receiver's velocity (``sensor_gps``), in 4 s windows and over the docking,
and EKF2's height error (EKF z - true z). PX4's velocity controller drives its *estimate* to the
setpoint; where the estimate is off, the vehicle flies off by as much. Flown with
``speed_tracking=False``: the setpoint is the navigator's command as it is.

PX4 binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import replace_block
from netns import inside, rerun_inside

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "px4_tracking.json"
DOC = ROOT / "docs" / "px4.md"
START, END = "<!-- px4-tracking:start -->", "<!-- px4-tracking:end -->"
INSIDE = "RANGEDOCK_PX4_TRACKING_NAMESPACE"
FLIGHTS = (2, 7)  # 0-based: flights 3 (landmark N, E = 1.3, 24.4) and 8 (1.2, -35.5) of the table
WINDOW = 4.0


def analyse(ulog: str) -> dict[str, Any]:
    """The docking's velocities and height error from a PX4 ULog (see the module docstring)."""
    from pyulog import ULog

    topics = ["trajectory_setpoint", "vehicle_local_position", "vehicle_local_position_groundtruth", "sensor_gps"]
    u = ULog(ulog, topics)
    d = {x.name: x.data for x in u.data_list if x.multi_id == 0}
    sp = d["trajectory_setpoint"]
    t_sp = sp["timestamp"] / 1e6
    moving = t_sp[np.hypot(sp["velocity[0]"], sp["velocity[1]"]) > 0.3]
    t0, t1 = float(moving[0]), float(moving[-1])
    tt = np.arange(t0, t1, 0.02)

    def at(topic: str, field: str) -> np.ndarray:
        return np.interp(tt, d[topic]["timestamp"] / 1e6, d[topic][field])

    sp_v = np.stack([np.interp(tt, t_sp, sp["velocity[0]"]), np.interp(tt, t_sp, sp["velocity[1]"])])
    ekf_v = np.stack([at("vehicle_local_position", "vx"), at("vehicle_local_position", "vy")])
    true_v = np.stack([at("vehicle_local_position_groundtruth", "vx"), at("vehicle_local_position_groundtruth", "vy")])
    gps_v = np.stack([at("sensor_gps", "vel_n_m_s"), at("sensor_gps", "vel_e_m_s")])
    dz = at("vehicle_local_position", "z") - at("vehicle_local_position_groundtruth", "z")
    windows = []
    for a in np.arange(t0, t1 - WINDOW + 1e-9, WINDOW):
        w = (tt >= a) & (tt < a + WINDOW)
        windows.append({
            "t_s": round(float(a - t0), 2),
            "setpoint_mps": sp_v[:, w].mean(axis=1).round(3).tolist(),
            "ekf_mps": ekf_v[:, w].mean(axis=1).round(3).tolist(),
            "true_mps": true_v[:, w].mean(axis=1).round(3).tolist(),
            "gps_mps": gps_v[:, w].mean(axis=1).round(3).tolist(),
            "ekf_velocity_error_mps": float(np.hypot(*(ekf_v[:, w] - true_v[:, w]).mean(axis=1))),
            "ekf_height_error_m": float(dz[w].mean()),
        })
    err = [w["ekf_velocity_error_mps"] for w in windows]
    return {
        "docking_s": t1 - t0,
        "mean_setpoint_mps": sp_v.mean(axis=1).tolist(), "mean_ekf_mps": ekf_v.mean(axis=1).tolist(),
        "mean_true_mps": true_v.mean(axis=1).tolist(), "mean_gps_mps": gps_v.mean(axis=1).tolist(),
        "ekf_minus_setpoint_rms_mps": float(np.sqrt(np.mean(np.sum((ekf_v - sp_v) ** 2, axis=0)))),
        "gps_minus_true_mean_mps": float(np.hypot(*(gps_v - true_v).mean(axis=1))),
        "max_window_ekf_velocity_error_mps": max(err), "median_window_ekf_velocity_error_mps": float(np.median(err)),
        "max_abs_ekf_height_error_m": float(np.max(np.abs(dz))),
        "windows": windows,
    }


def fly_and_analyse(i: int, sitl: str | None, speed_factor: float) -> dict[str, Any]:
    from flight import LANDMARK_HEIGHT, SCENARIO, TAKEOFF, simulate_same_start, starts
    from px4_flight import fly

    ne = starts(10)[i]
    landmark = (ne[0], ne[1], -LANDMARK_HEIGHT)
    with tempfile.TemporaryDirectory(prefix="rangedock-px4-tracking-") as tmp:
        ulog = str(Path(tmp) / "flight.ulg")
        f = fly(landmark=landmark, sitl=sitl, speed_factor=speed_factor, scenario=SCENARIO, takeoff=TAKEOFF,
                max_time=300.0, seed=100 + i, watch=0.0, geofence=math.hypot(*ne) + 10.0, ulog=ulog,
                speed_tracking=False)  # PX4's own tracking of the navigator's command, not rangedock's
        if "refused" in f:
            raise SystemExit(f"flight {i + 1}: {f['refused']}")
        a = analyse(ulog)
    sim = simulate_same_start(f["start_true_position_m"], landmark, 100 + i)
    return {"flight": i + 1, "landmark_ned": list(landmark), "speed_factor": speed_factor,
            "docked": f["docked"], "docking_time_s": f["docking_time_s"], "sim_docking_time_s": sim["docking_time_s"],
            "time_ratio": (f["docking_time_s"] / sim["docking_time_s"]
                           if f["docking_time_s"] and sim["docking_time_s"] else None),
            "start_true_ned": f["start_true_position_m"], **a}


def doc_block(data: dict[str, Any]) -> str:
    lines = [
        "Generated by `PYTHONPATH=src python benchmarks/px4_tracking.py --update-doc` from "
        "[benchmarks/results/px4_tracking.json](../benchmarks/results/px4_tracking.json); do not edit by hand.",
        "",
        "| flight | landmark N, E [m] | docking time [s] (simulated) | mean setpoint N, E [m/s] | mean EKF2 velocity "
        "| mean true velocity | mean GPS velocity | EKF2 velocity error, 4 s means: median, largest [m/s] "
        "| largest EKF2 height error [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def v(x: list[float]) -> str:
        return f"{x[0]:.2f}, {x[1]:.2f}"

    for f in data["flights"]:
        lines.append(
            f"| {f['flight']} | {f['landmark_ned'][0]:.1f}, {f['landmark_ned'][1]:.1f} | {f['docking_time_s']:.1f} "
            f"({f['sim_docking_time_s']:.1f}) | {v(f['mean_setpoint_mps'])} | {v(f['mean_ekf_mps'])} | "
            f"{v(f['mean_true_mps'])} | {v(f['mean_gps_mps'])} | {f['median_window_ekf_velocity_error_mps']:.2f}, "
            f"{f['max_window_ekf_velocity_error_mps']:.2f} | {f['max_abs_ekf_height_error_m']:.2f} |")
    lines.append("")
    lines.append(f"Speed factor {data['flights'][0]['speed_factor']:g}; the 4 s windows are in the JSON.")
    return "\n".join(lines)


def update_doc(data: dict[str, Any]) -> None:
    replace_block(DOC, START, END, doc_block(data))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sitl", default=None, help="PX4 SITL folder (default ../shared/tools/px4-sitl)")
    ap.add_argument("--speed-factor", type=float, default=4.0)
    ap.add_argument("--ulog", default=None, help="only analyse this ULog (prints JSON; no flying)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true")
    ap.add_argument("--from-json", action="store_true")
    args = ap.parse_args()
    if args.ulog:
        print(json.dumps(analyse(args.ulog), indent=1))
        return
    if args.from_json:
        data = json.loads(args.out.read_text())
    elif not inside(INSIDE):
        rerun_inside(INSIDE)
    else:
        t0 = time.perf_counter()
        flights = []
        for n, i in enumerate(FLIGHTS):
            print(f"\rPX4 tracking: flight {i + 1} ({n + 1}/{len(FLIGHTS)})   ", end="", file=sys.stderr, flush=True)
            flights.append(fly_and_analyse(i, args.sitl, args.speed_factor))
        print(file=sys.stderr)
        data = {"flights": flights, "wall_time_s": time.perf_counter() - t0}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        print(json.dumps([{k: v for k, v in f.items() if k != "windows"} for f in data["flights"]], indent=1))
    if args.update_doc:
        update_doc(data)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT / "src"))
    main()
