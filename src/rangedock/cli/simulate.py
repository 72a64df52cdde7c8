"""``rangedock simulate SCENARIO``: run one scenario, print its metrics, save CSV and/or a plot."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sim.scenario import list_scenarios
from ..sim.simulate import simulate
from ._common import load_with_note, metrics_rows, print_table


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate",
        help="run one scenario (a shipped name or a TOML file)",
        description="Simulate one scenario and print its metrics. SCENARIO is a shipped name "
        f"({', '.join(list_scenarios())}; see 'rangedock scenarios') or the path of a TOML scenario "
        "file (see docs/user-guide.md for its keys).",
        epilog="The CSV has one row per control period and a header naming each column with its "
        "unit: t_s, measured_distance_m, uav_x_m, ..., q_x_m, qhat_x_m, qtilde_x_m, u_x_mps, "
        "distance_m, lyapunov, status, accepted.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="shipped scenario name or path to a .toml file")
    p.add_argument("--out", metavar="CSV", help="write the trajectory as CSV (columns with units)")
    p.add_argument("--plot", metavar="PNG", help="save an overview figure (needs the plot extra)")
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
    traj = simulate(scenario)
    title = f"{scenario.name}" + (f" ({scenario.reference})" if scenario.reference else "")
    title += f": {traj.n_steps} steps of T = {scenario.params.period:g} s"
    print_table(metrics_rows(traj.metrics()), title)
    if args.out:
        path = traj.to_csv(Path(args.out))
        print(f"trajectory written to {path}")
    if args.plot:
        from ..plotting import plot_overview
        from ..plotting._mpl import pyplot

        fig = plot_overview(traj)
        fig.savefig(args.plot, dpi=90)
        pyplot().close(fig)
        print(f"figure written to {args.plot}")
    return 0
