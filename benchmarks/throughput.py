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
* the compile time (cold, in a subprocess with an empty numba cache; the small kernel
  ``run_batch_plain`` that ``rangedock montecarlo fig2d`` uses ``--compile-repeat`` times, as a
  median) and the first-call time in this process (numba's on-disk cache);
* peak memory, and the load average (the machine may be shared: compare with ``cpu_count``).
"""

from __future__ import annotations

import argparse
import json
import math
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
from numba import njit, prange

import rangedock as rd
from rangedock.controller import INSIDE
from rangedock.sim.batch import compile_kernels, rng, simulate_batch
from rangedock.sim.batch._numba import normal_pair, world_key
from rangedock.sim.batch.problem import make_problem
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


# ---- the yardstick: a plain blocked structure-of-arrays kernel of the same 2D mathematics ---------------
# fig2d's scalar gains, no metrics, no status beyond what the mathematics needs, IEEE-exact
# (fastmath "contract" only, as the engine). Its final states must equal the engine's (checked below).

YARD_BLOCK = 128




@njit(cache=True, parallel=True, error_model="numpy", fastmath={"contract"})
def yardstick_ideal(q0_in, samples_in, T, n_steps, gain, beta, exc, umax):  # pragma: no cover - compiled
    """fig2d, ideal sensors: plant (2), estimator (6), control (7), saturation (3); final q, q_hat."""
    B = q0_in.shape[0]
    samples = samples_in.copy()
    P = samples.shape[0]
    px = np.empty(B)
    py = np.empty(B)
    ex = np.empty(B)
    ey = np.empty(B)
    ux = np.empty(B)
    uy = np.empty(B)
    ld = np.empty(B)
    for i in range(B):
        px[i] = q0_in[i, 0]
        py[i] = q0_in[i, 1]
    s2 = (T * umax) * (T * umax)
    is2 = 1.0 / s2
    for blk in prange((B + YARD_BLOCK - 1) // YARD_BLOCK):
        b0 = np.uint64(blk * YARD_BLOCK)
        b1 = np.uint64(min(blk * YARD_BLOCK + YARD_BLOCK, B))
        for i in range(b0, b1):
            ex[i] = 0.0
            ey[i] = 0.0
            ux[i] = 0.0
            uy[i] = 0.0
            ld[i] = 0.0
        for k in range(n_steps + 1):
            S0 = samples[k % P, 0]
            S1 = samples[k % P, 1]
            pair = 1.0 if k > 0 else 0.0  # (6) needs a previous range
            for i in range(b0, b1):
                mx = T * ux[i]
                my = T * uy[i]
                x = px[i] + mx
                y = py[i] + my
                d = math.sqrt(x * x + y * y)
                phi2 = mx * mx + my * my
                ratio = 2.0 - phi2 * is2 if phi2 > s2 else 1.0  # (T U)^2 / ||Phi||^2 to 1e-30
                eps = 0.5 * (d * d - ld[i] * ld[i] - phi2) - (mx * ex[i] + my * ey[i])
                ge = pair * ((gain * ratio) * eps)
                qx = ex[i] + mx + ge * mx
                qy = ey[i] + my + ge * my
                cf = exc * d
                vx = -beta * qx + cf * S0
                vy = -beta * qy + cf * S1
                un = math.sqrt(vx * vx + vy * vy)
                s = (umax / un) * INSIDE if un > umax else 1.0
                px[i] = x
                py[i] = y
                ex[i] = qx
                ey[i] = qy
                ld[i] = d
                ux[i] = s * vx
                uy[i] = s * vy
    return px, py, ex, ey


@njit(cache=True, parallel=True, error_model="numpy", fastmath={"contract"})
def yardstick_noisy(
    q0_in, samples_in, T, n_steps, gain, beta, exc, umax, rs, os_, seed_key, world_offset,
):  # pragma: no cover - compiled
    """The same with Gaussian range and odometry noise: the engine's normals (counters 2k + 1, 2k + 2 of
    the world's key), a negative range rejected and its displacement kept; final q, q_hat."""
    B = q0_in.shape[0]
    samples = samples_in.copy()
    P = samples.shape[0]
    px = np.empty(B)
    py = np.empty(B)
    ex = np.empty(B)
    ey = np.empty(B)
    ax = np.empty(B)
    ay = np.empty(B)
    ux = np.empty(B)
    uy = np.empty(B)
    ld = np.empty(B)
    pa = np.empty(B)
    keys = np.empty(B, dtype=np.uint64)
    for i in range(B):
        px[i] = q0_in[i, 0]
        py[i] = q0_in[i, 1]
    s2 = (T * umax) * (T * umax)
    for blk in prange((B + YARD_BLOCK - 1) // YARD_BLOCK):
        b0 = np.uint64(blk * YARD_BLOCK)
        b1 = np.uint64(min(blk * YARD_BLOCK + YARD_BLOCK, B))
        for i in range(b0, b1):
            ex[i] = 0.0
            ey[i] = 0.0
            ax[i] = 0.0
            ay[i] = 0.0
            ux[i] = 0.0
            uy[i] = 0.0
            ld[i] = 0.0
            pa[i] = 0.0
            keys[i] = world_key(seed_key, np.uint64(world_offset) + i)
        for k in range(n_steps + 1):
            S0 = samples[k % P, 0]
            S1 = samples[k % P, 1]
            later = k > 0  # k = 0 is start(d_0): no displacement yet
            c1 = np.uint64(2 * k + 1)
            c2 = np.uint64(2 * k + 2)
            for i in range(b0, b1):
                z0, z1 = normal_pair(keys[i], c1)
                z2, _ = normal_pair(keys[i], c2)
                mx = T * ux[i]
                my = T * uy[i]
                x = px[i] + mx
                y = py[i] + my
                d = math.sqrt(x * x + y * y)
                r = d + rs * z0
                ox = mx + os_ * z1
                oy = my + os_ * z2
                e0 = ex[i]
                e1 = ey[i]
                anx = ax[i] + ox if later else ax[i]
                any_ = ay[i] + oy if later else ay[i]
                phi2 = anx * anx + any_ * any_
                ratio = s2 / phi2 if phi2 > s2 else 1.0
                eps = 0.5 * (r * r - ld[i] * ld[i] - phi2) - (anx * e0 + any_ * e1)
                ge = (gain * ratio) * eps
                paired = pa[i] > 0.5
                qx = e0 + anx
                qy = e1 + any_
                qx = qx + ge * anx if paired else qx
                qy = qy + ge * any_ if paired else qy
                ok = r >= 0.0  # a negative range is rejected; its displacement is kept
                e0 = qx if ok else e0
                e1 = qy if ok else e1
                a0 = 0.0 if ok else anx
                a1 = 0.0 if ok else any_
                dl = r if ok else ld[i]
                run = ok | paired
                cf = exc * dl
                vx = -beta * (e0 + a0) + cf * S0
                vy = -beta * (e1 + a1) + cf * S1
                vx = vx if run else 0.0
                vy = vy if run else 0.0
                un = math.sqrt(vx * vx + vy * vy)
                s = (umax / un) * INSIDE if un > umax else 1.0
                px[i] = x
                py[i] = y
                ex[i] = e0
                ey[i] = e1
                ax[i] = a0
                ay[i] = a1
                ld[i] = dl
                pa[i] = 1.0 if run else 0.0
                ux[i] = s * vx
                uy[i] = s * vy
    return px, py, ex + ax, ey + ay


def _yard_inputs(sc: rd.Scenario, q0: np.ndarray, steps: int) -> tuple[Any, ...]:
    prob = make_problem(sc, q0, steps, record="summary", decimate=1, stop_when_docked=False, seed=None,
                        world_offset=0, overrides=None, window=None)
    p = sc.params
    return (prob.q0 + prob.landmark[0], prob.samples, p.period, steps, p.estimator_gain, p.control_gain,
            p.excitation_gain, p.max_speed)


def _yard_call(noisy: bool, args: tuple[Any, ...], sc: rd.Scenario) -> tuple[np.ndarray, ...]:
    if noisy:
        return yardstick_noisy(*args, 0.1, 0.01, np.uint64(rng.seed_key(sc.seed)), 0)
    return yardstick_ideal(*args)


def _spread(seconds: list[float], world_steps: int) -> dict[str, Any]:
    med = float(np.median(seconds))
    return {"seconds": seconds, "median_s": med,
            "median_world_steps_per_s": world_steps / med,
            "min_world_steps_per_s": world_steps / max(seconds),
            "max_world_steps_per_s": world_steps / min(seconds),
            "max_over_min": max(seconds) / min(seconds)}


def against_yardstick(worlds: int, steps: int, noisy: bool, threads: int, repeat: int) -> dict[str, Any]:
    """``repeat`` calls of the engine and of the yardstick, alternated, on the same inputs and threads.

    Rates are world-steps per second: (median, min, max) over the calls, and max/min of the call times.
    """
    import numba

    sc = _scenario(noisy)
    q0 = _starts(worlds)
    args = _yard_inputs(sc, q0, steps)
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        _yard_call(noisy, _yard_inputs(sc, q0[:64], 4), sc)  # compile/load
        simulate_batch(sc, q0[:64], 4, stop_when_docked=False, threads=threads)
        te, ty = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = simulate_batch(sc, q0, steps, stop_when_docked=False, threads=threads)
            te.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            y = _yard_call(noisy, args, sc)
            ty.append(time.perf_counter() - t0)
    finally:
        numba.set_num_threads(old)
    # the yardstick computes the same thing: final q and q_hat equal to 1e-9
    diff = max(float(np.max(np.abs(r.final_relative_position[:, 0] - y[0]))),
               float(np.max(np.abs(r.final_relative_position[:, 1] - y[1]))),
               float(np.max(np.abs(r.final_estimate[:, 0] - y[2]))),
               float(np.max(np.abs(r.final_estimate[:, 1] - y[3]))))
    assert diff <= 1e-9, f"the yardstick differs from the engine by {diff}"
    ws = worlds * steps
    eng, yd = _spread(te, ws), _spread(ty, ws)
    return {"noisy": noisy, "threads": threads, "worlds": worlds, "steps": steps, "engine": eng, "yardstick": yd,
            "ratio_median": eng["median_world_steps_per_s"] / yd["median_world_steps_per_s"],
            "max_abs_difference": diff, "loadavg": os.getloadavg()}


def _engine_row(y: dict[str, Any]) -> dict[str, Any]:
    e = y["engine"]
    return {"kernel": "numba", "noisy": y["noisy"], "worlds": y["worlds"], "steps": y["steps"],
            "seconds": e["median_s"], "world_steps_per_s": e["median_world_steps_per_s"], "statistic": "median"}


def _acceptance(yard: dict[str, Any], threads: int) -> dict[str, Any]:
    """The targets of issue 11, each with its measured value."""
    out: dict[str, Any] = {}
    for sensors in ("ideal", "noisy"):
        one, many = yard[f"{sensors}_1_thread"], yard[f"{sensors}_{threads}_threads"]
        for label, y in ((f"{threads}_threads", many), ("1_thread", one)):
            out[f"{sensors}_{label}_median_vs_yardstick"] = {
                "target": 0.9, "value": y["ratio_median"], "met": y["ratio_median"] >= 0.9}
            out[f"{sensors}_{label}_max_over_min"] = {
                "target": 1.2, "value": y["engine"]["max_over_min"], "met": y["engine"]["max_over_min"] <= 1.2}
        sp = many["engine"]["median_world_steps_per_s"] / one["engine"]["median_world_steps_per_s"]
        ysp = many["yardstick"]["median_world_steps_per_s"] / one["yardstick"]["median_world_steps_per_s"]
        out[f"{sensors}_{threads}_over_1_thread"] = {"target": 1.7, "value": sp, "met": sp >= 1.7,
                                                     "yardstick_value": ysp}
    return out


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
import json, re, time
import numpy as np
import rangedock as rd
from rangedock.sim.batch import _numba as K
from rangedock.sim.batch import compile_kernels, simulate_batch
sc = rd.load_scenario("fig2d")
t0 = time.perf_counter()
simulate_batch(sc, np.full((1, 2), -5.0), 2, stop_when_docked=False, window=0.1)  # montecarlo fig2d's kernel
out = {"plain_2d_s": time.perf_counter() - t0}
out |= {"ideal_2d_s": compile_kernels(2, False), "noisy_2d_s": compile_kernels(2, True)}
asm = "\\n".join(K.run_batch.inspect_asm().values())
out["asm"] = {name: len(re.findall(pat, asm)) for name, pat in {
    "zmm_operands": r"%zmm", "ymm_operands": r"%ymm",
    "packed_double_instructions": r"\\bv[a-z0-9]+pd\\s", "scalar_double_instructions": r"\\bv[a-z0-9]+sd\\s",
    "vsqrtpd": r"\\bvsqrtpd\\b", "vdivpd": r"\\bvdivpd\\b", "vfmadd_pd": r"\\bvfn?m(add|sub)[0-9]+pd\\b",
    "vpmullq": r"\\bvpmullq\\b"}.items()}
print(json.dumps(out))
"""


_FLOOR_PROBE = """
import json, time
import numpy as np
from numba import njit

@njit(nogil=True)
def floor_kernel(a):
    s = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        s[i] = 2.0 * a[i]
    return s

t0 = time.perf_counter()
floor_kernel(np.ones(3))
print(json.dumps({"floor_s": time.perf_counter() - t0}))
"""

_PLAIN_PROBE = """
import json, time
import numpy as np
import rangedock as rd
from rangedock.sim.batch import _numba as K
from rangedock.sim.batch import simulate_batch
sc = rd.load_scenario("fig2d")
t0 = time.perf_counter()
simulate_batch(sc, np.full((1, 2), -5.0), 2, stop_when_docked=False, window=0.1)  # montecarlo fig2d's kernel
t1 = time.perf_counter()
timers = K.run_batch_plain.get_metadata(K.run_batch_plain.signatures[0]).get("timers", {})
print(json.dumps({"plain_s": t1 - t0, "llvm_s": timers.get("llvm_lock"), "compiler_s": timers.get("compiler_lock")}))
"""


def cold_compile_plain(runs: int) -> dict[str, Any]:
    """``runs`` cold compiles of ``run_batch_plain`` alone, each in a fresh interpreter with an empty
    numba cache: the median, min and max (the machine's speed varies from run to run), with numba's
    own split (the whole compile and its LLVM part); beside each, in another fresh process, the cold
    compile of the smallest kernel of the same kind (serial, ``nogil``: what any first compile costs,
    numba's setup)."""
    rows = []
    for _ in range(runs):
        row: dict[str, Any] = {}
        for probe in (_PLAIN_PROBE, _FLOOR_PROBE):
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache)
                out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                                     check=True)
            row |= json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(row)
    plain = [r["plain_s"] for r in rows]
    return {"runs": rows, "median_s": float(np.median(plain)), "min_s": min(plain), "max_s": max(plain),
            "loadavg": os.getloadavg()}


def cold_compile() -> dict[str, Any]:
    """Compile time with an empty numba cache, in a fresh interpreter; also counts the SIMD
    instructions in the compiled kernels (numba can only disassemble code it just compiled)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _ASM_PROBE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def cold_montecarlo(runs: int = 10_000) -> dict[str, Any]:
    """``rangedock montecarlo fig2d --runs N`` on an empty numba cache (a fresh install): seconds from
    the start of the process to its first line of results on stdout, and to its end."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "rangedock", "montecarlo", "fig2d", "--runs", str(runs)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        first = proc.stdout.readline()
        t_first = time.perf_counter() - t0
        rest, err = proc.communicate()
        t_end = time.perf_counter() - t0
    assert proc.returncode == 0, err
    return {"runs": runs, "first_result_s": t_first, "total_s": t_end, "first_line": first.strip(),
            "stderr": err.strip(), "loadavg": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", type=int, default=100_000, help="B for the batch measurements (default 100000)")
    ap.add_argument("--steps", type=int, default=2_000, help="steps for the batch measurements (default 2000)")
    ap.add_argument("--numpy-steps", type=int, default=None, help="steps for the numpy kernel (default --steps)")
    ap.add_argument("--python-worlds", type=int, default=5, help="worlds of the plain Python loop (default 5)")
    ap.add_argument("--mc-runs", type=int, default=10_000, help="Monte Carlo runs (default 10000)")
    ap.add_argument("--mc-steps", type=int, default=3_000, help="Monte Carlo step limit (default 3000)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--repeat", type=int, default=5,
                    help="calls per measurement: the compiled engine against the yardstick reports median, min and "
                    "max; the others the best (default 5)")
    ap.add_argument("--yardstick-only", action="store_true",
                    help="only the compiled engine against the yardstick (and the acceptance figures)")
    ap.add_argument("--label", default=None,
                    help="with --yardstick-only: the engine change measured (kept in the JSON)")
    ap.add_argument("--skip-cold-compile", action="store_true", help="do not measure the cold compile time")
    ap.add_argument("--compile-repeat", type=int, default=5,
                    help="cold compiles of the small kernel run_batch_plain, each in a fresh process (default 5)")
    ap.add_argument("--write-compile-estimates", action="store_true",
                    help="store the measured cold compile times in src/rangedock/sim/batch/compile_seconds.json "
                    "(the estimate of the command line's 'compiling the batch kernels' notice)")
    args = ap.parse_args(argv)
    passed = sys.argv[1:] if argv is None else argv

    load_before = os.getloadavg()
    if args.yardstick_only:
        import numba

        threads = args.threads or numba.get_num_threads()
        yard = {f"{sensors}_{th}_thread{'s' if th > 1 else ''}": against_yardstick(
            args.worlds, args.steps, sensors == "noisy", th, args.repeat)
            for sensors in ("ideal", "noisy") for th in (threads, 1)}
        cmd = " ".join(["PYTHONPATH=src python benchmarks/throughput.py", *passed])
        json.dump({"label": args.label, "command": cmd,
                   "loadavg_before": load_before, "loadavg_after": os.getloadavg(), "yardstick": yard,
                   "acceptance": _acceptance(yard, threads)}, sys.stdout, indent=2)
        print()
        return 0
    first_call = {"ideal_2d_s": compile_kernels(2, False), "noisy_2d_s": compile_kernels(2, True)}
    py = python_loop(args.python_worlds, args.steps)
    lat = navigator_latency()
    import numba

    threads = args.threads or numba.get_num_threads()
    yard = {}
    for sensors in ("ideal", "noisy"):
        for th in (threads, 1):
            yard[f"{sensors}_{th}_thread{'s' if th > 1 else ''}"] = against_yardstick(
                args.worlds, args.steps, sensors == "noisy", th, args.repeat)
    ideal, noisy = _engine_row(yard[f"ideal_{threads}_threads"]), _engine_row(yard[f"noisy_{threads}_threads"])
    ideal_1, noisy_1 = _engine_row(yard["ideal_1_thread"]), _engine_row(yard["noisy_1_thread"])
    acceptance = _acceptance(yard, threads)
    np_steps = args.numpy_steps or args.steps
    np_ideal = batch("numpy", args.worlds, np_steps, False, None, 1)
    np_noisy = batch("numpy", args.worlds, np_steps, True, None, 1)
    mc = monte_carlo(args.mc_runs, args.mc_steps, args.threads, args.repeat)
    mc_lib = monte_carlo_library(args.mc_runs, args.mc_steps, args.repeat)
    cold = None if args.skip_cold_compile else cold_compile()
    cold_plain = None if args.skip_cold_compile else cold_compile_plain(args.compile_repeat)
    cold_mc = None if args.skip_cold_compile else cold_montecarlo()
    if cold_mc is not None:
        acceptance["montecarlo_fig2d_10000_cold_first_result_s"] = {
            "target": 5.0, "value": cold_mc["first_result_s"], "met": cold_mc["first_result_s"] <= 5.0}
    if cold_plain is not None:
        acceptance["compile_plain_2d_s"] = {"target": 3.0, "value": cold_plain["median_s"],
                                            "statistic": f"median of {args.compile_repeat} cold compiles",
                                            "met": cold_plain["median_s"] <= 3.0}
    if cold is not None and args.write_compile_estimates:
        from pathlib import Path

        path = Path(__file__).resolve().parents[1] / "src" / "rangedock" / "sim" / "batch" / "compile_seconds.json"
        est = json.loads(path.read_text()) if path.exists() else {}  # keeps the per-world kernel's entry
        plain_s = cold_plain["median_s"] if cold_plain else cold["plain_2d_s"]
        est.update({"plain": round(plain_s, 1), "ideal": round(cold["ideal_2d_s"], 1),
                    "noisy": round(cold["noisy_2d_s"], 1), "measured_by": "benchmarks/throughput.py"})
        path.write_text(json.dumps(est, indent=2) + "\n")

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
        "yardstick": yard,
        "acceptance": acceptance,
        "monte_carlo": mc,
        "monte_carlo_library": mc_lib,
        "compile": {"cold": cold, "cold_plain": cold_plain, "first_call_with_cache": first_call,
                    "cold_montecarlo_fig2d": cold_mc},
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
