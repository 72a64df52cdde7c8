"""``rangedock scenarios``: list the shipped scenarios.

List the scenarios shipped with rangedock, with the figure or section of the paper (IROS 2018)
or the journal version (TCST 2020) each reproduces. Run one with 'rangedock simulate NAME'.
"""

from __future__ import annotations

import argparse

from ..sim.scenario import list_scenarios
from ._common import command, load_with_note


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(sub, "scenarios", __doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="also print each scenario's description")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    names = list_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        sc = load_with_note(name, quiet=True)
        flag = "" if sc.params.in_proven_region else "  [outside (9)-(10)]"
        print(f"{name:<{width}}  {sc.reference}{flag}")
        if args.verbose and sc.description:
            print(f"{'':<{width}}  {sc.description}")
    return 0
