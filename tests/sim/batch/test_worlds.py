"""The per-world kernel against the one-world simulator: equal with ideal (and deterministic)
sensors for every compiled estimator, statistically equal stage by stage with random sensors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import rangedock as rd
from rangedock import estimators
from rangedock.analysis.montecarlo import monte_carlo, run_one
from rangedock.errors import ParameterError, ParameterWarning, ScenarioError
from rangedock.estimators import by_name, register_estimator
from rangedock.estimators.compiled import CompiledEstimator
from rangedock.sim import sensors as S
from rangedock.sim.batch import BatchResult, simulate_batch

pytest.importorskip("numba")

TOL = 1e-9


#: The estimators with a compiled core (rangedock.estimators.compiled).
ESTIMATORS = ["paper", "ekf", "recommended"]
#: Those held to 1e-9 in every world by the tests below that run them all alike (recommended
#: with ideal sensors: test_recommended_with_ideal_sensors_equals_simulate).
CONTINUOUS = ["paper", "ekf"]


def _load(name: str) -> rd.Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return rd.load_scenario(name)


def _assert_equals_simulate(sc: rd.Scenario, q0s: np.ndarray, r: BatchResult, estimator: str,
                            twin: bool = False, tol: float = TOL) -> None:
    """Every world of ``r`` equals rangedock.simulate with the Python estimator (``twin``: with the
    compiled core wrapped as an Estimator, which isolates the kernel's own navigator, sensors and
    plant from the core's agreement with the Python class)."""
    lm0 = sc.landmark.position(0, 0.0)
    for b, q0 in enumerate(q0s):
        world = sc.replace(uav_start=lm0 + q0)
        est = by_name(estimator, world.params)
        tr = rd.simulate(world, estimator=CompiledEstimator(est, sc.n_steps + 1) if twin else est)
        assert r.estimate is not None and r.relative_position is not None and r.command is not None
        np.testing.assert_allclose(r.relative_position[b], tr.relative_position, rtol=0, atol=tol)
        np.testing.assert_allclose(r.estimate[b], tr.estimate, rtol=0, atol=tol)
        np.testing.assert_allclose(r.command[b], tr.command, rtol=0, atol=tol)
        np.testing.assert_allclose(r.distance[b], tr.distance, rtol=0, atol=tol)
        m = tr.metrics()
        np.testing.assert_allclose(r.docking_time[b], m.docking_time, atol=tol)
        assert bool(r.docked[b]) == m.docked
        assert r.status[b] == tr.status[-1]
        assert r.rejections[b] == m.rejections
        assert r.max_command[b] == pytest.approx(np.max(np.linalg.norm(tr.command, axis=1)), abs=tol)


@pytest.mark.parametrize("estimator", CONTINUOUS)
@pytest.mark.parametrize("name", ["fig2d", "fig3", "journal_3d_ideal", "journal_relative"])
def test_ideal_worlds_equal_simulate_with_the_same_estimator(name: str, estimator: str) -> None:
    sc = _load(name).replace(duration=40.0)
    m = sc.params.dimension
    rng = np.random.default_rng(4)
    q0s = np.vstack([sc.uav_start - sc.landmark.position(0, 0.0), rng.uniform(-3, 3, (1, m)),
                     rng.uniform(-30, 30, (1, m))])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, kernel="worlds", estimator=estimator)
    assert r.meta["kernel"] == "worlds" and r.meta["estimator"] == estimator
    assert r.relative_position.shape == (3, sc.n_steps + 1, m)
    _assert_equals_simulate(sc, q0s, r, estimator, twin=True)
    _assert_equals_simulate(sc, q0s, r, estimator)


