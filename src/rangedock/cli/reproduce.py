"""``rangedock reproduce``: run every shipped scenario and check the paper's claims.

Run every shipped scenario (the paper's Fig. 2a-d, Fig. 3, Section VI and the journal's 3D,
noisy and relative-docking cases), evaluate each claim of Section V against our numbers, and
write DIR/reproduction.md (report), DIR/summary.json (every number), DIR/metrics.md (table) and
DIR/figures/*.png (all or none of them). The committed docs/reproduction.md is made by
'{command}'.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

from .._outputs import reword
from ..paper.reproduce import REPRODUCE_COMMAND, reproduce, write_reproduction
from ._common import Outputs, command, default_output, require_plotting
from .progress import Progress


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(sub, "reproduce", (__doc__ or "").format(command=REPRODUCE_COMMAND),
                failure="when a claim is not shown by our runs")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder, created if missing (its parent must exist); default ./reproduction, or "
                   "./reproduction-2, -3, ... when an earlier run is there (never overwritten)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (no matplotlib needed)")
    p.set_defaults(func=run)


def _command(out: Path, no_figures: bool) -> str:
    """The command as run, for the report's header (the default --out spelled out)."""
    return "rangedock reproduce " + shlex.join(["--out", str(out)] + (["--no-figures"] if no_figures else []))


def run(args: argparse.Namespace) -> int:
    if not args.no_figures:
        require_plotting("pass --no-figures to write the report and numbers only")
    out = default_output(args.out if args.out is not None else "reproduction", args.out is not None)
    with Outputs() as outputs:
        outputs.folder(out, "--out")  # an unwritable location fails before the runs
        for name in ("reproduction.md", "summary.json", "metrics.md"):
            outputs.file(out / name, "--out")
        rep = reproduce(progress=Progress)
        # written into a temporary folder inside DIR, moved into place only once every file is there
        root = Path(tempfile.mkdtemp(dir=out, prefix=".reproduction.", suffix=".tmp"))
        staging = root / out.name
        try:
            try:
                files = write_reproduction(rep, staging, figures=not args.no_figures, progress=Progress,
                                           command=_command(out, args.no_figures))
            except Exception as exc:  # a message names DIR, never the staging folder
                new = reword(exc, staging, out)
                if new is exc:
                    raise
                raise new from None
            folders = {out}
            for src in sorted(p for p in staging.rglob("*") if p.is_file()):
                dest = out / src.relative_to(staging)
                if dest.parent not in folders:
                    outputs.folder(dest.parent, "--out")
                    folders.add(dest.parent)
                outputs.place(src, dest, "--out")
        finally:
            shutil.rmtree(root, ignore_errors=True)
    report, summary, table = (out / p.relative_to(staging) for p in (files.report, files.summary,
                                                                        files.metrics_table))
    figures = [out / p.relative_to(staging) for p in files.figures]
    width = max(len(c.key) for c in rep.claims)
    print("claim" + " " * (width - 5) + "  shown  source")
    for c in rep.claims:
        print(f"{c.key:<{width}}  {'yes' if c.holds else 'NO ':<5}  {c.source}")
    outside = [r.name for r in rep.runs.values() if not r.in_proven_region]
    if outside:
        print(f"outside the proven region of (9)-(10): {', '.join(outside)} (see the report)")
    print(f"{sum(c.holds for c in rep.claims)} of {len(rep.claims)} claims shown")
    print(f"report written to {report}")
    print(f"numbers written to {summary} and {table}")
    if figures:
        print(f"{len(figures)} figures written to {figures[0].parent}")
    if not rep.all_claims_hold:
        print("some claims are not shown by our runs; see the report", file=sys.stderr)
        return 1
    return 0
