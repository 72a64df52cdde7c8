"""Monte Carlo: replay of a single run, independence of the worker count, statuses, statistics."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

import rangedock as rd
from rangedock.analysis.montecarlo import (
    MonteCarloResult,
    RunStatus,
    monte_carlo,
    random_start,
    run_generator,
    run_one,
    wilson_interval,
)
from rangedock.sim.sensors import RangeDropout, RangeModel, SensorChain


@pytest.fixture(scope="module")
def scenario():
    return rd.load_scenario("fig2d_realistic").replace(duration=40.0)


@pytest.fixture(scope="module")
def batch(scenario):
    return monte_carlo(scenario, 8, 11, start_radius=40.0, window=10.0)


def test_a_run_replayed_alone_equals_its_row(scenario, batch):
    for i in reversed(range(len(batch))):  # alone, and in another order than the batch
        alone = run_one(scenario, 11, i, start_radius=40.0, window=10.0)
        assert alone.same_as(batch.row(i)), i
        for name, value in alone.to_dict().items():  # every metric, nan equal to nan
            np.testing.assert_array_equal(value, getattr(batch.row(i), name))
    assert len({r.start for r in batch.rows}) == 8  # each run its own start...
    assert len({r.rms_error for r in batch.rows}) == 8  # ...and its own noise
    sub = monte_carlo(scenario, 8, 11, start_radius=40.0, window=10.0, indices=[5, 2])
    assert sub.row(0).same_as(batch.row(5)) and sub.row(1).same_as(batch.row(2))


def test_run_generator_is_the_spawned_child():
    for i in (0, 3, 17):
        child = np.random.SeedSequence(42).spawn(20)[i]
        np.testing.assert_array_equal(np.random.default_rng(child).random(4), run_generator(42, i).random(4))
    with pytest.raises(rd.ParameterError, match="run index must be an integer >= 0"):
        run_generator(1, -1)


def test_another_seed_gives_other_runs(scenario, batch):
    other = monte_carlo(scenario, 3, 12, start_radius=40.0, window=10.0)
    assert all(a.start != b.start for a, b in zip(other.rows, batch.rows, strict=False))


def test_results_do_not_depend_on_the_number_of_jobs(scenario, batch):
    parallel = monte_carlo(scenario, 8, 11, start_radius=40.0, window=10.0, executor="processes", workers=2)
    assert [r.index for r in parallel.rows] == list(range(8))
    assert all(a.same_as(b) for a, b in zip(parallel.rows, batch.rows, strict=True))


def test_random_start_is_uniform_in_the_disc_and_the_ball():
    s2 = rd.load_scenario("fig2d")
    rng = np.random.default_rng(0)
    p = np.array([random_start(s2, 40.0, rng) for _ in range(4000)])
    r = np.linalg.norm(p, axis=1)
    assert r.max() <= 40.0
    u = (r / 40.0) ** 2  # uniform on [0, 1] for a uniform disc
    assert abs(u.mean() - 0.5) < 4 * math.sqrt(1 / 12 / 4000)
    assert abs(np.mean(np.arctan2(p[:, 1], p[:, 0]) > 0) - 0.5) < 0.04
    s3 = rd.load_scenario("journal_3d_noisy")
    centre = s3.landmark.positions(0, 0.1)[0]
    q = np.array([random_start(s3, 10.0, rng) for _ in range(4000)]) - centre
    u3 = (np.linalg.norm(q, axis=1) / 10.0) ** 3  # uniform for a uniform ball
    assert np.linalg.norm(q, axis=1).max() <= 10.0 and abs(u3.mean() - 0.5) < 4 * math.sqrt(1 / 12 / 4000)
    sp = rd.load_scenario("section6_experiment")
    if sp.planar:
        ps = random_start(sp, 5.0, rng)
        assert ps[2] == sp.uav_start[2]


@dataclass
class _ExplodingRange(RangeModel):
    """Raises in about half of the runs (drawn from the run's own generator)."""

    def reset(self) -> None:
        self._armed = None

    def apply(self, value, true_distance, k, t, rng):
        if k == 3 and rng.random() < 0.5:
            raise RuntimeError("sensor driver crashed")
        return value


def test_exceptions_and_faults_are_recorded_never_raised(scenario):
    crashing = scenario.replace(range_sensor=SensorChain([_ExplodingRange()]), duration=5.0)
    res = monte_carlo(crashing, 10, 0)
    statuses = {r.status for r in res.rows}
    errors = [r for r in res.rows if r.status == RunStatus.ERROR.name]
    assert RunStatus.ERROR.name in statuses and len(errors) < 10
    assert all(r.message == "RuntimeError: sensor driver crashed" and math.isnan(r.final_distance) for r in errors)
    assert res.summary.statuses["ERROR"] == len(errors)
    blind = scenario.replace(range_sensor=SensorChain([RangeDropout(1.0)]), duration=10.0)
    res = monte_carlo(blind, 2, 0)
    assert [r.status for r in res.rows] == ["FAULT", "FAULT"]
    assert res.rows[0].rejections == 101 and "FAULT after 101" in res.rows[0].message
    assert res.meta["engine"] == "batch" and "50 consecutive rejected readings" in res.rows[0].message
    assert res.summary.success_rate == 0.0


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    lo, hi = wilson_interval(990, 1000)
    assert 0.981 < lo < 0.982 and 0.994 < hi < 0.995
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_summary_agrees_with_the_table():
    res = monte_carlo(rd.load_scenario("fig2d_realistic"), 6, 3, start_radius=40.0)
    s = res.summary
    docked = res.column("docked")
    assert s.runs == 6 and s.docked == docked.sum() and s.success_rate == docked.mean()
    t = res.column("docking_time")[docked]
    assert s.docking_time["p50"] == pytest.approx(np.median(t)) and s.mean_docking_time == pytest.approx(t.mean())
    assert s.final_distance["p95"] == pytest.approx(np.percentile(res.column("final_distance"), 95))
    assert sum(s.statuses.values()) == 6 and s.runs_with_nan == 0
    assert s.max_command <= 0.75
    assert s.success_interval[0] <= s.success_rate <= s.success_interval[1]


def test_json_csv_and_dataframe(batch, tmp_path):
    paths = batch.save(tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())  # strict JSON: nan written as null
    assert summary["runs"] == 8 and summary["seed"] == 11 and "rows" not in summary
    assert summary["summary"]["success_rate"] == batch.summary.success_rate
    full = json.dumps(batch.to_dict(), allow_nan=False)
    assert len(json.loads(full)["rows"]) == 8
    import pandas as pd

    df = pd.read_csv(paths["runs"])
    assert list(df["index"]) == list(range(8)) and df.shape == (8, 13)
    np.testing.assert_array_equal(df["rms_error_m"].to_numpy(), batch.column("rms_error"))
    np.testing.assert_array_equal(df["start_x_m"].to_numpy(), batch.column("start")[:, 0])
    assert batch.to_dataframe().shape == (8, 13)


def test_tables_name_their_units(batch):
    # issue 8 item 15: every column with a unit says it; the CSV and the DataFrame agree
    names = list(batch.table())
    assert names == ["index", "start_x_m", "start_y_m", "docked", "docking_time_s", "time_ratio",
                     "final_distance_m", "rms_error_m", "rejections", "status", "max_command_mps",
                     "any_nan", "message"]
    assert list(batch.to_dataframe().columns) == names


def test_plots_draw_every_run(batch):
    from rangedock.plotting.montecarlo import cdfs, ecdf, histogram, histograms

    fig = histograms(batch)
    assert len(fig.axes) == 3
    fig = ecdf(batch, "final_distance")
    assert fig.axes[0].lines[0].get_ydata()[-1] == pytest.approx(1.0)
    fig = histogram(batch, "final_distance")
    assert sum(p.get_height() for p in fig.axes[0].patches) == 8
    assert len(cdfs(batch).axes) == 3
    with pytest.raises(ValueError, match="unknown quantity 'speed'"):
        histogram(batch, "speed")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"runs": 0}, r"runs must be an integer >= 1, got 0"),
        ({"runs": 2, "executor": "processes", "workers": 0}, r"workers must be an integer >= 1"),
        ({"runs": 2, "start_radius": -1.0}, r"start_radius \[m\] must be > 0"),
        ({"runs": 2, "start_radius": "x"}, r"start_radius \[m\] must be a real number"),
        ({"runs": 2, "window": 0.0}, r"window \[s\] must be > 0"),
        ({"runs": 2, "window": "x"}, r"window \[s\] must be a real number"),
        ({"runs": 2, "seed": -1}, r"seed must be an integer >= 0"),
        ({"runs": 1.5}, r"runs must be an integer >= 1"),
    ],
)
def test_bad_arguments_raise(scenario, kwargs, match):
    with pytest.raises(rd.ParameterError, match=match):
        monte_carlo(scenario, **kwargs)


