"""The journal's 3D scheme on real flight stacks: 3D docking to a landmark of unknown height.

    PYTHONPATH=src python benchmarks/flight_3d.py                  # flies; benchmarks/results/flight_3d.json
    PYTHONPATH=src python benchmarks/flight_3d.py --update-doc     # and docs/flight.md's block and figure
    PYTHONPATH=src python benchmarks/flight_3d.py --from-json --update-doc   # docs from the JSON, no flying

Scenario ``journal_3d_flight`` (the journal's 3D gains and spatial excitation, estimate projection,
d_eps = 1.5 m, altitude band 2-25 m, UWB noise 0.05 m). Ten flights per row, the landmark 20-40 m
away horizontally on bearings round the compass (``flight.starts``) and 0-15 m above or below
the take-off height (``geometry``: 0, 3.75, 7.5, 11.25 and 15 m, each above and below; the
take-off height max(5, 5 - dz), so every landmark is at least 5 m up), UWB seed 100 + i, speed
tracking on (``fly``'s default):

* ArduCopter 4.6.2 SITL with GPS, GUIDED, velocity in all three axes (20x);
* ArduCopter without GPS (optical flow; its SITL rangefinder set to a lidar's 40 m,
  ``RNGFND1_MAX_CM 4000``, since the flights climb past the default 7 m);
* PX4 v1.16 SITL (SIH, speed factor 2: ``PX4_SPEED_FACTOR``), OFFBOARD, no altitude setpoint.

with the paper's estimator (6), and without GPS also with ``recommended`` (the estimator the
docs say to fly on real sensors: it fits the landmark over windows, which copes with the
optical-flow EKF's drift and scale error, larger the higher the vehicle flies).

Each flight beside ``rangedock.simulate`` of the ideal-sensor 3D single integrator from the
flight's true start (the ratio is the flight's docking time over it), with its lowest and highest
true altitude against the band.

The SITL peers bind every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import add_result_arguments, fmt, replace_block, results
from flight import starts

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "flight_3d.json"
DOC = ROOT / "docs" / "flight.md"
FIGURE = ROOT / "docs" / "figures" / "flight_3d_track.png"
START, END = "<!-- flight-3d:start -->", "<!-- flight-3d:end -->"
INSIDE = "RANGEDOCK_FLIGHT_3D_NAMESPACE"
SCENARIO = "journal_3d_flight"
#: (row, stack, GPS, estimator, speed tracking)
#: PX4 SIH's speed factor. At 8 (the planar benchmarks' factor) on this 2-core machine EKF2's
#: altitude drifted up to 1.8 m from SIH's truth in these climbing and descending flights, and
#: one flight left the band by the truth while inside it by EKF2's altitude (the results at
#: commit 6a3c30a; ``ekf_minus_true_lowest_m``); at 2 the gaps are at most 0.32 m. Faster than
#: real time, SIH's sensors reach EKF2 as the machine's load lets them.
PX4_SPEED_FACTOR = 2.0
ROWS = (
    ("ArduCopter, GPS, paper", "ardupilot", True, "paper", True),
    ("ArduCopter, no GPS (optical flow), paper", "ardupilot", False, "paper", True),
    ("ArduCopter, no GPS (optical flow), recommended", "ardupilot", False, "recommended", True),
    ("PX4 SIH, paper", "px4", True, "paper", True),
    ("ArduCopter, no GPS (optical flow), recommended, tracking off", "ardupilot", False, "recommended", False),
    ("PX4 SIH, paper, tracking off", "px4", True, "paper", False),
)
RATIO, FINAL_M = 1.5, 2.0  # the acceptance


def geometry(n: int = 10) -> list[tuple[tuple[float, float, float], float]]:
    """(landmark NED, take-off height) of each flight: the landmark 0 to 15 m above (even flights)
    and as far below (odd ones) the take-off height, the height difference growing with the
    distance (both 15 m ones at 38-40 m); the take-off height max(5, 5 - dz), so every landmark is
    at least 5 m up."""
    out = []
    pairs = max((n - 1) // 2, 1)
    for i, (north, east) in enumerate(starts(n)):
        dz = 15.0 * (i // 2) / pairs * (1.0 if i % 2 == 0 else -1.0)
        h0 = max(5.0, 5.0 - dz)
        out.append(((north, east, -(h0 + dz)), h0))
    return out


def ideal_docking_time(start: list[float], landmark: tuple[float, float, float]) -> float | None:
    import rangedock as rd
    from rangedock.sim.landmark import StaticLandmark
    from rangedock.sim.sensors import SensorChain

    sc = rd.load_scenario(SCENARIO)
    sc = dataclasses.replace(sc, uav_start=np.asarray(start, dtype=float) - np.asarray(landmark, dtype=float),
                             landmark=StaticLandmark(np.zeros(3)), range_sensor=SensorChain(),
                             odometry_sensor=SensorChain(), duration=600.0, altitude_band=None)
    tr = rd.simulate(sc, stop_when_docked=True)
    return float(tr.t[-1]) if int(tr.status[-1]) == 2 else None


def ardupilot_flight(i: int, landmark: tuple[float, float, float], takeoff: float, gps: bool,
                     estimator: str, tracking: bool) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl
    from rangedock.vehicle.sources import SimRange

    sc = rd.load_scenario(SCENARIO)
    params = None if gps else {"RNGFND1_MAX_CM": 4000}
    with ArduCopterSitl(None, speedup=20.0, gps=gps, serial1=False, params=params) as sitl:
        link = MavlinkLink(sitl.connection)
        try:
            r = fly(link, detect(link), sc.params, SimRange(landmark, sc.range_sensor, seed=100 + i), takeoff=takeoff,
                    origin=None if gps else DEFAULT_HOME[:3], max_time=400.0, altitude_band=sc.altitude_band,
                    initial_estimate=sc.initial_estimate, dims=3, estimator=estimator, speed_tracking=tracking)
        finally:
            link.close()
    return r.to_dict(series=True)


def px4_flight(i: int, landmark: tuple[float, float, float], takeoff: float, estimator: str,
               tracking: bool) -> dict[str, Any]:
    from px4_flight import fly as px4_fly

    return px4_fly(landmark=landmark, scenario=SCENARIO, takeoff=takeoff, max_time=400.0, seed=100 + i,
                   speed_factor=PX4_SPEED_FACTOR, estimator=estimator, speed_tracking=tracking)


def one(row: tuple[str, str, bool, str, bool], i: int, landmark: tuple[float, float, float],
        takeoff: float) -> dict[str, Any]:
    wall0 = time.perf_counter()
    _, stack, gps, estimator, tracking = row
    if stack == "px4":
        f = px4_flight(i, landmark, takeoff, estimator, tracking)
    else:
        f = ardupilot_flight(i, landmark, takeoff, gps, estimator, tracking)
    start = f.get("start_true_position_m") or [0.0, 0.0, -takeoff]
    ideal = ideal_docking_time(start, landmark)
    t = f.get("docking_time_s")
    band = f.get("altitude_band_m") or [math.nan, math.nan]
    lo, hi = f.get("min_true_altitude_m"), f.get("max_true_altitude_m")
    series = f.get("true_distance_series") or []
    return {"flight": i, "landmark_ned": list(landmark), "takeoff_m": takeoff, "docked": bool(f.get("docked")),
            "stop_reason": f.get("stop_reason", f.get("refused")), "docking_time_s": t, "ideal_docking_time_s": ideal,
            "time_ratio": t / ideal if t and ideal else None, "final_distance_m": f.get("final_distance_m"),
            "min_true_altitude_m": lo, "max_true_altitude_m": hi, "altitude_band_m": band,
            "min_ekf_altitude_m": f.get("min_ekf_altitude_m"), "max_ekf_altitude_m": f.get("max_ekf_altitude_m"),
            "truth_height_shift_m": f.get("truth_height_shift_m"),
            "inside_band": lo is not None and hi is not None and band[0] <= lo and hi <= band[1],
            "max_command_mps": f.get("max_command_mps"), "wall_time_s": time.perf_counter() - wall0,
            "series": series[::10]}


def ekf_gaps(flights: list[dict[str, Any]]) -> list[float] | None:
    """The range of each flight's lowest EKF altitude less its lowest true one [m] (None where
    the flights did not record the EKF's)."""
    gaps = [f["min_ekf_altitude_m"] - f["min_true_altitude_m"] for f in flights
            if f.get("min_ekf_altitude_m") is not None and f["min_true_altitude_m"] is not None]
    return [min(gaps), max(gaps)] if gaps else None


