"""Plots: the only part of rangedock that imports matplotlib (the ``plot`` extra).

Every function takes a result (a Trajectory, a Monte Carlo or sweep result, ...), an optional
``ax`` (or ``fig``), and returns the matplotlib Figure; none calls ``show()``. Modules of this
package are split by the result they draw.
"""

from __future__ import annotations

from .trajectory import (
    STATE_COLORS,
    plot_distance,
    plot_lyapunov,
    plot_offset_error,
    plot_overview,
    plot_path,
    plot_path_3d,
    plot_states,
    plot_states_comparison,
)

__all__: list[str] = [
    "STATE_COLORS",
    "plot_distance",
    "plot_lyapunov",
    "plot_offset_error",
    "plot_overview",
    "plot_path",
    "plot_path_3d",
    "plot_states",
    "plot_states_comparison",
]
