"""The acceptance sweep of fig2d (20 x 20 cells x 50 runs) and what its maps show, as JSON.

    PYTHONPATH=src python benchmarks/sweep.py [--dask]

Runs ``sweep(fig2d, estimator_gain 1..600 x excitation_gain 0..8, 50 runs per cell, starts
within 20 m)`` in process (and, with ``--dask``, on a 2-worker LocalCluster, checking that the
numbers are identical), then prints: wall times, and per region of the (alpha, C) plane the
mean success rate, the median time ratio and the median final error of its cells. The numbers
of docs/sweeps.md come from this script.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import rangedock as rd
from rangedock.analysis.sweep import METRICS, sweep
from rangedock.sim.batch import compile_kernels

GRID = {"estimator_gain": np.linspace(1, 600, 20), "excitation_gain": np.linspace(0, 8, 20)}


def region(r: object, mask: np.ndarray) -> dict[str, float]:
    def med(a: np.ndarray) -> float:
        a = a[mask & np.isfinite(a)]
        return float(np.median(a)) if a.size else float("nan")

    return {
        "cells": int(mask.sum()),
        "mean_success_rate": float(r.success_rate[mask].mean()),  # type: ignore[attr-defined]
        "median_time_ratio": med(r.time_ratio),  # type: ignore[attr-defined]
        "median_final_error_m": med(r.final_error),  # type: ignore[attr-defined]
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dask", action="store_true", help="also run on a 2-worker LocalCluster and compare")
    args = ap.parse_args()
    compile_s = compile_kernels(2, False)
    scenario = rd.load_scenario("fig2d")
    t0 = time.perf_counter()
    r = sweep(scenario, GRID, runs_per_cell=50, seed=0, start_radius=20.0)
    wall = time.perf_counter() - t0
    alpha, c = np.meshgrid(*r.values, indexing="ij")
    p = r.base_params
    limit_9 = 2.0 / (p["period"] * p["max_speed"]) ** 2
    out: dict[str, object] = {
        "command": "sweep(fig2d, estimator_gain=1:600:20, excitation_gain=0:8:20, runs_per_cell=50, "
        "start_radius=20, seed=0)",
        "worlds": r.n_worlds,
        "steps_per_world": scenario.n_steps,
        "compile_s": compile_s,
        "wall_in_process_s": wall,
        "alpha_limit_9": limit_9,
        "beta": p["control_gain"],
        "regions": {
            "(9)-(10) hold": region(r, r.holds_conditions),
            "(9) broken: alpha > 2/(TU)^2": region(r, alpha > limit_9),
            "(9) holds, C >= beta": region(r, (alpha < limit_9) & (c >= p["control_gain"])),
            "C = 0": region(r, c == 0),
            "alpha = 1": region(r, alpha == 1),
        },
        "success_rate_last_column_inside_9": r.success_rate[alpha[:, 0] < limit_9][-1].tolist(),
        "success_rate_first_column_outside_9": r.success_rate[alpha[:, 0] > limit_9][0].tolist(),
        "alpha_columns_either_side_of_9": [float(alpha[alpha[:, 0] < limit_9][-1, 0]),
                                           float(alpha[alpha[:, 0] > limit_9][0, 0])],
        "summary": r.summary(),
    }
    if args.dask:
        t0 = time.perf_counter()
        d = sweep(scenario, GRID, runs_per_cell=50, seed=0, start_radius=20.0, executor="local", workers=2)
        out["wall_dask_local_2_workers_s"] = time.perf_counter() - t0
        out["dask_identical"] = all(
            np.array_equal(getattr(d, k), getattr(r, k), equal_nan=True) for k in METRICS
        )
    print(json.dumps(_strict(out), indent=1, allow_nan=False))


def _strict(obj: object) -> object:
    """nan -> null, so the output is strict JSON."""
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_strict(v) for v in obj]
    if isinstance(obj, float) and obj != obj:
        return None
    return obj


if __name__ == "__main__":
    main()