def acceptance(flights: list[dict[str, Any]]) -> dict[str, Any]:
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    finals = [f["final_distance_m"] for f in flights if f["docked"] and f["final_distance_m"] is not None]
    ok = all(f["docked"] and f["time_ratio"] is not None and f["time_ratio"] <= RATIO
             and f["final_distance_m"] is not None and f["final_distance_m"] <= FINAL_M and f["inside_band"]
             for f in flights)
    return {"flights": len(flights), "docked": sum(f["docked"] for f in flights),
            "median_ratio": float(np.median(ratios)) if ratios else None, "max_ratio": max(ratios) if ratios else None,
            "max_final_distance_m": max(finals) if finals else None,
            "lowest_m": min((f["min_true_altitude_m"] for f in flights if f["min_true_altitude_m"] is not None),
                            default=None),
            "highest_m": max((f["max_true_altitude_m"] for f in flights if f["max_true_altitude_m"] is not None),
                             default=None),
            "lowest_flight_ekf_m": min(((f["min_true_altitude_m"], f.get("min_ekf_altitude_m")) for f in flights
                                        if f["min_true_altitude_m"] is not None),
                                       key=lambda pair: pair[0], default=(None, None))[1],
            "ekf_minus_true_lowest_m": ekf_gaps(flights),
            "inside_band": all(f["inside_band"] for f in flights), "ok": ok and len(flights) > 0}


