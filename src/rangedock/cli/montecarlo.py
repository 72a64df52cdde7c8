"""``rangedock montecarlo SCENARIO --runs N --seed S``: many seeded runs, their summary and plots."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

__all__ = ["register", "run", "format_summary"]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "montecarlo",
        help="run a scenario many times with spawned seeds; print and save the statistics",
        description=(
            "Run SCENARIO N times. Run i draws its start and its sensor noise from the i-th child of "
            "numpy.random.SeedSequence(S), so any single run can be replayed alone "
            "(rangedock.analysis.montecarlo.run_one(scenario, S, i)). Failures inside a run are "
            "recorded as statuses. With --out, writes summary.json, runs.csv, histograms.png and cdf.png."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a shipped scenario name (e.g. fig2d_realistic) or a TOML file")
    p.add_argument("--runs", "-n", type=int, default=100, metavar="N", help="number of runs (default 100)")
    p.add_argument("--seed", "-s", type=int, default=0, metavar="S", help="batch seed (default 0)")
    p.add_argument(
        "--start-radius",
        type=float,
        default=None,
        metavar="R",
        help="random starts uniform within R m of the landmark (default: the scenario's start)",
    )
    p.add_argument(
        "--estimator",
        default=None,
        metavar="NAME",
        help="estimator name for rangedock.estimators.by_name (default: the paper's (6))",
    )
    p.add_argument(
        "--window", type=float, default=100.0, metavar="W", help="final window of the RMS error [s] (default 100)"
    )
    p.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="directory for summary.json, runs.csv and plots"
    )
    p.add_argument(
        "--engine",
        choices=("auto", "loop", "batch", "python", "compiled"),
        default="auto",
        help="auto (default): the batch engine where it supports the scenario and estimator "
        "(ideal or Gaussian sensors, the paper's estimator), else loop: one rangedock.simulate per run "
        "(python and compiled are deprecated names of loop and batch)",
    )
    p.add_argument("--kernel", choices=("numba", "numpy"), default="numba",
                   help="the batch engine's kernel (default numba; numpy needs no compiler, and is slower)")
    p.add_argument("--executor", default=None, metavar="processes|local|tcp://HOST:PORT",
                   help="where the runs execute: a process pool, a Dask LocalCluster, an existing Dask "
                   "scheduler (default: in this process); the rows do not depend on it")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes of --executor processes|local (default: one per core)")
    p.add_argument("--jobs", "-j", type=int, default=None, metavar="J",
                   help="deprecated: --executor processes --workers J")
    p.add_argument("--no-plots", action="store_true", help="with --out, skip the PNG plots")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show a progress bar on stderr (default: when stderr is a terminal)",
    )
    p.set_defaults(func=run)


def _f(x: float | None, fmt: str = ".3g") -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def format_summary(result: Any) -> str:
    """The summary as a few readable lines."""
    s = result.summary
    lo, hi = s.success_interval
    lines = [
        f"scenario {result.scenario}  runs {s.runs}  seed {result.seed}"
        f"  start radius {_f(result.start_radius)} m  estimator {result.estimator or 'paper'}"
        f"  engine {result.meta.get('engine', 'loop')}",
        f"docked        {s.docked}/{s.runs} = {_f(s.success_rate, '.1%')}"
        f"  (95% Wilson {_f(lo, '.1%')} - {_f(hi, '.1%')})",
        "statuses      " + ", ".join(f"{k} {v}" for k, v in s.statuses.items() if v),
    ]
    for label, q, unit in (
        ("docking time", s.docking_time, "s"),
        ("time ratio", s.time_ratio, ""),
        ("final dist.", s.final_distance, "m"),
        (f"RMS err {result.window:g}s", s.rms_error, "m"),
    ):
        lines.append(f"{label:<13} p5 {_f(q['p5'])}  p50 {_f(q['p50'])}  p95 {_f(q['p95'])} {unit}".rstrip())
    lines.append(f"max command   {_f(s.max_command, '.6g')} m/s   runs with NaN {s.runs_with_nan}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import sys

    from ..analysis.montecarlo import monte_carlo
    from ..sim.scenario import load_scenario
    from .progress import Progress

    scenario = load_scenario(args.scenario)
    engine = {"python": "loop", "compiled": "batch"}.get(args.engine, args.engine)
    if engine != args.engine:
        print(f"note: --engine {args.engine} is now --engine {engine}; the old name goes in the next release",
              file=sys.stderr)
    executor, workers = args.executor, args.workers
    if args.jobs is not None:
        print("note: --jobs J is now --executor processes --workers J", file=sys.stderr)
        if args.jobs > 1 and executor is None:
            executor, workers = "processes", args.jobs
    with Progress(args.runs, "runs", enabled=args.progress) as bar:
        result = monte_carlo(
            scenario,
            args.runs,
            args.seed,
            start_radius=args.start_radius,
            estimator=args.estimator,
            window=args.window,
            progress=bar.update,
            engine=engine,
            kernel=args.kernel,
            executor=executor,
            workers=workers,
        )
    print(format_summary(result))
    if args.out is not None:
        paths = result.save(args.out)
        if not args.no_plots:
            from ..plotting.montecarlo import cdfs, histograms

            for name, draw in (("histograms.png", histograms), ("cdf.png", cdfs)):
                fig = draw(result)
                fig.savefig(args.out / name, dpi=110)
                paths[name] = args.out / name
                fig.clf()
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