@pytest.mark.parametrize("old", [{"jobs": 2}, {"backend": "numba"}])
def test_the_removed_keywords_are_gone(scenario, old):
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        monte_carlo(scenario, 2, **old)


def test_unknown_estimator_raises_before_the_batch(scenario):
    with pytest.raises(ValueError, match="no-such"):
        monte_carlo(scenario, 2, estimator="no-such")


def test_result_is_a_typed_table(batch):
    assert isinstance(batch, MonteCarloResult) and len(batch) == 8
    assert batch.column("start").shape == (8, 2)


# -- the batch engine ---------------------------------------------------------------------
def test_auto_engine_is_batch_where_supported_and_loop_elsewhere():
    from rangedock.analysis.montecarlo import resolve_engine

    assert resolve_engine("auto", rd.load_scenario("fig2d"), None) == "batch"
    # the realistic sensors and the compiled estimators fly per world (tests/sim/batch/test_worlds.py)
    assert resolve_engine("auto", rd.load_scenario("fig2d_realistic"), None) == "batch"
    assert resolve_engine("auto", rd.load_scenario("fig2d_realistic"), None, kernel="numpy") == "loop"
    assert resolve_engine("auto", rd.load_scenario("fig2d"), "rls") == "loop"  # no compiled core
    assert resolve_engine("auto", rd.load_scenario("section6_experiment"), None) == "loop"  # planar
    with pytest.raises(rd.ParameterError, match="the batch engine cannot run this Monte Carlo: .*'rls'"):
        resolve_engine("batch", rd.load_scenario("fig2d_realistic"), "rls")
    with pytest.raises(rd.ParameterError, match="the batch engine cannot run this Monte Carlo: .*numpy kernel"):
        resolve_engine("batch", rd.load_scenario("fig2d_realistic"), None, kernel="numpy")
    with pytest.raises(rd.ParameterError, match="kernel must be one of"):
        resolve_engine("batch", rd.load_scenario("fig2d"), None, kernel="cuda")
    for gone in ("gpu", "python", "compiled"):  # the two old names went with 0.1.0's deprecation layer
        with pytest.raises(rd.ParameterError, match="engine must be one of"):
            resolve_engine(gone, rd.load_scenario("fig2d"), None)