def run_all(n: int, rows: list[tuple[str, str, bool, str, bool]]) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "rows": {}}
    t0 = time.perf_counter()
    total, done = n * len(rows), 0
    for row in rows:
        flights = []
        for i, (lm, h0) in enumerate(geometry(n)):
            f = one(row, i, lm, h0)
            flights.append(f)
            done += 1
            eta = (time.perf_counter() - t0) / done * (total - done)
            print(f"\rflight {done}/{total} ({row[0]}): {'docked' if f['docked'] else f['stop_reason']}, ratio "
                  f"{f['time_ratio'] or math.nan:.2f}; ~{eta:.0f} s left   ", end="", file=sys.stderr, flush=True)
        out["rows"][row[0]] = {"stack": row[1], "gps": row[2], "estimator": row[3], "tracking": row[4],
                               "speed_factor": PX4_SPEED_FACTOR if row[1] == "px4" else None,
                               "load_average": os.getloadavg(), "flights": flights, "acceptance": acceptance(flights)}
    print(file=sys.stderr)
    out["wall_time_s"] = time.perf_counter() - t0
    return out



def ekf_note(x: float | None) -> str:
    return "" if x is None else f"(EKF {fmt(x, 1)}) "


def doc_block(data: dict[str, Any]) -> str:
    rows = ["| stack | docked | ratio median / worst | worst final 3D distance [m] | true altitude lowest / highest "
            "[m] (band 2-25; the lowest flight's own lowest EKF altitude, where recorded) "
            "| target: 10 of 10 within 1.5x, <= 2 m, inside the band | load |",
            "|---|---|---|---|---|---|---|"]
    for name, row in data["rows"].items():
        a = row["acceptance"]
        rows.append(f"| {name} | {a['docked']} of {a['flights']} | {fmt(a['median_ratio'])} / {fmt(a['max_ratio'])} | "
                    f"{fmt(a['max_final_distance_m'])} | {fmt(a['lowest_m'], 1)} "
                    f"{ekf_note(a.get('lowest_flight_ekf_m'))}"
                    f"/ {fmt(a['highest_m'], 1)} | "
                    f"{'**met**' if a['ok'] else '**not met**'} | {fmt(row.get('load_average', [math.nan])[0], 1)} |")
    rows += ["", "Landmarks 20-40 m away and 0-15 m above or below the take-off height, speed tracking on unless the "
             f"row says off; PX4 SIH at speed factor {PX4_SPEED_FACTOR:g} (ArduCopter SITL at 20x); load: the "
             "1-minute load average after the row (2 cores); written by "
             "`PYTHONPATH=src python benchmarks/flight_3d.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min on 2 cores)."]
    return "\n".join(rows)


def figure(data: dict[str, Any], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        raise SystemExit("the figure needs matplotlib: pip install 'rangedock[plot]'") from None
    fig, ax = plt.subplots(1, len(data["rows"]), figsize=(4.2 * len(data["rows"]), 3.6), sharey=True)
    for a, (name, row) in zip(np.atleast_1d(ax), data["rows"].items(), strict=True):
        for f in row["flights"]:
            s = np.array(f["series"], dtype=float)
            if len(s):
                a.plot(s[:, 0], s[:, 1], lw=1)
        a.axhline(1.5, color="k", lw=0.8, ls="--")
        a.set_title(name, fontsize=9)
        a.set_xlabel("vehicle time [s]")
    np.atleast_1d(ax)[0].set_ylabel("true 3D distance [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def merged(path: Path, new: dict[str, Any]) -> dict[str, Any]:
    """``new``'s rows over those already in ``path`` (a run of some ``--rows`` keeps the others), in ROWS' order."""
    try:
        old = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return new
    order = [r[0] for r in ROWS]
    rows = {**{k: v for k, v in old.get("rows", {}).items() if k in order}, **new["rows"]}
    new["rows"] = {k: rows[k] for k in sorted(rows, key=order.index)}
    new["wall_time_s"] = sum(sum(f["wall_time_s"] for f in r["flights"]) for r in new["rows"].values())
    return new


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--rows", nargs="*", default=[r[0] for r in ROWS], choices=[r[0] for r in ROWS])
    add_result_arguments(ap, RESULTS)
    args = ap.parse_args()
    rows = [r for r in ROWS if r[0] in args.rows]
    data = results(args, INSIDE, lambda: merged(args.out, run_all(args.flights, rows)))
    for row in data["rows"].values():  # derived from the flights, not read back
        row["acceptance"] = acceptance(row["flights"])
    print(json.dumps({name: row["acceptance"] for name, row in data["rows"].items()}, indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))
        figure(data, FIGURE)


if __name__ == "__main__":
    main()
