"""Heat maps of a parameter sweep, with the cells where conditions (9)-(10) hold marked on them."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..analysis.sweep import METRICS, SweepResult
from ..errors import ParameterError
from ._mpl import pyplot

__all__ = ["plot_sweep", "parameter_label", "METRIC_LABELS"]

#: Axis labels with the paper's symbols and units.
PARAMETER_LABELS: dict[str, str] = {
    "estimator_gain": r"estimator gain $\alpha$ ($\Gamma = \alpha I$) [1/m$^2$]",
    "control_gain": r"control gain $\beta$ [1/s]",
    "excitation_gain": r"excitation gain $C$ [1/s]",
    "max_speed": r"speed limit $U$ [m/s]",
    "period": r"period $T$ [s]",
    "terminal_distance": r"terminal distance $d_\epsilon$ [m]",
    "excitation_limit": r"excitation limit $\lambda$ [m]",
}
_SYMBOLS = {
    "estimator_gain": r"\alpha", "control_gain": r"\beta", "excitation_gain": "C", "max_speed": "U",
    "period": "T", "terminal_distance": r"d_\epsilon", "excitation_limit": r"\lambda",
}

#: Colour-bar labels of the metrics.
METRIC_LABELS: dict[str, str] = {
    "success_rate": "success rate (fraction of runs docked)",
    "time_ratio": r"median docking-time ratio $t_{dock} / ((d_0 - r)/U)$",
    "docking_time": r"median docking time $t_{dock}$ [s]",
    "final_error": r"median final error $\|\tilde q\|$ [m]",
    "final_distance": r"median final distance $d$ [m]",
}
_CMAPS = {
    "success_rate": "viridis",
    "time_ratio": "magma_r",
    "docking_time": "magma_r",
    "final_error": "cividis_r",
    "final_distance": "cividis_r",
}
_LOG_METRICS = ("final_error", "final_distance")
#: Values above this are drawn in the "over" colour of the log maps (diverged runs reach 1e19 m).
_LOG_CEILING = 1e3


def parameter_label(name: str) -> str:
    """Axis label of a sweep parameter (paper symbol and unit)."""
    return PARAMETER_LABELS.get(name, name)


def plot_sweep(
    result: SweepResult,
    metric: str = "success_rate",
    *,
    fig: Any = None,
    ax: Any = None,
    show_region: bool = True,
) -> Any:
    """Heat map of one per-cell metric over the first two swept parameters.

    The first parameter runs along x, the second along y; each combination of the others
    (a third, a fourth...) gets its own panel, with one shared colour bar. A one-parameter sweep
    is drawn as a line. Each cell where conditions (9) alpha (TU)^2 < 2 and
    (10) 0 < C < beta < 1/T all hold (Theorem IV.1) is outlined (white in black): the cells of
    ``result.holds_conditions``, the array :meth:`SweepResult.summary` counts, so the figure
    and "(9)-(10) hold in N of M cells" agree by construction (a cell is judged at its centre,
    the parameters its worlds flew). The exact boundaries alpha = 2/(TU)^2, C = beta and
    beta = 1/T are drawn as labelled dashed lines where they cross the axes, for reference; in
    a line plot the cells outside are hatched.

    Parameters
    ----------
    result : SweepResult
    metric : str
        One of ``success_rate``, ``time_ratio``, ``docking_time``, ``final_error``,
        ``final_distance``.
    fig : matplotlib Figure, optional
        Draw into this figure (cleared first); default a new one.
    ax : matplotlib Axes, optional
        Draw into this axes (only without facets).
    show_region : bool
        Mark the cells where (9)-(10) hold (default True).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if metric not in METRICS:
        raise ParameterError(f"unknown sweep metric {metric!r}; expected one of {', '.join(METRICS)}")
    plt = pyplot()
    values = np.asarray(getattr(result, metric), dtype=float)
    if len(result.parameters) == 1:
        return _plot_line(plt, result, metric, values, fig, ax, show_region)

    facet_names = result.parameters[2:]
    facet_index = list(itertools.product(*(range(v.size) for v in result.values[2:])))
    n_panels = len(facet_index)
    if ax is not None and n_panels > 1:
        raise ParameterError(f"a sweep with {n_panels} facets needs a figure, not one ax; pass fig= or neither")
    ncols = min(n_panels, 3)
    nrows = math.ceil(n_panels / ncols)
    if ax is not None:
        fig = ax.figure
        axes = [ax]
    else:
        if fig is None:
            fig = plt.figure(figsize=(5.2 * ncols + 1.0, 4.2 * nrows), layout="constrained")
        else:
            fig.clear()
        grid = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
        axes = list(grid.ravel())
        for extra in axes[n_panels:]:
            extra.set_visible(False)
        axes = axes[:n_panels]

    cmap, norm, extend = _colour_scale(plt, metric, values)
    x, y = result.values[0], result.values[1]
    xe, ye = _edges(x), _edges(y)
    mesh = None
    for a, idx in zip(axes, facet_index, strict=True):
        where: tuple[Any, ...] = (slice(None), slice(None), *idx)
        table = values[where].T  # rows along y
        mesh = a.pcolormesh(xe, ye, np.ma.masked_invalid(table), cmap=cmap, norm=norm, shading="flat")
        fixed = {n: float(result.values[2 + i][j]) for i, (n, j) in enumerate(zip(facet_names, idx, strict=True))}
        if show_region:
            holds = np.asarray(result.holds_conditions, dtype=bool)[where].T  # rows along y, as table
            _mark_cells(a, xe, ye, holds)
            for kind, value, label in boundary_lines(result, fixed):
                _draw_line(a, kind, value, label, (xe[0], xe[-1]), (ye[0], ye[-1]))
        a.set_xlim(xe[0], xe[-1])
        a.set_ylim(ye[0], ye[-1])
        if fixed:
            a.set_title(", ".join(f"${_SYMBOLS.get(n, n)}$ = {v:g}" for n, v in fixed.items()), fontsize=10)
    for a in axes:
        if a.get_subplotspec() is None or a.get_subplotspec().is_last_row():
            a.set_xlabel(parameter_label(result.parameters[0]))
        if a.get_subplotspec() is None or a.get_subplotspec().is_first_col():
            a.set_ylabel(parameter_label(result.parameters[1]))
    fig.colorbar(mesh, ax=axes, label=METRIC_LABELS[metric], extend=extend)
    title = f"{result.scenario}: {result.runs_per_cell} runs per cell"
    if show_region:
        n_in = int(np.count_nonzero(result.holds_conditions))
        title += f"; outlined: the {n_in} of {result.n_cells} cells where (9)-(10) hold"
    fig.suptitle(title, fontsize=11)
    return fig