def test_matrix_gain_bounded_excitation_and_terminal_distance_equal_simulate() -> None:
    sc = _load("fig2d").replace(
        params={"estimator_gain": np.array([[10.0, 2.0], [2.0, 6.0]]), "terminal_distance": 1.5,
                "excitation_limit": 5.0},
        duration=60.0,
    )
    q0s = np.array([[-25.0, -32.0], [3.0, 1.0], [0.5, 0.2]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, kernel="worlds")
    assert r.status[2] == 2 and np.all(r.command[2] == 0.0)  # inside d_eps from the start
    _assert_equals_simulate(sc, q0s, r, "paper")
    simd = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False)
    np.testing.assert_allclose(r.estimate, simd.estimate, rtol=0, atol=TOL)


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("name", ["fig2d", "journal_3d_ideal"])
def test_deterministic_sensor_stages_equal_simulate(name: str, estimator: str) -> None:
    """A range bias and a 1 % scale error, a 3 Hz range rate and an odometry scale error draw no
    random number: every world equals simulate to 1e-9 for every compiled estimator, the empty
    periods of the slow sensor (no reading, no rejection) included."""
    sc = _load(name).replace(
        duration=40.0,
        range_sensor=S.SensorChain([S.RangeBias(0.23), S.RangeScale(0.01), S.RangeRate(rate_hz=3.0)]),
        odometry_sensor=S.SensorChain([S.OdometryScale([0.02, -0.03, 0.01][: _load(name).params.dimension])]),
    )
    m = sc.params.dimension
    q0s = np.vstack([sc.uav_start - sc.landmark.position(0, 0.0), np.random.default_rng(0).uniform(-30, 30, (4, m))])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, estimator=estimator)
    assert r.meta["kernel"] == "worlds"
    # recommended with a real bias: the biased fit of the first handful of 3 Hz ranges is
    # ill-conditioned, and rounding alone moves it (Python's own one-ulp self-gap); every world
    # is then held to ten times that, as tests/estimators/test_compiled.py does, else to 1e-9
    tol = TOL
    if estimator == "recommended":
        gap = _self_gap(sc, q0s, estimator)
        assert gap < 1e-7, f"recommended moves by {gap:.3g} m with one ulp of its ranges"  # not chaotic
        tol = max(TOL, 10.0 * gap)
    _assert_equals_simulate(sc, q0s, r, estimator, twin=True, tol=tol)
    _assert_equals_simulate(sc, q0s, r, estimator, tol=tol)


def _self_gap(sc: rd.Scenario, q0s: np.ndarray, estimator: str) -> float:
    """How far simulate's estimate moves when every range is one ulp longer or shorter [m]."""
    lm0 = sc.landmark.position(0, 0.0)
    gap = 0.0
    for q0 in q0s:
        world = sc.replace(uav_start=lm0 + q0)
        base = rd.simulate(world, estimator=by_name(estimator, world.params)).estimate
        for ulp in (2.0**-52, -(2.0**-52)):
            moved = world.replace(range_sensor=S.SensorChain([*world.range_sensor.models, S.RangeScale(ulp)]))
            other = rd.simulate(moved, estimator=by_name(estimator, world.params)).estimate
            gap = max(gap, float(np.max(np.abs(other - base))))
    return gap


