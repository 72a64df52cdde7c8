import numpy as np
import pytest

import rangedock as rd
from rangedock import DockingNavigator, MeasurementError, ParameterError
from rangedock.onboard import PlanarDockingLoop


def test_planar_loop_equals_the_simulated_section6_run():
    sc = rd.load_scenario("section6_experiment")
    tr = rd.simulate(sc)
    loop = PlanarDockingLoop(DockingNavigator(sc.params, sc.initial_estimate))
    rng = np.random.default_rng(sc.seed)
    pos, star = sc.uav_start.copy(), sc.landmark.position(0, 0.0)
    r_sensor, o_sensor = sc.range_sensor, sc.odometry_sensor
    v = loop.start(r_sensor.measure_range(float(np.linalg.norm(pos - star)), 0, 0.0, rng), pos[2] - star[2])
    for k in range(1, 200):
        move = 0.1 * v
        assert move[2] == 0.0
        pos = pos + move
        r = r_sensor.measure_range(float(np.linalg.norm(pos - star)), k, 0.1 * k, rng)
        phi = o_sensor.measure_odometry(move[:2], k, 0.1 * k, rng)
        v = loop.step(r, np.append(phi, 0.0), pos[2] - star[2])
        np.testing.assert_allclose(v[:2], tr.command[k], rtol=0, atol=1e-12)


def test_planar_loop_rejects_a_lost_height_and_checks_shapes():
    params = rd.load_scenario("fig2d").params
    loop = PlanarDockingLoop(DockingNavigator(params))
    loop.start(20.0, 1.0)
    loop.step(19.9, [0.05, 0.0, 0.0], float("nan"))
    assert loop.navigator.rejections == 1
    with pytest.raises(MeasurementError, match=r"shape \(2,\) or \(3,\)"):
        loop.step(19.9, [0.05], 1.0)
    with pytest.raises(MeasurementError, match="real numbers"):
        loop.step("far", [0.0, 0.0], 1.0)
    with pytest.raises(ParameterError, match="2D navigator"):
        PlanarDockingLoop(DockingNavigator(rd.load_scenario("journal_3d_ideal").params))
