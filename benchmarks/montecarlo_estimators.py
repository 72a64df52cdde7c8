"""Monte Carlo of fig2d_realistic per estimator in the compiled per-world kernel (issue 10, item 4).

    PYTHONPATH=src python benchmarks/montecarlo_estimators.py [--runs 1000] [--loop-runs 20]
        [--repeat 3] [--out benchmarks/results/montecarlo_estimators.json] [--update-doc]
        [--write-compile-estimate] [--doc-only]

For each estimator with a compiled core (paper, ekf, recommended): the cold compile time of the
per-world kernel with that core (a fresh process on an empty numba cache, one 2-run Monte Carlo),
the wall time of ``monte_carlo(fig2d_realistic, runs, estimator=...)`` through the library's
Monte Carlo path (what ``rangedock montecarlo fig2d_realistic --runs N --estimator NAME`` calls;
compiled beforehand, so compile time is excluded: median and min of ``--repeat`` calls), the
same command as a subprocess on the warm cache (interpreter start, imports and the cache load
included), and the Python loop (``engine="loop"``) for ``--loop-runs`` runs, for scale.
``os.getloadavg()`` is recorded before and after: the machine is shared.

``--update-doc`` rewrites the generated blocks of docs/montecarlo.md and docs/batch-engine.md
from the JSON (``--doc-only``: from the saved JSON, without measuring);
``--write-compile-estimate`` stores the cold compile time as the "worlds" entry of
src/rangedock/sim/batch/compile_seconds.json (the command line's notice).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "fig2d_realistic"
TARGET_S = 10.0
DOC_START = "<!-- montecarlo-estimators:start -->"
DOC_END = "<!-- montecarlo-estimators:end -->"


def _estimators() -> list[str]:
    from rangedock.estimators.compiled import CODES

    return [n for n in ("paper", "ekf", "recommended") if n in CODES]


def cold_compile(estimator: str) -> float:
    """Seconds of a 2-run Monte Carlo in a fresh process on an empty numba cache, minus the same
    call on the then warm cache (interpreter and imports cancel out)."""
    code = (
        "import time, rangedock as rd\n"
        "from rangedock.analysis.montecarlo import monte_carlo\n"
        f"sc = rd.load_scenario({SCENARIO!r})\n"
        "t = time.perf_counter()\n"
        f"monte_carlo(sc, 2, 0, estimator={estimator!r}, engine='batch')\n"
        "print(time.perf_counter() - t)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT / "src"))
        times = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            times.append(float(out.stdout.strip().splitlines()[-1]))
    return times[0] - times[1]


def library(estimator: str, runs: int, repeat: int) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.analysis.montecarlo import monte_carlo

    sc = rd.load_scenario(SCENARIO)
    t0 = time.perf_counter()
    monte_carlo(sc, 2, 0, estimator=estimator, engine="batch")  # compiles, or loads numba's cache
    first = time.perf_counter() - t0
    walls = []
    res = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = monte_carlo(sc, runs, 0, estimator=estimator)
        walls.append(time.perf_counter() - t0)
    assert res is not None and res.meta["engine"] == "batch"
    s = res.summary
    return {"runs": runs, "wall_s": statistics.median(walls), "wall_min_s": min(walls), "walls_s": walls,
            "first_call_s": first, "success_rate": s.success_rate, "median_final_distance_m": s.final_distance["p50"],
            "median_docking_time_s": s.docking_time["p50"], "statuses": s.statuses,
            "per_run_ms": 1e3 * statistics.median(walls) / runs}


def command_line(estimator: str, runs: int) -> dict[str, Any]:
    """``rangedock montecarlo`` as a user runs it, on the warm cache."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    cmd = [sys.executable, "-m", "rangedock", "montecarlo", SCENARIO, "--runs", str(runs), "--estimator", estimator,
           "--no-progress"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    return {"command": "rangedock " + " ".join(cmd[3:]), "wall_s": wall, "first_line": out.stdout.splitlines()[0],
            "compile_notice": "compiling" in out.stderr}


def loop(estimator: str, runs: int) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.analysis.montecarlo import monte_carlo

    sc = rd.load_scenario(SCENARIO)
    t0 = time.perf_counter()
    res = monte_carlo(sc, runs, 0, estimator=estimator, engine="loop")
    wall = time.perf_counter() - t0
    return {"runs": runs, "wall_s": wall, "per_run_ms": 1e3 * wall / runs, "success_rate": res.summary.success_rate}


