"""The paper's reproduction: run every shipped scenario, check each claim of Section V and the
journal's cases, write the report (``rangedock reproduce``). The only layer besides the CLI
that imports :mod:`rangedock.plotting`.
"""

from __future__ import annotations

from .reproduce import (
    REPRODUCE_COMMAND,
    Claim,
    PathShape,
    Reproduction,
    ReproductionFiles,
    ScenarioRun,
    evaluate_claims,
    path_shape,
    relative_docking_bound,
    reproduce,
    run_scenario,
    write_reproduction,
)

__all__ = [
    "REPRODUCE_COMMAND",
    "Claim",
    "PathShape",
    "Reproduction",
    "ReproductionFiles",
    "ScenarioRun",
    "evaluate_claims",
    "path_shape",
    "relative_docking_bound",
    "reproduce",
    "run_scenario",
    "write_reproduction",
]
