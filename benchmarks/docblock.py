"""Rewrite the generated block of a docs page: the text between two marker lines, which the
benchmark scripts' ``--update-doc`` options fill from their results."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any


def replace_block(path: Path, start: str, end: str, block: str) -> None:
    """Put ``block`` between the markers ``start`` and ``end`` of ``path`` (both must be there)."""
    text = path.read_text("utf-8")
    if start not in text or end not in text:
        raise SystemExit(f"{path}: no block between the markers {start!r} and {end!r} to replace")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    path.write_text(head + start + "\n" + block + "\n" + end + tail, "utf-8")


def fmt(x: object, digits: int = 2) -> str:
    """A number for a docs table: ``digits`` decimals, "n/a" for None, nan or inf."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def saved(path: Path | str) -> dict[str, Any]:
    """A benchmark's saved report (``--from-json``): the JSON object at ``path``, or one line saying
    why it cannot be read (missing, unreadable, not JSON, not an object)."""
    try:
        report = json.loads(Path(path).read_text("utf-8"))
    except (OSError, ValueError) as exc:
        raise SystemExit(f"--from-json: cannot read {path}: {exc}") from None
    if not isinstance(report, dict):
        raise SystemExit(f"--from-json: {path} holds no saved report (a JSON object)")
    return report


def results(args: Any, inside_flag: str, run: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """The flight benchmarks' ``--from-json`` or a run: read ``args.out``, or run ``run()`` inside a
    private network namespace (re-executing the script there) and save it to ``args.out``."""
    from netns import inside, rerun_inside

    if args.from_json:
        return saved(args.out)
    if not inside(inside_flag):
        rerun_inside(inside_flag)
    data = run()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    return data


def add_result_arguments(ap: Any, default_out: Path) -> None:
    """``--out``, ``--update-doc`` and ``--from-json`` of the flight benchmarks."""
    ap.add_argument("--out", type=Path, default=default_out)
    ap.add_argument("--update-doc", action="store_true", help="write the docs block from the results")
    ap.add_argument("--from-json", action="store_true", help="do not fly: read --out and write the docs")
