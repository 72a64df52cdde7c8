"""``rangedock simulate SCENARIO``: run one scenario, print its metrics, save CSV and/or a plot."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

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
        "'rangedock replay FILE' reads it back. --out FILE.bag, FILE.mcap or FILE.db3 writes the run as a ROS 1 bag "
        "or a ROS 2 mcap / sqlite3 file instead (needs the ros extra): /uwb/range (std_msgs/msg/Float64, exact), "
        "/odom (nav_msgs/msg/Odometry, the measured odometry), /mocap/pose (geometry_msgs/msg/PoseStamped, the "
        "true position) and /landmark/truth (geometry_msgs/msg/PointStamped); see docs/log-format.md. "
        + exit_codes(),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="shipped scenario name or path to a .toml file")
    p.add_argument("--csv", "--out", dest="csv", metavar="FILE",
                   help="write the trajectory to this CSV file (columns with units); a FILE ending in .bag, "
                   ".mcap or .db3 is written as a ROS bag (see below). --out is its older name: every other "
                   "command's --out is a folder")
    p.add_argument("--plot", metavar="FILE|DIR",
                   help="save an overview figure: FILE.png (the suffix picks the format: png, pdf, svg, ...; "
                   "none adds .png) or DIR/SCENARIO.png for an existing folder (needs the plot extra)")
    p.add_argument("--duration", type=float, metavar="S", help="override the simulated time [s]")
    p.add_argument("--seed", type=int, help="override the noise seed")
    p.set_defaults(func=run)


def is_bag_name(path: str | Path) -> bool:
    """An output path that names a bag: .bag (ROS 1), .mcap or .db3 (ROS 2)."""
    return Path(path).suffix.lower() in (".bag", ".mcap", ".db3")


def _write_bag(traj: Any, path: Path) -> None:
    """The run as a bag with write_bag's topics; the ranges as Float64, so the bag replays as the CSV does
    (a sensor_msgs/msg/Range holds a float32, which would round the simulated ranges)."""
    from ..io.bags import write_bag
    from ..io.logs import log_from_trajectory

    write_bag(log_from_trajectory(traj), path, range_type="Float64", overwrite=True)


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
        if args.csv and is_bag_name(args.csv):
            out.write(args.csv, lambda tmp: _write_bag(traj, tmp))
        elif args.csv:
            out.write(args.csv, traj.to_csv)
        if plot is not None:
            from ..plotting import plot_overview

            out.write(plot, lambda tmp: save_figure(plot_overview(traj), tmp, dpi=90))
    title = f"{scenario.name}" + (f" ({scenario.reference})" if scenario.reference else "")
    title += f": {traj.n_steps} steps of T = {scenario.params.period:g} s"
    print_table(metrics_rows(traj.metrics()), title)
    if args.csv:
        kind = "bag" if is_bag_name(args.csv) else "trajectory"
        print(f"{kind} written to {args.csv}")
    if plot is not None:
        print(f"figure written to {plot}")
    return 0
