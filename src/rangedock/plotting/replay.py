"""Plots of a log replay: landmark error against time, estimated against true landmark."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._mpl import pyplot

__all__ = ["plot_replay", "plot_replay_error", "plot_replay_landmark"]


def plot_replay_error(result: Any, ax: Any = None, *, label: str | None = None) -> Any:
    """||p_k - q_hat_k - p*_k|| [m] against t [s] for a ReplayResult (several: call with the same ax).

    Rejected ranges are marked with crosses on the time axis. Returns the Figure.
    """
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 3.5))
    fig = ax.figure
    name = label if label is not None else result.estimator
    if result.has_ground_truth:
        ax.plot(result.t, result.error, lw=1.0, label=name)
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no ground truth in this log", transform=ax.transAxes, ha="center", va="center")
    rejected = ~result.accepted
    if np.any(rejected):
        bottom = ax.get_ylim()[0]
        ax.plot(result.t[rejected], np.full(int(rejected.sum()), bottom), "x", ms=4, color="0.4",
                label=f"{name}: rejected ({int(rejected.sum())})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("landmark error [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def plot_replay_landmark(result: Any, ax: Any = None) -> Any:
    """Top view (x, y): the vehicle path, the landmark estimate over time and the true landmark."""
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(5, 5))
    fig = ax.figure
    ax.plot(result.position[:, 0], result.position[:, 1], lw=0.6, color="0.7", label="vehicle path")
    est = result.landmark_estimate
    finite = np.all(np.isfinite(est), axis=1)
    sc = ax.scatter(est[finite, 0], est[finite, 1], c=result.t[finite], s=4, cmap="viridis",
                    label=f"{result.estimator} estimate")
    fig.colorbar(sc, ax=ax, label="t [s]")
    anchors = [result.position[:, :2]]
    if result.true_landmark is not None:
        ax.plot(result.true_landmark[-1, 0], result.true_landmark[-1, 1], "r*", ms=14, label="true landmark")
        anchors.append(result.true_landmark[:, :2])
    # A diverged estimate would squash the picture to a dot: frame the path and the landmark,
    # and say how many estimates fall outside.
    pts = np.vstack(anchors)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = 0.25 * float(np.max(hi - lo)) + 1.0
    lo, hi = lo - margin, hi + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    outside = finite & ~np.all((est[:, :2] >= lo) & (est[:, :2] <= hi), axis=1)
    if np.any(outside) or not np.all(finite):
        n_out = int(outside.sum()) + int((~finite).sum())
        ax.text(0.02, 0.02, f"{n_out} estimates outside the view", transform=ax.transAxes, fontsize="small")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="best", fontsize="small")
    return fig


def plot_replay(result: Any, fig: Any = None) -> Any:
    """Both panels side by side for one ReplayResult; returns the Figure."""
    plt = pyplot()
    if fig is None:
        fig = plt.figure(figsize=(12, 4.5))
    ax1 = fig.add_subplot(1, 2, 1)
    ax2 = fig.add_subplot(1, 2, 2)
    plot_replay_error(result, ax=ax1)
    plot_replay_landmark(result, ax=ax2)
    title = f"replay of {result.source or 'log'}" + (f", anchor {result.anchor}" if result.anchor is not None else "")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig
