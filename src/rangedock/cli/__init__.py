"""The ``rangedock`` command-line tool: argument parsing and printing only, no mathematics.

Each sub-command lives in its own module of this package with a ``register(subparsers)``
function that adds its parser and sets ``func`` (called with the parsed arguments, returning
the exit code). Add a module's name to ``_COMMANDS`` to make it part of the tool.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ..errors import LogError, MeasurementError, ParameterError, ScenarioError

__all__ = ["main", "build_parser"]

#: Sub-command modules, in the order ``--help`` lists them.
_COMMANDS: tuple[str, ...] = ("demo", "simulate", "reproduce", "check", "scenarios", "montecarlo", "sweep", "replay")


def build_parser() -> argparse.ArgumentParser:
    from .._version import __version__

    parser = argparse.ArgumentParser(
        prog="rangedock",
        description="Dock a UAV onto a single landmark from distance and odometry alone "
        "(Nguyen et al., IROS 2018 / TCST 2020).",
    )
    parser.add_argument("--version", action="version", version=f"rangedock {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; returns the exit code (0 success, 1 a failed run, 2 bad usage or input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (ParameterError, ScenarioError, MeasurementError, LogError, OSError) as exc:
        print(f"rangedock {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"rangedock {args.command}: {exc}", file=sys.stderr)
        return 2
