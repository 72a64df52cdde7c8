"""``rangedock demo``: simulate the paper's Fig. 2d, print a summary and save a figure.

Simulate the paper's best case (IROS 2018 Fig. 2d: alpha = 10, beta = 5, C = 4, start 40.6 m
from a landmark at an unknown position), print a summary table, and save a PNG of the relative
position, estimate and error per axis, the path and the distance ({file}). Needs matplotlib
(pip install 'rangedock[plot]').
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .._outputs import numbered
from ..sim.simulate import simulate
from ._common import Outputs, command, load_with_note, metrics_rows, print_table, require_plotting, save_figure

DEMO_SCENARIO = "fig2d"
DEMO_FILE = "rangedock-demo-fig2d.png"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(sub, "demo", (__doc__ or "").format(file=DEMO_FILE))
    p.add_argument("--out", metavar="DIR", default=None,
                   help="folder for the PNG (created if missing, its parent must exist; an earlier PNG there is "
                   f"replaced). Default: the working folder, where an earlier {DEMO_FILE} is kept and the new "
                   "one numbered (rangedock-demo-fig2d-2.png, ...)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    require_plotting()
    from ..plotting import plot_overview

    scenario = load_with_note(DEMO_SCENARIO)
    with Outputs() as out:
        if args.out is None:
            path = numbered(Path(DEMO_FILE))  # a default never overwrites an earlier run
        else:
            out.folder(args.out, "--out")  # an unwritable folder fails before the run
            path = Path(args.out) / DEMO_FILE
        out.file(path, "--out")
        traj = simulate(scenario)
        out.write(path, lambda tmp: save_figure(plot_overview(traj), tmp, dpi=90))
    print_table(metrics_rows(traj.metrics()), f"{scenario.name} ({scenario.reference}): {scenario.description}")
    print(f"figure written to {path.resolve()}")
    return 0