def test_compiled_row_replays_alone_and_in_any_order():
    sc = rd.load_scenario("journal_3d_noisy").replace(duration=30.0)
    batch = monte_carlo(sc, 12, 5, start_radius=30.0, window=10.0, engine="batch")
    assert batch.meta["engine"] == "batch"
    for i in (0, 7, 11):
        assert run_one(sc, 5, i, start_radius=30.0, window=10.0, engine="batch").same_as(batch.row(i))
    sub = monte_carlo(sc, 12, 5, start_radius=30.0, window=10.0, engine="batch", indices=[9, 3, 4])
    for got, i in zip(sub.rows, (9, 3, 4), strict=True):
        assert got.same_as(batch.row(i))
    starts = batch.column("start")
    d = np.linalg.norm(starts - np.array([-5.0, 2.0, 10.0]) - np.array([5.0, 0.0, 1.25]), axis=1)
    assert np.all(d <= 30.0) and len(set(map(tuple, starts))) == 12


def test_compiled_and_python_rows_agree_with_ideal_sensors():
    sc = rd.load_scenario("fig2c").replace(duration=80.0)
    py = monte_carlo(sc, 1, 0, window=20.0, engine="loop").row(0)
    cc = monte_carlo(sc, 1, 0, window=20.0, engine="batch").row(0)
    for name in ("docking_time", "time_ratio", "final_distance", "rms_error", "max_command"):
        assert getattr(cc, name) == pytest.approx(getattr(py, name), rel=1e-9, abs=1e-12), name
    assert (cc.docked, cc.status, cc.rejections) == (py.docked, py.status, py.rejections)


