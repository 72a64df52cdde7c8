"""The flight benchmark's rows in simulation, with drifting odometry: the tail that ten flights cannot show.

    PYTHONPATH=src python benchmarks/robust_sim.py                 # benchmarks/results/robust_sim.json
    PYTHONPATH=src python benchmarks/robust_sim.py --update-doc    # and docs/flight.md's block
    PYTHONPATH=src python benchmarks/robust_sim.py --from-json --update-doc   # docs from the JSON

``benchmarks/flight_robust.py`` flies ten GPS-less ArduCopter SITL flights a row; a failure that
comes once in a hundred flights shows in one run of it and not in the next. This runs the same
rows on the single integrator (``rangedock.simulate``, the navigator with the physics gate that
``fly`` flies, ``RangeGate.from_sensors`` of the UWB chain), 1000 random starts each (the landmark
20-40 m away on a uniform bearing, seeded by the run's index), with what a GPS-less vehicle's
odometry does that the scenario's Gaussian one does not: ``drifting_odometry`` with a 4 % scale
error (ArduCopter's GPS-less EKF reads a path 3.5-5 % long on SITL, ``rangedock.gate``), a
drifting bias (a random walk of 0.3 mm per step per step: about 0.1 m/s after two minutes),
5 mm of noise per step and 1 % of displacements lost. Nothing here is a setting of the estimator
or of the gate: they come from the sensor models.

The ratio is each run's docking time over the ideal-sensor single integrator's from the same
start; the acceptance is no run above 2x on the harsh chain and none above 1.5x on the real-data
chain (issue 21). One process, one run at a time (``--workers`` spreads them over processes).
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
from docblock import fmt, replace_block
from flight import LANDMARK_HEIGHT, TAKEOFF
from flight_robust import SCENARIO, chain, ideal_docking_time

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "robust_sim.json"
DOC = ROOT / "docs" / "flight.md"
START, END = "<!-- robust-sim:start -->", "<!-- robust-sim:end -->"
#: (row name, estimator, chain, the acceptance's docking-time ratio bound or None: a contrast)
ROWS = (
    ("recommended, harsh chain", "recommended", "harsh", 2.0),
    ("recommended, real-data chain", "recommended", "real", 1.5),
    ("paper with the gate, real-data chain", "paper", "real", None),
)
#: The optical-flow stand-in: drifting_odometry's keywords (see the module docstring).
ODOMETRY = {"std": 0.005, "scale_error": 0.04, "drift_step_std": 3e-4, "dropout_probability": 0.01}
WORST = 5  # the worst runs a row lists


def one_run(args: tuple[int, str, str]) -> dict[str, Any]:
    """Run i of a row: a random start 20-40 m out (seeded by i), the chain, the gate, drifting odometry."""
    import rangedock as rd
    from rangedock.estimators import by_name
    from rangedock.gate import RangeGate
    from rangedock.sim.landmark import StaticLandmark
    from rangedock.sim.sensors import drifting_odometry

    i, estimator, chain_name = args
    rng = np.random.default_rng([7, i])
    d, b = rng.uniform(20.0, 40.0), rng.uniform(0.0, 2 * math.pi)
    landmark = (d * math.cos(b), d * math.sin(b), -LANDMARK_HEIGHT)
    ideal = ideal_docking_time([0.0, 0.0, -TAKEOFF], landmark)
    uwb = chain(chain_name)
    sc = rd.load_scenario(SCENARIO)
    sc = dataclasses.replace(sc, uav_start=np.array([-landmark[0], -landmark[1], TAKEOFF]),
                             landmark=StaticLandmark(np.array([0.0, 0.0, LANDMARK_HEIGHT])), range_sensor=uwb,
                             odometry_sensor=drifting_odometry(**ODOMETRY), seed=5000 + i, duration=600.0)
    tr = rd.simulate(sc, estimator=by_name(estimator, sc.params), stop_when_docked=True,
                     gate=RangeGate.from_sensors(uwb))
    docked = int(tr.status[-1]) == 2
    t = float(tr.t[-1]) if docked else None
    return {"run": i, "docked": docked, "time_ratio": t / ideal if t is not None and ideal else None,
            "final_planar_distance_m": float(tr.distance[-1])}


def row_summary(runs: list[dict[str, Any]], bound: float | None) -> dict[str, Any]:
    """A row's numbers from its runs; ``ok``: every run docked within ``bound`` (None without one)."""
    ratios = [r["time_ratio"] if r["time_ratio"] is not None else math.inf for r in runs]
    finite = [x for x in ratios if math.isfinite(x)]
    worst = sorted(range(len(runs)), key=lambda k: ratios[k])[-WORST:][::-1]
    return {"runs": len(runs), "docked": sum(r["docked"] for r in runs),
            "median_ratio": float(np.median(finite)) if finite else None,
            "p99_ratio": float(np.quantile(finite, 0.99)) if finite else None,
            "max_ratio": max(ratios) if ratios and math.isfinite(max(ratios)) else None,
            "over_bound": None if bound is None else sum(x > bound for x in ratios), "ratio_bound": bound,
            "ok": None if bound is None else bool(runs) and all(x <= bound for x in ratios),
            "worst_runs": [{"run": runs[k]["run"], "time_ratio": runs[k]["time_ratio"]} for k in worst]}


