import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import KalmanEstimator, WindowedEstimator, windowed


def _feed(est, x, r, t_step=1):
    """Feed vehicle positions x (n, m) and ranges r (n,) straight to an estimator."""
    est.reset(np.zeros(x.shape[1]))
    est.initialize(r[0])
    last, acc, steps, x_last = r[0], np.zeros(x.shape[1]), 0, x[0]
    for k in range(1, len(r)):
        acc = acc + (x[k] - x[k - 1])
        steps += t_step
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps, x_last = r[k], np.zeros(x.shape[1]), 0, x[k]
    return x_last


def _orbit_positions(n, m=2):
    k = np.arange(n)
    w = 2 * np.pi / 600
    radius = 10 + 2 * np.sin(2 * np.pi * k / 170)
    x = np.column_stack([radius * np.cos(w * k), radius * np.sin(w * k)])
    if m == 3:
        x = np.column_stack([x, 3 * np.sin(2 * np.pi * k / 230)])
    return x + 5.0  # an odometry origin away from the orbit centre


def test_static_landmark_with_bias_and_outliers_known_answer(fig2d):
    rng = np.random.default_rng(3)
    x = _orbit_positions(1500)
    p = np.array([-5.0, 5.0])
    r = np.linalg.norm(x - p, axis=1) + 0.25 + 0.05 * rng.standard_normal(1500)
    r[7::37] += 250.0
    est = windowed(fig2d.params)
    x_last = _feed(est, x, r)
    assert est.using_fit and not est.moving
    assert np.linalg.norm(est.estimate - (x_last - p)) < 0.05
    assert est.bias == pytest.approx(0.25, abs=0.03)


def test_moving_landmark_picks_the_drift_model(fig2d):
    rng = np.random.default_rng(4)
    n = 1500
    x = _orbit_positions(n)
    t = np.arange(n) * fig2d.params.period
    p = np.array([-5.0, 5.0]) + np.outer(t, [0.06, -0.05])  # 0.08 m/s
    r = np.linalg.norm(x - p, axis=1) + 0.1 * rng.standard_normal(n)
    est = windowed(fig2d.params)
    _feed(est, x, r)
    assert est.moving and not est.using_fit
    assert est.drift_ratio_last > 1.5
    assert np.array_equal(est.estimate, est.fallback.estimate)


def test_static_landmark_picks_the_static_model(fig2d):
    rng = np.random.default_rng(5)
    x = _orbit_positions(1500)
    r = np.linalg.norm(x - [-5.0, 5.0], axis=1) + 0.1 * rng.standard_normal(1500)
    est = windowed(fig2d.params)
    _feed(est, x, r)
    assert not est.moving and est.using_fit
    assert est.drift_ratio_last < 1.2


def test_straight_line_approach_falls_back(fig2d):
    """Ranges along a straight line cannot locate the landmark: the fit must not be used."""
    n = 400
    x = np.column_stack([np.linspace(-30, -5, n), np.full(n, -2.0)])
    r = np.linalg.norm(x, axis=1)
    est = windowed(fig2d.params)
    _feed(est, x, r)
    assert not est.using_fit
    assert np.array_equal(est.estimate, est.fallback.estimate)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=60, max_size=120),
    st.floats(0.0, 50.0),
)
def test_never_nan(ranges, step):
    params = rd.load_scenario("fig2d").params
    est = windowed(params, min_readings=5)
    n = len(ranges)
    x = np.column_stack([np.arange(n) * step * 1e-2, np.zeros(n)])  # a line, or standing still
    r = np.abs(np.array(ranges))
    _feed(est, x, r)
    assert np.all(np.isfinite(est.estimate)) and math.isfinite(est.bias)


def test_docks_on_fig2d_with_gross_outliers_and_uses_the_fit(fig2d):
    from rangedock.sim.sensors import BurstDropout, GrossOutliers, SensorChain

    sc = fig2d.replace(seed=11, range_sensor=SensorChain([GrossOutliers(probability=0.05),
                                                          BurstDropout(rate=0.05, duration=2.0)]))
    est = windowed(sc.params)
    m = rd.simulate(sc, estimator=est).metrics(window=50.0)
    assert m.docked and m.rms_error_window < 1e-3
    assert est.using_fit


def test_windowed_options_reach_both_parts(fig2d):
    est = windowed(fig2d.params, window=500, drift=False)
    assert isinstance(est, WindowedEstimator) and isinstance(est.fallback, KalmanEstimator)
    assert est.window == 500 and est.fallback.drift is False
    assert est.options()["fallback"]["name"] == "ekf"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window": 3}, "window must be an integer >= 7"),
        ({"static_ratio": 2.0, "drift_ratio": 1.5}, "static_ratio <= drift_ratio"),
        ({"static_speed": 0.1}, "static_speed <= drift_speed"),
        ({"max_std": 0.0}, "max_std must be > 0"),
        ({"max_bias": -1.0}, "max_bias must be > 0"),
        ({"compare_readings": 0}, "compare_readings must be an integer >= 1"),
    ],
)
def test_bad_options_raise(kwargs, match, fig2d):
    with pytest.raises(ParameterError, match=match):
        WindowedEstimator(fig2d.params, fallback=KalmanEstimator(fig2d.params), **kwargs)
    with pytest.raises(ParameterError, match="fallback must be an Estimator"):
        WindowedEstimator(fig2d.params, fallback=None)  # type: ignore[arg-type]
