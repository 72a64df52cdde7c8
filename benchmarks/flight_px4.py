"""Section VI on PX4: docking flights of PX4 v1.16 SITL (SIH) in OFFBOARD beside the single integrator.

    PYTHONPATH=src python benchmarks/flight_px4.py                    # flies, writes benchmarks/results/flight_px4.json
    PYTHONPATH=src python benchmarks/flight_px4.py --update-doc       # and the PX4 table and figure of docs/flight.md
    PYTHONPATH=src python benchmarks/flight_px4.py --from-json --update-doc   # docs from the JSON, no flying

The same ten flights as the ArduPilot table of ``benchmarks/flight.py`` (its ``starts``: the
landmark 20-40 m away, bearings round the compass, 2.5 m up; take-off to 4 m; the Fig. 2d gains
of ``section6_experiment`` with its UWB noise, seed 100 + flight), each in a fresh PX4 SITL at
speed factor 8 flown by ``rangedock.vehicle.fly.fly`` through ``rangedock.vehicle.px4.Px4``
(``benchmarks/px4_flight.py``), with PX4's GPS-aided EKF2 as odometry (SIH has no optical flow),
and each beside ``rangedock.simulate`` of the same start (``flight.simulate_same_start``).
The acceptance of issue 13 (at least 9 of 10 dock, each within 1.5x its simulated docking time,
the command never above U) is evaluated in ``acceptance``.

PX4 binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import replace_block
from flight import LANDMARK_HEIGHT, SCENARIO, TAKEOFF, plot_flights, simulate_same_start, starts
from flight import acceptance as flight_acceptance
from flight import table as flight_table
from netns import inside, rerun_inside

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "flight_px4.json"
ARDUPILOT = ROOT / "benchmarks" / "results" / "flight.json"
DOC = ROOT / "docs" / "flight.md"
FIGURE = ROOT / "docs" / "figures" / "flight_px4_distance.png"
START, END = "<!-- flight-px4-table:start -->", "<!-- flight-px4-table:end -->"
INSIDE = "RANGEDOCK_FLIGHT_PX4_NAMESPACE"
SPEED_FACTOR = 8.0
#: PX4 parameters of the table's vehicle: PX4's defaults (``--px4-param NAME=VALUE`` changes them).
PX4_PARAMS: dict[str, float] = {}
FENCE_MARGIN = 10.0
ACCEPT = {"docked_of_10": 9, "time_ratio": 1.5}


def one_flight(i: int, landmark_ne: tuple[float, float], sitl: str | None,
               speed_factor: float = SPEED_FACTOR, px4_params: dict[str, float] | None = None) -> dict[str, Any]:
    from px4_flight import fly

    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    d0 = math.hypot(*landmark_ne)
    fence = d0 + FENCE_MARGIN
    seed = 100 + i
    wall0 = time.perf_counter()
    f = fly(landmark=landmark, sitl=sitl, speed_factor=speed_factor, scenario=SCENARIO, takeoff=TAKEOFF,
            max_time=300.0, seed=seed, watch=0.0, geofence=fence, params=px4_params)
    if "refused" in f:
        raise SystemExit(f"flight {i + 1}: {f['refused']}")
    series = f.pop("true_distance_series")
    start = f["start_true_position_m"] or [0.0, 0.0, -TAKEOFF]
    sim = simulate_same_start(start, landmark, seed)
    ratio = (f["docking_time_s"] / sim["docking_time_s"]
             if f["docking_time_s"] is not None and sim["docking_time_s"] else None)
    return {
        "flight": i, "autopilot": f["autopilot"], "landmark_ned": list(landmark), "start_true_ned": start,
        "initial_planar_distance_m": d0,
        "docked": f["docked"], "stop_reason": f["stop_reason"], "docking_time_s": f["docking_time_s"],
        "sim_docking_time_s": sim["docking_time_s"], "time_ratio": ratio,
        "final_planar_distance_m": f["final_planar_distance_m"], "final_distance_m": f["final_distance_m"],
        "path_length_m": f["path_length_m"], "sim_path_length_m": sim["path_length_m"],
        "max_command_mps": f["max_command_mps"], "max_speed_mps": f["max_speed_mps"],
        "max_fence_distance_m": f["max_fence_distance_m"], "geofence_m": fence,
        "inside_geofence": f["stop_reason"] != "geofence" and f["max_fence_distance_m"] <= fence,
        "rejections": f["rejections"], "periods": f["periods"], "missed_periods": f["missed_periods"],
        "link_ms_per_period": f["link_ms_per_period"], "navigator_ms_per_period": f["navigator_ms_per_period"],
        "vehicle_time_s": f["vehicle_time_s"], "wall_time_s": time.perf_counter() - wall0,
        "mode_at_end": f["mode"], "sih_sensor_params": f["sih_sensor_params"],
        "series": series[::4], "sim_series": sim["series"],
    }


def acceptance(flights: list[dict[str, Any]]) -> dict[str, Any]:
    a = flight_acceptance(flights)
    docked = [f for f in flights if f["docked"]]
    a["docked_ok"] = len(docked) >= ACCEPT["docked_of_10"] * len(flights) / 10
    a["time_ratio_ok"] = all(f["time_ratio"] is not None and f["time_ratio"] <= ACCEPT["time_ratio"] for f in docked)
    within = [f for f in docked if f["time_ratio"] is not None and f["time_ratio"] <= ACCEPT["time_ratio"]]
    a["docked_within_ratio"] = len(within)
    a["docked_within_ratio_ok"] = len(within) >= ACCEPT["docked_of_10"] * len(flights) / 10
    return a


def run_all(n: int, sitl: str | None, speed_factor: float = SPEED_FACTOR,
            px4_params: dict[str, float] | None = None) -> dict[str, Any]:
    from rangedock.vehicle.px4_sitl import SIH_SENSOR_PARAMS

    out: dict[str, Any] = {"scenario": SCENARIO, "autopilot": "px4", "speed_factor": speed_factor,
                           "px4_params": dict(px4_params or {}), "sih_sensor_params": dict(SIH_SENSOR_PARAMS),
                           "takeoff_m": TAKEOFF, "landmark_height_m": LANDMARK_HEIGHT, "acceptance_targets": ACCEPT}
    flights = []
    t0 = time.perf_counter()
    for i, lm in enumerate(starts(max(n, 10))[:n]):
        f = one_flight(i, lm, sitl, speed_factor, px4_params)
        flights.append(f)
        eta = (time.perf_counter() - t0) / (i + 1) * (n - i - 1)
        print(f"\rPX4 flight {i + 1}/{n}: {'docked' if f['docked'] else f['stop_reason']} in "
              f"{f['docking_time_s'] or float('nan'):.1f} s, ratio {f['time_ratio'] or float('nan'):.2f}; "
              f"~{eta:.0f} s left   ", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    out["px4"] = {"flights": flights, "acceptance": acceptance(flights)}
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# -- documents ----------------------------------------------------------------------------------
def _f(x: Any, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _median(flights: list[dict[str, Any]], key: str) -> float | None:
    values = [f[key] for f in flights if f["docked"] and f.get(key) is not None]
    return float(np.median(values)) if values else None


def compare(data: dict[str, Any]) -> str:
    """The two stacks side by side (the ArduPilot numbers from benchmarks/results/flight.json)."""
    px4 = data["px4"]["flights"]
    rows = ["| stack | odometry | docked | median docking time [s] | median ratio to simulated | largest ratio | "
            "median final planar distance [m] | median path [m] | median simulated path [m] |",
            "|---|---|---|---|---|---|---|---|---|"]

    def row(name: str, odometry: str, fl: list[dict[str, Any]]) -> str:
        ratios = [f["time_ratio"] for f in fl if f["docked"] and f["time_ratio"] is not None]
        return (f"| {name} | {odometry} | {sum(f['docked'] for f in fl)} of {len(fl)} | "
                f"{_f(_median(fl, 'docking_time_s'), 1)} | {_f(_median(fl, 'time_ratio'))} | "
                f"{_f(max(ratios) if ratios else None)} | {_f(_median(fl, 'final_planar_distance_m'))} | "
                f"{_f(_median(fl, 'path_length_m'), 1)} | {_f(_median(fl, 'sim_path_length_m'), 1)} |")

    rows.append(row("PX4 v1.16 SIH, OFFBOARD", "EKF2 with GPS", px4))
    if ARDUPILOT.is_file():
        ap = json.loads(ARDUPILOT.read_text())
        if "gps_denied" in ap:
            rows.append(row("ArduCopter 4.6 SITL, GUIDED", "EKF3, optical flow (no GPS)", ap["gps_denied"]["flights"]))
        if "gps" in ap:
            rows.append(row("ArduCopter 4.6 SITL, GUIDED", "EKF3 with GPS", ap["gps"]["flights"]))
    else:
        rows += ["", "(the ArduPilot rows appear once `benchmarks/flight.py` has written "
                 "benchmarks/results/flight.json)"]
    return "\n".join(rows)


def figure(data: dict[str, Any], path: Path) -> None:
    plot_flights(data["px4"]["flights"], path,
                 "PX4 SITL (SIH) in OFFBOARD (solid) and the single integrator (dotted), Fig. 2d gains")


def doc_block(data: dict[str, Any]) -> str:
    a = data["px4"]["acceptance"]
    tuned = ", ".join(f"{k} = {v:g}" for k, v in data.get("px4_params", {}).items())
    if all(f.get("sih_sensor_params") for f in data["px4"]["flights"]):
        sih = ", ".join(f"{k} = {v:g}" for k, v in data.get("sih_sensor_params", {}).items())
        tuned = (tuned + "; " if tuned else "its defaults, and ") + (
            f"EKF2 told SIH's barometer ({sih}: `Px4Sitl`'s SIH_SENSOR_PARAMS, [px4.md](px4.md#ekf2-on-sihs-sensors))")
    within = sum(1 for f in data["px4"]["flights"]
                 if f["docked"] and f["time_ratio"] is not None and f["time_ratio"] <= ACCEPT["time_ratio"])
    return "\n".join([
        "Generated by `PYTHONPATH=src python benchmarks/flight_px4.py --update-doc` from "
        "[benchmarks/results/flight_px4.json](../benchmarks/results/flight_px4.json); do not edit by hand.",
        "",
        f"![planar distance against time, PX4](figures/{FIGURE.name})",
        "",
        flight_table(data["px4"]),
        "",
        f"PX4 parameters: {tuned or 'its defaults'}; speed factor {data['speed_factor']:g}.",
        "",
        f"Acceptance (issue 13): {a['docked']} of {a['flights']} docked (at least 9: "
        f"{'yes' if a['docked_ok'] else 'no'}); docked within 1.5x their simulated docking time: "
        f"{within} of {a['flights']} (at least 9: {'yes' if within >= 9 * a['flights'] / 10 else 'no'}); every "
        f"docked flight within 1.5x: {'yes' if a['time_ratio_ok'] else 'no'}; the command never above U: "
        f"{'yes' if a['command_ok'] else 'no'}.",
        "",
        "### The two stacks",
        "",
        compare(data),
    ])


def update_docs(data: dict[str, Any]) -> None:
    figure(data, FIGURE)
    replace_block(DOC, START, END, doc_block(data))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--sitl", default=None, help="PX4 SITL folder (default ../shared/tools/px4-sitl)")
    ap.add_argument("--speed-factor", type=float, default=SPEED_FACTOR,
                    help=f"PX4_SIM_SPEED_FACTOR (default {SPEED_FACTOR:g})")
    ap.add_argument("--px4-param", action="append", default=None, metavar="NAME=VALUE",
                    help="a PX4 parameter of the vehicle (default: PX4's defaults)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true", help="write the PX4 table and figure of docs/flight.md")
    ap.add_argument("--from-json", action="store_true", help="do not fly: read --out and write the docs")
    args = ap.parse_args()
    if args.from_json:
        data = json.loads(args.out.read_text())
    elif not inside(INSIDE):
        rerun_inside(INSIDE)
    else:
        px4_params: dict[str, float] = dict(PX4_PARAMS)
        if args.px4_param is not None:
            px4_params = {}
            for item in args.px4_param:
                name, _, value = item.partition("=")
                px4_params[name] = float(value)
        data = run_all(args.flights, args.sitl, args.speed_factor, px4_params)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        print(json.dumps(data["px4"]["acceptance"], indent=2))
    if args.update_doc:
        update_docs(data)
        print(f"docs written: {DOC}, {FIGURE}", file=sys.stderr)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "benchmarks"))
    main()
