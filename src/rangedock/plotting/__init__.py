"""Plots: the only part of rangedock that imports matplotlib (the ``plot`` extra).

Every function takes a result (a Trajectory, a Monte Carlo or sweep result, ...), an optional
``ax`` (or ``fig``), and returns the matplotlib Figure; none calls ``show()``. Modules of this
package are split by the result they draw.
"""

from __future__ import annotations

__all__: list[str] = []
