"""The batch engine against the one-world simulator: equal with ideal sensors, statistically
equal with noise, independent of how worlds are chunked."""

from __future__ import annotations

import math
import pickle
import time
import tracemalloc
import warnings

import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ParameterError, ParameterWarning, ScenarioError
from rangedock.sim.batch import BatchResult, concatenate, simulate_batch
from rangedock.sim.landmark import CallableLandmark, OrbitingLandmark
from rangedock.sim.sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain

KERNELS = ["numba", "numpy"]
TOL = 1e-9


def _load(name: str) -> rd.Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)  # fig2a sits on the boundary of (10)
        return rd.load_scenario(name)


def _noisy(scenario: rd.Scenario, range_std: float = 0.1, odometry_std: float = 0.01) -> rd.Scenario:
    return scenario.replace(
        range_sensor=SensorChain([GaussianRangeNoise(range_std)]),
        odometry_sensor=SensorChain([GaussianOdometryNoise(odometry_std)]),
    )


def _starts(scenario: rd.Scenario, seed: int = 1) -> np.ndarray:
    """The scenario's start, two near starts (unsaturated from k = 0) and two far ones (saturated)."""
    m = scenario.params.dimension
    rng = np.random.default_rng(seed)
    own = scenario.uav_start - scenario.landmark.position(0, 0.0)
    return np.vstack([own, rng.uniform(-3, 3, (2, m)), rng.uniform(-40, 40, (2, m))])


#: rangedock.simulate's trajectories by the pickled scenario they fly: each test compares both
#: kernels with the same worlds, and simulate is deterministic (its noise seeded by the scenario).
_SIMULATED: dict[bytes, rd.Trajectory] = {}


def _simulated(scenario: rd.Scenario) -> rd.Trajectory:
    try:
        key = pickle.dumps(scenario)
    except (pickle.PicklingError, AttributeError, TypeError):  # a landmark of a local function, say
        return rd.simulate(scenario)
    if key not in _SIMULATED:
        _SIMULATED[key] = rd.simulate(scenario)
    return _SIMULATED[key]


def _assert_equals_simulate(scenario: rd.Scenario, q0s: np.ndarray, result: BatchResult) -> None:
    lm0 = scenario.landmark.position(0, 0.0)
    for b, q0 in enumerate(q0s):
        tr = _simulated(scenario.replace(uav_start=lm0 + q0))
        assert result.relative_position is not None and result.estimate is not None
        np.testing.assert_allclose(result.relative_position[b], tr.relative_position, rtol=0, atol=TOL)
        np.testing.assert_allclose(result.estimate[b], tr.estimate, rtol=0, atol=TOL)
        np.testing.assert_allclose(result.command[b], tr.command, rtol=0, atol=TOL)
        np.testing.assert_allclose(result.distance[b], tr.distance, rtol=0, atol=TOL)
        m = tr.metrics()
        assert result.final_error[b] == pytest.approx(m.final_error, abs=TOL)
        assert result.final_distance[b] == pytest.approx(m.final_distance, abs=TOL)
        assert result.initial_distance[b] == pytest.approx(m.initial_distance, abs=TOL)
        np.testing.assert_allclose(result.docking_time[b], m.docking_time, atol=1e-9)
        np.testing.assert_allclose(result.time_ratio[b], m.time_ratio, atol=1e-9)
        assert bool(result.docked[b]) == m.docked
        assert result.status[b] == tr.status[-1]
        assert result.max_command[b] == pytest.approx(np.max(np.linalg.norm(tr.command, axis=1)), abs=TOL)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("name", ["fig2d", "fig2a", "fig3", "journal_3d_ideal", "journal_relative"])
def test_ideal_worlds_equal_simulate_over_the_whole_trajectory(name: str, kernel: str) -> None:
    sc = _load(name)
    q0s = _starts(sc)
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, kernel=kernel)
    assert r.relative_position.shape == (5, sc.n_steps + 1, sc.params.dimension)
    _assert_equals_simulate(sc, q0s, r)


