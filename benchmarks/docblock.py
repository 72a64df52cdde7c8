"""Rewrite the generated block of a docs page: the text between two marker lines, which the
benchmark scripts' ``--update-doc`` options fill from their results."""

from __future__ import annotations

from pathlib import Path


def replace_block(path: Path, start: str, end: str, block: str) -> None:
    """Put ``block`` between the markers ``start`` and ``end`` of ``path`` (both must be there)."""
    text = path.read_text("utf-8")
    if start not in text or end not in text:
        raise SystemExit(f"{path}: no block between the markers {start!r} and {end!r} to replace")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    path.write_text(head + start + "\n" + block + "\n" + end + tail, "utf-8")
