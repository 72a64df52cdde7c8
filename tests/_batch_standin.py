"""Test-only stand-in for ``rangedock.analysis.simulate_batch`` until the compiled engine lands.

It loops over ``rangedock.simulate`` with the engine's signature and its counter-based keying:
world b of a chunk draws its noise from a generator keyed by (seed, world_offset + b), so its
numbers do not depend on how worlds are split into chunks. Slow (a Python loop), used only by
the sweep and back-end tests with tiny scenarios. Not part of the package.
"""

from __future__ import annotations

import dataclasses
import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np

import rangedock as rd


def simulate_batch(
    scenario: rd.Scenario,
    initial_relative_positions: Any = None,
    steps: int | None = None,
    *,
    record: str = "summary",
    decimate: int = 1,
    stop_when_docked: bool = True,
    seed: int | None = None,
    world_offset: int = 0,
    overrides: dict[str, Any] | None = None,
    backend: str = "python",
    threads: int | None = None,
) -> SimpleNamespace:
    overrides = overrides or {}
    lengths = {len(v) for v in overrides.values()}
    if initial_relative_positions is not None:
        lengths.add(len(initial_relative_positions))
    (n,) = lengths or {1}
    p0 = scenario.landmark.position(0, 0.0)
    names = ("docked", "docking_time", "final_distance", "final_error", "time_ratio")
    cols: dict[str, list[Any]] = {k: [] for k in names}
    for b in range(n):
        changes = {k: float(v[b]) for k, v in overrides.items()}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rd.ParameterWarning)
            params = dataclasses.replace(scenario.params, **changes)
        start = scenario.uav_start
        if initial_relative_positions is not None:
            start = p0 + np.asarray(initial_relative_positions[b])
        world = scenario.replace(params=params, uav_start=start)
        if steps is not None:
            world = world.replace(duration=steps * params.period)
        rng = np.random.default_rng([int(seed or 0), int(world_offset + b)])
        m = rd.simulate(world, rng=rng, stop_when_docked=stop_when_docked).metrics()
        for k in cols:
            cols[k].append(getattr(m, k))
    return SimpleNamespace(**{k: np.asarray(v) for k, v in cols.items()})