@pytest.mark.parametrize("estimator", CONTINUOUS)
def test_quantisation_and_a_range_timeout_equal_simulate(estimator: str) -> None:
    """1 cm quantisation (round half to even in both) on top of the deterministic stages; then a
    sensor every 4th period with a 0.25 s timeout: FAULT by the range timeout, as the navigator."""
    sc = _load("fig2d").replace(
        duration=40.0,
        range_sensor=S.SensorChain([S.RangeBias(0.23), S.RangeQuantisation(0.01), S.RangeRate(rate_hz=3.0)]),
        odometry_sensor=S.SensorChain([S.OdometryScale([0.02, -0.03])]),
    )
    q0s = np.array([[-25.0, -32.0], [2.0, -1.5]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, estimator=estimator)
    _assert_equals_simulate(sc, q0s, r, estimator)
    slow = sc.replace(range_sensor=S.SensorChain([S.RangeRate(every=4)]), range_timeout=0.25)
    r = simulate_batch(slow, q0s, record="trajectory", stop_when_docked=False, estimator=estimator)
    assert np.all(r.status == 3) and np.all(r.rejections == 0)
    _assert_equals_simulate(slow, q0s, r, estimator)
    blind = sc.replace(range_sensor=S.SensorChain([S.RangeDropout(1.0)]), duration=10.0)
    rb = simulate_batch(blind, q0s, stop_when_docked=False, estimator=estimator)
    lm0 = sc.landmark.position(0, 0.0)
    for b, q0 in enumerate(q0s):  # the navigator's own words, but for the last rejected reading's reason
        assert r.fault_reason[b] == rd.simulate(slow.replace(uav_start=lm0 + q0)).meta["fault_reason"]
        assert r.fault_reason[b].startswith("range timeout: no accepted range for 0.3 s (3 periods")
        assert rd.simulate(blind.replace(uav_start=lm0 + q0)).meta["fault_reason"].startswith(rb.fault_reason[b])
        assert rb.fault_reason[b] == "50 consecutive rejected readings" and rb.rejections[b] == 101


@pytest.mark.parametrize(("name", "worlds"), [("fig2d", 24), ("journal_3d_ideal", 12)])
def test_recommended_with_ideal_sensors_equals_simulate(name: str, worlds: int) -> None:
    """recommended with exact ranges, from the scenario's start and random ones within 30 m: every
    world within 1e-9 of simulate with the Python class over the whole run, and of simulate
    driven by the same compiled core. (With the bias prior only in the criterion, not in the
    fit, the biased model's degenerate valley over the first handful of ranges made both
    implementations part by up to 1e-8 there.)"""
    sc = _load(name).replace(duration=40.0)
    m = sc.params.dimension
    q0s = np.vstack([sc.uav_start - sc.landmark.position(0, 0.0),
                     np.random.default_rng(0).uniform(-30, 30, (worlds, m))])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, estimator="recommended")
    assert r.meta["kernel"] == "worlds"
    _assert_equals_simulate(sc, q0s, r, "recommended", twin=True)
    _assert_equals_simulate(sc, q0s, r, "recommended")


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b| (nan rows dropped)."""
    a, b = np.sort(a[np.isfinite(a)]), np.sort(b[np.isfinite(b)])
    x = np.concatenate([a, b])
    return float(np.max(np.abs(np.searchsorted(a, x, "right") / a.size - np.searchsorted(b, x, "right") / b.size)))


_LOOP, _WORLDS = 80, 2000
#: KS critical value at alpha = 0.001 for n = 80 loop runs against m = 2000 worlds.
_CRIT = 1.95 * np.sqrt((_LOOP + _WORLDS) / (_LOOP * _WORLDS))

_STAGES = {
    # one stage each, set where its effect on the run is plain (the rejection counts or the error)
    "gaussian": ([S.GaussianRangeNoise(0.3)], []),
    "nlos_exponential": ([S.NLOSOutliers(0.2, 1.0)], []),
    "nlos_uniform": ([S.NLOSOutliers(0.3, 2.0, "uniform")], []),
    "gross_outliers": ([S.GrossOutliers(0.05)], []),
    "dropout": ([S.RangeDropout(0.2)], []),
    "burst_dropout": ([S.BurstDropout(0.1, 1.0)], []),
    "odometry_gaussian": ([], [S.GaussianOdometryNoise(0.02)]),
    "odometry_bias_drift": ([], [S.OdometryBiasDrift(1e-3, [0.002, -0.001])]),
    "odometry_dropout": ([], [S.OdometryDropout(0.1)]),
    "realistic": (list(S.realistic_uwb(nlos_probability=0.01, rate_hz=6.0).models),
                  list(S.drifting_odometry().models)),
}


def _mc(rng_models: list, odo_models: list, engine: str, runs: int) -> dict[str, np.ndarray]:
    sc = _load("fig2d").replace(uav_start=np.array([-8.0, 6.0]), duration=30.0,
                                range_sensor=S.SensorChain(rng_models), odometry_sensor=S.SensorChain(odo_models))
    res = monte_carlo(sc, runs, 3, window=10.0, engine=engine)
    assert res.meta["engine"] == engine
    return {n: res.column(n).astype(float) for n in ("final_distance", "rms_error", "rejections")}


@pytest.mark.parametrize("stage", sorted(_STAGES))
def test_each_random_stage_is_statistically_equal_to_the_loop(stage: str) -> None:
    """KS two-sample test at alpha = 0.001 on the final distance, the RMS error of the last 10 s and
    the rejection count after 30 s of fig2d, 80 runs of rangedock.simulate against 2000 worlds."""
    rm, om = _STAGES[stage]
    loop = _mc(rm, om, "loop", _LOOP)
    worlds = _mc(rm, om, "batch", _WORLDS)
    stats = {n: _ks(loop[n], worlds[n]) for n in loop}
    assert max(stats.values()) < _CRIT, stats
    if stage in ("dropout", "burst_dropout", "gross_outliers", "odometry_dropout"):
        assert worlds["rejections"].mean() > 5  # the stage is seen by the navigator


def test_the_stage_test_tells_a_wrong_stage_apart() -> None:
    """Negative control: the same test fails when the worlds' outlier rate is twice the loop's."""
    loop = _mc([S.GrossOutliers(0.05)], [], "loop", _LOOP)
    worlds = _mc([S.GrossOutliers(0.10)], [], "batch", _WORLDS)
    assert _ks(loop["rejections"], worlds["rejections"]) > _CRIT


def test_noise_does_not_depend_on_chunks_or_threads() -> None:
    sc = _load("fig2d_realistic").replace(duration=40.0)
    q0 = np.random.default_rng(0).uniform(-20, 20, (60, 2))
    whole = simulate_batch(sc, q0, stop_when_docked=False, window=10.0, threads=2)
    assert whole.meta["kernel"] == "worlds"
    rec = [simulate_batch(sc, q0[:9], record="trajectory", decimate=4, threads=th) for th in (1, 2, 3)]
    for r in rec[1:]:  # records of worlds that stop at different steps, joined back in order
        for name in ("estimate", "relative_position", "distance", "steps_run", "status"):
            np.testing.assert_array_equal(getattr(r, name), getattr(rec[0], name), err_msg=name)
    parts = [simulate_batch(sc, q0[i:j], stop_when_docked=False, window=10.0, world_offset=i, threads=1)
             for i, j in [(0, 7), (7, 60)]]
    for name in ("final_estimate", "final_relative_position", "rejections", "docking_time", "rms_error_window"):
        np.testing.assert_array_equal(getattr(whole, name), np.concatenate([getattr(p, name) for p in parts]))
    assert whole.rejections.sum() > 0
    other = simulate_batch(sc, q0, stop_when_docked=False, seed=1)
    assert not np.array_equal(other.final_estimate, whole.final_estimate)


def test_stop_when_docked_stops_each_world_at_its_first_passage() -> None:
    sc = _load("fig2d_realistic").replace(duration=60.0)
    q0 = np.array([[-10.0, 4.0], [0.3, 0.1], [-80.0, 60.0]])
    whole = simulate_batch(sc, q0, stop_when_docked=False, record="trajectory")
    stop = simulate_batch(sc, q0, record="trajectory")
    for b in range(3):
        below = np.flatnonzero(whole.distance[b] < sc.metrics_radius)
        if below.size == 0:
            assert not stop.docked[b] and stop.steps_run[b] == sc.n_steps
            continue
        k = int(below[0])
        assert stop.docked[b] and stop.steps_run[b] == k and stop.docking_time[b] == pytest.approx(k * 0.1)
        np.testing.assert_array_equal(stop.estimate[b, : k + 1], whole.estimate[b, : k + 1])
        assert np.all(np.isnan(stop.distance[b, k + 1 :]))


def test_bad_input_is_refused_naming_it() -> None:
    sc = _load("fig2d_realistic")

    class Custom(S.RangeModel):
        kind = "custom"

        def apply(self, value, true_distance, k, t, rng):
            return value

    with pytest.raises(ScenarioError, match="no compiled range sensor model 'custom'"):
        simulate_batch(sc.replace(range_sensor=S.SensorChain([Custom()])))
    with pytest.raises(ParameterError, match="kernel='numpy' flies the paper's estimator"):
        simulate_batch(sc, kernel="numpy")
    with pytest.raises(ParameterError, match=r"overrides \['max_speed'\] are not supported"):
        simulate_batch(sc, np.zeros((2, 2)) + 5.0, overrides={"max_speed": 1.0})
    with pytest.raises(ParameterError, match="unknown estimator 'nope'"):
        simulate_batch(sc, estimator="nope")
    with pytest.raises(ParameterError, match="estimator must be a registered name"):
        simulate_batch(sc, estimator=3)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="no core for estimator 'rls'|'rls'"):
        simulate_batch(_load("fig2d"), estimator="rls")
    with pytest.raises(ScenarioError, match="planar"):
        simulate_batch(_load("section6_experiment"), estimator="paper", kernel="worlds")


def test_per_world_gains_and_landmark_velocity_equal_simulate() -> None:
    sc = _load("fig2d").replace(duration=40.0)
    over = {"control_gain": np.array([5.0, 2.0]), "excitation_gain": np.array([4.0, 1.0]),
            "landmark_velocity": np.array([[0.0, 0.0], [0.1, -0.05]])}
    q0s = np.array([[-10.0, 4.0], [2.0, -3.0]])
    r = simulate_batch(sc, q0s, record="trajectory", stop_when_docked=False, overrides=over, kernel="worlds")
    lm = sc.landmark
    for b in range(2):
        moving = rd.sim.landmark.OrbitingLandmark(lm.location, np.zeros(2), np.zeros(2), np.zeros(2),
                                                  over["landmark_velocity"][b])
        world = sc.replace(landmark=moving, uav_start=moving.position(0, 0.0) + q0s[b],
                           params={"control_gain": float(over["control_gain"][b]),
                                   "excitation_gain": float(over["excitation_gain"][b])})
        tr = rd.simulate(world)
        np.testing.assert_allclose(r.estimate[b], tr.estimate, rtol=0, atol=TOL)
        np.testing.assert_allclose(r.relative_position[b], tr.relative_position, rtol=0, atol=TOL)


@pytest.mark.parametrize("estimator", ["ekf", "recommended"])
def test_compiled_estimators_with_realistic_sensors_are_statistically_equal_to_the_loop(estimator: str) -> None:
    """fig2d_realistic for 60 s from random starts within 20 m: 60 runs of rangedock.simulate against
    1000 worlds of the per-world kernel; KS at alpha = 0.001 on the final distance, the RMS error of
    the last 20 s and the docking time. The loop is Python's (its sensors, navigator and metrics)
    around the estimator's compiled core wrapped as an Estimator, at a fraction of the Python
    estimator's cost: CompiledEstimator flies the same closed loop as the Python estimator
    (tests/estimators/test_compiled.py), here checked on three of the loop's runs, so what is
    compared is the kernel's own sensors, navigator and metrics."""
    sc = _load("fig2d_realistic").replace(duration=60.0)
    with estimators._ESTIMATORS.restored():  # the name is this test's alone
        register_estimator(f"{estimator}-twin", lambda params, **o: CompiledEstimator(by_name(estimator, params, **o)))
        loop = monte_carlo(sc, 60, 5, start_radius=20.0, window=20.0, estimator=f"{estimator}-twin", engine="loop")
    for i in (0, 29, 59):  # the twin's runs are the Python estimator's (1e-8 m apart, measured)
        python = run_one(sc, 5, i, start_radius=20.0, window=20.0, estimator=estimator, engine="loop")
        assert abs(python.final_distance - loop.row(i).final_distance) <= 1e-6
        assert python.docking_time == pytest.approx(loop.row(i).docking_time, abs=0.1, nan_ok=True)  # a period
    batch = monte_carlo(sc, 1000, 5, start_radius=20.0, window=20.0, estimator=estimator)
    assert batch.meta["engine"] == "batch" and loop.meta["engine"] == "loop"
    crit = 1.95 * np.sqrt((60 + 1000) / (60 * 1000))
    stats = {n: _ks(loop.column(n).astype(float), batch.column(n).astype(float))
             for n in ("final_distance", "rms_error", "docking_time")}
    assert max(stats.values()) < crit, stats
    assert batch.summary.runs_with_nan == 0


