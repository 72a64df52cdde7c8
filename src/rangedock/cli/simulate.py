"""``rangedock simulate``: run one scenario (a shipped name or a TOML file).

Simulate one scenario and print its metrics. SCENARIO is a shipped name ({scenarios}; see
'rangedock scenarios') or the path of a TOML scenario file (see docs/user-guide.md for its
keys).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..sim.scenario import list_scenarios
from ..sim.simulate import simulate
from ..sim.trajectory import STATUS_CODES
from ._common import (
    CLIError,
    Outputs,
    command,
    exit_codes,
    load_with_note,
    metrics_rows,
    plot_target,
    print_table,
    save_figure,
)

#: The integer codes of the CSV's status column, as the epilog and docs/user-guide.md list them.
STATUS_LEGEND = ", ".join(
    f"{code} {status.name}" for status, code in sorted(STATUS_CODES.items(), key=lambda kv: kv[1])
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(
        sub, "simulate", (__doc__ or "").format(scenarios=", ".join(list_scenarios())),
        epilog="The CSV (--csv FILE) has one row per control period and a header naming each column with "
        "its unit: t_s, measured_distance_m, uav_x_m, ..., q_x_m, qhat_x_m, qtilde_x_m, u_x_mps, "
        f"distance_m, lyapunov, status, accepted. status is the navigator's state after the step as an "
        f"integer code ({STATUS_LEGEND}); accepted is 1 when the step's reading was used, 0 when refused. "
        "'rangedock replay FILE' reads it back. --bag FILE.bag, FILE.mcap or FILE.db3 writes the run as a ROS 1 bag "
        "or a ROS 2 mcap / sqlite3 file (needs the ros extra): /uwb/range (std_msgs/msg/Float64, exact), "
        "/odom (nav_msgs/msg/Odometry, the measured odometry), /mocap/pose (geometry_msgs/msg/PoseStamped, the "
        "true position) and /landmark/truth (geometry_msgs/msg/PointStamped), stamped from 2018-10-01T00:00:00Z "
        "(t = 0; docs/log-format.md). --out DIR writes DIR/trajectory.csv and DIR/trajectory.mcap. "
        + exit_codes())
    p.add_argument("scenario", metavar="SCENARIO", help="shipped scenario name or path to a .toml file")
    p.add_argument("--csv", metavar="FILE", help="write the trajectory to this CSV file (columns with units)")
    p.add_argument("--bag", metavar="FILE", help="write the run as a ROS bag: FILE.bag (ROS 1), FILE.mcap or "
                   "FILE.db3 (ROS 2); needs the ros extra")
    p.add_argument("--out", metavar="DIR", help="output folder (created if missing, its parent must exist): "
                   "DIR/trajectory.csv and DIR/trajectory.mcap (the bag needs the ros extra)")
    p.add_argument("--plot", metavar="FILE|DIR",
                   help="save an overview figure: FILE.png (the suffix picks the format: png, pdf, svg, ...; "
                   "none adds .png) or DIR/SCENARIO.png for an existing folder (needs the plot extra)")
    p.add_argument("--duration", type=float, metavar="S", help="override the simulated time [s] (at least one "
                   "period T)")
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


def _targets(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """(csv, bag) from --csv, --bag and --out, each with one meaning; conflicts refused."""
    csv, bag = args.csv, args.bag
    if csv is not None and is_bag_name(csv):
        raise CLIError(f"--csv {csv}: a bag name; write a ROS bag with --bag {csv}")
    if bag is not None and not is_bag_name(bag):
        raise CLIError(f"--bag {bag}: a bag is FILE.bag (ROS 1), FILE.mcap or FILE.db3 (ROS 2)")
    if args.out is not None:
        if is_bag_name(args.out) or (Path(args.out).suffix.lower() == ".csv" and not Path(args.out).is_dir()):
            flag = "--bag" if is_bag_name(args.out) else "--csv"
            raise CLIError(f"--out {args.out}: --out is a folder (DIR/trajectory.csv and DIR/trajectory.mcap); "
                           f"write that one file with {flag} {args.out}")
        given = [f for f, v in (("--csv", csv), ("--bag", bag)) if v is not None]
        if given:
            raise CLIError(f"--out {args.out} and {' and '.join(given)}: --out writes trajectory.csv and "
                           "trajectory.mcap itself; give --out DIR, or the files by name, not both")
        csv, bag = str(Path(args.out) / "trajectory.csv"), str(Path(args.out) / "trajectory.mcap")
    return csv, bag


def run(args: argparse.Namespace) -> int:
    csv, bag = _targets(args)
    scenario = load_with_note(args.scenario)
    changes: dict[str, Any] = {}
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.seed is not None:
        changes["seed"] = args.seed
    if changes:
        scenario = scenario.replace(**changes)
    if bag is not None:
        from ..io.bags import _rosbags

        _rosbags()  # without the ros extra: its one-line ImportError now, before the run
    # every output is checked, and written all or nothing, before anything is printed
    plot = plot_target(args.plot, scenario.name) if args.plot else None
    with Outputs() as out:
        if Path(args.scenario).suffix.lower() == ".toml" or Path(args.scenario).exists():
            out.input("SCENARIO", args.scenario)
        if args.out is not None:
            out.folder(args.out, "--out")
        for path, label in ((csv, "--csv"), (bag, "--bag"), (plot, "--plot")):
            if path is not None:
                out.file(path, "--out" if args.out is not None and label != "--plot" else label)
        try:
            traj = simulate(scenario)
        except MemoryError as exc:
            raise MemoryError(f"{exc} (--duration {scenario.duration:g} s is too long to hold in memory)") from None
        if csv is not None:
            out.write(csv, traj.to_csv)
        if bag is not None:
            out.write(bag, lambda tmp: _write_bag(traj, tmp))
        if plot is not None:
            from ..plotting import plot_overview

            out.write(plot, lambda tmp: save_figure(plot_overview(traj), tmp, dpi=90))
    title = f"{scenario.name}" + (f" ({scenario.reference})" if scenario.reference else "")
    title += f": {traj.n_steps} steps of T = {scenario.params.period:g} s"
    print_table(metrics_rows(traj.metrics()), title)
    if csv is not None:
        print(f"trajectory written to {csv}")
    if bag is not None:
        print(f"bag written to {bag}")
    if plot is not None:
        print(f"figure written to {plot}")
    return 0
