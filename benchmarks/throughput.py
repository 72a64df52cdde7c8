"""Throughput of the batch engine against a plain Python loop and numpy; prints JSON.

    PYTHONPATH=src python benchmarks/throughput.py > benchmarks/throughput.json
    PYTHONPATH=src python benchmarks/throughput.py --worlds 10000 --steps 500 --numpy-steps 50   # quick

Measures (fig2d gains, 2D): world-steps per second of
* a plain Python loop over ``DockingNavigator`` (a few worlds, per step),
* ``simulate_batch(kernel="numpy")`` and ``simulate_batch(kernel="numba")`` at
  ``--worlds`` x ``--steps`` (default 100,000 x 2,000), ideal sensors and with Gaussian noise
  (range 0.1 m, odometry 0.01 m per axis), ``stop_when_docked=False`` so every world runs
  every step;
* the navigator's per-step latency (median, p99) over 10,000 ``step`` calls;
* the wall time of a 10,000-run Monte Carlo of fig2d from random starts, to docking or 3,000
  steps (compile time excluded);
* the same on one thread (per-core throughput, less sensitive to a shared machine);
* the compile time (cold, in a subprocess with an empty numba cache) and the first-call time
  in this process (numba's on-disk cache);
* peak memory, and the load average (the machine may be shared: compare with ``cpu_count``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from typing import Any

import numpy as np

import rangedock as rd
from rangedock.sim.batch import compile_kernels, simulate_batch
from rangedock.sim.sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain


def _scenario(noisy: bool) -> rd.Scenario:
    sc = rd.load_scenario("fig2d")
    if noisy:
        sc = sc.replace(
            range_sensor=SensorChain([GaussianRangeNoise(0.1)]),
            odometry_sensor=SensorChain([GaussianOdometryNoise(0.01)]),
        )
    return sc


def _starts(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-40.0, 40.0, (n, 2))


def python_loop(worlds: int, steps: int) -> dict[str, float]:
    """Plant (2) + DockingNavigator in plain Python, ideal sensors."""
    sc = _scenario(False)
    p = sc.params
    t0 = time.perf_counter()
    for q0 in _starts(worlds):
        nav = rd.DockingNavigator(p)
        q = q0.copy()
        u = nav.start(float(np.sqrt(q @ q)))
        for _ in range(steps):
            move = p.period * u
            q = q + move
            u = nav.step(float(np.sqrt(q @ q)), move)
    el = time.perf_counter() - t0
    return {"worlds": worlds, "steps": steps, "seconds": el, "world_steps_per_s": worlds * steps / el}


def navigator_latency(n: int = 10_000) -> dict[str, float]:
    """Per-call latency of DockingNavigator.step along a fig2d flight [microseconds]."""
    sc = _scenario(False)
    p = sc.params
    nav = rd.DockingNavigator(p)
    q = sc.uav_start.copy()
    u = nav.start(float(np.sqrt(q @ q)))
    lat = np.empty(n)
    for k in range(n):
        move = p.period * u
        q = q + move
        d = float(np.sqrt(q @ q))
        t0 = time.perf_counter_ns()
        u = nav.step(d, move)
        lat[k] = time.perf_counter_ns() - t0
    lat /= 1000.0
    return {"steps": n, "median_us": float(np.median(lat)), "p99_us": float(np.percentile(lat, 99))}


def batch(kernel: str, worlds: int, steps: int, noisy: bool, threads: int | None, repeat: int) -> dict[str, Any]:
    sc = _scenario(noisy)
    q0 = _starts(worlds)
    simulate_batch(sc, q0[:64], 4, stop_when_docked=False, kernel=kernel, threads=threads)  # compile/load
    best = np.inf
    tracemalloc.start()
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = simulate_batch(sc, q0, steps, stop_when_docked=False, kernel=kernel, threads=threads)
        best = min(best, time.perf_counter() - t0)
    traced_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {
        "kernel": kernel,
        "noisy": noisy,
        "worlds": worlds,
        "steps": steps,
        "seconds": best,
        "world_steps_per_s": worlds * steps / best,
        "traced_peak_bytes": int(traced_peak),
        "success_rate": r.success_rate,
    }


def monte_carlo(runs: int, steps: int, threads: int | None, repeat: int) -> dict[str, Any]:
    """fig2d from random starts, each world to docking (d < 1 m) or ``steps``."""
    sc = _scenario(False)
    q0 = _starts(runs, seed=1)
    simulate_batch(sc, q0[:64], 4, threads=threads)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = simulate_batch(sc, q0, steps, threads=threads)
        best = min(best, time.perf_counter() - t0)
    return {
        "runs": runs,
        "max_steps": steps,
        "wall_s": best,
        "world_steps": int(r.steps_run.sum()),
        "success_rate": r.success_rate,
        "median_time_ratio": float(np.nanmedian(r.time_ratio)),
    }


def monte_carlo_library(runs: int, steps: int, repeat: int) -> dict[str, Any]:
    """The same batch through the library's Monte Carlo (``rangedock montecarlo``'s path): fig2d
    from random starts within 40 m, every run flown for ``steps`` periods, per-run rows built."""
    from rangedock.analysis.montecarlo import monte_carlo as mc_library

    sc = rd.load_scenario("fig2d")
    sc = sc.replace(duration=steps * sc.params.period)
    mc_library(sc, 64, 0, start_radius=40.0, engine="batch")  # load the compiled code
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = mc_library(sc, runs, 0, start_radius=40.0, engine="batch")
        best = min(best, time.perf_counter() - t0)
    s = res.summary
    return {"runs": runs, "steps": steps, "wall_s": best, "success_rate": s.success_rate,
            "median_time_ratio": s.time_ratio["p50"], "runs_with_nan": s.runs_with_nan, "max_command": s.max_command}


_ASM_PROBE = """
import json, re
from rangedock.sim.batch import _numba as K
from rangedock.sim.batch import compile_kernels
out = {"ideal_2d_s": compile_kernels(2, False), "noisy_2d_s": compile_kernels(2, True)}
asm = "\\n".join(K.run_batch.inspect_asm().values())
out["asm"] = {name: len(re.findall(pat, asm)) for name, pat in {
    "zmm_operands": r"%zmm", "ymm_operands": r"%ymm",
    "packed_double_instructions": r"\\bv[a-z0-9]+pd\\s", "scalar_double_instructions": r"\\bv[a-z0-9]+sd\\s",
    "vsqrtpd": r"\\bvsqrtpd\\b", "vdivpd": r"\\bvdivpd\\b", "vfmadd_pd": r"\\bvfn?m(add|sub)[0-9]+pd\\b",
    "vpmullq": r"\\bvpmullq\\b"}.items()}
