"""``rangedock simulate SCENARIO``: run one scenario, print its metrics, save CSV and/or a plot."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sim.scenario import list_scenarios
from ..sim.simulate import simulate
from ..sim.trajectory import STATUS_CODES
from ._common import Outputs, exit_codes, load_with_note, metrics_rows, plot_target, print_table, save_figure

#: The integer codes of the CSV's status column, as the epilog and docs/user-guide.md list them.
STATUS_LEGEND = ", ".join(
    f"{code} {status.name}" for status, code in sorted(STATUS_CODES.items(), key=lambda kv: kv[1])
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate",
        help="run one scenario (a shipped name or a TOML file)",
        description="Simulate one scenario and print its metrics. SCENARIO is a shipped name "
        f"({', '.join(list_scenarios())}; see 'rangedock scenarios') or the path of a TOML scenario "
        "file (see docs/user-guide.md for its keys).",
        epilog="The CSV (--csv FILE) has one row per control period and a header naming each column with "
        "its unit: t_s, measured_distance_m, uav_x_m, ..., q_x_m, qhat_x_m, qtilde_x_m, u_x_mps, "
        f"distance_m, lyapunov, status, accepted. status is the navigator's state after the step as an "
        f"integer code ({STATUS_LEGEND}); accepted is 1 when the step's reading was used, 0 when refused. "
        "'rangedock replay FILE' reads it back. " + exit_codes(),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="shipped scenario name or path to a .toml file")
    p.add_argument("--csv", "--out", dest="csv", metavar="FILE",
                   help="write the trajectory to this CSV file (columns with units). --out is its older "
                   "name: every other command's --out is a folder")
    p.add_argument("--plot", metavar="FILE|DIR",
                   help="save an overview figure: FILE.png (the suffix picks the format: png, pdf, svg, ...; "
                   "none adds .png) or DIR/SCENARIO.png for an existing folder (needs the plot extra)")
    p.add_argument("--duration", type=float, metavar="S", help="override the simulated time [s]")
    p.add_argument("--seed", type=int, help="override the noise seed")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_with_note(args.scenario)
    changes = {}
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.seed is not None:
        changes["seed"] = args.seed
    if changes:
        scenario = scenario.replace(**changes)
    # every output is checked, and written all or nothing, before anything is printed
    plot = plot_target(args.plot, scenario.name) if args.plot else None
    with Outputs() as out:
        for path in (args.csv, plot):
            if path is not None:
                out.folder(Path(path).parent)  # fails now if the folder cannot be created
        try:
            traj = simulate(scenario)
        except MemoryError as exc:
            raise MemoryError(f"{exc} (--duration {scenario.duration:g} s is too long to hold in memory)") from None
        if args.csv:
            out.write(args.csv, traj.to_csv)
        if plot is not None:
            from ..plotting import plot_overview

            out.write(plot, lambda tmp: save_figure(plot_overview(traj), tmp, dpi=90))
    title = f"{scenario.name}" + (f" ({scenario.reference})" if scenario.reference else "")
    title += f": {traj.n_steps} steps of T = {scenario.params.period:g} s"
    print_table(metrics_rows(traj.metrics()), title)
    if args.csv:
        print(f"trajectory written to {args.csv}")
    if plot is not None:
        print(f"figure written to {plot}")
    return 0