def _plot_line(
    plt: Any, result: SweepResult, metric: str, values: NDArray[np.float64], fig: Any, ax: Any, show_region: bool
) -> Any:
    if ax is None:
        if fig is None:
            fig = plt.figure(figsize=(6.4, 4.2), layout="constrained")
        else:
            fig.clear()
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    x = result.values[0]
    ax.plot(x, values, "o-", color="C0")
    ax.set_xlabel(parameter_label(result.parameters[0]))
    ax.set_ylabel(METRIC_LABELS[metric])
    if metric in _LOG_METRICS and np.any(values > 0):
        ax.set_yscale("log")
    title = f"{result.scenario}: {result.runs_per_cell} runs per point"
    if show_region:
        # whole cells (halfway between points) from holds_conditions, as the summary counts them
        holds = np.asarray(result.holds_conditions, dtype=bool).reshape(-1)
        xe = _edges(x)
        xs = np.repeat(xe, 2)[1:-1]  # each cell's two edges
        if not holds.all():
            ax.fill_between(
                xs, 0, 1, where=np.repeat(~holds, 2), transform=ax.get_xaxis_transform(), facecolor="none",
                edgecolor="0.4", hatch="//", linewidth=0.0, label="outside (9)-(10)",
            )
            ax.legend(loc="best", fontsize=9)
        title += f"; (9)-(10) hold at {int(holds.sum())} of {holds.size}"
    ax.set_title(title, fontsize=11)
    return fig


def _colour_scale(plt: Any, metric: str, values: NDArray[np.float64]) -> tuple[Any, Any, str]:
    from matplotlib.colors import LogNorm, Normalize

    # cells with no value (no run docked) light grey; diverged cells above the log ceiling black
    cmap = plt.get_cmap(_CMAPS[metric]).with_extremes(bad="0.85", over="black")
    finite = values[np.isfinite(values)]
    if metric == "success_rate":
        return cmap, Normalize(0.0, 1.0), "neither"
    if metric in _LOG_METRICS:
        positive = finite[finite > 0]
        lo = float(positive.min()) if positive.size else 1e-6
        hi = float(positive.max()) if positive.size else 1.0
        extend = "max" if hi > _LOG_CEILING else "neither"
        hi = min(hi, _LOG_CEILING)
        lo = min(max(lo, 1e-9), hi / 10)
        return cmap, LogNorm(lo, hi), extend
    lo = float(finite.min()) if finite.size else 0.0
    hi = float(finite.max()) if finite.size else 1.0
    if metric == "time_ratio":
        lo = min(lo, 1.0)
    # A few cells that barely dock (time ratios in the hundreds) would wash out the rest: the
    # scale ends at the 95th percentile and the cells above it get the "over" colour.
    extend = "neither"
    if finite.size >= 20:
        top = float(np.percentile(finite, 95))
        if top < hi:
            hi, extend = top, "max"
    return cmap, Normalize(lo, hi if hi > lo else lo + 1.0), extend