print(json.dumps(out))
"""


def cold_compile() -> dict[str, Any]:
    """Compile time with an empty numba cache, in a fresh interpreter; also counts the SIMD
    instructions in the compiled kernels (numba can only disassemble code it just compiled)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _ASM_PROBE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", type=int, default=100_000, help="B for the batch measurements (default 100000)")
    ap.add_argument("--steps", type=int, default=2_000, help="steps for the batch measurements (default 2000)")
    ap.add_argument("--numpy-steps", type=int, default=None, help="steps for the numpy kernel (default --steps)")
    ap.add_argument("--python-worlds", type=int, default=5, help="worlds of the plain Python loop (default 5)")
    ap.add_argument("--mc-runs", type=int, default=10_000, help="Monte Carlo runs (default 10000)")
    ap.add_argument("--mc-steps", type=int, default=3_000, help="Monte Carlo step limit (default 3000)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions; the best is reported (default 3)")
    ap.add_argument("--skip-cold-compile", action="store_true", help="do not measure the cold compile time")
    args = ap.parse_args(argv)
    passed = sys.argv[1:] if argv is None else argv

    load_before = os.getloadavg()
    first_call = {"ideal_2d_s": compile_kernels(2, False), "noisy_2d_s": compile_kernels(2, True)}
    py = python_loop(args.python_worlds, args.steps)
    lat = navigator_latency()
    ideal = batch("numba", args.worlds, args.steps, False, args.threads, args.repeat)
    noisy = batch("numba", args.worlds, args.steps, True, args.threads, args.repeat)
    ideal_1 = batch("numba", args.worlds, args.steps, False, 1, args.repeat)
    noisy_1 = batch("numba", args.worlds, args.steps, True, 1, args.repeat)
    np_steps = args.numpy_steps or args.steps
    np_ideal = batch("numpy", args.worlds, np_steps, False, None, 1)
    np_noisy = batch("numpy", args.worlds, np_steps, True, None, 1)
    mc = monte_carlo(args.mc_runs, args.mc_steps, args.threads, args.repeat)
    mc_lib = monte_carlo_library(args.mc_runs, args.mc_steps, args.repeat)
    cold = None if args.skip_cold_compile else cold_compile()
    import numba

    report = {
        "benchmark": "benchmarks/throughput.py",
        "command": " ".join(["PYTHONPATH=src python benchmarks/throughput.py", *passed]),
        "scenario": "fig2d (alpha = 10, beta = 5, C = 4, T = 0.1 s, U = 0.75 m/s), 2D",
        "machine": {
            "cpu_count": os.cpu_count(),
            "numba_threads": numba.get_num_threads() if args.threads is None else args.threads,
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
        },
        "python_loop": py,
        "navigator_latency": lat,
        "numpy_ideal": np_ideal,
        "numpy_noisy": np_noisy,
        "numba_ideal": ideal,
        "numba_noisy": noisy,
        "numba_ideal_1_thread": ideal_1,
        "numba_noisy_1_thread": noisy_1,
        "monte_carlo": mc,
        "monte_carlo_library": mc_lib,
        "compile": {"cold": cold, "first_call_with_cache": first_call},
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "speedup_numba_vs_python": ideal["world_steps_per_s"] / py["world_steps_per_s"],
        "speedup_numba_vs_numpy": ideal["world_steps_per_s"] / np_ideal["world_steps_per_s"],
        "targets": {
            "numba_ideal_world_steps_per_s": {"target": 4e8, "met": ideal["world_steps_per_s"] >= 4e8},
            "numba_noisy_world_steps_per_s": {"target": 1e8, "met": noisy["world_steps_per_s"] >= 1e8},
            "monte_carlo_10000_wall_s": {"target": 0.5, "met": mc["wall_s"] < 0.5},
            "monte_carlo_library_10000_wall_s": {"target": 0.5, "met": mc_lib["wall_s"] < 0.5},
            "navigator_median_us": {"target": 15.0, "met": lat["median_us"] <= 15.0},
        },
    }
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
