"""Sweeps: the grid syntax, per-cell summaries, (9)-(10) per cell, files, reproducibility."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import rangedock as rd
from rangedock.analysis.sweep import (
    COLUMN_NAMES,
    METRICS,
    SWEEPABLE_PARAMETERS,
    SweepResult,
    _starts,
    parse_grid,
    parse_grid_spec,
    sweep,
)
from rangedock.sim.sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain


def short(duration: float = 15.0, noisy: bool = False) -> rd.Scenario:
    s = rd.load_scenario("fig2d").replace(duration=duration)
    if noisy:
        s = s.replace(range_sensor=SensorChain([GaussianRangeNoise(0.05)]),
                      odometry_sensor=SensorChain([GaussianOdometryNoise(0.005)]))
    return s


# -- grid specs ------------------------------------------------------------------------------


def test_range_spec_is_inclusive_linspace() -> None:
    name, values = parse_grid_spec("estimator_gain=1:300:25")
    assert name == "estimator_gain"
    assert values.shape == (25,)
    assert values[0] == 1.0 and values[-1] == 300.0
    np.testing.assert_allclose(np.diff(values), 299.0 / 24)


def test_list_and_single_value_specs() -> None:
    assert parse_grid_spec("excitation_gain=0,2.5,4e0")[1].tolist() == [0.0, 2.5, 4.0]
    assert parse_grid_spec(" control_gain = 5 ")[1].tolist() == [5.0]
    assert parse_grid_spec("max_speed=0.5:1.5:1")[1].tolist() == [0.5]


def test_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(rd.ParameterError, match="unknown sweep parameter 'alpha'") as info:
        parse_grid_spec("alpha=1:2:3")
    for name in SWEEPABLE_PARAMETERS:
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("estimator_gain", "malformed"),
        ("estimator_gain=1=2", "malformed"),
        ("estimator_gain=1:300", "START:STOP:COUNT"),
        ("estimator_gain=1:300:2.5", "START:STOP:COUNT"),
        ("estimator_gain=1:300:0", "COUNT must be >= 1"),
        ("estimator_gain=3:3:4", "repeats one value"),
        ("estimator_gain=1,,2", "numbers separated by commas"),
        ("estimator_gain=a,b", "numbers separated by commas"),
        ("estimator_gain=1,2,1", "twice"),
        ("estimator_gain=nan,2", "finite"),
    ],
)
def test_malformed_specs(spec: str, match: str) -> None:
    with pytest.raises(rd.ParameterError, match=match):
        parse_grid_spec(spec)


def test_parse_grid_keeps_order_and_rejects_repeats() -> None:
    grid = parse_grid(["excitation_gain=0:8:5", "estimator_gain=1,2"])
    assert list(grid) == ["excitation_gain", "estimator_gain"]
    with pytest.raises(rd.ParameterError, match="given twice"):
        parse_grid(["excitation_gain=1", "excitation_gain=2"])
    with pytest.raises(rd.ParameterError, match="at least one --grid"):
        parse_grid([])


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.integers(2, 50))
def test_range_spec_roundtrip(start: float, stop: float, count: int) -> None:
    if start == stop:
        return
    _, values = parse_grid_spec(f"period={start!r}:{stop!r}:{count}")
    assert values.size == count
    assert values[0] == start and values[-1] == stop


# -- the sweep -------------------------------------------------------------------------------

GRID = {"estimator_gain": [10.0, 200.0, 400.0], "excitation_gain": [0.0, 4.0, 6.0]}


@pytest.fixture(scope="module")
def noisy_sweep() -> SweepResult:
    return sweep(short(noisy=True), GRID, runs_per_cell=3, seed=7, start_radius=5.0, chunk_size=4)


def test_shape_and_conditions_per_cell(noisy_sweep: SweepResult) -> None:
    r = noisy_sweep
    assert r.parameters == ("estimator_gain", "excitation_gain")
    assert r.shape == (3, 3) and r.n_worlds == 27
    for i, g in enumerate(GRID["estimator_gain"]):
        for j, c in enumerate(GRID["excitation_gain"]):
            assert r.holds_conditions[i, j] == rd.check_conditions(0.1, 0.75, g, 5.0, c).holds
    # (9) fails at 400 > 355.56, (10) at C = 6 > beta = 5 and at C = 0: one cell column/row each
    assert r.holds_conditions.tolist() == [[False, True, False], [False, True, False], [False, False, False]]
    assert np.all((r.success_rate >= 0) & (r.success_rate <= 1))
    # the paper's gains (alpha = 10, C = 4) dock from 5 m in 15 s; C = 0 leaves the estimator
    # unexcited (only noise moves it), and (9) broken makes the estimate diverge
    assert r.success_rate[0, 1] == 1.0
    assert np.all(r.success_rate[:, 0] < 1.0)
    assert r.success_rate[2].mean() < 0.5
    assert np.all(r.final_error[2] > 1e3 * r.final_error[0, 1])
    assert np.all(r.time_ratio[r.success_rate > 0] >= 1.0)


def test_chunking_does_not_change_the_numbers(noisy_sweep: SweepResult) -> None:
    other = sweep(short(noisy=True), GRID, runs_per_cell=3, seed=7, start_radius=5.0, chunk_size=27)
    assert other.meta["chunks"] == 1 and noisy_sweep.meta["chunks"] == 7
    for name in ("success_rate", "time_ratio", "docking_time", "final_error", "final_distance"):
        np.testing.assert_array_equal(getattr(other, name), getattr(noisy_sweep, name))


def test_seed_changes_noise_and_starts(noisy_sweep: SweepResult) -> None:
    other = sweep(short(noisy=True), GRID, runs_per_cell=3, seed=8, start_radius=5.0, chunk_size=27)
    assert not np.array_equal(other.final_error, noisy_sweep.final_error)


def test_ideal_cell_equals_one_world_simulation() -> None:
    s = short(40.0)
    r = sweep(s, {"control_gain": [5.0, 8.0]}, runs_per_cell=2)
    for i, beta in enumerate((5.0, 8.0)):
        m = rd.simulate(s.replace(params={"control_gain": beta})).metrics()
        assert r.success_rate[i] == float(m.docked)
        assert r.final_error[i] == pytest.approx(m.final_error, rel=1e-7, abs=1e-9)
        assert r.final_distance[i] == pytest.approx(m.final_distance, rel=1e-7, abs=1e-9)
        if m.docked:
            assert r.time_ratio[i] == pytest.approx(m.time_ratio, rel=1e-9)
            assert r.docking_time[i] == pytest.approx(m.docking_time, rel=1e-9)


def test_scenario_level_parameter_gets_its_own_engine_calls() -> None:
    s = short(10.0)
    r = sweep(s, {"period": [0.1, 0.05], "estimator_gain": [10.0, 700.0]}, runs_per_cell=1)
    assert r.meta["chunks"] == 2  # one scenario per period
    # (9) alpha (TU)^2 < 2: 700 breaks it at T = 0.1 (limit 355.6), not at T = 0.05 (limit 1422.2)
    assert r.holds_conditions.tolist() == [[True, False], [True, True]]
    for i, T in enumerate((0.1, 0.05)):
        m = rd.simulate(s.replace(params={"period": T})).metrics()
        assert r.final_distance[i, 0] == pytest.approx(m.final_distance, rel=1e-9)


def test_outside_the_region_raises_no_warning() -> None:
    # filterwarnings = error: a leaked ParameterWarning would fail this test
    r = sweep(short(5.0), {"control_gain": [12.0]}, runs_per_cell=1)
    assert not r.holds_conditions[0]


def test_bad_values_name_the_cell() -> None:
    with pytest.raises(rd.ParameterError, match=r"sweep cell \(control_gain = -1\).*control_gain must be > 0"):
        sweep(short(5.0), {"control_gain": [5.0, -1.0]})
    with pytest.raises(rd.ParameterError, match="runs_per_cell must be an integer >= 1"):
        sweep(short(5.0), {"control_gain": [5.0]}, runs_per_cell=0)
    with pytest.raises(rd.ParameterError, match="unknown sweep parameter"):
        sweep(short(5.0), {"gain": [5.0]})
    with pytest.raises(rd.ParameterError, match=r"start_radius \[m\] must be > 0"):
        sweep(short(5.0), {"control_gain": [5.0]}, start_radius=-2.0)


def test_starts_are_uniform_in_the_disk() -> None:
    q0 = _starts(short(), 4000, seed=3, radius=10.0)
    assert q0 is not None and q0.shape == (4000, 2)
    r = np.linalg.norm(q0, axis=1)
    assert r.max() <= 10.0
    # uniform in area: P(r < R/2) = 1/4, E[r^2] = R^2 / 2
    assert np.mean(r < 5.0) == pytest.approx(0.25, abs=0.03)
    assert np.mean(r**2) == pytest.approx(50.0, rel=0.05)
    np.testing.assert_array_equal(q0, _starts(short(), 4000, seed=3, radius=10.0))
    np.testing.assert_array_equal(_starts(short(), 2, seed=3, radius=None), [[-25.0, -32.0], [-25.0, -32.0]])


# -- result files ----------------------------------------------------------------------------


def test_json_roundtrip_is_strict(noisy_sweep: SweepResult, tmp_path) -> None:
    path = noisy_sweep.to_json(tmp_path / "s.json")
    table = json.loads(path.read_text())  # strict JSON: no NaN tokens
    assert "NaN" not in path.read_text()
    assert table["cells"]["time_ratio_median"][2][0] is None  # alpha = 400: no run docked
    assert set(table["cells"]) == {"success_rate", "time_ratio_median", "docking_time_median_s",
                                   "final_error_median_m", "final_distance_median_m", "holds_conditions"}
    back = SweepResult.from_json(path)
    assert back.parameters == noisy_sweep.parameters
    for name in ("success_rate", "time_ratio", "final_error", "holds_conditions"):
        np.testing.assert_array_equal(getattr(back, name), getattr(noisy_sweep, name))
    assert back.base_params["estimator_gain"] == 10.0


def test_a_version_1_sweep_json_still_reads(noisy_sweep: SweepResult) -> None:
    # before the units were in the names: {"version": 1, "cells": {"time_ratio": ...}}
    table = noisy_sweep.to_dict()
    table["version"] = 1
    table["cells"] = {name: table["cells"][COLUMN_NAMES[name]] for name in METRICS} | {
        "holds_conditions": table["cells"]["holds_conditions"]}
    back = SweepResult.from_dict(table)
    np.testing.assert_array_equal(back.final_error, noisy_sweep.final_error)


def test_csv_and_dataframe(noisy_sweep: SweepResult, tmp_path) -> None:
    lines = noisy_sweep.to_csv(tmp_path / "s.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:3] == ["estimator_gain", "excitation_gain", "success_rate"]
    assert "final_error_median_m" in header and header[-1] == "holds_conditions"
    assert len(lines) == 1 + 9
    first = lines[1].split(",")
    assert first[0] == "10" and first[1] == "0" and first[-1] == "0"
    diverged = lines[1 + 6].split(",")  # alpha = 400, C = 0: nothing docked, so no time ratio
    # missing values are "nan", as in runs.csv and the trajectory CSV
    assert diverged[0] == "400" and diverged[header.index("time_ratio_median")] == "nan"
    df = noisy_sweep.to_dataframe()
    assert df.shape == (9, len(header))
    assert df["holds_conditions"].sum() == 2


def test_summary(noisy_sweep: SweepResult) -> None:
    s = noisy_sweep.summary()
    assert s["cells"] == 9 and s["worlds"] == 27 and s["cells_in_region"] == 2
    inside = noisy_sweep.success_rate[noisy_sweep.holds_conditions]
    assert s["success_inside"] == pytest.approx(float(inside.mean()))
    assert s["best"]["success_rate"] == float(noisy_sweep.success_rate.max())
    assert not math.isnan(s["best"]["time_ratio"])


def test_seed_runs_and_workers_are_checked():
    sc = rd.load_scenario("fig2d")
    with pytest.raises(rd.ParameterError, match="seed must be an integer >= 0"):
        sweep(sc, {"estimator_gain": [10.0]}, seed=-1)
    with pytest.raises(rd.ParameterError, match="runs_per_cell must be an integer >= 1"):
        sweep(sc, {"estimator_gain": [10.0]}, runs_per_cell=1.5)
    with pytest.raises(rd.ParameterError, match="workers applies to executor='processes' or 'local'"):
        sweep(sc, {"estimator_gain": [10.0]}, workers=0)


def test_terminal_distance_sweep_counts_the_navigators_docked() -> None:
    """A world whose navigator declared DOCKED (measured range < d_eps) is a success, whatever
    d_eps is; fig2d's 1 m radius applies to d_eps = 0 only."""
    s = short(80.0)
    r = sweep(s, {"terminal_distance": [0.0, 1.5, 2.5]}, runs_per_cell=4, start_radius=15.0, seed=3)
    assert r.success_rate.tolist() == [1.0, 1.0, 1.0]
    assert np.all(np.isfinite(r.time_ratio)) and np.all(r.time_ratio >= 1.0)
    assert r.docking_time[2] < r.docking_time[1] < r.docking_time[0]
    assert set(r.meta["docking_rule"]) == {
        rd.sim.trajectory.docking_rule(0.0, 1.0), rd.sim.trajectory.docking_rule(1.5, 1.0),
        rd.sim.trajectory.docking_rule(2.5, 1.0),
    }