def _doc_block(report: dict[str, Any]) -> str:
    rows = [
        "| estimator | runs | wall time (compiled) | per run | loop, per run | speed-up | docked |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in report["estimators"].items():
        lib, lp = r["library"], r["loop"]
        rows.append(
            f"| {name} | {lib['runs']} | {lib['wall_s']:.2f} s | {lib['per_run_ms']:.2f} ms | "
            f"{lp['per_run_ms']:.0f} ms | {lp['per_run_ms'] / lib['per_run_ms']:.0f}x | {lib['success_rate']:.1%} |"
        )
    la = report["loadavg_before"]
    rows.append("")
    rows.append(
        f"`{SCENARIO}`, 150 s at T = 0.1 s (1,501 steps per run), seed 0, on {report['machine']['cpu_count']} cores "
        f"(load average {la[0]:.1f} before); wall time: median of {report['repeat']} calls of `monte_carlo` "
        f"through the library's path, compiled beforehand; the loop: {report['loop_runs']} runs of "
        f"`rangedock.simulate`. Written by `python benchmarks/montecarlo_estimators.py --update-doc` from "
        "`benchmarks/results/montecarlo_estimators.json`."
    )
    if report.get("cold_compile_s") is not None:
        rows.append("")
        rows.append(f"Compile time, excluded above: {report['cold_compile_s']:.0f} s for the per-world kernel with "
                    "every estimator core, once (a fresh process on an empty numba cache; later processes load it "
                    "from the cache).")
    for r in list(report["estimators"].values())[-1:]:
        if "command_line" in r:
            c = r["command_line"]
            rows.append("")
            rows.append(f"`{c['command']}` as a command on the warm cache (interpreter, imports and the cache "
                        f"load included): {c['wall_s']:.1f} s.")
    return "\n".join(rows)


def _update_doc(report: dict[str, Any]) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from docblock import replace_block

    block = _doc_block(report)
    for page in ("montecarlo.md", "batch-engine.md"):
        replace_block(ROOT / "docs" / page, DOC_START, DOC_END, block)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--loop-runs", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--estimators", nargs="*", default=None, help="default: every estimator with a compiled core")
    ap.add_argument("--skip-cold-compile", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "montecarlo_estimators.json")
    ap.add_argument("--update-doc", action="store_true")
    ap.add_argument("--write-compile-estimate", action="store_true")
    ap.add_argument("--doc-only", action="store_true", help="only rewrite the docs blocks from the JSON of --out")
    args = ap.parse_args(argv)
    if args.doc_only:
        _update_doc(json.loads(args.out.read_text()))
        return 0
    import numba

    report: dict[str, Any] = {
        "benchmark": "benchmarks/montecarlo_estimators.py",
        "command": " ".join(["PYTHONPATH=src python benchmarks/montecarlo_estimators.py", *(argv or sys.argv[1:])]),
        "scenario": SCENARIO, "repeat": args.repeat, "loop_runs": args.loop_runs,
        "machine": {"cpu_count": os.cpu_count(), "numba_threads": numba.get_num_threads()},
        "loadavg_before": os.getloadavg(), "target_s": TARGET_S, "estimators": {},
    }
    names = args.estimators or _estimators()
    # one kernel for every estimator (the core is picked at run time): one cold compile
    report["cold_compile_s"] = None if args.skip_cold_compile else cold_compile(names[-1])
    for name in names:
        print(f"{name}: ...", file=sys.stderr, flush=True)
        row: dict[str, Any] = {}
        row["library"] = library(name, args.runs, args.repeat)
        row["command_line"] = command_line(name, args.runs)
        row["loop"] = loop(name, args.loop_runs)
        row["target_met"] = row["library"]["wall_s"] <= TARGET_S
        report["estimators"][name] = row
        print(f"{name}: {row['library']['wall_s']:.2f} s for {args.runs} runs", file=sys.stderr, flush=True)
    report["loadavg_after"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    if args.update_doc:
        _update_doc(report)
    if args.write_compile_estimate and report["cold_compile_s"] is not None:
        path = ROOT / "src" / "rangedock" / "sim" / "batch" / "compile_seconds.json"
        est = json.loads(path.read_text()) if path.exists() else {}
        est["worlds"] = round(report["cold_compile_s"], 1)
        est["worlds_measured_by"] = "benchmarks/montecarlo_estimators.py"
        path.write_text(json.dumps(est, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