def test_compiled_and_python_batches_are_statistically_equal():
    """Same scenario, two engines, independent streams: the docking-time distributions agree."""
    sc = rd.load_scenario("fig2d").replace(
        duration=120.0,
        range_sensor=rd.sim.SensorChain([rd.sim.GaussianRangeNoise(0.1)]),
        odometry_sensor=rd.sim.SensorChain([rd.sim.GaussianOdometryNoise(0.01)]),
    )
    n = 60
    py = monte_carlo(sc, n, 1, start_radius=30.0, window=20.0, engine="loop").column("docking_time")
    cc = monte_carlo(sc, 2000, 1, start_radius=30.0, window=20.0, engine="batch").column("docking_time")
    py, cc = np.sort(py[np.isfinite(py)]), np.sort(cc[np.isfinite(cc)])
    grid = np.union1d(py, cc)
    ks = np.max(np.abs(np.searchsorted(py, grid, "right") / py.size - np.searchsorted(cc, grid, "right") / cc.size))
    critical = 1.949 * np.sqrt((py.size + cc.size) / (py.size * cc.size))  # alpha = 0.001
    assert ks < critical


# -- one definition of "docked" (issue 8, item 4) and honest provenance (item 7) -----------------


def test_section6_runs_that_reach_docked_count_as_docked():
    sc = rd.load_scenario("section6_experiment")
    mc = monte_carlo(sc, 3, 0)
    assert mc.meta["engine"] == "loop"  # planar: the batch engine cannot fly it
    for row in mc.rows:
        assert row.docked and row.status == "DOCKED" and math.isfinite(row.time_ratio)
    assert mc.summary.docked == 3
    assert "DOCKED" in mc.meta["docking_rule"]


@pytest.mark.parametrize("engine", ["loop", "batch"])
def test_terminal_distance_rows_follow_the_navigator_in_both_engines(engine):
    sc = rd.load_scenario("fig2d").replace(params={"terminal_distance": 1.5}, duration=80.0)
    mc = monte_carlo(sc, 6, 2, start_radius=20.0, engine=engine, kernel="numpy")
    from rangedock.analysis.montecarlo import counter_starts, random_start, run_generator
    from rangedock.sim.batch import simulate_batch

    for i, row in enumerate(mc.rows):
        # the navigator's own final state, flown again outside monte_carlo
        if engine == "loop":
            rng = run_generator(2, i)
            start = random_start(sc, 20.0, rng)
            navigator_docked = rd.simulate(sc.replace(uav_start=start), rng=rng).final_status.name == "DOCKED"
        else:
            start = counter_starts(sc, 2, [i], 20.0)
            res = simulate_batch(sc, start - sc.landmark.position(0, 0.0), stop_when_docked=False, seed=2,
                                 world_offset=i, kernel="numpy")
            navigator_docked = res.status_names[0] == "DOCKED"
        assert row.docked == navigator_docked, i
    assert mc.summary.docked >= 4
    assert mc.meta["docking_rule"] == rd.sim.trajectory.docking_rule(1.5, 1.0)


