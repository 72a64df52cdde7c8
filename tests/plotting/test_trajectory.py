"""Plots of one trajectory: the expected axes and lines, and the data in the lines is the run's."""

from __future__ import annotations

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import rangedock as rd  # noqa: E402
from rangedock import plotting as P  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def fig2d() -> rd.Trajectory:
    return rd.simulate(rd.load_scenario("fig2d").replace(duration=30.0))


@pytest.fixture(scope="module")
def drifting() -> rd.Trajectory:
    return rd.simulate(rd.load_scenario("fig3").replace(duration=30.0))


@pytest.fixture(scope="module")
def spatial() -> rd.Trajectory:
    return rd.simulate(rd.load_scenario("journal_3d_noisy").replace(duration=20.0))


def _lines(ax) -> dict[str, object]:
    return {ln.get_label(): ln for ln in ax.get_lines()}


@pytest.mark.parametrize("name", ["fig2d", "spatial"])
def test_states_one_axis_per_component_with_q_qhat_qtilde(name, request):
    tr = request.getfixturevalue(name)
    fig = P.plot_states(tr)
    assert isinstance(fig, Figure)
    m = tr.estimate.shape[1]
    assert len(fig.axes) == m
    for i, ax in enumerate(fig.axes):
        lines = _lines(ax)
        for label, arr, colour in (
            ("q", tr.relative_position, "red"),
            ("q_hat", tr.estimate, "blue"),
            ("q_tilde", tr.error, "green"),
        ):
            ln = lines[label]
            np.testing.assert_array_equal(ln.get_xdata(), tr.t)
            np.testing.assert_array_equal(ln.get_ydata(), arr[:, i])
            assert to_rgba(ln.get_color()) == to_rgba(colour)
    assert fig.axes[-1].get_xlabel() == "t [s]"


def test_states_draws_into_given_axes_and_checks_their_number(fig2d):
    fig, axes = plt.subplots(2, 1)
    assert P.plot_states(fig2d, axes) is fig
    with pytest.raises(ValueError, match="needs 2 axes"):
        P.plot_states(fig2d, [axes[0]])


def test_path_static_landmark_marks_start_red_landmark_green(fig2d):
    fig = P.plot_path(fig2d)
    (ax,) = fig.axes
    lines = _lines(ax)
    np.testing.assert_array_equal(lines["UAV"].get_xdata(), fig2d.uav_position[:, 0])
    np.testing.assert_array_equal(lines["UAV"].get_ydata(), fig2d.uav_position[:, 1])
    assert "landmark" not in lines  # static: only its marker
    start = lines["UAV start"]
    assert (start.get_xdata()[0], start.get_ydata()[0]) == tuple(fig2d.uav_position[0])
    assert to_rgba(start.get_markeredgecolor()) == to_rgba("red")
    lm = lines["landmark start"]
    assert (lm.get_xdata()[0], lm.get_ydata()[0]) == tuple(fig2d.landmark_position[0])
    assert to_rgba(lm.get_markeredgecolor()) == to_rgba("green")


def test_path_moving_landmark_draws_its_path(drifting):
    lines = _lines(P.plot_path(drifting).axes[0])
    np.testing.assert_array_equal(lines["landmark"].get_xdata(), drifting.landmark_position[:, 0])
    np.testing.assert_array_equal(lines["landmark"].get_ydata(), drifting.landmark_position[:, 1])
    assert np.ptp(lines["landmark"].get_xdata()) > 0


def test_distance_one_line_per_run_and_the_threshold(fig2d, drifting):
    fig = P.plot_distance(fig2d)
    (ax,) = fig.axes
    lines = ax.get_lines()
    np.testing.assert_array_equal(lines[0].get_ydata(), fig2d.distance)
    # d_eps = 0 in Fig. 2: the docking radius (1 m) is drawn instead
    assert lines[-1].get_ydata()[0] == pytest.approx(fig2d.docking_radius) == 1.0
    assert "docking radius" in lines[-1].get_label()
    several = P.plot_distance([fig2d, drifting]).axes[0].get_lines()
    assert len(several) == 3
    np.testing.assert_array_equal(several[1].get_ydata(), drifting.distance)
    assert [several[0].get_label(), several[1].get_label()] == ["fig2d", "fig3"]
    with pytest.raises(ValueError, match="at least one"):
        P.plot_distance([])


def test_distance_draws_the_terminal_distance_when_there_is_one():
    tr = rd.simulate(rd.load_scenario("section6_experiment").replace(duration=5.0))
    line = P.plot_distance(tr).axes[0].get_lines()[-1]
    assert line.get_ydata()[0] == pytest.approx(1.5)
    assert "terminal distance" in line.get_label()


def test_lyapunov_v_log_scale_and_delta_v(fig2d):
    fig = P.plot_lyapunov(fig2d)
    ax_v, ax_dv = fig.axes
    np.testing.assert_array_equal(_lines(ax_v)["V"].get_ydata(), fig2d.lyapunov)
    np.testing.assert_array_equal(_lines(ax_dv)["Delta V"].get_ydata(), fig2d.lyapunov_change)
    assert ax_v.get_yscale() == "log"
    assert ax_dv.get_yscale() == "symlog"
    assert np.all(fig2d.lyapunov_change <= 1e-12)  # (12) with ideal sensors: what the plot shows


def test_path_3d_data_and_2d_refused(spatial, fig2d):
    fig = P.plot_path_3d(spatial)
    (ax,) = fig.axes
    assert ax.name == "3d"
    uav = _lines(ax)["UAV"]
    x, y, z = uav.get_data_3d()
    np.testing.assert_array_equal(np.column_stack([x, y, z]), spatial.uav_position)
    lm = np.column_stack(_lines(ax)["landmark"].get_data_3d())
    np.testing.assert_array_equal(lm, spatial.landmark_position)
    with pytest.raises(ValueError, match="needs a 3D world"):
        P.plot_path_3d(fig2d)


@pytest.mark.parametrize("name", ["fig2d", "spatial"])
def test_overview_has_states_path_and_distance(name, request):
    tr = request.getfixturevalue(name)
    fig = P.plot_overview(tr)
    assert isinstance(fig, Figure)
    m = tr.estimate.shape[1]
    assert len(fig.get_axes()) == m + 2
    assert any(ax.name == "3d" for ax in fig.get_axes()) == (m == 3)


def test_states_comparison_grid(fig2d, drifting):
    fig = P.plot_states_comparison([fig2d, drifting])
    assert len(fig.axes) == 4
    row2_y = _lines(fig.axes[3])["q"].get_ydata()
    np.testing.assert_array_equal(row2_y, drifting.relative_position[:, 1])


def test_offset_error_line_and_bound():
    tr = rd.simulate(rd.load_scenario("journal_relative").replace(duration=10.0))
    q_star = np.array([-20.0, 5.0, 2.0])
    ax = P.plot_offset_error(tr, q_star, 0.8).axes[0]
    lines = ax.get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), np.linalg.norm(tr.relative_position - q_star, axis=1))
    assert lines[1].get_ydata()[0] == pytest.approx(0.8)
