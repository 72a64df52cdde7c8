"""``rangedock montecarlo``: run a scenario many times with spawned seeds; print and save the statistics.

Run SCENARIO N times. Run i draws its start and its sensor noise from the i-th child of
numpy.random.SeedSequence(S) in the loop engine, from the generator keyed by (S, i) in the batch
engine; either way any single run can be replayed alone
(rangedock.analysis.montecarlo.run_one(scenario, S, i, engine=...), with the same engine).
Failures inside a run are recorded as statuses. With --out DIR, writes DIR/summary.json,
DIR/runs.csv, DIR/histograms.png and DIR/cdf.png (all or none of them; the plots need
matplotlib, --no-plots skips them).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ._common import (
    CLIError,
    Outputs,
    check_executor_options,
    command,
    exit_codes,
    load_with_note,
    require_plotting,
    save_figure,
)

__all__ = ["register", "run", "format_summary"]


def register(subparsers: Any) -> None:
    p = command(
        subparsers, "montecarlo", __doc__,
        epilog=exit_codes())
    p.add_argument("scenario", metavar="SCENARIO", help="a shipped scenario name (e.g. fig2d_realistic) or a TOML file")
    p.add_argument("--runs", type=int, default=100, metavar="N", help="number of runs (default 100)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="batch seed (default 0)")
    # the old short spellings keep working, unlisted: no other command has short options
    p.add_argument("-n", dest="runs", type=int, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    p.add_argument("-s", dest="seed", type=int, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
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
        "--out", type=Path, default=None, metavar="DIR",
        help="folder for summary.json, runs.csv and plots (created if missing, its parent must exist)"
    )
    p.add_argument(
        "--engine",
        choices=("auto", "loop", "batch"),
        default="auto",
        help="auto (default): the batch engine where it supports the scenario and estimator "
        "(the sensor models of rangedock.sim.sensors; the paper, ekf and recommended estimators), "
        "else loop: one rangedock.simulate per run",
    )
    p.add_argument("--kernel", choices=("numba", "numpy"), default="numba",
                   help="the batch engine's kernel (default numba; numpy needs no compiler, and is slower)")
    p.add_argument("--executor", default=None, metavar="processes|local|tcp://HOST:PORT",
                   help="where the runs execute: a process pool, a Dask LocalCluster, an existing Dask "
                   "scheduler (default: in this process); the rows do not depend on it")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes of --executor processes|local (default: one per core)")
    p.add_argument("--no-plots", action="store_true", help="with --out, skip the PNG plots (no matplotlib needed)")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show a progress bar on stderr (default: when stderr is a terminal)",
    )
    p.set_defaults(func=run)


def _f(x: float | None, fmt: str = ".3g") -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _start(radius: float | None) -> str:
    if radius is None or (isinstance(radius, float) and math.isnan(radius)):
        return "start scenario start"
    return f"start radius {radius:g} m"


def format_summary(result: Any) -> str:
    """The summary as a few readable lines."""
    s = result.summary
    lo, hi = s.success_interval
    lines = [
        f"scenario {result.scenario}  runs {s.runs}  seed {result.seed}"
        f"  {_start(result.start_radius)}  estimator {result.estimator or 'paper'}"
        f"  engine {result.meta.get('engine', 'loop')}",
        f"docked        {s.docked}/{s.runs} = {_f(s.success_rate, '.1%')}"
        f"  (95% Wilson {_f(lo, '.1%')} - {_f(hi, '.1%')})",
        "statuses      " + ", ".join(f"{k} {v}" for k, v in s.statuses.items() if v),
    ]
    if result.meta.get("docking_rule"):
        lines.insert(2, f"docked means  {result.meta['docking_rule']}")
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

    from ..analysis.montecarlo import batch_unsupported, monte_carlo
    from ..estimators import by_name
    from .progress import Progress

    plots = args.out is not None and not args.no_plots
    if plots:
        require_plotting("pass --no-plots to write summary.json and runs.csv only")
    scenario = load_with_note(args.scenario)
    engine, executor, workers = args.engine, args.executor, args.workers
    check_executor_options(executor, workers)
    if args.estimator is not None:  # an unknown name: its own message, not the engines' advice
        by_name(args.estimator, scenario.params)
    if engine == "batch":
        reason = batch_unsupported(scenario, args.estimator, args.kernel)
        if reason is not None:
            raise CLIError(_engine_message(reason, scenario.name))
    with Outputs() as out:
        if Path(args.scenario).exists():
            out.input("SCENARIO", args.scenario)
        if args.out is not None:
            out.folder(args.out, "--out")  # an unwritable folder fails before the batch
            for name in ["summary.json", "runs.csv"] + (["histograms.png", "cdf.png"] if plots else []):
                out.file(args.out / name, "--out")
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
        paths = []
        if args.out is not None:
            paths.append(out.write(args.out / "summary.json", result.write_json))
            paths.append(out.write(args.out / "runs.csv", result.write_csv))
            if plots:
                from ..plotting.montecarlo import cdfs, histograms

                for name, draw in (("histograms.png", histograms), ("cdf.png", cdfs)):
                    paths.append(out.write(args.out / name, lambda tmp, draw=draw: save_figure(draw(result), tmp, 110)))
    print(format_summary(result))
    if paths:
        print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _engine_message(reason: str, scenario: str) -> str:
    """The library's reason why the batch engine cannot run, with the command line's advice."""
    return f"--engine batch cannot run scenario {scenario!r}: {reason}; pass --engine loop (or --engine auto)"
