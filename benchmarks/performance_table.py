"""Turn the JSON of benchmarks/throughput.py into docs/performance.md.

    PYTHONPATH=src python benchmarks/throughput.py > benchmarks/throughput.json
    python benchmarks/performance_table.py benchmarks/throughput.json > docs/performance.md
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path
from typing import Any


def _rate(x: float) -> str:
    if x >= 1e9:
        return f"{x / 1e9:.2f} G"
    if x >= 1e6:
        return f"{x / 1e6:.1f} M"
    return f"{x / 1e3:.1f} k"


def _mb(x: float) -> str:
    return f"{x / 2**20:.1f} MiB"


def _library_mc_line(r: dict[str, Any]) -> list[str]:
    lib = r.get("monte_carlo_library")
    if not lib:
        return []
    return [
        f"* The same through `rangedock.analysis.montecarlo.monte_carlo(..., engine=\"batch\")` (the path of "
        f"`rangedock montecarlo`): {lib['runs']:,} runs, every run flown {lib['steps']:,} steps with its per-run row "
        f"(final-window RMS error included): **{lib['wall_s'] * 1000:.0f} ms** wall; success rate "
        f"{lib['success_rate']:.3f}, runs with NaN {lib['runs_with_nan']}, largest command "
        f"{lib['max_command']:.16g} m/s."
    ]


def _library_mc_target(r: dict[str, Any], t: dict[str, Any]) -> list[str]:
    lib = r.get("monte_carlo_library")
    if not lib:
        return []
    met = t.get("monte_carlo_library_10000_wall_s", {}).get("met")
    label = "10,000-run Monte Carlo < 0.5 s, library path (`rangedock montecarlo`)"
    return [f"| {label} | {lib['wall_s']:.3f} s | {'yes' if met else 'no'} |"]


def _asm_line(cold: dict[str, Any]) -> str:
    a = cold.get("asm")
    if not a:
        return "* SIMD check: not measured (run without --skip-cold-compile)."
    return (
        f"* SIMD check (`run_batch.inspect_asm()` of the ideal and noisy 2D kernels): {a['ymm_operands']} ymm and "
        f"{a['zmm_operands']} zmm operands, {a['packed_double_instructions']} packed-double instructions "
        f"({a['vsqrtpd']} vsqrtpd, {a['vdivpd']} vdivpd, {a['vfmadd_pd']} packed FMA), {a['vpmullq']} vpmullq "
        "(the 64-bit multiplies of the vectorised splitmix64)."
    )


def _yardstick_lines(r: dict[str, Any]) -> list[str]:
    yard = r.get("yardstick")
    if not yard:
        return []
    out = [
        "## Against the yardstick (issue 11)",
        "",
        "The benchmark carries a plain blocked structure-of-arrays numba kernel of the same 2D mathematics "
        "(fig2d's gains, no metrics; the noisy one draws the same normals with the same counter-based generator), "
        "IEEE-exact as the engine (`fastmath={\"contract\"}` only), run alternately with the engine in the same "
        "process on the same inputs; its final states equal the engine's to 1e-9 (asserted). "
        f"{_calls(yard)} calls each; rates in world-steps/s, load average at the end of each row.",
        "",
        "| sensors | threads | engine median (min - max) | yardstick median (min - max) | engine / yardstick "
        "| engine max/min | load |",
        "|---|---|---|---|---|---|---|",
    ]
    for y in yard.values():
        e, d = y["engine"], y["yardstick"]
        out.append(
            f"| {'noisy' if y['noisy'] else 'ideal'} | {y['threads']} | {_rate(e['median_world_steps_per_s'])} "
            f"({_rate(e['min_world_steps_per_s'])} - {_rate(e['max_world_steps_per_s'])}) | "
            f"{_rate(d['median_world_steps_per_s'])} ({_rate(d['min_world_steps_per_s'])} - "
            f"{_rate(d['max_world_steps_per_s'])}) | {y['ratio_median']:.2f} | {e['max_over_min']:.2f} | "
            f"{y['loadavg'][0]:.2f} |")
    out += ["", "| acceptance (issue 11) | target | measured | met |", "|---|---|---|---|"]
    for name, a in r.get("acceptance", {}).items():
        op = "<=" if ("max_over_min" in name or name.endswith("_s")) else ">="
        extra = f" (yardstick {a['yardstick_value']:.2f})" if "yardstick_value" in a else ""
        out.append(f"| {name.replace('_', ' ')} | {op} {a['target']:g} | {a['value']:.2f}{extra} | "
                   f"{'yes' if a['met'] else 'no'} |")
    return [*out, ""]


def _calls(yard: dict[str, Any]) -> int:
    return len(next(iter(yard.values()))["engine"]["seconds"])


def _changes_lines(results: list[dict[str, Any]]) -> list[str]:
    """What each change of issue 11 bought, from benchmarks/results/issue11-*.json (one run of
    ``throughput.py --yardstick-only`` after each change)."""
    if not results:
        return []
    out = [
        "## What each change bought (issue 11)",
        "",
        "Each row is one run of `PYTHONPATH=src python benchmarks/throughput.py --yardstick-only` after the change "
        "(`benchmarks/results/issue11-*.json`), 100,000 worlds x 2,000 steps, median of 5 calls, with the load "
        "average before / after the run. Engine / yardstick in brackets.",
        "",
        "| change | ideal, 2 threads | ideal, 1 thread | noisy, 2 threads | noisy, 1 thread | load |",
        "|---|---|---|---|---|---|",
    ]
    for res in results:
        cells = []
        for y in res["yardstick"].values():
            cells.append(f"{_rate(y['engine']['median_world_steps_per_s'])} ({y['ratio_median']:.2f})")
        out.append(f"| {res['label']} | " + " | ".join(cells) +
                   f" | {res['loadavg_before'][0]:.2f} / {res['loadavg_after'][0]:.2f} |")
    return [*out, ""]


def _cold_lines(r: dict[str, Any]) -> list[str]:
    c = r["compile"]
    cold, mc = c.get("cold") or {}, c.get("cold_montecarlo_fig2d")
    out = []
    plain = c.get("cold_plain")
    if plain:
        floor = statistics.median(x["floor_s"] for x in plain["runs"])
        llvm_runs = [x["llvm_s"] for x in plain["runs"] if x.get("llvm_s") is not None]
        llvm = f"{statistics.median(llvm_runs):.2f} s" if llvm_runs else "unknown"
        out.append(
            f"* Cold compile of `run_batch_plain`, the kernel of the demo's and `rangedock montecarlo fig2d`'s "
            f"batch runs, {len(plain['runs'])} times in fresh processes: median **{plain['median_s']:.2f} s** "
            f"(min {plain['min_s']:.2f}, max {plain['max_s']:.2f}; load {plain['loadavg'][0]:.2f}), of which LLVM "
            f"{llvm} (numba's timers); the smallest serial kernel compiles in {floor:.2f} s in fresh "
            "processes (numba's fixed cost of a first compile).")
    if "plain_2d_s" in cold:
        out.append(
            f"* Cold compile (empty numba cache, fresh process): the small kernel `run_batch_plain` that "
            f"`rangedock montecarlo fig2d` and the ideal benchmarks use {cold['plain_2d_s']:.1f} s; the general "
            f"kernel `run_batch`, ideal {cold['ideal_2d_s']:.1f} s, noisy {cold['noisy_2d_s']:.1f} s.")
    if mc:
        out.append(
            f"* `rangedock montecarlo fig2d --runs {mc['runs']}` on an empty numba cache: first result line after "
            f"**{mc['first_result_s']:.1f} s** (process end {mc['total_s']:.1f} s; load {mc['loadavg'][0]:.2f}); "
            f"its stderr: \"{mc['stderr']}\".")
    return out


def render(r: dict[str, Any], source: str) -> str:
    m = r["machine"]
    py, lat, mc = r["python_loop"], r["navigator_latency"], r["monte_carlo"]
    rows = [
        ("Python loop over DockingNavigator", py, "ideal"),
        ("numpy batch (`kernel=\"numpy\"`)", r["numpy_ideal"], "ideal"),
        ("numpy batch (`kernel=\"numpy\"`)", r["numpy_noisy"], "noisy"),
        ("compiled batch (`kernel=\"numba\"`)", r["numba_ideal"], "ideal"),
        ("compiled batch (`kernel=\"numba\"`)", r["numba_noisy"], "noisy"),
    ]
    for key, sensors in (("numba_ideal_1_thread", "ideal"), ("numba_noisy_1_thread", "noisy")):
        if key in r:
            rows.append(("compiled batch, 1 thread", r[key], sensors))
    t = r["targets"]
    cold = r["compile"]["cold"] or {}
    first = r["compile"]["first_call_with_cache"]
    out = [
        "# Performance of the batch engine",
        "",
        "<!-- generated by benchmarks/performance_table.py from "
        f"{source}; do not edit by hand -->",
        "",
        f"Measured by `{r['command']}` on {m['cpu_count']} cores ({m['processor']}), numba "
        f"{m['numba']} with {m['numba_threads']} threads, numpy {m['numpy']}, Python {m['python']}. "
        f"Load average before / after: {m['loadavg_before'][0]:.2f} / {m['loadavg_after'][0]:.2f} "
        "(the machine was shared when the load is above 0; numbers on an idle machine are higher).",
        "",
        f"Scenario: {r['scenario']}. Noisy: Gaussian range noise 0.1 m and odometry noise 0.01 m per "
        "axis. Batch runs use `stop_when_docked=False`, so every world runs every step.",
        "",
        "| engine | sensors | worlds x steps | world-steps/s | traced peak memory |",
        "|---|---|---|---|---|",
    ]
    for name, row, sensors in rows:
        mem = _mb(row["traced_peak_bytes"]) if "traced_peak_bytes" in row else "-"
        out.append(f"| {name} | {sensors} | {row['worlds']:,} x {row['steps']:,} | "
                   f"{_rate(row['world_steps_per_s'])} | {mem} |")
    out += [
        "",
        f"* Compiled vs Python loop: {r['speedup_numba_vs_python']:,.0f}x; compiled vs numpy: "
        f"{r['speedup_numba_vs_numpy']:.0f}x.",
        f"* Monte Carlo of fig2d, {mc['runs']:,} random starts to docking (d < 1 m) or "
        f"{mc['max_steps']:,} steps: **{mc['wall_s'] * 1000:.0f} ms** wall "
        f"({mc['world_steps']:,} world-steps; success rate {mc['success_rate']:.3f}; median time ratio "
        f"{mc['median_time_ratio']:.2f}); compile time excluded.",
        *_library_mc_line(r),
        f"* Navigator per-step latency (plain Python, {lat['steps']:,} steps): median "
        f"**{lat['median_us']:.1f} us**, p99 {lat['p99_us']:.1f} us.",
        *_cold_lines(r),
        "* First call in the benchmark process "
        "(a cache load, or a compile if the cache was stale): ideal "
        f"{first['ideal_2d_s']:.2f} s, noisy {first['noisy_2d_s']:.2f} s (numba `cache=True`; one "
        "compilation per combination of features: dimension, noise, projection, matrix gain, ...).",
        _asm_line(cold),
        f"* Peak resident memory of the benchmark process: {_mb(r['peak_rss_bytes'])}. Summary mode keeps "
        "O(B) state (about 30 floats per world), independent of the number of steps.",
        "",
        *_yardstick_lines(r),
        *_changes_lines(r.get("changes", [])),
        "## Targets",
        "",
        "| target | value | met |",
        "|---|---|---|",
        f"| compiled, ideal, >= 400 M world-steps/s | {_rate(r['numba_ideal']['world_steps_per_s'])} | "
        f"{'yes' if t['numba_ideal_world_steps_per_s']['met'] else 'no'} |",
        f"| compiled, noisy, >= 100 M world-steps/s | {_rate(r['numba_noisy']['world_steps_per_s'])} | "
        f"{'yes' if t['numba_noisy_world_steps_per_s']['met'] else 'no'} |",
        f"| 10,000-run Monte Carlo < 0.5 s | {mc['wall_s']:.3f} s | "
        f"{'yes' if t['monte_carlo_10000_wall_s']['met'] else 'no'} |",
        *_library_mc_target(r, t),
        f"| navigator median <= 15 us | {lat['median_us']:.1f} us | "
        f"{'yes' if t['navigator_median_us']['met'] else 'no'} |",
        "",
        "## How the compiled engine gets there",
        "",
        "Worlds are processed in blocks of 128 (`rangedock.sim.batch.BLOCK`); threads take shares of whole "
        "blocks in turn (`rangedock.sim.batch.shares`; the kernels are serial and release the GIL). "
        "Within a block the time loop is outside and the world loop innermost; "
        "the state is a structure of arrays (one 1-D array per component) and the loop body is "
        "branch-free (selects), so LLVM vectorises it (AVX-512 instructions on 256-bit registers on this "
        "CPU, 4 worlds per instruction). The details that were needed for LLVM to vectorise are listed in "
        "the docstring of `rangedock/sim/batch/_numba.py`; the counter-based noise (splitmix64 + "
        "Box-Muller) uses branch-free polynomial `log` and `sincos` so that it vectorises too. "
        "float64 throughout: the equality tests with `rangedock.simulate` need 1e-9.",
        "",
        "What issue 11 changed (the table above says what each step bought):",
        "",
        "* Per world-step work beyond the mathematics. With ideal sensors the accumulated displacement, the "
        "pairing flag, the consecutive-rejection count and the rejection count never change, and without d_eps "
        "the status stays RUNNING: those rows are no longer loaded and stored every step. The final-window sums "
        "run only when a window is asked for, the first passage only for the docking rules that read it, and the "
        "window's step count follows from the steps run.",
        "* Compile-time flags inside the parallel body (while the kernels were parallel). A value computed before "
        "the `prange` reached numba's outlined parallel body as a runtime argument, so `steady = noisy is None and "
        "...` computed there left its selects and a masked store in the loop; computed inside the body it was a "
        "constant and they vanished.",
        "* Shared gains as floats. When every world has the same gain, beta, C, U and noise (no overrides), the "
        "kernel gets six floats instead of six arrays: six loads fewer per world-step and fewer spilled registers.",
        "* A small kernel for the common case. `run_batch_plain` (2D, ideal, static landmark, shared gains, "
        "d_eps = 0, whole run, summary) is the steady path of `run_batch` alone, with the same operations in the "
        "same order; it compiles in a fraction of the time (see the compile line above), and has fewer live "
        "values, so fewer spills.",
        "* Per-call overhead: the final norms by `np.hypot` over the columns (one pass, still overflow-safe) "
        "instead of the scaled four-pass norm, the final loop over the worlds in parallel (then), the landmark's last "
        "position computed once.",
        "* Compile time. Under `parallel=True` numba outlines every parallel loop into a gufunc compiled apart, "
        "and turns each `np.zeros`, `np.full` or `copy` into one more (`run_batch_plain` had five); with parfor "
        "fusion that was more than half of the SIMD kernels' cold compile. All the kernels (`run_batch_plain`, "
        "`run_batch`, the per-world `run_worlds`) are serial and `nogil` now, and `rangedock.sim.batch.shares` "
        "runs them on threads over contiguous shares of the worlds (whole blocks), guided as OpenMP's guided "
        "schedule (each share 1/(2 x threads) of the worlds left), each thread taking the next share when "
        "done. Serial, the world loop lost the `noalias` arguments of the gufunc numba makes of a prange body, "
        "and LLVM checked the rows for overlap at every entry into it (slower on one thread); the block loop of "
        "`run_batch_plain` is a function of its own now, compiled with `noalias` arguments through a numba "
        "pipeline with one extra pass. The cold compile lines above have the figures.",
        "",
        "Not changed, because measuring did not show a gain on this machine: first-touch of the state rows "
        "inside the blocks; dynamic scheduling of the parallel kernels' blocks (`numba.set_parallel_chunksize`, "
        "before they were serial). Spread between calls (max/min) here follows the machine's other load: the "
        "yardstick's own calls spread too in the same runs (its min - max in the table above).",
        "",
    ]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0] if args else "benchmarks/throughput.json")
    r = json.loads(path.read_text())
    r["changes"] = [json.loads(f.read_text()) for f in sorted(path.parent.glob("results/issue11-*.json"))]
    print(render(r, str(path)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