def _edges(centres: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cell edges halfway between centres (any spacing); one value gets a cell of +-10 %."""
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        half = 0.1 * abs(c[0]) if c[0] != 0 else 0.5
        return np.array([c[0] - half, c[0] + half])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def region_mask(
    result: SweepResult, xs: NDArray[np.float64], ys: NDArray[np.float64], fixed: dict[str, float] | None = None
) -> NDArray[np.bool_]:
    """Where (9)-(10) hold on the mesh ``xs`` x ``ys`` of the first two swept parameters.

    Returns
    -------
    ndarray of bool, shape (ys.size, xs.size)
    """
    px, py = result.parameters[0], result.parameters[1]
    fixed = fixed or {}
    return np.array(
        [[result.conditions_at(**{px: x, py: y}, **fixed).holds for x in xs] for y in ys], dtype=bool
    )


def _mark_cells(a: Any, xe: NDArray[np.float64], ye: NDArray[np.float64], holds: NDArray[np.bool_]) -> None:
    """Outline each cell where ``holds`` (rows along y) is True; a note when none or all are."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    rows, cols = np.nonzero(holds)
    if rows.size == 0 or rows.size == holds.size:
        text = "(9)-(10) hold everywhere here" if rows.size else "(9)-(10) fail everywhere here"
        a.text(0.02, 0.98, text, transform=a.transAxes, va="top", fontsize=8, color="black",
               bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none"})
    if rows.size == 0:
        return
    # inset by a few percent of a cell so that neighbouring outlines do not merge into one line
    cells = []
    for j, i in zip(rows.tolist(), cols.tolist(), strict=True):
        w, h = xe[i + 1] - xe[i], ye[j + 1] - ye[j]
        cells.append(Rectangle((xe[i] + 0.06 * w, ye[j] + 0.06 * h), 0.88 * w, 0.88 * h))
    # a white line in a black stroke: visible on the light and on the dark end of every colour map
    from matplotlib import patheffects

    a.add_collection(PatchCollection(
        cells, facecolor="none", edgecolor="white", linewidth=0.9, label="(9)-(10) hold", zorder=3,
        path_effects=[patheffects.withStroke(linewidth=2.4, foreground="black")],
    ))


def boundary_lines(result: SweepResult, fixed: dict[str, float] | None = None) -> list[tuple[str, float, str]]:
    """The straight boundary lines of (9)-(10) in the axes of the first two swept parameters.

    Returns
    -------
    list of (kind, value, label)
        kind "x" (a vertical line x = value), "y" (horizontal, y = value) or "diagonal" (y = x);
        label the condition in the paper's symbols. Empty when T or U is an axis (the
        boundaries are then curves; the outline of the region still shows them).
    """
    px, py = result.parameters[0], result.parameters[1]
    if {"period", "max_speed"} & {px, py}:
        return []
    p = {**result.base_params, **(fixed or {})}
    T, U = p["period"], p["max_speed"]
    out: list[tuple[str, float, str]] = []

    def along(name: str, value: float, label: str) -> None:
        if px == name:
            out.append(("x", value, label))
        elif py == name:
            out.append(("y", value, label))

    along("estimator_gain", 2.0 / (T * U) ** 2, r"$\alpha (TU)^2 = 2$")
    if {px, py} == {"control_gain", "excitation_gain"}:
        out.append(("diagonal", 0.0, r"$C = \beta$"))
    else:
        along("excitation_gain", p["control_gain"], r"$C = \beta$")
        along("control_gain", p["excitation_gain"], r"$\beta = C$")
    along("control_gain", 1.0 / T, r"$\beta = 1/T$")
    return out


def _draw_line(a: Any, kind: str, value: float, label: str, xlim: tuple[float, float],
               ylim: tuple[float, float]) -> None:
    style = {"color": "white", "linestyle": (0, (4, 4)), "linewidth": 1.0}
    box = {"facecolor": "white", "alpha": 0.8, "edgecolor": "none", "pad": 1.5}
    if kind == "x" and xlim[0] <= value <= xlim[1]:
        a.axvline(value, **style)
        a.text(value, ylim[1] - 0.03 * (ylim[1] - ylim[0]), " " + label, rotation=90, va="top", ha="right",
               fontsize=8, bbox=box)
    elif kind == "y" and ylim[0] <= value <= ylim[1]:
        a.axhline(value, **style)
        a.text(xlim[1] - 0.02 * (xlim[1] - xlim[0]), value, label, va="bottom", ha="right", fontsize=8, bbox=box)
    elif kind == "diagonal":
        lo, hi = max(xlim[0], ylim[0]), min(xlim[1], ylim[1])
        if lo < hi:
            a.plot([lo, hi], [lo, hi], **style)
            a.text(hi, hi, label, va="top", ha="right", fontsize=8, bbox=box)
