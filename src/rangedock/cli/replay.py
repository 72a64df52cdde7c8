"""``rangedock replay``: replay a recorded range log through an estimator (open loop).

Feed every range of one anchor of LOG, with the odometry between consecutive ranges, through the
navigator's estimator (open loop: the logged trajectory, not our controller), and report the
landmark-position error |p_k - qhat_k - p*| where the log has ground truth. LOG may be a
rangedock log, a CSV written by 'rangedock simulate' (Trajectory.to_csv), or a <name>_ranges.csv
of ../shared/data/uwb, or a ROS bag: a ROS 1 .bag, a ROS 2 bag folder or a ROS 2 .db3 / .mcap
file, read from --range-topic and --odom-topic (or the rangedock ros2 node's --input-topic;
needs the ros extra; see docs/log-format.md), or a PX4 flight log FLIGHT.ulg (the px4 extra;
docs/px4.md). The parameters default to ones fitted to the log (rangedock.replay.replay_params);
--scenario takes them from a scenario instead, and the gain options override single values.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

from ..errors import ParameterWarning
from ..io.readers import DEFAULT_ODOM_TOPIC, DEFAULT_RANGE_TOPIC
from ._common import (
    CLIError,
    Outputs,
    add_gain_arguments,
    command,
    exit_codes,
    gain_overrides,
    load_with_note,
    plot_target,
    save_figure,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(
        subparsers, "replay", __doc__,
        epilog="--csv FILE writes the time series, one row per range: t_s, range_m, accepted, qhat_x_m, ..., "
        "position_x_m, ..., landmark_estimate_x_m, ..., true_landmark_x_m, ... (with ground truth), error_m "
        "(docs/replay.md). " + exit_codes())
    p.add_argument("log", metavar="LOG", help="CSV log file, a ROS bag (.bag, .db3, .mcap or a rosbag2 "
                   "folder) or a PX4 ULog (.ulg)")
    p.add_argument("--anchor", type=_anchor, default=None, help="anchor id to treat as the landmark (needed when "
                   "the log holds several); for a bag, the ranges' frame_id or its number (2 picks anchor_2)")
    p.add_argument("--tag", type=int, default=None, help="tag id (needed when the log holds several)")
    p.add_argument("--estimator", default="paper", metavar="NAME",
                   help="estimator name: paper (the faithful (6), default), recommended, rls, mig, ekf where "
                   "installed, or batch-fit (the offline robust least-squares yardstick)")
    p.add_argument("--odometry-noise", type=float, default=0.0, metavar="SIGMA",
                   help="std of N(0, SIGMA^2) noise added per axis to each displacement [m] (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the odometry noise (default 0)")
    p.add_argument("--scenario", default=None, metavar="NAME|FILE",
                   help="take the DockingParams (gains, period, speed limit, excitation) from this scenario; "
                   "its terminal distance is set to 0, so the replay never stops estimating")
    ulog = p.add_argument_group("PX4 ULog (.ulg) options (docs/px4.md)")
    ulog.add_argument("--range-instance", type=int, default=None, metavar="N",
                      help="the distance_sensor instance that carries the UWB range (default: the only one that "
                      "is not a downward rangefinder)")
    ulog.add_argument("--range-device-id", type=int, default=None, metavar="ID",
                      help="choose the UWB distance_sensor by its device_id")
    ulog.add_argument("--range-orientation", type=int, default=None, metavar="O",
                      help="choose the UWB distance_sensor by its MAV_SENSOR_ORIENTATION")
    ulog.add_argument("--landmark-ned", default=None, metavar="N,E,D",
                      help="the landmark's position in the EKF's local NED frame [m], to score against the "
                      "log's ground truth (PX4 SITL logs one)")
    ulog.add_argument("--planar", action="store_true", default=None,
                      help="Section VI's planar form: the range reduced to the planar distance with the relative "
                      "height to the landmark (needs --landmark-ned), the odometry's x, y")
    ulog.add_argument("--start", type=float, default=None, metavar="S", help="first vehicle time to replay [s]")
    ulog.add_argument("--end", type=float, default=None, metavar="S", help="last vehicle time to replay [s]")
    add_gain_arguments(p.add_argument_group("parameter overrides (as in 'rangedock check')"), required=False)
    bag = p.add_argument_group("ROS bags (docs/log-format.md, 'ROS bags')")
    bag.add_argument("--range-topic", default=None, metavar="TOPIC",
                     help="the ranges: sensor_msgs/msg/Range, std_msgs/msg/Float32 or Float64 "
                     f"(default {DEFAULT_RANGE_TOPIC})")
    bag.add_argument("--odom-topic", default=None, metavar="TOPIC",
                     help="the odometry positions: nav_msgs/msg/Odometry, geometry_msgs/msg/PoseStamped, "
                     f"PoseWithCovarianceStamped or PointStamped (default {DEFAULT_ODOM_TOPIC})")
    bag.add_argument("--truth-topic", default=None, metavar="TOPIC",
                     help="the true vehicle position (same types), for scoring")
    bag.add_argument("--landmark", default=None, metavar="X,Y[,Z]", type=_point,
                     help="the true landmark position [m] in the truth's frame, for scoring")
    bag.add_argument("--landmark-topic", default=None, metavar="TOPIC",
                     help="the true landmark as a topic (TOPIC/<frame_id> per anchor, as rangedock writes it)")
    bag.add_argument("--stamp", choices=("header", "bag"), default="header",
                     help="a message's time: its header stamp (default) or when the bag recorded it")
    bag.add_argument("--input-topic", default=None, metavar="TOPIC",
                     help="the rangedock ros2 node's input (std_msgs/msg/Float64MultiArray [t_s, distance_m, dx_m, "
                     "dy_m(, dz_m)]) instead of --range-topic and --odom-topic")
    bag.add_argument("--dimension", type=int, choices=(2, 3), default=None,
                     help="the odometry's dimension (default: 2 when every odometry z is 0, else 3)")
    join = p.add_argument_group("ranges without odometry (a UWB module's capture: docs/uwb.md)")
    join.add_argument("--odometry-from", default=None, metavar="LOG",
                      help="LOG is a ranges CSV (t_s, range_m[, anchor_id, tag_id], as 'rangedock uwb decode --csv' "
                      "writes); take the odometry (and any truth) from this log, bag or ULog, interpolated at "
                      "each range")
    join.add_argument("--time-offset", type=float, default=0.0, metavar="S",
                      help="with --odometry-from: the odometry log's time at the ranges' t = 0 [s] (default 0)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the summary as JSON here")
    p.add_argument("--csv", type=Path, default=None, metavar="FILE", help="write the time series as CSV here")
    p.add_argument("--plot", default=None, metavar="FILE|DIR",
                   help="save the error and landmark plots: FILE (suffix picks the format, none adds .png) or "
                   "DIR/<log name>_replay.png for an existing folder")
    p.set_defaults(func=run)


def _anchor(text: str) -> int | str:
    """--anchor: an integer id, or (for a bag) a frame_id."""
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        if not text:
            raise argparse.ArgumentTypeError("an anchor id or frame_id, not empty") from None
        return text


def _point(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"X,Y[,Z] in metres, got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"X,Y[,Z]: 2 or 3 finite numbers in metres, got {text!r}")
    return values


#: The options of one kind of log: their attribute on the command line -> the reader's keyword
#: (rangedock.io.read_range_log), with what the messages call the kind.
_KIND_OPTIONS: dict[str, tuple[str, dict[str, str]]] = {
    "ulog": ("a PX4 ULog (.ulg)", {"range_instance": "range_instance", "range_device_id": "range_device_id",
                                   "range_orientation": "range_orientation", "landmark_ned": "landmark",
                                   "planar": "planar", "start": "start_s", "end": "end_s"}),
    "bag": ("a ROS bag", {n: n for n in ("range_topic", "odom_topic", "truth_topic", "landmark", "landmark_topic",
                                         "input_topic", "dimension", "stamp")}),
}


def _given(args: argparse.Namespace, names: Any) -> list[str]:
    """The options among ``names`` given on the command line (``--stamp`` when not its default)."""
    return [n for n in names if getattr(args, n, None) is not None and not (n == "stamp" and args.stamp == "header")]


def _read_input(args: argparse.Namespace) -> tuple[Any, list[str], dict[str, Any]]:
    """LOG as a RangeLog (rangedock.io.read_range_log, which picks the reader; with --odometry-from,
    LOG's ranges joined with that log's odometry), the lines to print about the reading, and what to
    add to the JSON. The options of another kind of log than the one read are refused, by name."""
    from ..io.readers import KINDS, log_kind, read_range_log
    from .progress import Progress

    joined = args.odometry_from is not None
    if not joined and args.time_offset != 0.0:
        raise CLIError("--time-offset goes with --odometry-from (it puts the ranges on the odometry's clock)")
    if not math.isfinite(args.time_offset):
        raise CLIError(f"--time-offset must be a finite number of seconds, got {args.time_offset}")
    source = args.odometry_from if joined else args.log
    kind = log_kind(source)
    for other, (what, names) in _KIND_OPTIONS.items():
        given = [f"--{n.replace('_', '-')}" for n in _given(args, names)]
        if other != kind and given:
            raise CLIError(f"{', '.join(given)}: options for {what}, but {source} is {KINDS[kind]}")
    if kind == "bag":
        if args.input_topic is not None and (args.range_topic is not None or args.odom_topic is not None):
            raise CLIError("--input-topic replaces --range-topic and --odom-topic: give one or the other")
        if args.tag is not None and not joined:
            raise CLIError("--tag: a bag holds the ranges of one tag; drop --tag")
    if kind == "ulog" and not joined and (args.anchor is not None or args.tag is not None):
        raise CLIError("--anchor/--tag: a PX4 ULog holds one range sensor, chosen with --range-instance, "
                       "--range-device-id or --range-orientation")
    keywords = _KIND_OPTIONS[kind][1] if kind in _KIND_OPTIONS else {}
    options = {keywords[n]: getattr(args, n) for n in _given(args, keywords)}
    if "landmark" in options and kind == "ulog":
        options["landmark"] = _landmark(options["landmark"])
    log = read_range_log(args.log, odometry_from=args.odometry_from, time_offset=args.time_offset,
                         progress=Progress, anchor=args.anchor, tag=args.tag, **options)
    lines: list[str] = []
    extra: dict[str, Any] = {}
    if log.report is not None:  # a bag's: what was done with each topic
        lines, extra = log.report.describe(), {log.report.name: log.report.to_dict()}
    if joined:
        dropped = log.meta["dropped_outside"]
        lines.append(f"ranges {args.log} joined with the odometry of {args.odometry_from} (time offset "
                     f"{args.time_offset:g} s): {log.n_rows} ranges, {dropped} outside its time span")
        extra["joined"] = {"odometry_from": str(args.odometry_from), "time_offset_s": args.time_offset,
                           "dropped_outside": dropped}
    return log, lines, extra


def _fmt(value: float | None, unit: str = " m") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.3f}{unit}"


def _params(args: argparse.Namespace, log: Any) -> Any:
    """The DockingParams of the replay: None (the library's default) unless --scenario or a gain is given."""
    from ..replay import BATCH_FIT_NAME, prepare_replay, replay_params

    overrides = gain_overrides(args)
    if args.scenario is None and not overrides:
        return None
    if args.estimator == BATCH_FIT_NAME:
        return None  # the batch fit has no gains
    if args.scenario is not None:
        base = dataclasses.replace(load_with_note(args.scenario).params, terminal_distance=0.0)
    else:
        base = replay_params(prepare_replay(log))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        params = dataclasses.replace(base, **overrides)
    for w in caught:
        if issubclass(w.category, ParameterWarning):
            print(f"note: the replay's parameters are {w.message}", file=sys.stderr)
    return params


def _landmark(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CLIError(f"--landmark-ned takes three numbers N,E,D in metres, got {text!r}")
    return values  # type: ignore[return-value]


def run(args: argparse.Namespace) -> int:
    plot = plot_target(args.plot, f"{Path(args.log).stem}_replay") if args.plot is not None else None
    with Outputs() as out:
        # every output is checked against LOG, --scenario and each other before the log is read
        out.input("LOG", args.log)
        if args.odometry_from is not None:
            out.input("--odometry-from", args.odometry_from)
        if args.scenario is not None and Path(args.scenario).exists():
            out.input("--scenario", args.scenario)
        for path, label in ((args.json, "--json"), (args.csv, "--csv"), (plot, "--plot")):
            if path is not None:
                out.file(path, label)
        summary, result, read_lines = _replay(args, out, plot)
    _report(args, result, read_lines, plot)
    return 0


def _replay(args: argparse.Namespace, out: Outputs, plot: Path | None) -> tuple[dict[str, Any], Any, list[str]]:
    from ..replay import replay

    log, read_lines, read_json = _read_input(args)  # its anchor and tag chosen by the reader
    result = replay(
        log,
        estimator=args.estimator,
        params=_params(args, log),
        odometry_noise=args.odometry_noise,
        seed=args.seed,
    )
    summary = {**result.to_dict(), **read_json}
    if args.json is not None:
        out.write(args.json, lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n", "utf-8"))
    if args.csv is not None:
        out.write(args.csv, result.to_csv)
    if plot is not None:
        from ..plotting.replay import plot_replay

        out.write(plot, lambda tmp: save_figure(plot_replay(result), tmp, 120))
    return summary, result, read_lines


def _report(args: argparse.Namespace, result: Any, read_lines: list[str], plot: Path | None) -> None:
    s = result.summary()
    for line in read_lines:
        print(line)
    which = f", anchor {s.anchor}" if s.anchor is not None else ""
    print(f"replay of {args.log}{which}: estimator {s.estimator}, {s.n_ranges} ranges over {s.duration_s:.1f} s")
    print(f"  median error, second half : {_fmt(s.median_error_second_half_m)}")
    print(f"  final error               : {_fmt(s.final_error_m)}")
    print(f"  rejections                : {s.rejections}")
    print(f"  diverged                  : {'yes' if s.diverged else 'no'}")
    if "bias_m" in result.info:
        print(f"  fitted range bias         : {_fmt(result.info['bias_m'])}")
    if args.json is not None:
        print(f"  summary written to {args.json}")
    if args.csv is not None:
        print(f"  time series written to {args.csv}")
    if plot is not None:
        print(f"  plot written to {plot}")
