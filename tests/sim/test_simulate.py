import warnings

import numpy as np
import pytest

import rangedock as rd
from rangedock import DockingNavigator, NavigatorStatus
from rangedock.sim import CallableLandmark, GaussianOdometryNoise, GaussianRangeNoise, SensorChain


def load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rd.ParameterWarning)
        return rd.load_scenario(name)


def test_by_hand_equals_simulate_exactly():
    """Driving DockingNavigator over the plant (2) by hand gives simulate's trajectory."""
    sc = load("fig3")
    tr = rd.simulate(sc)
    p = sc.params
    nav = DockingNavigator(p, sc.initial_estimate)
    pos = sc.uav_start.copy()
    star = lambda k: sc.landmark.position(k, k * p.period)  # noqa: E731
    u = nav.start(np.linalg.norm(pos - star(0)))
    est = [nav.estimate.copy()]
    cmds = [u]
    positions = [pos.copy()]
    for k in range(1, sc.n_steps + 1):
        phi = p.period * u
        pos = pos + phi
        u = nav.step(np.linalg.norm(pos - star(k)), phi)
        est.append(nav.estimate.copy())
        cmds.append(u)
        positions.append(pos.copy())
    np.testing.assert_array_equal(tr.estimate, np.array(est))
    np.testing.assert_array_equal(tr.command, np.array(cmds))
    np.testing.assert_array_equal(tr.uav_position, np.array(positions))


@pytest.mark.parametrize("name", ["fig2a", "fig2b", "fig2c", "fig2d"])
def test_the_four_static_cases_dock(name):
    tr = rd.simulate(load(name))
    m = tr.metrics()
    assert m.docked and tr.distance[-1] < 1.0
    assert np.all(np.linalg.norm(tr.command, axis=1) <= 0.75)
    assert np.all(np.diff(tr.lyapunov) <= 1e-9 * tr.lyapunov[0])  # (12), ideal sensors


def test_fig2_boundary_cases_warn_outside_the_proven_region():
    for name in ("fig2a", "fig2b"):
        with pytest.warns(rd.ParameterWarning, match=r"condition \(10\)"):
            sc = rd.load_scenario(name)
        assert not sc.params.in_proven_region
    assert rd.load_scenario("fig2d").params.in_proven_region


def test_recursion_11_along_a_simulated_trajectory():
    sc = load("fig2c")
    tr = rd.simulate(sc)
    G = sc.params.gain_matrix
    for k in range(1, tr.n_steps + 1):
        phi = tr.measured_displacement[k]
        expected = (np.eye(2) - G @ np.outer(phi, phi)) @ tr.error[k - 1]
        np.testing.assert_allclose(tr.error[k], expected, atol=1e-9)


def test_fig3_tracks_the_drifting_landmark():
    sc = load("fig3")
    tr = rd.simulate(sc)
    landmark_motion = np.linalg.norm(tr.landmark_position[-1] - tr.landmark_position[0])
    assert landmark_motion > 5.0
    last = tr.t >= tr.t[-1] - 100
    assert tr.distance[last].mean() < 1.0


def test_journal_3d_docking_converges():
    tr = rd.simulate(load("journal_3d_ideal"))
    assert tr.distance[0] > 30
    assert tr.distance[-1] < 0.2 and np.linalg.norm(tr.error[-1]) < 0.2
    assert np.all(np.linalg.norm(tr.estimate, axis=1) <= tr.distance * (1 + 1e-12))  # projection on


@pytest.mark.parametrize("name", ["journal_relative", "journal_relative_c10"])
def test_relative_docking_stays_within_alpha_bar(name):
    sc = load(name)
    p = sc.params
    T, beta, C = p.period, p.control_gain, p.excitation_gain
    alpha_bar = (C / beta) * (1 + abs(1 - T * beta)) / (2 - T * beta)
    tr = rd.simulate(sc)
    rel = np.linalg.norm(tr.relative_position - p.docking_offset, axis=1)
    after = tr.t >= 150.0
    assert rel[after].max() <= alpha_bar
    assert rel[0] > 10 * alpha_bar


def test_section6_planar_reduction_docks_at_the_terminal_distance():
    sc = rd.load_scenario("section6_experiment")
    tr = rd.simulate(sc)
    assert tr.final_status is NavigatorStatus.DOCKED
    assert tr.uav_position.shape[1] == 3 and np.all(tr.uav_position[:, 2] == sc.uav_start[2])
    horizontal = np.linalg.norm(tr.uav_position[:, :2] - tr.landmark_position[:, :2], axis=1)
    np.testing.assert_allclose(tr.distance, horizontal)
    assert tr.distance[-1] < 1.5 + 0.2
    docked_at = int(np.argmax(tr.status == 2))
    assert np.all(tr.command[docked_at:] == 0.0)
    assert tr.metrics().docked


def test_stop_when_docked_truncates():
    sc = rd.load_scenario("section6_experiment")
    full, short = rd.simulate(sc), rd.simulate(sc, stop_when_docked=True)
    assert short.n_steps < full.n_steps and short.final_status is NavigatorStatus.DOCKED
    np.testing.assert_array_equal(short.uav_position, full.uav_position[: short.n_steps + 1])


def test_noise_is_seeded_and_reproducible():
    sc = rd.load_scenario("journal_3d_noisy").replace(duration=20.0)
    a, b = rd.simulate(sc), rd.simulate(sc)
    np.testing.assert_array_equal(a.measured_distance, b.measured_distance)
    c = rd.simulate(sc.replace(seed=1))
    assert not np.array_equal(a.measured_distance, c.measured_distance)
    resid = a.measured_distance - a.distance
    assert abs(resid.mean()) < 0.03 and 0.08 < resid.std() < 0.12
    odo = a.measured_displacement[1:] - a.command[:-1] * 0.1
    assert 0.008 < odo.std() < 0.012


def test_gaussian_noise_models_and_callable_landmark():
    params = rd.load_scenario("fig2d").params
    sc = rd.Scenario(
        params,
        uav_start=[10.0, 0.0],
        landmark=CallableLandmark(lambda k, t: [0.01 * t, 0.0], 2),
        duration=60.0,
        range_sensor=SensorChain([GaussianRangeNoise(0.05)]),
        odometry_sensor=SensorChain([GaussianOdometryNoise(0.0)]),
        seed=4,
    )
    tr = rd.simulate(sc)
    np.testing.assert_allclose(tr.landmark_position[:, 0], 0.01 * tr.t)
    assert tr.metrics().final_distance < 1.0


def test_metrics_definitions():
    tr = rd.simulate(rd.load_scenario("fig2d"))
    m = tr.metrics(docking_radius=1.0, localization_threshold=0.5, window=50.0)
    d = tr.distance
    i = int(round(m.docking_time / 0.1))
    assert d[i] < 1.0 and d[i - 1] >= 1.0 and np.all(d[i:] < 1.0)
    e = np.linalg.norm(tr.error, axis=1)
    j = int(round(m.localization_time / 0.1))
    assert np.all(e[j:] < 0.5) and e[j - 1] >= 0.5
    assert m.time_bound == pytest.approx((np.linalg.norm([25, 32]) - 1.0) / 0.75)
    assert m.time_ratio == pytest.approx(m.docking_time / m.time_bound) and m.time_ratio > 1
    assert m.path_length >= np.linalg.norm([25, 32]) - 1.0
    assert m.initial_distance == pytest.approx(np.linalg.norm([25, 32]))
    assert tr.metrics(docking_radius=1e-9).docked is False
    assert np.isnan(tr.metrics(docking_radius=1e-9).docking_time)


def test_simulate_needs_a_scenario_object():
    with pytest.raises(rd.ScenarioError, match="load one with rangedock.load_scenario"):
        rd.simulate("fig2d")  # type: ignore[arg-type]


def test_planar_simulation_refuses_impossible_geometry_like_the_onboard_loop() -> None:
    # a range far shorter than the height: the simulator's planar reduction uses the same rule
    # (and reason) as PlanarDockingLoop, not a bare nan
    from rangedock.onboard import planar_reading

    rejected = planar_reading(20.0, 50.0, 0.3)
    assert isinstance(rejected, rd.navigator.RejectedRange) and "impossible geometry" in rejected.reason
    assert planar_reading(2.9, 3.0, 0.3) == 0.0
    assert np.isnan(planar_reading(-5.0, 0.0, 0.3))  # a negative range is an invalid distance, not geometry
    # a UWB that reads 3 m short, 10 m above the landmark and 1 m off it horizontally: r < |q_z|
    sc = rd.load_scenario("section6_experiment").replace(
        uav_start=[1.0, 0.0, 13.0], duration=2.0, range_sensor=rd.sim.SensorChain([rd.sim.RangeBias(-3.0)])
    )
    tr = rd.simulate(sc)
    assert not tr.accepted.any() and np.isnan(tr.measured_distance).all()
