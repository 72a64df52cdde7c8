"""``rangedock replay LOG``: run an estimator open loop over a recorded log (docs/replay.md)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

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
            "<name>_ranges.csv of ../shared/data/uwb (see docs/log-format.md)."
        ),
    )
    p.add_argument("log", metavar="LOG", help="CSV log file")
    p.add_argument("--anchor", type=int, default=None, help="anchor id to treat as the landmark (needed when "
                   "the log holds several)")
    p.add_argument("--tag", type=int, default=None, help="tag id (needed when the log holds several)")
    p.add_argument("--estimator", default="paper", metavar="NAME",
                   help="estimator name: paper (the faithful (6), default), recommended, rls, mig, ekf where "
                   "installed, or batch-fit (the offline robust least-squares yardstick)")
    p.add_argument("--odometry-noise", type=float, default=0.0, metavar="SIGMA",
                   help="std of N(0, SIGMA^2) noise added per axis to each displacement [m] (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the odometry noise (default 0)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the summary as JSON here")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG", help="save the error and landmark plots here")
    p.set_defaults(func=run)


def _fmt(value: float | None, unit: str = " m") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.3f}{unit}"


def run(args: argparse.Namespace) -> int:
    from ..replay import replay

    result = replay(
        args.log,
        estimator=args.estimator,
        odometry_noise=args.odometry_noise,
        seed=args.seed,
        anchor=args.anchor,
        tag=args.tag,
    )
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
        args.json.write_text(json.dumps(result.to_dict(), indent=2) + "\n")
        print(f"  summary written to {args.json}")
    if args.plot is not None:
        from ..plotting.replay import plot_replay

        fig = plot_replay(result)
        fig.savefig(args.plot, dpi=120)
        print(f"  plot written to {args.plot}")
    return 0
