"""Plots of one simulated run (a :class:`rangedock.Trajectory`), after the paper's figures.

* :func:`plot_states` - q, q_hat, q_tilde per axis against time (Fig. 2: red, blue, green).
* :func:`plot_path` - the planar path with the landmark (Fig. 3: start red, landmark green).
* :func:`plot_distance` - distance against time with the terminal distance (Fig. 5).
* :func:`plot_lyapunov` - V_k and Delta V_k of (12).
* :func:`plot_path_3d` - the path in space (the journal's 3D cases).
* :func:`plot_overview` - states, path and distance on one page (what ``rangedock demo`` saves).
* :func:`plot_states_comparison` - several runs' states, one row each (Fig. 2's layout).
* :func:`plot_offset_error` - ||q - q_star|| with the journal's bound alpha_bar (relative docking).

Each takes the trajectory and an optional ``ax`` (or ``axes`` / ``fig``) to draw into, and
returns the matplotlib Figure; none calls ``show()``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..sim.trajectory import Trajectory
from ._mpl import pyplot

__all__ = [
    "plot_states",
    "plot_path",
    "plot_distance",
    "plot_lyapunov",
    "plot_path_3d",
    "plot_overview",
    "plot_states_comparison",
    "plot_offset_error",
    "STATE_COLORS",
]

#: Colours of Fig. 2: q red, q_hat blue, q_tilde green.
STATE_COLORS: dict[str, str] = {"q": "red", "q_hat": "blue", "q_tilde": "green"}
_AXES = "xyz"


def _root(ax: Any) -> Any:
    """The top-level Figure of ``ax`` (``ax.figure`` is a SubFigure inside subfigures)."""
    fig = ax.figure
    while getattr(fig, "figure", fig) is not fig:
        fig = fig.figure
    return fig


def _title(traj: Trajectory) -> str:
    return traj.name if traj.name and traj.name != "custom" else ""


def plot_states(traj: Trajectory, axes: Sequence[Any] | None = None, *, fig: Any = None) -> Any:
    """q_k (red), q_hat_k (blue) and q_tilde_k (green) against time, one subplot per axis (Fig. 2).

    Parameters
    ----------
    traj : Trajectory
    axes : sequence of matplotlib Axes, length m, optional
        Where to draw axis i; default a new column of m subplots (in ``fig`` if given).
    fig : matplotlib Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        Axis i holds three lines labelled ``q``, ``q_hat``, ``q_tilde`` with x = ``traj.t`` [s]
        and y = column i of ``relative_position``, ``estimate``, ``error`` [m].
    """
    plt = pyplot()
    m = traj.estimate.shape[1]
    if axes is None:
        if fig is None:
            fig = plt.figure(figsize=(7.0, 1.9 * m + 0.6), layout="constrained")
        axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    axes = list(axes)
    if len(axes) != m:
        raise ValueError(f"plot_states needs {m} axes (one per axis of q), got {len(axes)}")
    for i, ax in enumerate(axes):
        ax.plot(traj.t, traj.relative_position[:, i], color=STATE_COLORS["q"], label="q")
        ax.plot(traj.t, traj.estimate[:, i], color=STATE_COLORS["q_hat"], label="q_hat")
        ax.plot(traj.t, traj.error[:, i], color=STATE_COLORS["q_tilde"], label="q_tilde")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{_AXES[i]} [m]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize="small", ncol=3)
    if _title(traj):
        axes[0].set_title(f"{_title(traj)}: relative position, estimate, error")
    return _root(axes[0])


def plot_path(traj: Trajectory, ax: Any = None) -> Any:
    """The UAV's path in the plane with the landmark, as in Fig. 3.

    The start is a red circle, the landmark's initial position a green circle; a moving
    landmark's path is drawn in green too. Axes are equal (a circle looks round). For a 3D
    world the x-y projection is drawn.

    Returns
    -------
    matplotlib.figure.Figure
        The axes hold a line labelled ``UAV`` (x, y of ``uav_position``) and, when the landmark
        moves, one labelled ``landmark`` (x, y of ``landmark_position``).
    """
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 5.0), layout="constrained")
    p = traj.uav_position
    lm = traj.landmark_position
    ax.plot(p[:, 0], p[:, 1], color="black", lw=1.0, label="UAV")
    moves = bool(np.ptp(lm[:, :2], axis=0).max() > 0.0)
    if moves:
        ax.plot(lm[:, 0], lm[:, 1], color="green", lw=1.2, ls="--", label="landmark")
    ax.plot(p[0, 0], p[0, 1], "o", ms=9, mfc="none", mec="red", mew=2, label="UAV start")
    ax.plot(lm[0, 0], lm[0, 1], "o", ms=9, mfc="none", mec="green", mew=2, label="landmark start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if _title(traj):
        ax.set_title(f"{_title(traj)}: path")
    return _root(ax)


def plot_distance(
    trajs: Trajectory | Sequence[Trajectory], ax: Any = None, *, terminal_distance: float | None = None
) -> Any:
    """Distance to the landmark against time, with the terminal distance drawn, as in Fig. 5.

    Parameters
    ----------
    trajs : Trajectory or sequence of Trajectory
        One line per trajectory (Fig. 5 shows five flights), labelled by ``name``.
    ax : matplotlib Axes, optional
    terminal_distance : float, optional
        Height of the dashed horizontal line [m]. Default: the first trajectory's d_eps when
        it is > 0, else its docking radius (the metrics' threshold), labelled as such.

    Returns
    -------
    matplotlib.figure.Figure
        One line per trajectory (x = ``t`` [s], y = ``distance`` [m]), then the threshold line.
    """
    plt = pyplot()
    runs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    if not runs:
        raise ValueError("plot_distance needs at least one trajectory")
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 3.6), layout="constrained")
    for i, tr in enumerate(runs):
        label = tr.name if len(runs) > 1 or tr.name != "custom" else "distance"
        if len(runs) > 1 and sum(r.name == tr.name for r in runs) > 1:
            label = f"{tr.name} #{i + 1}"
        ax.plot(tr.t, tr.distance, lw=1.2, label=label)
    first = runs[0]
    if terminal_distance is not None:
        level, what = float(terminal_distance), "terminal distance"
    elif first.terminal_distance > 0:
        level, what = first.terminal_distance, "terminal distance d_eps"
    else:
        level, what = first.docking_radius, "docking radius"
    ax.axhline(level, color="0.3", ls="--", lw=1.0, label=f"{what} = {level:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    if len(runs) == 1 and _title(first):
        ax.set_title(f"{_title(first)}: distance to the landmark")
    return _root(ax)


def plot_lyapunov(traj: Trajectory, axes: Sequence[Any] | None = None, *, fig: Any = None) -> Any:
    """V_k = q_tilde' Gamma^-1 q_tilde and Delta V_k = V_k - V_{k-1} of (12) against time.

    V_k is drawn on a log scale when it stays positive (it decays over decades); Delta V_k,
    which (12) makes <= 0 with ideal sensors, is drawn on a symmetric-log scale so that both
    the large early steps and the tiny late ones (and any positive step from noise) show.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: a line ``V`` (y = ``lyapunov``) and a line ``Delta V`` (y =
        ``lyapunov_change``), both with x = ``t`` [s].
    """
    plt = pyplot()
    if axes is None:
        if fig is None:
            fig = plt.figure(figsize=(7.0, 4.6), layout="constrained")
        axes = fig.subplots(2, 1, sharex=True)
    ax_v, ax_dv = list(axes)
    V = traj.lyapunov
    dV = traj.lyapunov_change
    ax_v.plot(traj.t, V, color="purple", label="V")
    if np.all(V > 0):
        ax_v.set_yscale("log")
    ax_v.set_ylabel("V_k")
    ax_dv.plot(traj.t, dV, color="darkorange", label="Delta V")
    nonzero = np.abs(dV[dV != 0])
    if nonzero.size:
        ax_dv.set_yscale("symlog", linthresh=max(float(np.quantile(nonzero, 0.1)), 1e-12))
    ax_dv.axhline(0.0, color="0.6", lw=0.6)
    ax_dv.set_ylabel("Delta V_k")
    ax_dv.set_xlabel("t [s]")
    for ax in (ax_v, ax_dv):
        ax.grid(True, alpha=0.3)
    if _title(traj):
        ax_v.set_title(f"{_title(traj)}: Lyapunov function (12)")
    return _root(ax_v)


def plot_path_3d(traj: Trajectory, ax: Any = None) -> Any:
    """The UAV's path in space with the landmark (its path if it moves).

    Needs a 3D world (``uav_position`` with 3 columns). Start red, landmark start green.

    Returns
    -------
    matplotlib.figure.Figure
        A 3D axes with a line ``UAV`` (and ``landmark`` when it moves).
    """
    plt = pyplot()
    p = traj.uav_position
    if p.shape[1] != 3:
        raise ValueError(f"plot_path_3d needs a 3D world, this trajectory is {p.shape[1]}D; use plot_path")
    if ax is None:
        fig = plt.figure(figsize=(6.0, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    lm = traj.landmark_position
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="black", lw=1.0, label="UAV")
    if np.ptp(lm, axis=0).max() > 0.0:
        ax.plot(lm[:, 0], lm[:, 1], lm[:, 2], color="green", ls="--", lw=1.2, label="landmark")
    ax.scatter([p[0, 0]], [p[0, 1]], [p[0, 2]], color="red", s=40, label="UAV start")
    ax.scatter([lm[0, 0]], [lm[0, 1]], [lm[0, 2]], color="green", s=40, label="landmark start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize="small")
    if _title(traj):
        ax.set_title(f"{_title(traj)}: path")
    return _root(ax)


def plot_overview(traj: Trajectory, fig: Any = None) -> Any:
    """States per axis (left), path and distance (right) on one figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    m = traj.estimate.shape[1]
    if fig is None:
        fig = plt.figure(figsize=(12.0, max(6.0, 2.0 * m + 1.0)), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=[1.2, 1.0])
    plot_states(traj, left.subplots(m, 1, sharex=True, squeeze=False)[:, 0])
    ax_path, ax_d = right.subplots(2, 1, height_ratios=[1.4, 1.0])
    if traj.uav_position.shape[1] == 3 and m == 3:
        ax_path.remove()
        ax_path = right.add_subplot(2, 1, 1, projection="3d")
        plot_path_3d(traj, ax_path)
    else:
        plot_path(traj, ax_path)
    plot_distance(traj, ax_d)
    return fig


def plot_states_comparison(trajs: Sequence[Trajectory], fig: Any = None) -> Any:
    """Fig. 2 as the paper lays it out: one row per run (top to bottom), one column per axis.

    Returns
    -------
    matplotlib.figure.Figure
        Row r, column i is :func:`plot_states` axis i of ``trajs[r]``.
    """
    plt = pyplot()
    runs = list(trajs)
    if not runs:
        raise ValueError("plot_states_comparison needs at least one trajectory")
    m = runs[0].estimate.shape[1]
    if fig is None:
        fig = plt.figure(figsize=(4.2 * m, 2.3 * len(runs) + 0.4), layout="constrained")
    grid = fig.subplots(len(runs), m, sharex=True, squeeze=False)
    for r, tr in enumerate(runs):
        if tr.estimate.shape[1] != m:
            raise ValueError("plot_states_comparison needs runs of one dimension")
        plot_states(tr, grid[r, :])
        for i in range(m):
            grid[r, i].set_title(f"{tr.name}: {_AXES[i]}", fontsize="medium")
            if r < len(runs) - 1:
                grid[r, i].set_xlabel("")
        if r:
            grid[r, 0].get_legend().remove()
    return fig


def plot_offset_error(traj: Trajectory, offset: Any, bound: float | None = None, ax: Any = None) -> Any:
    """||q_k - q_star|| against time for relative docking, with the journal's bound alpha_bar.

    Parameters
    ----------
    traj : Trajectory
    offset : array_like, shape (m,)
        q_star [m] (``DockingParams.docking_offset``).
    bound : float, optional
        alpha_bar = (C / beta)(1 + |1 - T beta|)/(2 - T beta) [m], drawn dashed.

    Returns
    -------
    matplotlib.figure.Figure
        A line ``||q - q_star||`` (x = ``t`` [s]) and, if given, the bound line.
    """
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 3.4), layout="constrained")
    err = np.linalg.norm(traj.relative_position - np.asarray(offset, dtype=float), axis=1)
    ax.plot(traj.t, err, color="black", lw=1.0, label="||q - q_star||")
    if bound is not None:
        ax.axhline(bound, color="red", ls="--", lw=1.0, label=f"alpha_bar = {bound:.3g} m")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("||q - q_star|| [m]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="upper right", fontsize="small")
    if _title(traj):
        ax.set_title(f"{_title(traj)}: distance to the docking offset")
    return _root(ax)
