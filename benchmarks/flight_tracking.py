"""Where the flights lose docking time against the single integrator, and what speed tracking does.

    PYTHONPATH=src python benchmarks/flight_tracking.py                 # flies; benchmarks/results/flight_tracking.json
    PYTHONPATH=src python benchmarks/flight_tracking.py --update-doc    # and docs/flight.md's block
    PYTHONPATH=src python benchmarks/flight_tracking.py --from-json --update-doc
    PYTHONPATH=src python benchmarks/flight_tracking.py --rows "PX4 SIH, paper, tracking on"   # some rows

Ten flights a row (scenario ``section6_experiment``, the landmarks of ``flight.starts``, 2.5 m
up, take-off to 4 m, UWB seed 100 + i), each against the ideal-sensor single integrator from its
true start (the ratio), speed tracking (``rangedock.onboard.SpeedTracker``) off
(``--no-speed-tracking``: the navigator's command as it is) and on:

* GPS-less ArduCopter 4.6.2 SITL (20x), calm: ``paper`` and ``recommended``, and a diagnosis
  row, ``paper`` with tracking off and the odometry replaced by the simulator's truth
  (SIM_STATE): the vehicle's own dynamics without the optical-flow EKF's errors (no real
  vehicle has it);
* the same in a 6 m/s wind from the north-west with 1.5 m/s of turbulence (``SIM_WIND_SPD 6``,
  ``SIM_WIND_DIR 315``, ``SIM_WIND_TURB 1.5``, the wind the same at every height:
  ``SIM_WIND_T 1``, ``SIM_WIND_T_COEF 0``);
* PX4 v1.16 SIH (speed factor 8, GPS), ``paper``, calm, and with three times the
  translational drag (``SIH_KDV 3``).

The issue's targets, on the tracking rows: GPS-less ArduCopter calm median ratio <= 1.10 and
worst <= 1.15; in the wind worst <= 1.2; PX4 calm worst <= 1.15; PX4 with ``SIH_KDV 3`` worst
<= 1.3; and on every tracking row no flight's mean measured speed above U. SITL binds every
interface: the script runs itself inside ``unshare -n``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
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
WIND = {"SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 315.0, "SIM_WIND_TURB": 1.5, "SIM_WIND_T": 1, "SIM_WIND_T_COEF": 0.0}
DRAG = {"SIH_KDV": 3.0}
#: the issue's targets (median, worst) of each condition's tracking rows
TARGETS = {"calm": (1.10, 1.15), "wind": (None, 1.2), "px4": (None, 1.15), "px4 drag": (None, 1.3)}
#: (row, stack, condition, estimator, speed tracking, odometry from the truth)
ROWS = (
    ("paper, tracking off", "ardupilot", "calm", "paper", False, False),
    ("paper, tracking on", "ardupilot", "calm", "paper", True, False),
    ("paper, tracking off, truth as odometry (diagnosis)", "ardupilot", "calm", "paper", False, True),
    ("recommended, tracking off", "ardupilot", "calm", "recommended", False, False),
    ("recommended, tracking on", "ardupilot", "calm", "recommended", True, False),
    ("wind 6 m/s, paper, tracking off", "ardupilot", "wind", "paper", False, False),
    ("wind 6 m/s, paper, tracking on", "ardupilot", "wind", "paper", True, False),
    ("wind 6 m/s, recommended, tracking off", "ardupilot", "wind", "recommended", False, False),
    ("wind 6 m/s, recommended, tracking on", "ardupilot", "wind", "recommended", True, False),
    ("PX4 SIH, paper, tracking off", "px4", "px4", "paper", False, False),
    ("PX4 SIH, paper, tracking on", "px4", "px4", "paper", True, False),
    ("PX4 SIH SIH_KDV 3, paper, tracking off", "px4", "px4 drag", "paper", False, False),
    ("PX4 SIH SIH_KDV 3, paper, tracking on", "px4", "px4 drag", "paper", True, False),
)
U = 0.75
T = 0.1  # the scenario's period [s]


def one_flight(i: int, landmark_ne: tuple[float, float], row: tuple[Any, ...]) -> dict[str, Any]:
    _, stack, condition, estimator, tracking, truth = row
    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        log = str(Path(tmp) / "flight.csv")
        if stack == "px4":
            from px4_flight import fly as px4_fly

            f = px4_fly(landmark=landmark, scenario=SCENARIO, takeoff=TAKEOFF, max_time=300.0, seed=100 + i,
                        speed_factor=8.0, estimator=estimator, speed_tracking=tracking,
                        params=DRAG if condition == "px4 drag" else None, log=log)
        else:
            f = ardupilot_flight(i, landmark, estimator, tracking, truth, WIND if condition == "wind" else None, log)
        off_grid = off_grid_share(log)
    ideal = ideal_docking_time(f.get("start_true_position_m") or [0.0, 0.0, -TAKEOFF], landmark)
    t = f.get("docking_time_s")
    return {"flight": i, "docked": bool(f.get("docked")), "stop_reason": f.get("stop_reason", f.get("refused")),
            "docking_time_s": t, "ideal_docking_time_s": ideal, "time_ratio": t / ideal if t and ideal else None,
            "mean_true_speed_mps": f.get("mean_true_speed_mps"),
            "mean_measured_speed_mps": f.get("mean_measured_speed_mps"), "max_setpoint_mps": f.get("max_setpoint_mps"),
            "max_command_mps": f.get("max_command_mps"), "missed_periods": f.get("missed_periods"),
            "off_grid_periods": off_grid, "wall_time_s": time.perf_counter() - wall0}


def off_grid_share(log: str) -> float | None:
    """The share of a flight's periods whose sample came more than 5 ms off T after the last one
    (the freshest sample serves the tick: late when the machine is loaded), from its log."""
    try:
        lines = [ln for ln in Path(log).read_text().splitlines() if ln and not ln.startswith("#")]
    except OSError:
        return None
    col = lines[0].split(",").index("vehicle_time_s")
    t = np.array([float(ln.split(",")[col]) for ln in lines[1:] if ln.split(",")[col]])
    if len(t) < 2:
        return None
    return float(np.mean(np.abs(np.diff(t) - T) > 0.005))


def ardupilot_flight(i: int, landmark: tuple[float, float, float], estimator: str, tracking: bool, truth: bool,
                     params: dict[str, float] | None, log: str) -> dict[str, Any]:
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
    with ArduCopterSitl(None, speedup=20.0, gps=False, serial1=False, params=params) as sitl:
        link = (TruthOdometry if truth else MavlinkLink)(sitl.connection)
        try:
            r = fly(link, detect(link), sc.params, SimRange(landmark, sc.range_sensor, seed=100 + i), takeoff=TAKEOFF,
                    origin=DEFAULT_HOME[:3], max_time=300.0, estimator=estimator, speed_tracking=tracking,
                    initial_estimate=sc.initial_estimate, log=log)
        finally:
            link.close()
    return r.to_dict()


def acceptance(flights: list[dict[str, Any]], targets: tuple[float | None, float] | None) -> dict[str, Any]:
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    speeds = [f["mean_measured_speed_mps"] for f in flights if f["mean_measured_speed_mps"] is not None]
    median = float(np.median(ratios)) if ratios else None
    worst = max(ratios) if ratios else None
    ok = None
    if targets is not None:
        top, most = targets
        ok = bool(len(ratios) == len(flights) and worst is not None and worst <= most
                  and (top is None or (median is not None and median <= top)) and all(v <= U for v in speeds))
    true_speeds = [f["mean_true_speed_mps"] for f in flights if f["mean_true_speed_mps"] is not None]
    grid = [f["off_grid_periods"] for f in flights if f.get("off_grid_periods") is not None]
    return {"flights": len(flights), "docked": sum(f["docked"] for f in flights), "median_ratio": median,
            "max_ratio": worst, "mean_true_speed_mps": float(np.mean(true_speeds)) if true_speeds else None,
            "max_mean_measured_speed_mps": max(speeds) if speeds else None,
            "off_grid_periods": float(np.median(grid)) if grid else None, "ok": ok}


def run_all(n: int, rows: list[tuple[Any, ...]]) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "max_speed_mps": U, "wind": WIND, "drag": DRAG, "rows": {}}
    t0 = time.perf_counter()
    total, done = n * len(rows), 0
    for row in rows:
        name, stack, condition, estimator, tracking, truth = row
        flights = []
        for i, lm in enumerate(starts(n)):
            f = one_flight(i, lm, row)
            flights.append(f)
            done += 1
            eta = (time.perf_counter() - t0) / done * (total - done)
            print(f"\rflight {done}/{total} ({name}): ratio {f['time_ratio'] or math.nan:.2f}; ~{eta:.0f} s left   ",
                  end="", file=sys.stderr, flush=True)
        out["rows"][name] = {"stack": stack, "condition": condition, "estimator": estimator, "tracking": tracking,
                             "truth_odometry": truth, "load_average": os.getloadavg(), "flights": flights,
                             "acceptance": acceptance(flights, TARGETS[condition] if tracking else None)}
    print(file=sys.stderr)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def doc_block(data: dict[str, Any]) -> str:
    rows = ["| row | docked | ratio median / worst | mean true speed [m/s] | largest mean measured speed [m/s] "
            "| periods off T | target | load |", "|---|---|---|---|---|---|---|---|"]
    for name, row in data["rows"].items():
        a = row["acceptance"]
        top, most = TARGETS[row.get("condition", "calm")]
        goal = ("" if top is None else f"median <= {top:g}, ") + f"worst <= {most:g}"
        target = "-" if a["ok"] is None else (f"{goal}: " + ("**met**" if a["ok"] else "**not met**"))
        load = row.get("load_average")
        rows.append(f"| {name} | {a['docked']} of {a['flights']} | {fmt(a['median_ratio'])} / {fmt(a['max_ratio'])} | "
                    f"{fmt(a['mean_true_speed_mps'], 3)} | {fmt(a['max_mean_measured_speed_mps'], 3)} | "
                    f"{pct(a.get('off_grid_periods'))} | {target} | "
                    f"{'-' if load is None else fmt(load[0], 1)} |")
    rows += ["", f"U = {data['max_speed_mps']:g} m/s; GPS-less ArduCopter 4.6.2 SITL at 20x, PX4 v1.16 SIH at 8x; "
             "periods off T: the median share of a flight's periods whose sample came more than 5 ms off T after "
             "the last one; load: the machine's 1-minute load average after the row (2 cores); written by "
             "`PYTHONPATH=src python benchmarks/flight_tracking.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min)."]
    return "\n".join(rows)


def merged(path: Path, new: dict[str, Any]) -> dict[str, Any]:
    """``new``'s rows over those already in ``path`` (a run of some ``--rows`` keeps the others), in ROWS' order."""
    try:
        old = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return new
    rows = {**old.get("rows", {}), **new["rows"]}
    order = [r[0] for r in ROWS]
    new["rows"] = {k: rows[k] for k in sorted(rows, key=lambda k: order.index(k) if k in order else len(order))
                   if k in order}
    new["wall_time_s"] = sum(sum(f["wall_time_s"] for f in r["flights"]) for r in new["rows"].values())
    return new


def pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--rows", nargs="*", default=[r[0] for r in ROWS], choices=[r[0] for r in ROWS])
    add_result_arguments(ap, RESULTS)
    args = ap.parse_args()
    rows = [r for r in ROWS if r[0] in args.rows]
    data = results(args, INSIDE, lambda: merged(args.out, run_all(args.flights, rows)))
    print(json.dumps({name: row["acceptance"] for name, row in data["rows"].items()}, indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    main()
