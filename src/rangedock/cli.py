"""Command-line interface (placeholder until the CLI lands)."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    print("rangedock: the command-line tool is not written yet", file=sys.stderr)
    return 2
