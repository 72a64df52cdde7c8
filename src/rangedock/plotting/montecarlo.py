"""Plots of a Monte Carlo batch: histograms and empirical CDFs of the per-run metrics."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._mpl import pyplot

__all__ = ["histogram", "ecdf", "histograms", "cdfs", "QUANTITIES"]

#: Per-run quantities that can be drawn, with their axis labels.
QUANTITIES: dict[str, str] = {
    "docking_time": "docking time [s]",
    "time_ratio": "docking time / time bound [-]",
    "final_distance": "final distance [m]",
    "rms_error": "RMS estimation error, final window [m]",
}


def _values(result: Any, quantity: str) -> np.ndarray:
    if quantity not in QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r}; expected one of {sorted(QUANTITIES)}")
    v = np.asarray(result.column(quantity), dtype=float)
    return v[np.isfinite(v)]


def _axes(ax: Any) -> Any:
    """``ax``, or the axes of a new 5 x 3.5 in figure."""
    return pyplot().subplots(figsize=(5, 3.5))[1] if ax is None else ax


def histogram(result: Any, quantity: str = "docking_time", *, ax: Any = None, bins: int | str = "auto") -> Any:
    """Histogram of one per-run quantity over the runs where it is finite.

    Parameters
    ----------
    result : MonteCarloResult
    quantity : str
        A key of :data:`QUANTITIES`.
    ax : matplotlib Axes, optional
    bins : int or str
        Passed to ``Axes.hist``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    v = _values(result, quantity)
    ax = _axes(ax)
    if v.size:
        ax.hist(v, bins=bins, color="C0", alpha=0.8)
    ax.set_xlabel(QUANTITIES[quantity])
    ax.set_ylabel("runs")
    ax.set_title(f"{result.scenario}: {v.size} of {len(result)} runs")
    return ax.figure


def ecdf(result: Any, quantity: str = "docking_time", *, ax: Any = None) -> Any:
    """Empirical CDF of one per-run quantity; the curve ends at (finite runs) / (all runs), so
    for the docking time its height is the success rate.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = max(len(result), 1)
    v = np.sort(_values(result, quantity))  # an unknown quantity fails before a figure is made
    ax = _axes(ax)
    if v.size:
        ax.step(np.concatenate([[v[0]], v]), np.arange(v.size + 1) / n, where="post", color="C1")
    ax.set_xlabel(QUANTITIES[quantity])
    ax.set_ylabel("fraction of runs")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    return ax.figure


def _panel(result: Any, draw: Any, quantities: tuple[str, ...], fig: Any) -> Any:
    plt = pyplot()
    if fig is None:
        fig = plt.figure(figsize=(4.2 * len(quantities), 3.5))
    axes = fig.subplots(1, len(quantities), squeeze=False)[0]
    for ax, q in zip(axes, quantities, strict=True):
        draw(result, q, ax=ax)
    fig.tight_layout()
    return fig


def histograms(
    result: Any, quantities: tuple[str, ...] = ("docking_time", "time_ratio", "final_distance"), *, fig: Any = None
) -> Any:
    """One histogram per quantity, side by side; returns the Figure."""
    return _panel(result, histogram, quantities, fig)


def cdfs(
    result: Any, quantities: tuple[str, ...] = ("docking_time", "time_ratio", "final_distance"), *, fig: Any = None
) -> Any:
    """One empirical CDF per quantity, side by side; returns the Figure."""
    return _panel(result, ecdf, quantities, fig)