@pytest.mark.parametrize("kernel", KERNELS)
def test_matrix_gain_bounded_excitation_and_terminal_distance_equal_simulate(kernel: str) -> None:
    sc = _load("fig2d").replace(
        params={
            "estimator_gain": np.array([[10.0, 2.0], [2.0, 6.0]]),
            "terminal_distance": 1.5,
            "excitation_limit": 5.0,
        },
        duration=60.0,
    )
    q0s = np.array([[-25.0, -32.0], [3.0, 1.0], [0.5, 0.2], [12.0, -4.0]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, kernel=kernel)
    # [0.5, 0.2] starts inside d_eps: DOCKED at once, zero command for the whole run
    assert r.status[2] == 2 and np.all(r.command[2] == 0.0)
    _assert_equals_simulate(sc, q0s, r)


@pytest.mark.parametrize("kernel", KERNELS)
def test_per_world_overrides_equal_simulate_with_replaced_params(kernel: str) -> None:
    sc = _load("fig2d").replace(duration=50.0)
    over = {
        "estimator_gain": np.array([10.0, 3.0, 50.0, 150.0]),
        "control_gain": np.array([5.0, 2.0, 8.0, 5.0]),
        "excitation_gain": np.array([4.0, 1.0, 6.0, 0.5]),
        "max_speed": np.array([0.75, 1.0, 0.5, 0.3]),
    }
    q0s = np.array([[-10.0, 4.0], [2.0, -3.0], [-6.0, -6.0], [8.0, 1.0]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, overrides=over, kernel=kernel)
    lm0 = sc.landmark.position(0, 0.0)
    for b in range(4):
        params = {k: float(v[b]) for k, v in over.items()}
        tr = rd.simulate(sc.replace(params=params, uav_start=lm0 + q0s[b]))
        np.testing.assert_allclose(r.estimate[b], tr.estimate, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.relative_position[b], tr.relative_position, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.command[b], tr.command, rtol=0, atol=TOL)
        assert r.time_ratio[b] == pytest.approx(tr.metrics().time_ratio, abs=1e-9, nan_ok=True)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("name", ["fig2d", "fig3"])
def test_per_world_landmark_velocity_equals_simulate_with_that_landmark(name: str, kernel: str) -> None:
    sc = _load(name).replace(duration=60.0)
    vel = np.array([[0.0, 0.0], [0.1, -0.05], [-0.3, 0.2]])
    q0s = np.array([[-10.0, 4.0], [2.0, -3.0], [-6.0, -6.0]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, overrides={"landmark_velocity": vel},
                       kernel=kernel)
    lm = sc.landmark
    for b in range(3):
        if isinstance(lm, OrbitingLandmark):
            moving = OrbitingLandmark(lm.initial, lm.amplitude, lm.angular_rate, lm.phase, vel[b])
        else:
            moving = OrbitingLandmark(lm.location, np.zeros(2), np.zeros(2), np.zeros(2), vel[b])
        world = sc.replace(landmark=moving, uav_start=moving.position(0, 0.0) + q0s[b])
        tr = rd.simulate(world)
        np.testing.assert_allclose(r.relative_position[b], tr.relative_position, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.estimate[b], tr.estimate, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.distance[b], tr.distance, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.final_relative_position[b], tr.relative_position[-1], rtol=0, atol=TOL)


@pytest.mark.parametrize("kernel", KERNELS)
def test_early_exit_stops_each_world_at_first_passage(kernel: str) -> None:
    sc = _load("fig2d")  # d_eps = 0: the criterion is the true distance below metrics_radius = 1 m
    q0s = np.array([[-25.0, -32.0], [3.0, 1.0], [0.3, 0.1], [-80.0, 60.0]])
    r = simulate_batch(sc, q0s, record="trajectory", kernel=kernel)
    lm0 = sc.landmark.position(0, 0.0)
    for b in range(4):
        tr = rd.simulate(sc.replace(uav_start=lm0 + q0s[b]))
        below = np.flatnonzero(tr.distance < sc.metrics_radius)
        if below.size == 0:  # the far start cannot arrive in 150 s at 0.75 m/s
            assert not r.docked[b] and np.isnan(r.docking_time[b]) and r.steps_run[b] == sc.n_steps
            continue
        k = int(below[0])
        assert r.docked[b] and r.steps_run[b] == k and r.docking_time[b] == pytest.approx(k * sc.params.period)
        np.testing.assert_allclose(r.final_relative_position[b], tr.relative_position[k], atol=TOL)
        np.testing.assert_allclose(r.final_estimate[b], tr.estimate[k], atol=TOL)
        assert np.all(np.isnan(r.distance[b, k + 1 :])) and not np.any(np.isnan(r.distance[b, : k + 1]))
    assert r.steps_run[2] == 0  # started inside the radius


@pytest.mark.parametrize("kernel", KERNELS)
def test_early_exit_with_terminal_distance_matches_simulate_stop_when_docked(kernel: str) -> None:
    sc = _load("fig2d").replace(params={"terminal_distance": 1.5})
    q0s = np.array([[-25.0, -32.0], [6.0, 2.0]])
    r = simulate_batch(sc, q0s, kernel=kernel)
    lm0 = sc.landmark.position(0, 0.0)
    for b in range(2):
        tr = rd.simulate(sc.replace(uav_start=lm0 + q0s[b]), stop_when_docked=True)
        assert tr.final_status is rd.NavigatorStatus.DOCKED and r.status[b] == 2 and r.docked[b]
        assert r.steps_run[b] == tr.n_steps
        np.testing.assert_allclose(r.final_relative_position[b], tr.relative_position[-1], atol=TOL)


@pytest.mark.parametrize("stop", [False, True])
def test_the_general_kernel_gives_the_same_worlds_on_any_number_of_threads(stop: bool) -> None:
    # run_batch over several shares (600 worlds: 5 blocks; guided shares on 2 and 3 threads), with
    # noise keyed by the world's index, per-world gains and landmark drift sliced per share,
    # records joined back in order, a world offset, and (stop) worlds that end at different steps
    pytest.importorskip("numba")
    sc = _noisy(_load("fig2d")).replace(duration=25.0)
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-8, 8, (600, 2))
    over = {"estimator_gain": rng.uniform(5.0, 20.0, 600), "landmark_velocity": rng.uniform(-0.05, 0.05, (600, 2))}
    kw = {"stop_when_docked": stop, "record": "trajectory", "decimate": 5, "overrides": over, "world_offset": 17}
    one = simulate_batch(sc, q0, threads=1, **kw)
    assert one.meta["kernel"] == "numba" and not one.meta["per_world"]
    for threads in (2, 3):
        many = simulate_batch(sc, q0, threads=threads, **kw)
        for name in ("estimate", "relative_position", "command", "distance", "final_distance", "docking_time",
                     "rejections", "steps_run", "status"):
            np.testing.assert_array_equal(getattr(many, name), getattr(one, name), err_msg=f"{name}, {threads}")
    if stop:
        assert len(set(one.steps_run.tolist())) > 10  # the worlds stop at many different steps
    # the noise is the world's: another offset gives other noise
    other = simulate_batch(sc, q0, threads=2, **(kw | {"world_offset": 18}))
    assert not np.array_equal(other.estimate, one.estimate)


def test_noise_does_not_depend_on_chunks_threads_or_kernel() -> None:
    sc = _noisy(_load("fig2d")).replace(duration=30.0)
    q0 = np.random.default_rng(0).uniform(-6, 6, (90, 2))
    kw = {"stop_when_docked": False, "record": "trajectory", "decimate": 7}
    whole = simulate_batch(sc, q0, **kw)
    parts = concatenate(
        [simulate_batch(sc, q0[i:j], world_offset=i, threads=1, **kw) for i, j in [(0, 5), (5, 70), (70, 90)]]
    )
    for name in ("estimate", "relative_position", "command", "distance", "final_distance", "docking_time"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(parts, name))
    np.testing.assert_array_equal(whole.rejections, parts.rejections)
    assert whole.rejections.sum() > 0  # the test reaches the navigator's rejection of negative ranges
    numpy = simulate_batch(sc, q0, kernel="numpy", **kw)
    np.testing.assert_allclose(numpy.estimate, whole.estimate, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(numpy.rejections, whole.rejections)
    other_seed = simulate_batch(sc, q0, seed=sc.seed + 1, **kw)
    assert not np.allclose(other_seed.estimate, whole.estimate)


def test_noisy_3d_moving_landmark_with_early_exit_matches_numpy_and_chunks() -> None:
    sc = _load("journal_3d_noisy").replace(params={"terminal_distance": 2.0, "project_estimate": False})
    q0 = np.random.default_rng(3).uniform(-50, 50, (40, 3))  # some dock within 60 s, some do not
    whole = simulate_batch(sc, q0, 600, record="trajectory", decimate=5)
    assert 0 < whole.docked.sum() < 40 and np.all(whole.status[whole.docked] == 2)
    assert np.all(whole.steps_run[whole.docked] < 600)
    numpy = simulate_batch(sc, q0, 600, record="trajectory", decimate=5, kernel="numpy")
    np.testing.assert_array_equal(numpy.steps_run, whole.steps_run)
    np.testing.assert_allclose(numpy.estimate, whole.estimate, rtol=0, atol=1e-8)
    parts = concatenate([simulate_batch(sc, q0[i:i + 8], 600, record="trajectory", decimate=5, world_offset=i)
                         for i in range(0, 40, 8)])
    np.testing.assert_array_equal(parts.estimate, whole.estimate)
    np.testing.assert_array_equal(parts.docking_time, whole.docking_time)


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b|."""
    a, b = np.sort(a), np.sort(b)
    x = np.concatenate([a, b])
    fa = np.searchsorted(a, x, side="right") / a.size
    fb = np.searchsorted(b, x, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def test_noisy_batch_is_statistically_equal_to_simulate() -> None:
    """KS two-sample test at alpha = 0.001 (critical D = 1.95 sqrt((n+m)/(n m)) = 0.197 for
    n = 100 simulate runs and m = 4000 worlds) on the final distance, the final ||q_tilde|| and the
    RMS ||q_tilde|| of the last 10 s, after 30 s of fig2d with range noise 0.1 m and odometry
    noise 0.01 m. Negative controls: doubling either noise must fail the same test."""
    sc = _noisy(_load("fig2d")).replace(uav_start=np.array([-8.0, 6.0]), duration=30.0)
    sims = [rd.simulate(sc, rng=np.random.default_rng(s)) for s in range(100)]
    ref = {
        "final_distance": np.array([t.distance[-1] for t in sims]),
        "final_error": np.array([np.linalg.norm(t.error[-1]) for t in sims]),
        "rms": np.array([np.sqrt(np.mean(np.sum(t.error[-100:] ** 2, axis=1))) for t in sims]),
    }
    crit = 1.95 * np.sqrt((100 + 4000) / (100 * 4000))

    def stats(**over: float) -> dict[str, float]:
        r = simulate_batch(sc, np.tile([-8.0, 6.0], (4000, 1)), stop_when_docked=False, record="trajectory",
                           overrides=over)
        err = r.estimate - r.relative_position
        got = {
            "final_distance": r.final_distance,
            "final_error": r.final_error,
            "rms": np.sqrt(np.mean(np.sum(err[:, -100:] ** 2, axis=2), axis=1)),
        }
        return {k: _ks(ref[k], got[k]) for k in ref}

    same = stats()
    assert max(same.values()) < crit, same
    assert max(stats(odometry_std=0.02).values()) > crit
    assert max(stats(range_std=0.2).values()) > crit


def test_unsupported_features_raise_naming_them() -> None:
    with pytest.raises(ScenarioError, match="planar.*rangedock.simulate"):
        simulate_batch(_load("section6_experiment"))
    sc = _load("fig2d")
    moving = sc.replace(landmark=CallableLandmark(lambda k, t: np.array([0.01 * t, 0.0]), 2))
    with pytest.raises(ScenarioError, match="CallableLandmark.*rangedock.simulate"):
        simulate_batch(moving)
    two = sc.replace(range_sensor=SensorChain([GaussianRangeNoise(0.1), GaussianRangeNoise(0.1)]))
    with pytest.raises(ParameterError, match="kernel='numpy' flies the paper's estimator with ideal or Gaussian"):
        simulate_batch(two, kernel="numpy")  # the numba kernel flies it per world (test_worlds.py)
    with pytest.raises(ParameterError, match="unknown override.*'period'"):
        simulate_batch(sc, overrides={"period": np.ones(1)})
    with pytest.raises(ParameterError, match=r"overrides\['control_gain'\] must be > 0"):
        simulate_batch(sc, np.zeros((2, 2)), overrides={"control_gain": np.array([1.0, -1.0])})
    with pytest.raises(ParameterError, match=r"shape \(B, 2\)"):
        simulate_batch(sc, np.zeros((4, 3)))
    with pytest.raises(ParameterError, match="kernel"):
        simulate_batch(sc, kernel="cuda")  # type: ignore[arg-type]


def test_summary_memory_does_not_grow_with_steps() -> None:
    sc = _load("fig2d")
    q0 = np.random.default_rng(2).uniform(-30, 30, (2000, 2))
    peaks = []
    for steps in (100, 20_000):
        simulate_batch(sc, q0[:10], steps, stop_when_docked=False)  # compiled before measuring
        tracemalloc.start()
        r = simulate_batch(sc, q0, steps, stop_when_docked=False)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert r.steps_run.max() == steps and r.relative_position is None
    assert peaks[1] < 1.05 * peaks[0] + 4096, peaks
    assert peaks[1] < 2_000 * 400  # O(B): a few hundred bytes per world, nothing per step


def test_result_to_dict_and_concatenate() -> None:
    sc = _load("fig2d")
    q0 = np.array([[-5.0, 2.0], [300.0, 0.0], [1.0, 1.0]])
    r = simulate_batch(sc, q0, 400, record="trajectory", decimate=100)
    assert r.t is not None and r.t.tolist() == pytest.approx([0.0, 10.0, 20.0, 30.0, 40.0])
    d = r.to_dict()
    assert d["docked"] == [True, False, True] and d["docking_time"][1] is None
    assert list(r.status_names) == ["RUNNING", "RUNNING", "RUNNING"]
    assert r.success_rate == pytest.approx(2 / 3)
    both = concatenate([r, r])
    assert both.n_worlds == 6 and both.estimate.shape == (6, 5, 2)
    with pytest.raises(ValueError, match="recorded in some chunks"):
        concatenate([r, simulate_batch(sc, q0, 400)])
    assert np.all(r.max_command <= sc.params.max_speed + 1e-12)


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_final_window_metrics_equal_trajectory_metrics(kernel):
    """rms_error_window / mean_distance_window are Trajectory.metrics' final-window values."""
    sc = rd.load_scenario("fig2c").replace(duration=60.0)
    starts = np.array([[-25.0, -32.0], [10.0, 3.0], [4.0, -1.0]])
    res = simulate_batch(sc, starts, stop_when_docked=False, window=17.3, kernel=kernel)
    for b, q0 in enumerate(starts):
        tr = rd.simulate(sc.replace(uav_start=q0))
        m = tr.metrics(window=17.3)
        assert res.rms_error_window[b] == pytest.approx(m.rms_error_window, rel=1e-9)
        assert res.mean_distance_window[b] == pytest.approx(m.mean_distance_window, rel=1e-9)
    plain = simulate_batch(sc, starts, stop_when_docked=False, kernel=kernel)
    assert plain.rms_error_window is None
    np.testing.assert_array_equal(plain.final_distance, res.final_distance)
    with pytest.raises(rd.ParameterError, match="window must be a number > 0"):
        simulate_batch(sc, starts, window=0.0, kernel=kernel)


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_a_diverging_gain_fails_cleanly_as_in_simulate(kernel):
    """Far outside (9) the estimate grows without bound. Both engines report a world that does not
    dock, with finite numbers and no warning; where float64 overflows they part ways (the
    navigator undoes the overflowed update and FAULTs, the batch engine's command saturates to
    zero), as docs/batch-engine.md says."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        sc = rd.load_scenario("fig2d").replace(params={"estimator_gain": 1e6, "enforce_conditions": False})
    tr = rd.simulate(sc)
    assert tr.final_status.name == "FAULT" and not tr.metrics().docked
    res = simulate_batch(sc, stop_when_docked=False, kernel=kernel)
    assert not res.docked[0] and res.final_error[0] > 1e100
    assert np.all(np.isfinite(res.final_estimate)) and np.isfinite(res.final_distance[0])


# -- one definition of "docked" (issue 8, item 4) ------------------------------------------------


@pytest.mark.parametrize("stop", [False, True])
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("name", ["fig2d", "fig3"])
def test_terminal_distance_docked_flags_and_times_equal_simulate(name: str, kernel: str, stop: bool) -> None:
    """With d_eps > 0 a world is docked when its navigator declares DOCKED, at that time, in
    both stopping modes; here d_eps = 1.5 m lies above the scenario's 1 m radius (fig2d: the
    UAV hovers between 1 and 1.5 m) and fig3's landmark orbits away from the hovering UAV."""
    sc = _load(name).replace(params={"terminal_distance": 1.5}, docking_radius=1.0, duration=80.0)
    q0s = _starts(sc)
    r = simulate_batch(sc, q0s, stop_when_docked=stop, kernel=kernel)
    assert r.meta["docking_rule"] == rd.sim.trajectory.docking_rule(1.5, 1.0)
    assert r.docking_radius == 1.5
    lm0 = sc.landmark.position(0, 0.0)
    n_docked = 0
    for b, q0 in enumerate(q0s):
        tr = rd.simulate(sc.replace(uav_start=lm0 + q0), stop_when_docked=stop)
        m = tr.metrics()
        assert bool(r.docked[b]) == m.docked == (tr.final_status is rd.NavigatorStatus.DOCKED)
        np.testing.assert_allclose(r.docking_time[b], m.docking_time, atol=TOL)
        np.testing.assert_allclose(r.time_ratio[b], m.time_ratio, atol=TOL)
        assert r.status[b] == tr.status[-1]
        n_docked += m.docked
    assert n_docked >= 3  # the test compares docked worlds, not only failures


def test_median_skips_undefined_rows_and_counts_them() -> None:
    sc = _load("fig2d").replace(duration=60.0)
    q0s = np.array([[-10.0, 4.0], [0.3, 0.1], [8.0, -6.0], [-80.0, 60.0]])  # inside; cannot arrive
    r = simulate_batch(sc, q0s, kernel="numpy")
    assert np.isnan(np.median(r.time_ratio))
    m = r.median("time_ratio")
    assert (m.used, m.skipped) == (2, 2)
    assert m.value == pytest.approx(np.median(r.time_ratio[[0, 2]]))
    s = r.summary()
    assert s["worlds"] == 4 and s["docked"] == 3 and s["time_ratio"]["skipped"] == 2
    assert s["docking_rule"] == r.meta["docking_rule"]
    with pytest.raises(ValueError, match="time_ratio"):
        r.median("nope")


def test_columns_and_dataframe_name_their_units() -> None:
    pd = pytest.importorskip("pandas")
    sc = _load("fig2d")
    r = simulate_batch(sc, np.array([[-12.0, 9.0], [0.2, 0.1], [30.0, -4.0]]), 400, window=10.0,
                       world_offset=5, kernel="numpy")
    df = r.to_dataframe()
    assert isinstance(df, pd.DataFrame) and len(df) == 3
    assert list(df["world"]) == [5, 6, 7]
    for name in ("docking_time_s", "final_distance_m", "final_error_m", "max_command_mps", "q_x_m", "qhat_y_m",
                 "rms_error_window_m", "initial_distance_m"):
        assert name in df.columns, name
    np.testing.assert_array_equal(df["final_distance_m"].to_numpy(), r.final_distance)
    assert set(df["status"]) <= {"WAITING", "RUNNING", "DOCKED", "FAULT"}


@pytest.mark.parametrize("window", [None, 20.0])
def test_the_small_kernel_of_the_common_case_equals_the_numpy_kernel_and_simulate(window) -> None:
    # fig2d in summary mode (2D, ideal, shared gains, d_eps = 0) takes run_batch_plain: it must
    # give what run_batch / the numpy kernel / rangedock.simulate give
    pytest.importorskip("numba")
    from rangedock.sim.batch import engine
    from rangedock.sim.batch.problem import make_problem

    sc = _load("fig2d")
    q0 = np.random.default_rng(1).uniform(-30.0, 30.0, (6, 2))
    prob = make_problem(sc, q0, stop_when_docked=False, window=window)
    assert engine._plain(prob, engine._per_world_parameters(prob), 0)
    fast = simulate_batch(sc, q0, stop_when_docked=False, window=window)
    ref = simulate_batch(sc, q0, stop_when_docked=False, window=window, kernel="numpy")
    for name in ("final_relative_position", "final_estimate", "docking_time", "time_ratio", "max_command",
                 "status", "rejections", "steps_run", "rms_error_window", "mean_distance_window"):
        a, b = getattr(fast, name), getattr(ref, name)
        if a is None:
            assert b is None and window is None, name
            continue
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL, err_msg=name)
    for i in range(2):
        tr = rd.simulate(sc.replace(uav_start=sc.landmark.position(0, 0.0) + q0[i]))
        np.testing.assert_allclose(fast.final_relative_position[i], tr.relative_position[-1], rtol=0, atol=TOL)
        assert fast.docking_time[i] == pytest.approx(tr.metrics().docking_time, abs=TOL)


def test_the_small_kernel_gives_the_same_worlds_on_any_number_of_threads() -> None:
    # run_batch_plain is serial; the engine cuts the worlds into shares of whole blocks, one or
    # more per thread, and the shares must cover every world once (the output starts
    # uninitialised): 1,000 worlds are 7 full blocks and one of 104
    pytest.importorskip("numba")
    import numba

    from rangedock.sim.batch import BLOCK

    sc = _load("fig2d")
    q0 = np.random.default_rng(7).uniform(-30.0, 30.0, (1000, 2))
    assert q0.shape[0] % BLOCK != 0
    runs = {th: simulate_batch(sc, q0, 300, stop_when_docked=False, window=10.0, threads=th)
            for th in sorted({1, 2, int(numba.config.NUMBA_NUM_THREADS)})}
    ref = simulate_batch(sc, q0, 300, stop_when_docked=False, window=10.0, kernel="numpy")
    for r in runs.values():
        for name in ("final_relative_position", "final_estimate", "max_command", "status", "steps_run",
                     "rms_error_window", "initial_distance"):
            a, b = getattr(r, name), getattr(runs[1], name)
            np.testing.assert_array_equal(a, b, err_msg=name)
            np.testing.assert_allclose(a, getattr(ref, name), rtol=0, atol=TOL, err_msg=name)


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("n_worlds", [1, 127, 128, 1000, 100_000])
def test_shares_cover_every_world_once_in_whole_blocks(threads, n_worlds) -> None:
    from rangedock.sim.batch import BLOCK, shares

    seen: list[tuple[int, int]] = []

    def run(w0: int, w1: int) -> tuple[int, int]:
        if w0 == w1:  # the warm-up call on the calling thread (a kernel compiles there)
            return (w0, w1)
        if w0 == 0:
            time.sleep(0.02)  # the first share finishes last
        seen.append((w0, w1))
        return (w0, w1)

    out = shares.in_shares(n_worlds, threads, run, BLOCK)
    assert sorted(out) == sorted(seen) and len(out) == len(seen)  # every share run once
    assert out == sorted(out)  # results in share order, whichever finished first
    assert out[0][0] == 0 and out[-1][1] == n_worlds
    assert all(a[1] == b[0] for a, b in zip(out, out[1:], strict=False))
    assert all(w0 < w1 and w0 % BLOCK == 0 for w0, w1 in out)
    sizes = [w1 - w0 for w0, w1 in out]
    assert sizes == sorted(sizes, reverse=True)  # guided: large first, small last
    if threads > 1 and n_worlds >= 100 * BLOCK:
        assert sizes[0] <= n_worlds // (2 * threads) + BLOCK and sizes[-1] <= BLOCK
        assert len(out) <= 4 * threads * math.log(n_worlds / BLOCK)  # a few dozen calls, not one per block


def test_an_error_in_a_worker_thread_reaches_the_caller() -> None:
    import threading

    from rangedock.sim.batch import shares

    ran: list[int] = []

    def run(w0: int, w1: int) -> None:
        if w0 == w1:
            return
        if threading.current_thread() is not threading.main_thread():
            raise ValueError(f"share {w0} in a worker")
        time.sleep(0.01)
        ran.append(w0)

    with pytest.raises(ValueError, match="in a worker"):
        shares.in_shares(10_000, 2, run, 1)
    assert len(ran) < len(shares.share_edges(10_000, 2, 1)) - 2  # no share is taken after the error


def test_a_kernel_compiles_on_the_calling_thread() -> None:
    # the first call has no worlds and runs on the caller (Ctrl-C reaches a compile there)
    import threading

    from rangedock.sim.batch import shares

    calls: list[tuple[int, int, bool]] = []
    shares.in_shares(1000, 2, lambda w0, w1: calls.append((w0, w1, threading.current_thread() is
                                                            threading.main_thread())), 1)
    assert calls[0] == (0, 0, True)


def test_the_named_kernel_arguments_are_the_kernels_parameters_in_order() -> None:
    """The engine calls the compiled kernels with ``*KernelArgs`` and ``*PlainArgs, w0, w1, out``: a
    field renamed, dropped or moved in either would hand a kernel the wrong value, so the two are
    held to the kernels' own parameter lists."""
    import inspect

    pytest.importorskip("numba")
    from rangedock.sim.batch import _numba, engine

    assert engine.KernelArgs._fields == tuple(inspect.signature(_numba.run_batch.py_func).parameters)
    assert (*engine.PlainArgs._fields, "w0", "w1", "out") == tuple(
        inspect.signature(_numba.run_batch_plain.py_func).parameters)
    assert all(f in engine.KernelArgs._fields for f in engine._PLAIN_FROM)
    assert len(engine._PLAIN_FROM) == len(engine.PlainArgs._fields)


def test_a_share_of_the_kernel_arguments_cuts_every_per_world_row_and_moves_the_noise_streams() -> None:
    from rangedock.sim.batch import engine
    from rangedock.sim.batch.problem import make_problem

    sc = rd.load_scenario("fig2d")
    q0s = np.arange(20.0).reshape(10, 2)
    prob = make_problem(sc, q0s, 10, record="summary", decimate=1, stop_when_docked=True, seed=None,
                        world_offset=7, overrides={"control_gain": np.linspace(1.0, 2.0, 10)}, window=None,
                        gaussian_only=True)
    args = engine._kernel_args(prob, engine._per_world_parameters(prob), 0)
    part = args.share(3, 6)
    np.testing.assert_array_equal(part.q0_in, q0s[3:6])
    np.testing.assert_array_equal(part.beta_in, np.linspace(1.0, 2.0, 10)[3:6])
    assert part.gain_in.shape == (3,) and part.world_offset == 10 and part.drift_in is None
    assert part._replace(q0_in=None, gain_in=None, beta_in=None, exc_in=None, umax_in=None, range_std_in=None,
                         odo_std_in=None, world_offset=None) == args._replace(
        q0_in=None, gain_in=None, beta_in=None, exc_in=None, umax_in=None, range_std_in=None, odo_std_in=None,
        world_offset=None)  # everything else is the whole run's
