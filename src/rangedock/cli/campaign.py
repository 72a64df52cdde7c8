"""``rangedock campaign``: fly many SITL docking flights under sampled conditions; a report.

Fly flights 0..N-1 of a campaign (a shipped name, `rangedock campaign --list`, or a TOML file):
each a fresh ArduPilot or PX4 SITL in its own private network namespace, under the wind,
landmark, GPS and airframe that flight i draws from (S, i). Each flight's row is appended to
DIR/flights.csv as it ends, its log and JSON kept in DIR/flights/i/; running the same command
again flies only the flights DIR does not hold yet. At the end DIR/summary.json and DIR/report.md
(with ratio_vs_wind.png and failed_tracks.png; --no-plots skips the figures). Exits 1 when a
flight did not dock.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ._common import CLIError, check_executor_options, command, require_plotting, save_figure

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    p = command(subparsers, "campaign", __doc__, failure="when a flight did not dock",
                example="rangedock campaign section6_wind --flights 8 --workers 2 --out wind8")
    p.add_argument("campaign", metavar="CAMPAIGN", nargs="?",
                   help="a shipped campaign (section6_wind, section6_px4) or a TOML file")
    p.add_argument("--list", action="store_true", help="list the shipped campaigns and exit")
    p.add_argument("--flights", type=int, default=None, metavar="N",
                   help="number of flights (default: the campaign file's flights)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the conditions (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="the campaign's folder (required; created if missing, its parent must exist; "
                   "the same folder again resumes)")
    p.add_argument("--executor", default=None, metavar="processes|local|tcp://HOST:PORT",
                   help="where the flights run: a process pool, a Dask LocalCluster, an existing Dask scheduler "
                   "(default: one after the other in this process; with --workers, a process pool)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="flights at once (a process pool unless --executor local; default one per core "
                   "with --executor processes|local); each flight's SITL needs a core of its own")
    p.add_argument("--sitl", default=None, metavar="PATH",
                   help="the SITL build: ArduPilot's folder of arducopter, or PX4's tree (default: "
                   "$RANGEDOCK_ARDUPILOT_SITL / $RANGEDOCK_PX4_SITL, as the launchers find it)")
    p.add_argument("--no-plots", action="store_true", help="write the report without its figures (no matplotlib)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis.campaign import list_campaigns, load_campaign, read_rows, run_campaign
    from ..analysis.campaign_report import write_report
    from .progress import Progress

    if args.list:
        for name in list_campaigns():
            print(f"{name:<16} {load_campaign(name).description}")
        return 0
    if args.campaign is None:
        raise CLIError("give a CAMPAIGN (a shipped name or a TOML file; --list shows the shipped ones)")
    if args.out is None:
        raise CLIError("give --out DIR (the campaign's folder)")
    if args.flights is not None and args.flights < 1:
        raise CLIError(f"--flights must be >= 1, got {args.flights}")
    executor = "processes" if args.workers is not None and args.executor is None else args.executor
    check_executor_options(executor, args.workers)
    plots = not args.no_plots
    if plots:
        require_plotting("pass --no-plots to write the report without figures")
    campaign = load_campaign(args.campaign)
    if args.flights is None:
        if campaign.flights is None:
            raise CLIError(f"give --flights N (campaign {campaign.name!r} names no number of flights)")
        args.flights = campaign.flights
    before = len([i for i in read_rows(args.out / "flights.csv") if i < args.flights]) if args.out.is_dir() else 0
    todo = args.flights - before
    if before:
        print(f"{args.out}: {before} of {args.flights} flights already flown; flying the other {todo}",
              file=sys.stderr)
    start = time.perf_counter()
    with Progress(todo, "flights", enabled=args.progress) as bar:
        def progress(done: int, docked: int) -> None:
            bar.label = f"flights, {docked} docked"
            bar.update(1)

        result = run_campaign(campaign, args.flights, args.seed, args.out, executor=executor,
                              workers=args.workers, sitl=args.sitl, progress=progress, report=not plots)
    figures: list[str] = []
    if plots:
        from ..plotting.campaign import failed_tracks, ratio_against_wind

        for name, fig in (("ratio_vs_wind.png", ratio_against_wind(result.rows)),
                          ("failed_tracks.png", failed_tracks(args.out, result.rows))):
            save_figure(fig, args.out / name, 110)
            figures.append(name)
        write_report(args.out, campaign, result.summary, figures)
    s = result.summary
    lo, hi = s["wilson_95"]
    minutes = (time.perf_counter() - start) / 60.0
    print(f"campaign {campaign.name}: {s['docked']}/{s['flights']} docked (95 % Wilson "
          f"{100 * lo:.0f}-{100 * hi:.0f} %), {len(result.flown_now)} flown now in {minutes:.1f} min; "
          f"stop reasons " + ", ".join(f"{k} {v}" for k, v in s["stop_reasons"].items()))
    print(f"wrote {args.out / 'flights.csv'}, {args.out / 'summary.json'}, {args.out / 'report.md'}"
          + "".join(f", {args.out / f}" for f in figures))
    return 0 if s["docked"] == s["flights"] == args.flights else 1
