"""Sweep heat maps: panels, colour bars, labels, and the (9)-(10) boundary where the paper puts it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock.analysis.sweep import METRICS, SweepResult
from rangedock.plotting._mpl import pyplot
from rangedock.plotting.sweep import boundary_lines, plot_sweep, region_mask

plt = pyplot()
BASE = {"period": 0.1, "max_speed": 0.75, "estimator_gain": 10.0, "control_gain": 5.0, "excitation_gain": 4.0}


def synthetic(grid: dict[str, list[float]], base: dict[str, float] | None = None) -> SweepResult:
    """A SweepResult with made-up metrics (plotting needs no engine)."""
    base = dict(BASE if base is None else base)
    names = list(grid)
    values = tuple(np.asarray(v, dtype=float) for v in grid.values())
    shape = tuple(v.size for v in values)
    holds = np.zeros(shape, dtype=bool)
    for idx in np.ndindex(shape):
        p = {**base, **{n: float(values[i][idx[i]]) for i, n in enumerate(names)}}
        holds[idx] = rd.check_conditions(
            p["period"], p["max_speed"], p["estimator_gain"], p["control_gain"], p["excitation_gain"]
        ).holds
    rng = np.random.default_rng(0)
    success = np.where(holds, 1.0, rng.random(shape) * 0.5)
    ratio = np.where(success > 0, 1.0 + rng.random(shape), np.nan)
    error = np.where(holds, 1e-3, 1e15)
    return SweepResult(
        parameters=tuple(names), values=values, success_rate=success, time_ratio=ratio, docking_time=ratio * 50,
        final_error=error, final_distance=error, holds_conditions=holds, runs_per_cell=5, seed=0,
        start_radius=None, scenario="fig2d", base_params=base,
    )


@pytest.fixture(autouse=True)
def _close() -> None:
    yield
    plt.close("all")


def test_map_has_colour_bar_labels_and_boundary_lines_at_condition_9() -> None:
    r = synthetic({"estimator_gain": list(np.linspace(1, 600, 20)), "excitation_gain": list(np.linspace(0, 8, 20))})
    fig = plot_sweep(r, "success_rate")
    assert len(fig.axes) == 2  # the map and its colour bar
    ax, cbar = fig.axes
    assert r"\alpha" in ax.get_xlabel() and "$C$" in ax.get_ylabel()
    assert "success rate" in cbar.get_ylabel()
    # the marked cells end at the last column inside (9): alpha = 347.8 < 355.56 < 379.3
    assert max(cx for cx, _ in marked_cells(ax, r)) == pytest.approx(r.values[0][11])
    # the labelled dashed lines: alpha = 355.56 vertical, C = beta = 5 horizontal
    lines = boundary_lines(r)
    assert ("x", pytest.approx(355.5555, rel=1e-5), r"$\alpha (TU)^2 = 2$") in lines
    assert ("y", 5.0, r"$C = \beta$") in lines
    texts = {t.get_text().strip() for t in ax.texts}
    assert r"$\alpha (TU)^2 = 2$" in texts and r"$C = \beta$" in texts


@pytest.mark.parametrize("metric", METRICS)
def test_every_metric_draws(metric: str) -> None:
    r = synthetic({"control_gain": [2.0, 5.0, 9.0, 12.0], "excitation_gain": [0.0, 3.0, 6.0]})
    fig = plot_sweep(r, metric)
    assert len(fig.axes) == 2
    mesh = fig.axes[0].collections[0]
    assert mesh.get_array().shape == (3, 4)  # rows along y (C), columns along x (beta)


def test_log_scale_clips_diverged_cells() -> None:
    from matplotlib.colors import LogNorm

    r = synthetic({"estimator_gain": [10.0, 200.0, 400.0], "excitation_gain": [2.0, 4.0]})
    fig = plot_sweep(r, "final_error")
    mesh = fig.axes[0].collections[0]
    assert isinstance(mesh.norm, LogNorm)
    assert mesh.norm.vmax == 1e3 and mesh.norm.vmin == pytest.approx(1e-3)


def test_control_vs_excitation_has_diagonal_and_one_over_T() -> None:
    r = synthetic({"control_gain": list(np.linspace(1, 12, 12)), "excitation_gain": list(np.linspace(0, 12, 13))})
    lines = boundary_lines(r)
    assert ("diagonal", 0.0, r"$C = \beta$") in lines
    assert ("x", 10.0, r"$\beta = 1/T$") in lines
    mask = region_mask(r, np.array([4.0, 6.0, 11.0]), np.array([3.0, 5.0]))
    # rows y = C, columns x = beta: C < beta < 10
    assert mask.tolist() == [[True, True, False], [False, True, False]]


def test_facets_one_panel_per_value_of_the_third_parameter() -> None:
    r = synthetic({"control_gain": [3.0, 6.0, 11.0], "excitation_gain": [0.0, 4.0, 8.0],
                   "estimator_gain": [10.0, 200.0, 400.0, 500.0]})
    fig = plot_sweep(r, "time_ratio")
    visible = [a for a in fig.axes if a.get_visible()]
    assert len(visible) == 4 + 1  # four facets and one shared colour bar
    assert [a.get_label() for a in visible].count("<colorbar>") == 1
    titles = [a.get_title() for a in fig.axes[:4]]
    assert titles == [rf"$\alpha$ = {v:g}" for v in (10, 200, 400, 500)]
    # alpha = 400 > 355.56 breaks (9) everywhere in its panel: no outline, a note instead
    assert any("fail everywhere" in t.get_text() for t in fig.axes[2].texts)
    with pytest.raises(rd.ParameterError, match="needs a figure"):
        plot_sweep(r, ax=plt.figure().add_subplot())


def test_one_parameter_is_a_line_with_the_outside_hatched() -> None:
    r = synthetic({"estimator_gain": [10.0, 200.0, 400.0, 600.0]})
    fig = plot_sweep(r, "final_error")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [10.0, 200.0, 400.0, 600.0])
    (band,) = [c for c in ax.collections if c.get_label() == "outside (9)-(10)"]
    xs = np.concatenate([p.vertices[:, 0] for p in band.get_paths()])
    # whole cells, from holds_conditions: the band starts at the edge between 200 and 400
    # (the points 400 and 600 fail), not at the exact alpha = 355.56 between two points
    assert r.holds_conditions.tolist() == [True, True, False, False]
    assert xs.min() == pytest.approx(300.0)


def marked_boxes(ax: object) -> list[np.ndarray]:
    """Corner points of each cell outlined as "(9)-(10) hold" in one panel."""
    sets = [c for c in ax.collections if c.get_label() == "(9)-(10) hold"]  # type: ignore[attr-defined]
    if not sets:
        return []
    (cells,) = sets
    return [p.vertices[:4] for p in cells.get_paths()]


def marked_cells(ax: object, r: SweepResult | None = None) -> list[tuple[float, float]]:
    """The grid points (x_i, y_j) whose cell is outlined (each box holds exactly one point)."""
    out = []
    for box in marked_boxes(ax):
        lo, hi = box.min(axis=0), box.max(axis=0)
        if r is None:
            out.append(tuple((lo + hi) / 2))
            continue
        inside = [(float(x), float(y)) for x in r.values[0] for y in r.values[1]
                  if lo[0] < x < hi[0] and lo[1] < y < hi[1]]
        assert len(inside) == 1, f"a marked box holds {len(inside)} grid points"
        out.append(inside[0])
    return out


@pytest.mark.parametrize("grid", [
    {"estimator_gain": [1.0, 150.0, 300.0, 450.0, 600.0], "excitation_gain": [0.0, 2.0, 4.0, 6.0]},
    {"control_gain": [0.5, 3.0, 6.0, 9.0, 12.0], "excitation_gain": [0.0, 2.5, 5.0, 7.5]},
])
def test_marked_cells_are_the_cells_where_the_conditions_hold(grid: dict[str, list[float]]) -> None:
    """The figure marks whole cells from SweepResult.holds_conditions, the array the summary
    counts, so the map and "(9)-(10) hold in N of M cells" agree by construction; a cell whose
    centre fails (C = 0, alpha = 450 > 355.56) is not marked even where the exact boundary
    crosses it."""
    r = synthetic(grid)
    fig = plot_sweep(r, "success_rate")
    ax = fig.axes[0]
    centres = marked_cells(ax, r)
    assert len(centres) == int(r.holds_conditions.sum()) == r.summary()["cells_in_region"] > 0
    x, y = r.values
    got = sorted((float(cx), float(cy)) for cx, cy in centres)
    want = sorted((float(x[i]), float(y[j])) for i, j in zip(*np.nonzero(r.holds_conditions), strict=True))
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert all(cy != 0.0 for _, cy in centres)  # the C = 0 row fails (10) and is not marked
    assert f"{r.summary()['cells_in_region']} of {r.n_cells} cells" in fig.get_suptitle()
    # no continuous region drawn over the cells any more
    assert not [c for c in ax.collections if hasattr(c, "levels")]


def test_facet_marks_its_own_cells() -> None:
    r = synthetic({"control_gain": [3.0, 6.0, 11.0], "excitation_gain": [0.0, 4.0, 8.0],
                   "estimator_gain": [10.0, 400.0]})
    fig = plot_sweep(r, "success_rate")
    assert len(marked_cells(fig.axes[0])) == int(r.holds_conditions[:, :, 0].sum()) > 0
    assert marked_cells(fig.axes[1]) == [] and int(r.holds_conditions[:, :, 1].sum()) == 0


def test_draws_into_a_given_axes_and_rejects_unknown_metric() -> None:
    r = synthetic({"estimator_gain": [10.0, 200.0], "excitation_gain": [2.0, 4.0]})
    ax = plt.figure().add_subplot()
    assert plot_sweep(r, ax=ax) is ax.figure
    with pytest.raises(rd.ParameterError, match="unknown sweep metric 'speed'"):
        plot_sweep(r, "speed")


@settings(max_examples=40)
@given(st.floats(1.0, 600.0), st.floats(0.0, 8.0), st.floats(0.5, 12.0))
def test_region_mask_is_check_conditions(alpha: float, c: float, beta: float) -> None:
    r = synthetic({"estimator_gain": [10.0, 20.0], "excitation_gain": [1.0, 2.0]})
    got = region_mask(r, np.array([alpha]), np.array([c]), {"control_gain": beta})[0, 0]
    assert got == rd.check_conditions(0.1, 0.75, alpha, beta, c).holds


def test_time_ratio_scale_ignores_a_few_outliers() -> None:
    r = synthetic({"estimator_gain": list(np.linspace(1, 300, 6)), "excitation_gain": list(np.linspace(1, 4, 5))})
    ratio = np.full(r.shape, 1.2)
    ratio[0, 0] = 380.0  # one cell that barely docks
    r = SweepResult(**{**r.__dict__, "time_ratio": ratio})
    mesh = plot_sweep(r, "time_ratio").axes[0].collections[0]
    assert mesh.norm.vmax < 2.0  # not 380: the 95th percentile
    assert mesh.norm.vmin == 1.0
