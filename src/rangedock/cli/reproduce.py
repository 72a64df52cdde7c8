"""``rangedock reproduce``: every shipped scenario, its figures, and a verdict per claim."""

from __future__ import annotations

import argparse
import sys

from ..paper.reproduce import REPRODUCE_COMMAND, reproduce, write_reproduction
from .progress import Progress


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "reproduce",
        help="run every shipped scenario and check the paper's claims",
        description="Run every shipped scenario (the paper's Fig. 2a-d, Fig. 3, Section VI and the "
        "journal's 3D, noisy and relative-docking cases), evaluate each claim of Section V against "
        "our numbers, and write DIR/reproduction.md (report), DIR/summary.json (every number), "
        "DIR/metrics.md (table) and DIR/figures/*.png. "
        f"The committed docs/reproduction.md is made by '{REPRODUCE_COMMAND}'.",
        epilog="Exit code 0 when every claim is shown by our runs, 1 when one is not.",
    )
    p.add_argument("--out", metavar="DIR", default="reproduction", help="output folder (default: reproduction)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (no matplotlib needed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rep = reproduce(progress=Progress)
    files = write_reproduction(rep, args.out, figures=not args.no_figures, progress=Progress)
    width = max(len(c.key) for c in rep.claims)
    print("claim" + " " * (width - 5) + "  shown  source")
    for c in rep.claims:
        print(f"{c.key:<{width}}  {'yes' if c.holds else 'NO ':<5}  {c.source}")
    outside = [r.name for r in rep.runs.values() if not r.in_proven_region]
    if outside:
        print(f"outside the proven region of (9)-(10): {', '.join(outside)} (see the report)")
    print(f"{sum(c.holds for c in rep.claims)} of {len(rep.claims)} claims shown")
    print(f"report written to {files.report}")
    print(f"numbers written to {files.summary} and {files.metrics_table}")
    if files.figures:
        print(f"{len(files.figures)} figures written to {files.figures[0].parent}")
    if not rep.all_claims_hold:
        print("some claims are not shown by our runs; see the report", file=sys.stderr)
        return 1
    return 0