def test_a_compiled_estimator_row_replays_alone() -> None:
    sc = _load("fig2d_realistic").replace(duration=40.0)
    batch = monte_carlo(sc, 10, 2, start_radius=30.0, window=10.0, estimator="recommended")
    assert batch.meta["engine"] == "batch" and batch.estimator == "recommended"
    for i in (0, 6, 9):
        assert run_one(sc, 2, i, start_radius=30.0, window=10.0, estimator="recommended").same_as(batch.row(i))
    paper = monte_carlo(sc, 10, 2, start_radius=30.0, window=10.0)
    assert [r.start for r in paper.rows] == [r.start for r in batch.rows]  # same starts, other estimator
    assert any(a.final_distance != b.final_distance for a, b in zip(paper.rows, batch.rows, strict=True))


def test_the_compile_notice_covers_the_per_world_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command line's "compiling the batch kernels" notice listens for run_worlds under the name
    "worlds", whose cold compile time benchmarks/montecarlo_estimators.py stores (the notice itself
    is tested end to end, on an empty cache, in tests/cli/test_montecarlo.py)."""
    import contextlib

    from rangedock.sim.batch import _worlds, compile_estimate, engine

    seen = []

    @contextlib.contextmanager
    def spy(ours, kernel):
        seen.append((ours, kernel))
        yield

    monkeypatch.setattr(engine, "_compile_notice", spy)
    simulate_batch(_load("fig2d_realistic"), steps=5, estimator="ekf")
    assert seen == [((_worlds.run_worlds,), "worlds")]
    assert compile_estimate("worlds") is not None and compile_estimate("worlds") > 0


def test_a_change_of_a_linked_module_drops_the_cached_kernel(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """numba keys each cached dispatcher of _worlds.py on _worlds.py alone: worlds.run keeps a stamp
    of the modules linked into them (every module of the estimator cores' folder, the constants they
    compile in, the random numbers...)
    and flushes every cached dispatcher of _worlds.py when the stamp changes; the stamp is written
    only once the kernel ran."""
    from types import ModuleType, SimpleNamespace

    from rangedock.sim.batch import worlds

    assert {"estimators/compiled", "estimators/constants.py"} <= set(worlds._LINKED)
    flushed: list[str] = []

    def dispatcher(name: str, module: str = "fake_worlds") -> SimpleNamespace:
        cache = SimpleNamespace(_cache_path=str(tmp_path), flush=lambda: flushed.append(name))
        return SimpleNamespace(_cache=cache, __module__=module)

    kernel = ModuleType("fake_worlds")
    for name in ("run_worlds", "_measure_range", "_measure_odometry", "_command"):
        setattr(kernel, name, dispatcher(name))
    kernel.normal_pair = dispatcher("normal_pair", module="elsewhere")  # imported: cached on its own source
    marker = tmp_path / worlds._MARKER
    per_call = ["_command", "_measure_odometry", "_measure_range", "run_worlds"]

    monkeypatch.setattr(worlds, "_FRESH", [])
    write = worlds._refresh_cache(kernel)  # first sight: flush them all, no stamp until the kernel ran
    assert sorted(flushed) == per_call and not marker.exists()
    monkeypatch.setattr(worlds, "_FRESH", [])
    assert worlds._refresh_cache(kernel) is not None  # the kernel failed last time: flush again
    assert len(flushed) == 8
    write()
    assert marker.is_file()
    monkeypatch.setattr(worlds, "_FRESH", [])
    assert worlds._refresh_cache(kernel) is None and len(flushed) == 8  # same sources: keep
    marker.write_text("another build\n")
    monkeypatch.setattr(worlds, "_FRESH", [])
    assert worlds._refresh_cache(kernel) is not None and len(flushed) == 12  # a changed stamp: flush
    monkeypatch.setattr(worlds, "_FRESH", [True])  # once per process
    marker.write_text("yet another\n")
    assert worlds._refresh_cache(kernel) is None and len(flushed) == 12
    monkeypatch.setattr(worlds, "_FRESH", [])  # a sourceless install (only .pyc): no stamp, no error
    assert worlds._refresh_cache(kernel, root=tmp_path / "no-sources") is None and len(flushed) == 12
    # a folder of _LINKED counts every module in it: an edit of any one of them flushes
    root = tmp_path / "src"
    for rel in worlds._LINKED:
        path = root / rel
        if rel.endswith(".py"):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("x = 1\n")
        else:
            path.mkdir(parents=True)
            for name in ("a.py", "b.py"):
                (path / name).write_text("y = 1\n")
    monkeypatch.setattr(worlds, "_FRESH", [])
    worlds._refresh_cache(kernel, root=root)()  # a new stamp: flush, then the kernel ran
    assert len(flushed) == 16
    monkeypatch.setattr(worlds, "_FRESH", [])
    assert worlds._refresh_cache(kernel, root=root) is None and len(flushed) == 16
    (root / "estimators" / "compiled" / "b.py").write_text("y = 2\n")
    monkeypatch.setattr(worlds, "_FRESH", [])
    assert worlds._refresh_cache(kernel, root=root) is not None and len(flushed) == 20


def test_a_paper_estimator_instance_with_its_own_settings_flies_them() -> None:
    """The SIMD kernels take the paper estimator's gain from the scenario: an instance with its own
    gain goes to the per-world kernel, which reads the instance (as rangedock.simulate does)."""
    from rangedock.estimators import PaperEstimator

    sc = _load("fig2d").replace(duration=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        slow = sc.replace(params={"estimator_gain": 1.0})
    q0s = np.array([[-25.0, -32.0], [30.0, 10.0], [5.0, -40.0]])
    own = simulate_batch(sc, q0s, estimator=PaperEstimator(slow.params))
    assert own.meta["per_world"]
    same = simulate_batch(slow, q0s, kernel="worlds")  # the scenario's gain 1.0, the same kernel
    np.testing.assert_array_equal(own.final_estimate, same.final_estimate)
    default = simulate_batch(sc, q0s)  # gain 10: not what the instance asked for
    assert not default.meta["per_world"]
    assert np.max(np.abs(own.final_estimate - default.final_estimate)) > 0.1
    # an instance with the scenario's settings stays on the SIMD kernel
    assert not simulate_batch(sc, q0s, estimator=PaperEstimator(sc.params)).meta["per_world"]
