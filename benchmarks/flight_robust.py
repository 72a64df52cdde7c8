"""Trusting no reading: docking flights of GPS-less ArduCopter SITL on a real-data UWB chain.

    PYTHONPATH=src python benchmarks/flight_robust.py                 # flies; benchmarks/results/flight_robust.json
    PYTHONPATH=src python benchmarks/flight_robust.py --update-doc    # and docs/flight.md's block
    PYTHONPATH=src python benchmarks/flight_robust.py --from-json --update-doc   # docs from the JSON, no flying

Rows (each ten flights of the Section VI gains, ``section6_uwb``: the landmark 20-40 m away on
bearings spread round the compass, UWB seed 100 + i, optical-flow odometry, fresh SITL at 20x):

* ``recommended`` on the real-data chain (``section6_uwb``: bias 0.23 m, noise 0.1 m, 0.4 % gross
  outliers, quantisation, dropouts, 2 s bursts, as the recordings in ../shared behave);
* ``recommended`` on the harsh chain (2 % gross outliers, 5 % NLOS, 10 % dropouts, 6 Hz);
* ``paper`` (the paper's (6)) with the physics gate, on the real-data chain;
* ``paper`` without the gate (the flight path before it: every reading trusted), for contrast.

Each flight is set beside ``rangedock.simulate`` of the ideal-sensor single integrator from the
flight's true start (the vehicle's true position when docking began); the ratio is the flight's
docking time over that. The same four rows on the single integrator itself (``rangedock.simulate``
with the chain and the gate, 1000 random starts each, 20-40 m) say what the sensor chain costs
without the autopilot. The physics gate's settings come from the chain's models
(``RangeGate.from_sensors``), never from these flights.

SITL binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from docblock import add_result_arguments, fmt, replace_block, results
from flight import FENCE_MARGIN, LANDMARK_HEIGHT, SPEEDUP, TAKEOFF, starts

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "flight_robust.json"
DOC = ROOT / "docs" / "flight.md"
START, END = "<!-- flight-robust:start -->", "<!-- flight-robust:end -->"
INSIDE = "RANGEDOCK_FLIGHT_ROBUST_NAMESPACE"
SCENARIO = "section6_uwb"
#: (row name, estimator, chain, gate on, the acceptance's docking-time ratio bound or None)
ROWS = (
    ("recommended, real-data chain", "recommended", "real", True, 1.5),
    ("recommended, harsh chain", "recommended", "harsh", True, 2.0),
    ("paper with the gate, real-data chain", "paper", "real", True, 1.5),
    ("paper without the gate, real-data chain", "paper", "real", False, None),
)
#: Rows flown more than once over the same starts and UWB seeds (SITL is not deterministic): the
#: harsh chain's worst flight varies most from one pass to the next.
PASSES = {"recommended, harsh chain": 2}
FINAL_M = 2.0  # the acceptance's final true planar distance [m]


def chain(name: str) -> Any:
    import rangedock as rd
    from rangedock.sim.sensors import realistic_uwb

    if name == "real":
        return rd.load_scenario(SCENARIO).range_sensor
    return realistic_uwb(gross_probability=0.02, nlos_probability=0.05, dropout_probability=0.1, rate_hz=6.0)


def ideal_docking_time(start: list[float], landmark: tuple[float, float, float]) -> float | None:
    """The ideal-sensor single integrator's docking time [s] from ``start`` (NED) to ``landmark``."""
    import rangedock as rd
    from rangedock.sim.landmark import StaticLandmark
    from rangedock.sim.sensors import SensorChain

    sc = rd.load_scenario(SCENARIO)
    q0 = np.array([start[0] - landmark[0], start[1] - landmark[1], -start[2]])
    sc = dataclasses.replace(sc, uav_start=q0, landmark=StaticLandmark(np.array([0.0, 0.0, -landmark[2]])),
                             range_sensor=SensorChain(), odometry_sensor=SensorChain(), duration=400.0)
    tr = rd.simulate(sc, stop_when_docked=True)
    return float(tr.t[-1]) if int(tr.status[-1]) == 2 else None


