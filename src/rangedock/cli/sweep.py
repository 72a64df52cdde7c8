"""``rangedock sweep``: sweep gains over a grid: success rate, docking-time ratio, final error per cell.

Run --runs-per-cell worlds of SCENARIO in every cell of a parameter grid with the batch engine,
and draw heat maps with the region where conditions (9)-(10) hold outlined. Cells outside that
region are run too (enforce_conditions is turned off for the sweep).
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
    default_output,
    exit_codes,
    load_with_note,
    require_plotting,
    save_figure,
)
from .progress import Progress

__all__ = ["register"]

_MAPS = ("success_rate", "time_ratio", "final_error")
_MIN_CHUNK = 250

_EPILOG = """\
grid syntax (repeat --grid once per parameter; the first is x, the second y, more are facets):
  NAME=START:STOP:COUNT   COUNT values from START to STOP, both included (linspace)
  NAME=V1,V2,V3           the listed values
parameters: estimator_gain (alpha), control_gain (beta), excitation_gain (C), max_speed (U),
            period (T), terminal_distance (d_eps), excitation_limit (lambda)

example:
  rangedock sweep fig2d --grid estimator_gain=1:600:20 --grid excitation_gain=0:8:20 \\
      --runs-per-cell 50 --start-radius 20 --out sweep-fig2d
writes sweep.json, sweep.csv and success_rate.png, time_ratio.png, final_error.png into the
folder --out (all or none of them; --no-plots skips the PNGs and needs no matplotlib).

""" + exit_codes()


def register(subparsers: Any) -> None:
    p = command(
        subparsers, "sweep", __doc__,
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", metavar="SCENARIO", help="a shipped scenario name (e.g. fig2d) or a TOML file")
    p.add_argument("--grid", action="append", required=True, metavar="SPEC",
                   help="NAME=START:STOP:COUNT or NAME=V1,V2,...; repeat for each parameter")
    p.add_argument("--runs-per-cell", type=int, default=10, metavar="R", help="worlds per cell (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of starts and sensor noise (default 0)")
    p.add_argument("--start-radius", type=float, default=None, metavar="M",
                   help="draw starts uniformly within M metres of the landmark (default: the scenario's start)")
    p.add_argument("--executor", default=None, metavar="processes|local|tcp://HOST:PORT",
                   help="run on a process pool, a Dask LocalCluster ('local') or an existing Dask scheduler "
                   "(default: in this process)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of --executor processes|local (default: one per core)")
    p.add_argument("--kernel", choices=("numba", "numpy"), default="numba",
                   help="the batch engine's kernel (default numba; numpy needs no compiler, and is slower)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="worlds per engine call (default 2000; does not change the numbers)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder, created if missing (its parent must exist); default ./sweep-out, or "
                   "./sweep-out-2, -3, ... when an earlier run is there (never overwritten)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG maps (no matplotlib needed)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis.sweep import DEFAULT_CHUNK_SIZE, parse_grid, sweep

    check_executor_options(args.executor, args.workers)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise CLIError(f"--chunk-size must be >= 1 world, got {args.chunk_size}")
    if not args.no_plots:
        require_plotting("pass --no-plots to write sweep.json and sweep.csv only")
    grid = parse_grid(args.grid)
    scenario = load_with_note(args.scenario)
    n_cells = math.prod(v.size for v in grid.values())
    total = n_cells * max(args.runs_per_cell, 0)
    bar = Progress(total, "runs", enabled=args.progress)
    chunk_size = args.chunk_size
    if chunk_size is None and bar.enabled:
        # the bar moves once per chunk: with it shown, about 20 chunks, none below 250 worlds
        # (smaller engine calls cost more than they show); the numbers do not depend on it
        chunk_size = min(DEFAULT_CHUNK_SIZE, max(_MIN_CHUNK, math.ceil(total / 20)))
    out_dir = default_output(args.out if args.out is not None else "sweep-out", args.out is not None)
    names = ["sweep.json", "sweep.csv"] + ([] if args.no_plots else [f"{m}.png" for m in _MAPS])
    with Outputs() as out:
        if Path(args.scenario).exists():
            out.input("SCENARIO", args.scenario)
        out.folder(out_dir, "--out")  # an unwritable folder fails before the sweep
        for name in names:
            out.file(out_dir / name, "--out")
        with bar:
            result = sweep(
                scenario, grid, runs_per_cell=args.runs_per_cell, seed=args.seed, start_radius=args.start_radius,
                executor=args.executor, workers=args.workers, chunk_size=chunk_size, progress=bar.update,
                kernel=args.kernel,
            )
        written = [out.write(out_dir / "sweep.json", result.to_json), out.write(out_dir / "sweep.csv", result.to_csv)]
        if not args.no_plots:
            from ..plotting.sweep import plot_sweep

            for metric in _MAPS:
                written.append(out.write(out_dir / f"{metric}.png",
                                         lambda tmp, m=metric: save_figure(plot_sweep(result, m), tmp, 120)))
    s = result.summary()
    print(
        f"sweep {result.scenario}: {s['cells']} cells x {result.runs_per_cell} runs = {s['worlds']} worlds "
        f"in {result.meta['wall_time_s']:.1f} s ({result.meta['executor']}, {result.meta['kernel']} kernel)"
    )
    print(
        f"(9)-(10) hold in {s['cells_in_region']} of {s['cells']} cells; mean success rate "
        f"{_fmt(s['success_inside'])} inside, {_fmt(s['success_outside'])} outside"
    )
    best = s["best"]
    where = ", ".join(f"{p} = {best[p]:.4g}" for p in result.parameters)
    print(
        f"best cell: {where}: success {best['success_rate']:.2f}, median time ratio {_fmt(best['time_ratio'])}, "
        f"median final error {best['final_error']:.3g} m"
    )
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _fmt(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.2f}"
