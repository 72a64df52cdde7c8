"""``rangedock replay LOG``: run an estimator open loop over a recorded log (docs/replay.md)."""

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
from ._common import (
    CLIError,
    Outputs,
    add_gain_arguments,
    exit_codes,
    gain_overrides,
    load_with_note,
    plot_target,
    save_figure,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "replay",
        help="replay a recorded range log through an estimator (open loop)",
        description=(
            "Feed every range of one anchor of LOG, with the odometry between consecutive ranges, "
            "through the navigator's estimator (open loop: the logged trajectory, not our controller), "
            "and report the landmark-position error |p_k - qhat_k - p*| where the log has ground truth. "
            "LOG may be a rangedock log, a CSV written by 'rangedock simulate' (Trajectory.to_csv), or a "
            "<name>_ranges.csv of ../shared/data/uwb (see docs/log-format.md), or a PX4 flight log FLIGHT.ulg (the "
            "px4 extra; docs/px4.md). The parameters default to "
            "ones fitted to the log (rangedock.replay.replay_params); --scenario takes them from a scenario "
            "instead, and the gain options override single values."
        ),
        epilog="--csv FILE writes the time series, one row per range: t_s, range_m, accepted, qhat_x_m, ..., "
        "position_x_m, ..., landmark_estimate_x_m, ..., true_landmark_x_m, ... (with ground truth), error_m "
        "(docs/replay.md). " + exit_codes(),
    )
    p.add_argument("log", metavar="LOG", help="CSV log file, or a PX4 ULog (.ulg)")
    p.add_argument("--anchor", type=int, default=None, help="anchor id to treat as the landmark (needed when "
                   "the log holds several)")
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
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the summary as JSON here")
    p.add_argument("--csv", type=Path, default=None, metavar="FILE", help="write the time series as CSV here")
    p.add_argument("--plot", default=None, metavar="FILE|DIR",
                   help="save the error and landmark plots: FILE (suffix picks the format, none adds .png) or "
                   "DIR/<log name>_replay.png for an existing folder")
    p.set_defaults(func=run)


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
        base = replay_params(prepare_replay(log, anchor=args.anchor, tag=args.tag))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        params = dataclasses.replace(base, **overrides)
    for w in caught:
        if issubclass(w.category, ParameterWarning):
            print(f"note: the replay's parameters are {w.message}", file=sys.stderr)
    return params


_ULOG_OPTIONS = ("range_instance", "range_device_id", "range_orientation", "landmark_ned", "planar", "start", "end")


def _landmark(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CLIError(f"--landmark-ned takes three numbers N,E,D in metres, got {text!r}")
    return values  # type: ignore[return-value]


def read_flight(args: argparse.Namespace) -> Any:
    """The RangeLog of LOG, by its extension: ``.ulg`` is a PX4 ULog (rangedock.io.ulog), anything else
    a CSV range log (rangedock.io.logs); the ULog options are refused for a CSV log."""
    if Path(args.log).suffix.lower() == ".ulg":
        from ..io.ulog import read_ulog

        return read_ulog(
            args.log,
            range_instance=args.range_instance,
            range_device_id=args.range_device_id,
            range_orientation=args.range_orientation,
            landmark=None if args.landmark_ned is None else _landmark(args.landmark_ned),
            start_s=args.start,
            end_s=args.end,
            planar=bool(args.planar),
        )
    given = [f"--{name.replace('_', '-')}" for name in _ULOG_OPTIONS if getattr(args, name, None) is not None]
    if given:
        raise CLIError(f"{', '.join(given)}: only for a PX4 ULog (.ulg); {args.log} is read as a CSV range log")
    from ..io.logs import read_log

    return read_log(args.log)


def run(args: argparse.Namespace) -> int:
    from ..replay import replay

    plot = plot_target(args.plot, f"{Path(args.log).stem}_replay") if args.plot is not None else None
    log = read_flight(args)
    result = replay(
        log,
        estimator=args.estimator,
        params=_params(args, log),
        odometry_noise=args.odometry_noise,
        seed=args.seed,
        anchor=args.anchor,
        tag=args.tag,
    )
    with Outputs() as out:
        if args.json is not None:
            out.write(args.json, lambda tmp: tmp.write_text(json.dumps(result.to_dict(), indent=2) + "\n", "utf-8"))
        if args.csv is not None:
            out.write(args.csv, result.to_csv)
        if plot is not None:
            from ..plotting.replay import plot_replay

            out.write(plot, lambda tmp: save_figure(plot_replay(result), tmp, 120))
    s = result.summary()
    anchor = f", anchor {s.anchor}" if s.anchor is not None else ""
    print(f"replay of {args.log}{anchor}: estimator {s.estimator}, {s.n_ranges} ranges over {s.duration_s:.1f} s")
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
    return 0
