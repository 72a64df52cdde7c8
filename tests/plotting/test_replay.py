"""Replay plots return Figures and draw what they say."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rangedock.plotting._mpl import pyplot
from rangedock.plotting.replay import plot_replay, plot_replay_error, plot_replay_landmark
from rangedock.replay import replay

LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"


def test_replay_plots() -> None:
    plt = pyplot()
    result = replay(LIAS, anchor=1)
    fig = plot_replay(result)
    assert len(fig.axes) == 3  # error, landmark, colour bar
    line = fig.axes[0].lines[0]
    np.testing.assert_allclose(line.get_ydata(), result.error)
    plt.close(fig)
    fig, ax = plt.subplots()
    assert plot_replay_error(result, ax=ax) is fig
    assert plot_replay_error(replay(LIAS, anchor=1, estimator="batch-fit"), ax=ax) is fig
    assert len(ax.lines) == 2
    plt.close(fig)
    fig = plot_replay_landmark(result)
    star = [ln for ln in fig.axes[0].lines if ln.get_marker() == "*"][0]
    np.testing.assert_allclose([star.get_xdata()[0], star.get_ydata()[0]], [0.0016, 3.011])
    plt.close(fig)