def one_flight(i: int, landmark_ne: tuple[float, float], estimator: str, chain_name: str, gated: bool,
               sitl_dir: str | None) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.gate import RangeGate
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl
    from rangedock.vehicle.sources import SimRange

    sc = rd.load_scenario(SCENARIO)
    uwb = chain(chain_name)
    gate = RangeGate.from_sensors(uwb) if gated else None
    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    fence = math.hypot(*landmark_ne) + FENCE_MARGIN
    wall0 = time.perf_counter()
    with ArduCopterSitl(sitl_dir, speedup=SPEEDUP, gps=False, serial1=False) as sitl:
        link = MavlinkLink(sitl.connection)
        try:
            result = fly(link, detect(link), sc.params, SimRange(landmark, uwb, seed=100 + i), takeoff=TAKEOFF,
                         origin=DEFAULT_HOME[:3], geofence=fence, max_time=300.0, estimator=estimator, gate=gate,
                         initial_estimate=sc.initial_estimate)
        finally:
            link.close()
    f = result.to_dict()
    start = f["start_true_position_m"] or [0.0, 0.0, -TAKEOFF]
    ideal = ideal_docking_time(start, landmark)
    ratio = f["docking_time_s"] / ideal if f["docking_time_s"] is not None and ideal else None
    return {"flight": i, "landmark_ned": list(landmark), "docked": f["docked"], "stop_reason": f["stop_reason"],
            "docking_time_s": f["docking_time_s"], "ideal_docking_time_s": ideal, "time_ratio": ratio,
            "final_planar_distance_m": f["final_planar_distance_m"],
            "max_fence_distance_m": f["max_fence_distance_m"],
            "rejections": f["rejections"], "rejection_counts": f["rejection_counts"],
            "anchor_replacements": f["anchor_replacements"], "bad_bytes": f["bad_bytes"],
            "max_command_mps": f["max_command_mps"], "wall_time_s": time.perf_counter() - wall0}


def _sim_run(args: tuple[int, str, str, bool]) -> dict[str, Any]:
    """One single-integrator run: a random start 20-40 m out (seeded by i), the chain and gate."""
    import rangedock as rd
    from rangedock.estimators import by_name
    from rangedock.gate import RangeGate

    i, estimator, chain_name, gated = args
    rng = np.random.default_rng([7, i])
    d, b = rng.uniform(20.0, 40.0), rng.uniform(0.0, 2 * math.pi)
    landmark = (d * math.cos(b), d * math.sin(b), -LANDMARK_HEIGHT)
    start = [0.0, 0.0, -TAKEOFF]
    ideal = ideal_docking_time(start, landmark)
    sc = rd.load_scenario(SCENARIO)
    uwb = chain(chain_name)
    from rangedock.sim.landmark import StaticLandmark

    q0 = np.array([-landmark[0], -landmark[1], TAKEOFF])
    sc = dataclasses.replace(sc, uav_start=q0, landmark=StaticLandmark(np.array([0.0, 0.0, LANDMARK_HEIGHT])),
                             range_sensor=uwb, seed=1000 + i, duration=600.0)
    tr = rd.simulate(sc, estimator=by_name(estimator, sc.params), stop_when_docked=True,
                     gate=RangeGate.from_sensors(uwb) if gated else None)
    docked = int(tr.status[-1]) == 2
    t = float(tr.t[-1]) if docked else None
    return {"docked": docked, "time_ratio": t / ideal if t is not None and ideal else None,
            "final_planar_distance_m": float(tr.distance[-1])}


def single_integrator(runs: int, workers: int) -> dict[str, Any]:
    out = {}
    with ProcessPoolExecutor(workers) as pool:
        for name, estimator, chain_name, gated, _ in ROWS:
            t0 = time.perf_counter()
            rows = list(pool.map(_sim_run, [(i, estimator, chain_name, gated) for i in range(runs)], chunksize=20))
            ratios = [r["time_ratio"] for r in rows if r["time_ratio"] is not None]
            finals = [r["final_planar_distance_m"] for r in rows if r["docked"]]
            out[name] = {"runs": runs, "docked": sum(r["docked"] for r in rows),
                         "median_ratio": float(np.median(ratios)) if ratios else None,
                         "p99_ratio": float(np.quantile(ratios, 0.99)) if ratios else None,
                         "max_ratio": max(ratios) if ratios else None,
                         "max_final_planar_distance_m": max(finals) if finals else None,
                         "docked_beyond_2m": sum(f > FINAL_M for f in finals),
                         "wall_time_s": time.perf_counter() - t0}
            print(f"single integrator, {name}: {out[name]['docked']}/{runs} docked", file=sys.stderr, flush=True)
    return out


def acceptance(flights: list[dict[str, Any]], bound: float | None) -> dict[str, Any]:
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    finals = [f["final_planar_distance_m"] for f in flights if f["docked"]]
    docked = sum(f["docked"] for f in flights)
    ok = None
    if bound is not None:
        ok = (docked == len(flights) and all(f["time_ratio"] is not None and f["time_ratio"] <= bound
                                             and f["final_planar_distance_m"] <= FINAL_M for f in flights))
    return {"flights": len(flights), "docked": docked, "median_ratio": float(np.median(ratios)) if ratios else None,
            "max_ratio": max(ratios) if ratios else None,
            "max_final_planar_distance_m": max(finals) if finals else None, "ratio_bound": bound, "ok": ok,
            "max_bad_bytes": max(f["bad_bytes"] for f in flights)}


def run_all(n: int, sitl_dir: str | None, runs: int, workers: int) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "speedup": SPEEDUP, "takeoff_m": TAKEOFF, "rows": {}}
    t0 = time.perf_counter()
    total, done = n * sum(PASSES.get(r[0], 1) for r in ROWS), 0
    for name, estimator, chain_name, gated, bound in ROWS:
        flights = []
        for pass_, (i, lm) in ((p, f) for p in range(PASSES.get(name, 1)) for f in enumerate(starts(n))):
            f = {"pass": pass_, **one_flight(i, lm, estimator, chain_name, gated, sitl_dir)}
            flights.append(f)
            done += 1
            eta = (time.perf_counter() - t0) / done * (total - done)
            print(f"\rflight {done}/{total} ({name}): {'docked' if f['docked'] else f['stop_reason']}, ratio "
                  f"{f['time_ratio'] or math.nan:.2f}; ~{eta:.0f} s left   ", end="", file=sys.stderr, flush=True)
        out["rows"][name] = {"estimator": estimator, "chain": chain_name, "gate": gated, "flights": flights,
                             "acceptance": acceptance(flights, bound)}
    print(file=sys.stderr)
    out["single_integrator"] = single_integrator(runs, workers)
    out["wall_time_s"] = time.perf_counter() - t0
    return out



def doc_block(data: dict[str, Any]) -> str:
    rows = ["| row | SITL docked | SITL ratio median / worst | SITL worst final planar distance [m] | target | "
            "single integrator docked | its ratio median / 99 % / worst | its docked beyond 2 m (worst final) |",
            "|---|---|---|---|---|---|---|---|"]
    for name, row in data["rows"].items():
        a = row["acceptance"]
        si = data["single_integrator"][name]
        target = "n/a (contrast)" if a["ratio_bound"] is None else (
            f"{a['flights']} of {a['flights']} within {a['ratio_bound']:g}x, <= {FINAL_M:g} m: "
            f"{'**met**' if a['ok'] else '**not met**'}")
        rows.append(f"| {name} | {a['docked']} of {a['flights']} | {fmt(a['median_ratio'])} / {fmt(a['max_ratio'])} | "
                    f"{fmt(a['max_final_planar_distance_m'])} | {target} | {si['docked']} of {si['runs']} | "
                    f"{fmt(si['median_ratio'])} / {fmt(si['p99_ratio'])} / {fmt(si['max_ratio'])} | "
                    f"{si['docked_beyond_2m']} ({fmt(si['max_final_planar_distance_m'], 1)} m) |")
    bad = max(r["acceptance"]["max_bad_bytes"] for r in data["rows"].values())
    passes = {name: 1 + max(f.get("pass", 0) for f in row["flights"]) for name, row in data["rows"].items()}
    again = ", ".join(f"{name} {k} times over the same starts" for name, k in passes.items() if k > 1)
    rows += ["", f"GPS-less ArduCopter 4.6.2 SITL at {data['speedup']:g}x, take-off to {data['takeoff_m']:g} m, "
             f"ten flights a row{f' ({again})' if again else ''}; the single integrator "
             f"{next(iter(data['single_integrator'].values()))['runs']} runs a row. Largest bad-byte count of a "
             f"flight: {bad}. Written by `PYTHONPATH=src python benchmarks/flight_robust.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min on 2 cores)."]
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--runs", type=int, default=1000, help="single-integrator runs a row (default 1000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sitl", default=None, help="ArduCopter SITL folder (default: ../shared/tools/ardupilot-sitl)")
    add_result_arguments(ap, RESULTS)
    args = ap.parse_args()
    data = results(args, INSIDE, lambda: run_all(args.flights, args.sitl, args.runs, args.workers))
    print(json.dumps({name: row["acceptance"] for name, row in data["rows"].items()}, indent=1))
    print(json.dumps(data["single_integrator"], indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    main()