def test_the_result_names_the_estimator_and_no_start_radius():
    sc = rd.load_scenario("fig2d").replace(duration=5.0)
    mc = monte_carlo(sc, 2, 0)
    assert mc.estimator == "paper"
    assert mc.start_radius is None
    d = mc.to_dict(include_runs=False)
    assert d["estimator"] == "paper" and d["start_radius"] is None


@pytest.mark.parametrize("engine", ["loop", "batch"])
def test_a_short_range_timeout_faults_alike_in_both_engines(engine):
    # a noisy range that is often negative near the landmark, and a one-period timeout: the
    # batch engine bounds its rejections in a row by the timeout as the navigator does
    from rangedock.sim.sensors import GaussianRangeNoise, SensorChain

    sc = rd.load_scenario("fig2d").replace(range_sensor=SensorChain([GaussianRangeNoise(0.5)]), range_timeout=0.1,
                                           duration=60.0)
    mc = monte_carlo(sc, 20, 0, start_radius=3.0, engine=engine, kernel="numpy", window=10.0)
    faults = [r for r in mc.rows if r.status == "FAULT"]
    assert len(faults) >= 10, mc.summary.statuses
    assert all("rejected readings" in r.message for r in faults)
    if engine == "loop":
        assert all("range timeout" in r.message for r in faults)


def test_a_start_radius_beyond_the_navigators_reach_is_refused():
    sc = rd.load_scenario("fig2d")
    for engine in ("loop", "batch"):
        with pytest.raises(rd.ParameterError, match=r"start_radius \[m\] must be <= 10000"):
            monte_carlo(sc, 2, 0, start_radius=1e300, engine=engine)
    from rangedock.sim.batch import simulate_batch

    with pytest.raises(rd.ParameterError, match="beyond the navigator's max_distance"):
        simulate_batch(sc, [[2e4, 0.0]], 10)


_WITHOUT_NUMBA = """
import sys
sys.modules["numba"] = None  # as if numba were not installed
import rangedock as rd
from rangedock.analysis.montecarlo import monte_carlo
from rangedock.cli import main
res = monte_carlo(rd.load_scenario("fig2d_realistic").replace(duration=20.0), 2, 0, engine="auto")
print(res.meta["engine"], len(res.rows), sum(math.isfinite(r.final_distance) for r in res.rows))
print("exit", main(["montecarlo", "fig2d_realistic", "--runs", "2", "--engine", "batch", "--no-progress"]))
""".replace("import sys\n", "import math, sys\n", 1)


def test_without_numba_auto_flies_the_loop_and_batch_says_numba_is_missing():
    # the compiled estimator cores import numba at load: engine="auto" must fall back to the loop
    # (not fail), and --engine batch must name the missing numba in one line (exit 2)
    out = subprocess.run([sys.executable, "-c", _WITHOUT_NUMBA], capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "loop 2 2"
    assert lines[1] == "exit 2"
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "numba is not installed" in err[0] and "Traceback" not in out.stderr


@pytest.mark.parametrize("engine", ["auto", "loop", "batch"])
def test_kernel_worlds_is_refused_in_one_line(engine):
    # simulate_batch's kernel="worlds" is chosen by the batch engine itself: monte_carlo and run_one
    # refuse it (they would otherwise skip the numba check) whatever the engine
    sc = rd.load_scenario("fig2d").replace(duration=5.0)
    for call in (lambda: monte_carlo(sc, 2, 0, engine=engine, kernel="worlds"),
                 lambda: run_one(sc, 0, 0, engine=engine, kernel="worlds")):
        with pytest.raises(rd.ParameterError, match="kernel must be one of numba, numpy, got 'worlds'"):
            call()
