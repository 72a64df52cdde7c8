"""Where GPS-less ArduCopter loses docking time against the single integrator, and what speed tracking does.

    PYTHONPATH=src python benchmarks/flight_tracking.py                 # flies; benchmarks/results/flight_tracking.json
    PYTHONPATH=src python benchmarks/flight_tracking.py --update-doc    # and docs/flight.md's block
    PYTHONPATH=src python benchmarks/flight_tracking.py --from-json --update-doc

Ten GPS-less ArduCopter 4.6.2 SITL flights a row (scenario ``section6_experiment``, the
landmarks of ``flight.starts``, 2.5 m up, take-off to 4 m, UWB seed 100 + i), each against the
ideal-sensor single integrator from its true start (the ratio):

* ``paper``, speed tracking off: today's flight;
* ``paper``, speed tracking on (``rangedock.onboard.SpeedTracker``);
* ``paper``, tracking off, the odometry replaced by the simulator's truth (SIM_STATE): the
  vehicle's own dynamics alone, without the optical-flow EKF's errors (a diagnosis: no real
  vehicle has it);
* ``recommended``, tracking off, and on.

The issue's targets (median ratio <= 1.10, worst <= 1.15 on GPS-less ArduCopter calm) are
evaluated on the tracking rows. SITL binds every interface: the script runs itself inside
``unshare -n``.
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
from docblock import add_result_arguments, fmt, replace_block, results
from flight import LANDMARK_HEIGHT, TAKEOFF, starts
from flight_robust import ideal_docking_time

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "flight_tracking.json"
DOC = ROOT / "docs" / "flight.md"
START, END = "<!-- flight-tracking:start -->", "<!-- flight-tracking:end -->"
INSIDE = "RANGEDOCK_FLIGHT_TRACKING_NAMESPACE"
SCENARIO = "section6_experiment"
#: (row, estimator, speed tracking, odometry from the truth, the issue's targets apply)
ROWS = (
    ("paper, tracking off", "paper", False, False, False),
    ("paper, tracking on", "paper", True, False, True),
    ("paper, tracking off, truth as odometry (diagnosis)", "paper", False, True, False),
    ("recommended, tracking off", "recommended", False, False, False),
    ("recommended, tracking on", "recommended", True, False, True),
)
MEDIAN, WORST = 1.10, 1.15


def one_flight(i: int, landmark_ne: tuple[float, float], estimator: str, tracking: bool,
               truth: bool) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl
    from rangedock.vehicle.sources import SimRange

    class TruthOdometry(MavlinkLink):
        """The diagnosis: the loop's odometry is the simulator's true position."""

        def next_sample(self, not_before: float, **kw: Any) -> Any:
            s = super().next_sample(not_before, **kw)
            return s._replace(position=s.true_position.copy()) if s.true_position is not None else s

    sc = rd.load_scenario(SCENARIO)
    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    wall0 = time.perf_counter()
    with ArduCopterSitl(None, speedup=20.0, gps=False, serial1=False) as sitl:
        link = (TruthOdometry if truth else MavlinkLink)(sitl.connection)
        try:
            r = fly(link, detect(link), sc.params, SimRange(landmark, sc.range_sensor, seed=100 + i), takeoff=TAKEOFF,
                    origin=DEFAULT_HOME[:3], max_time=300.0, estimator=estimator, speed_tracking=tracking,
                    initial_estimate=sc.initial_estimate)
        finally:
            link.close()
    f = r.to_dict()
    ideal = ideal_docking_time(f["start_true_position_m"] or [0.0, 0.0, -TAKEOFF], landmark)
    t = f["docking_time_s"]
    return {"flight": i, "docked": f["docked"], "docking_time_s": t, "ideal_docking_time_s": ideal,
            "time_ratio": t / ideal if t and ideal else None, "mean_true_speed_mps": f["mean_true_speed_mps"],
            "mean_measured_speed_mps": f["mean_measured_speed_mps"], "max_setpoint_mps": f["max_setpoint_mps"],
            "max_command_mps": f["max_command_mps"], "wall_time_s": time.perf_counter() - wall0}


def acceptance(flights: list[dict[str, Any]], targets: bool) -> dict[str, Any]:
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    speeds = [f["mean_measured_speed_mps"] for f in flights if f["mean_measured_speed_mps"] is not None]
    median = float(np.median(ratios)) if ratios else None
    worst = max(ratios) if ratios else None
    ok = None
    if targets:
        ok = (len(ratios) == len(flights) and median is not None and median <= MEDIAN and worst <= WORST
              and all(s <= 0.75 for s in speeds))
    return {"flights": len(flights), "docked": sum(f["docked"] for f in flights), "median_ratio": median,
            "max_ratio": worst, "mean_true_speed_mps": float(np.mean([f["mean_true_speed_mps"] for f in flights])),
            "max_mean_measured_speed_mps": max(speeds) if speeds else None, "ok": ok}


def run_all(n: int) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "max_speed_mps": 0.75, "rows": {}}
    t0 = time.perf_counter()
    total, done = n * len(ROWS), 0
    for name, estimator, tracking, truth, targets in ROWS:
        flights = []
        for i, lm in enumerate(starts(n)):
            f = one_flight(i, lm, estimator, tracking, truth)
            flights.append(f)
            done += 1
            eta = (time.perf_counter() - t0) / done * (total - done)
            print(f"\rflight {done}/{total} ({name}): ratio {f['time_ratio'] or math.nan:.2f}; ~{eta:.0f} s left   ",
                  end="", file=sys.stderr, flush=True)
        out["rows"][name] = {"estimator": estimator, "tracking": tracking, "truth_odometry": truth,
                             "flights": flights, "acceptance": acceptance(flights, targets)}
    print(file=sys.stderr)
    out["wall_time_s"] = time.perf_counter() - t0
    return out



def doc_block(data: dict[str, Any]) -> str:
    rows = ["| row | docked | ratio median / worst | mean true speed [m/s] | largest mean measured speed [m/s] "
            f"| target (median <= {MEDIAN:g}, worst <= {WORST:g}) |", "|---|---|---|---|---|---|"]
    for name, row in data["rows"].items():
        a = row["acceptance"]
        target = "-" if a["ok"] is None else ("**met**" if a["ok"] else "**not met**")
        rows.append(f"| {name} | {a['docked']} of {a['flights']} | {fmt(a['median_ratio'])} / {fmt(a['max_ratio'])} | "
                    f"{fmt(a['mean_true_speed_mps'], 3)} | {fmt(a['max_mean_measured_speed_mps'], 3)} | {target} |")
    rows += ["", f"GPS-less ArduCopter 4.6.2 SITL, U = {data['max_speed_mps']:g} m/s; written by "
             "`PYTHONPATH=src python benchmarks/flight_tracking.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min on 2 cores)."]
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    add_result_arguments(ap, RESULTS)
    args = ap.parse_args()
    data = results(args, INSIDE, lambda: run_all(args.flights))
    print(json.dumps({name: row["acceptance"] for name, row in data["rows"].items()}, indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    main()