def run_all(n: int, workers: int) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "odometry": ODOMETRY, "rows": {}}
    t0 = time.perf_counter()
    pool = ProcessPoolExecutor(workers) if workers > 1 else None
    try:
        for name, estimator, chain_name, bound in ROWS:
            t_row = time.perf_counter()
            jobs = [(i, estimator, chain_name) for i in range(n)]
            runs = list(pool.map(one_run, jobs, chunksize=20) if pool else map(one_run, jobs))
            out["rows"][name] = {"estimator": estimator, "chain": chain_name, **row_summary(runs, bound),
                                 "wall_time_s": time.perf_counter() - t_row}
            print(f"{name}: {out['rows'][name]['docked']}/{n} docked, worst {fmt(out['rows'][name]['max_ratio'])}",
                  file=sys.stderr, flush=True)
    finally:
        if pool:
            pool.shutdown()
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def doc_block(data: dict[str, Any]) -> str:
    rows = ["| row | runs docked | ratio median / 99 % / worst | runs above the target | target |",
            "|---|---|---|---|---|"]
    for name, r in data["rows"].items():
        target = ("n/a (contrast)" if r["ratio_bound"] is None else
                  f"none above {r['ratio_bound']:g}x: {'**met**' if r['ok'] else '**not met**'}")
        over = "n/a" if r["over_bound"] is None else r["over_bound"]
        rows.append(f"| {name} | {r['docked']} of {r['runs']} | {fmt(r['median_ratio'])} / {fmt(r['p99_ratio'])} / "
                    f"{fmt(r['max_ratio'])} | {over} | {target} |")
    o = data["odometry"]
    rows += ["", f"`rangedock.simulate` with the physics gate, odometry `drifting_odometry(std={o['std']:g}, "
             f"scale_error={o['scale_error']:g}, drift_step_std={o['drift_step_std']:g}, "
             f"dropout_probability={o['dropout_probability']:g})`. Written by "
             "`PYTHONPATH=src python benchmarks/robust_sim.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min)."]
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="runs a row (default 1000)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1: the runs one after another)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true", help="write docs/flight.md's block from the results")
    ap.add_argument("--from-json", action="store_true", help="do not run: read --out and write the docs")
    args = ap.parse_args()
    if args.from_json:
        data = json.loads(args.out.read_text())
    else:
        data = run_all(args.runs, args.workers)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(json.dumps({k: {f: v for f, v in r.items() if f != "worst_runs"} for k, r in data["rows"].items()},
                     indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    main()
