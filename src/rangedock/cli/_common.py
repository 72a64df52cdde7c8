"""Helpers shared by the sub-commands: loading a scenario with its warning turned into a note,
and printing metrics as an aligned table. Printing only; no mathematics."""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from ..errors import ParameterWarning
from ..sim.scenario import Scenario, load_scenario
from ..sim.trajectory import Metrics


def load_with_note(name_or_path: str, *, quiet: bool = False) -> Scenario:
    """Load a scenario; a ParameterWarning (outside the proven region) is printed as a note
    on stderr (not at all when ``quiet``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        scenario = load_scenario(name_or_path)
    for w in caught:
        if issubclass(w.category, ParameterWarning):
            if quiet:
                continue
            print(f"note: scenario {scenario.name!r} is {w.message}", file=sys.stderr)
        else:  # pragma: no cover - nothing else warns today
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return scenario


def _value(x: Any, unit: str = "", digits: int = 2) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if math.isnan(x):
            return "not reached"
        return f"{x:.{digits}f}{(' ' + unit) if unit else ''}"
    return str(x)


def metrics_rows(m: Metrics) -> list[tuple[str, str]]:
    """The metrics a person reads first, as (label, value) pairs."""
    return [
        ("docked", _value(m.docked)),
        (f"docking time (d stays < {m.docking_radius:g} m)", _value(m.docking_time, "s", 1)),
        (f"localization time (|q_tilde| stays < {m.localization_threshold:g} m)", _value(m.localization_time, "s", 1)),
        ("initial distance", _value(m.initial_distance, "m")),
        ("final distance", _value(m.final_distance, "m", 3)),
        ("final estimation error", _value(m.final_error, "m", 3)),
        ("path length", _value(m.path_length, "m", 1)),
        ("docking time / speed-limited bound", _value(m.time_ratio, "", 2)),
        ("rejected readings", _value(m.rejections)),
        ("final navigator status", m.status),
    ]


def print_table(rows: Sequence[tuple[str, str]], title: str = "") -> None:
    if title:
        print(title)
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
