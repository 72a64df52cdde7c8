"""Accuracy of the estimators under realistic sensors; prints JSON.

    PYTHONPATH=src python benchmarks/accuracy.py [--runs 200] [--journal-seeds 100]
        [--outlier-runs 1000] [--workers 2] [--out results.json]

Three parts (issue 3, item 6):

* ``grid``: estimators x sensor conditions on fig2d (static landmark, the paper's gains) from
  random starts within 40 m: success rate (d stays below 1 m to the end of 150 s), docking-time
  ratio (docking time / the speed-limit bound), final distance, RMS estimation error over the
  last 50 s. Conditions: ideal; the journal's noise (N(0, 0.1^2) range, N(0, 0.01^2) odometry);
  realistic UWB (``realistic_uwb()``: bias 0.23 m, noise, 1 cm steps, gross outliers,
  dropouts and bursts) with the journal's odometry noise; optical-flow drift
  (``drifting_odometry()``: 2 % scale, random-walk bias, dropouts) with 0.1 m range noise.
* ``journal``: the journal's 3D noisy moving-landmark scenario, one run per seed, paper vs
  recommended: mean distance and RMS estimation error over the last 100 s, the time after
  which d stays below 3 m, docking success.
* ``fig2d_outliers``: fig2d from random starts within 40 m, 5 % gross range outliers and 2 s
  dropout bursts: docking rate, and whether any run produced a NaN or a command over U.

Every run is ``rangedock.simulate(scenario.replace(seed=..., uav_start=...), estimator=...)``;
seeds come from ``np.random.SeedSequence(seed).spawn`` so each run can be replayed alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

import rangedock as rd
from rangedock.estimators import by_name
from rangedock.sim.sensors import (
    BurstDropout,
    GaussianOdometryNoise,
    GaussianRangeNoise,
    GrossOutliers,
    SensorChain,
    drifting_odometry,
    realistic_uwb,
)

GRID_ESTIMATORS = ["paper", "rls", "mig", "ekf", "recommended"]
CONDITIONS = ["ideal", "journal_noise", "realistic_uwb", "optical_flow_drift"]


def _condition(name: str) -> tuple[SensorChain, SensorChain]:
    if name == "ideal":
        return SensorChain(), SensorChain()
    if name == "journal_noise":
        return SensorChain([GaussianRangeNoise(0.1)]), SensorChain([GaussianOdometryNoise(0.01)])
    if name == "realistic_uwb":
        return realistic_uwb(), SensorChain([GaussianOdometryNoise(0.01)])
    if name == "optical_flow_drift":
        return SensorChain([GaussianRangeNoise(0.1)]), drifting_odometry()
    if name == "outliers_dropouts":
        # 5 % gross outliers (the default mix: mostly negative, 10-270 m off) and 2 s bursts
        # starting on average every 20 s
        return SensorChain([GrossOutliers(probability=0.05), BurstDropout(rate=0.05, duration=2.0)]), SensorChain()
    raise ValueError(name)


def _start(seed_seq: np.random.SeedSequence, radius: float = 40.0) -> np.ndarray:
    rng = np.random.default_rng(seed_seq)
    r = max(radius * math.sqrt(rng.uniform()), 2.0)
    a = rng.uniform(0, 2 * math.pi)
    return np.array([r * math.cos(a), r * math.sin(a)])


def _run(task: tuple[str, str, str, int, int]) -> dict[str, Any]:
    part, estimator, condition, seed, index = task
    if part == "journal":
        sc = rd.load_scenario("journal_3d_noisy").replace(seed=seed + index)
        window = 100.0
    else:
        child = np.random.SeedSequence(seed).spawn(index + 1)[index]
        start_seq, sim_seq = child.spawn(2)
        rs, od = _condition(condition)
        base = rd.load_scenario("fig2d")
        sim_seed = int(sim_seq.generate_state(1)[0])
        sc = base.replace(seed=sim_seed, uav_start=_start(start_seq), range_sensor=rs, odometry_sensor=od)
        window = 50.0
    tr = rd.simulate(sc, estimator=by_name(estimator, sc.params))
    m = tr.metrics(window=window)
    speeds = np.linalg.norm(tr.command, axis=1)
    return {
        "part": part, "estimator": estimator, "condition": condition, "index": index,
        "docked": m.docked, "time_ratio": m.time_ratio, "docking_time": m.docking_time,
        "final_distance": m.final_distance, "rms_error": m.rms_error_window,
        "mean_distance": m.mean_distance_window, "rejections": m.rejections,
        "nan": bool(not (np.all(np.isfinite(tr.command)) and np.all(np.isfinite(tr.estimate)))),
        "max_speed_ratio": float(np.max(speeds)) / sc.params.max_speed,
    }


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def med(key: str) -> float:
        v = np.array([r[key] for r in rows], float)
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size else math.nan

    def mean(key: str) -> float:
        v = np.array([r[key] for r in rows], float)
        return float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else math.nan

    return {
        "runs": len(rows),
        "success_rate": float(np.mean([r["docked"] for r in rows])),
        "time_ratio_median": med("time_ratio"),
        "final_distance_median": med("final_distance"),
        "final_distance_mean": mean("final_distance"),
        "rms_error_median": med("rms_error"),
        "rms_error_mean": mean("rms_error"),
        "mean_distance_mean": mean("mean_distance"),
        "docking_time_median": med("docking_time"),
        "rejections_mean": mean("rejections"),
        "any_nan": any(r["nan"] for r in rows),
        "max_speed_ratio": max(r["max_speed_ratio"] for r in rows),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200, help="runs per estimator x condition (default 200)")
    ap.add_argument("--journal-seeds", type=int, default=100, help="seeds of the journal scenario (default 100)")
    ap.add_argument("--outlier-runs", type=int, default=1000, help="runs of the fig2d outlier case (default 1000)")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--parts", default="grid,journal,fig2d_outliers")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    tasks: list[tuple[str, str, str, int, int]] = []
    if "journal" in parts:
        tasks += [("journal", e, "journal_3d_noisy", 0, i) for e in ("paper", "recommended")
                  for i in range(args.journal_seeds)]
    if "fig2d_outliers" in parts:
        tasks += [("fig2d_outliers", e, "outliers_dropouts", args.seed + 1, i) for e in ("paper", "recommended")
                  for i in range(args.outlier_runs)]
    if "grid" in parts:
        tasks += [("grid", e, c, args.seed, i) for c in CONDITIONS for e in GRID_ESTIMATORS for i in range(args.runs)]
    from rangedock.cli.progress import Progress

    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with Progress(len(tasks), "runs") as bar, ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(_run, tasks, chunksize=8):
            rows.append(row)
            bar.update(1)
    out: dict[str, Any] = {"command": "python benchmarks/accuracy.py " + " ".join(argv or sys.argv[1:]),
                           "seconds": round(time.perf_counter() - t0, 1)}
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["part"], r["condition"], r["estimator"]), []).append(r)
    for (part, cond, est), rs in sorted(groups.items()):
        out.setdefault(part, {}).setdefault(cond, {})[est] = _summary(rs)
    if "journal" in out:
        j = out["journal"]["journal_3d_noisy"]
        p, r = j["paper"], j["recommended"]
        out["journal"]["ratios"] = {
            "mean_distance": p["mean_distance_mean"] / r["mean_distance_mean"],
            "rms_error": p["rms_error_mean"] / r["rms_error_mean"],
        }
    text = json.dumps(out, indent=1, allow_nan=True)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
