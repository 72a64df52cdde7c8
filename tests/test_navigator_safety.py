"""Issue 8: the navigator is safe in flight (range timeout, non-finite displacements,
estimators by name, bounded initial estimates)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rangedock as rd
from rangedock import DockingNavigator, NavigatorStatus, ParameterError

FIG2D = rd.load_scenario("fig2d").params


def _fly_with_ranges(nav: DockingNavigator, seconds: float) -> np.ndarray:
    q = np.array([-25.0, -32.0])
    u = nav.start(float(np.linalg.norm(q)))
    for _ in range(int(round(seconds / FIG2D.period))):
        move = FIG2D.period * u
        q = q + move
        u = nav.step(float(np.linalg.norm(q)), move)
    return q


def test_losing_the_range_sensor_faults_after_the_range_timeout():
    nav = DockingNavigator(FIG2D)
    _fly_with_ranges(nav, 10.0)
    assert nav.status is NavigatorStatus.RUNNING
    u = nav.command
    steps_to_fault = None
    for k in range(1, 2901):  # 290 s without a range
        u = nav.step(None, FIG2D.period * u)
        if nav.status is NavigatorStatus.FAULT and steps_to_fault is None:
            steps_to_fault = k
    assert nav.status is NavigatorStatus.FAULT
    np.testing.assert_array_equal(u, [0.0, 0.0])
    assert steps_to_fault == 50  # the default range timeout, 5 s at T = 0.1 s
    assert nav.fault_reason.startswith("range timeout: no accepted range for 5 s")
    # the timeout is configurable, in seconds; recover() starts the clock again
    nav = DockingNavigator(FIG2D, range_timeout=1.0)
    _fly_with_ranges(nav, 2.0)
    for _ in range(9):
        nav.step(None, np.zeros(2))
    assert nav.status is NavigatorStatus.RUNNING
    nav.step(None, np.zeros(2))
    assert nav.status is NavigatorStatus.FAULT and "1 s" in nav.fault_reason
    nav.recover()
    assert nav.status is NavigatorStatus.RUNNING
    nav.step(None, np.zeros(2))
    assert nav.status is NavigatorStatus.RUNNING


def test_range_timeout_counts_rejected_ranges_too_and_is_validated():
    nav = DockingNavigator(FIG2D, range_timeout=0.5, max_rejections=1000)
    _fly_with_ranges(nav, 1.0)
    for _ in range(5):
        nav.step(math.nan, np.zeros(2))
    assert nav.status is NavigatorStatus.FAULT and nav.fault_reason.startswith("range timeout")
    nav = DockingNavigator(FIG2D, range_timeout=math.inf)  # off
    _fly_with_ranges(nav, 1.0)
    for _ in range(1000):
        nav.step(None, np.zeros(2))
    assert nav.status is NavigatorStatus.RUNNING
    for bad in (0, -1.0, math.nan, "5", True):
        with pytest.raises(ParameterError, match="range_timeout"):
            DockingNavigator(FIG2D, range_timeout=bad)


def test_a_waiting_navigator_does_not_time_out():
    nav = DockingNavigator(FIG2D, range_timeout=0.5)
    nav.start(None)
    for _ in range(100):
        nav.step(None, np.zeros(2))
    assert nav.status is NavigatorStatus.WAITING


def test_max_rejections_fault_reason_is_reported():
    nav = DockingNavigator(FIG2D, max_rejections=3)
    nav.start(10.0)
    for _ in range(3):
        nav.step(-1.0, np.zeros(2))
    assert nav.status is NavigatorStatus.FAULT
    assert nav.fault_reason.startswith("3 consecutive rejected readings")
    nav.recover()
    assert nav.fault_reason == ""


def test_an_infinite_displacement_is_rejected_even_without_a_length_limit():
    nav = DockingNavigator(FIG2D, max_displacement=math.inf)
    nav.start(5.0)
    nav.step(4.8, [math.inf, 0.0])
    assert not nav.last.accepted and nav.last.reason == "non-finite displacement"
    assert np.all(np.isfinite(nav.estimate))
    nav.step(4.7, [math.nan, 0.0])
    assert np.all(np.isfinite(nav.estimate))


def test_estimator_by_name():
    nav = DockingNavigator(FIG2D, estimator="paper")
    assert type(nav.estimator).__name__ == "PaperEstimator"
    with pytest.raises(ParameterError, match="unknown estimator 'nope'"):
        DockingNavigator(FIG2D, estimator="nope")
    with pytest.raises(ParameterError, match="estimator must be a registered name .*, an Estimator or None, got int"):
        DockingNavigator(FIG2D, estimator=42)  # type: ignore[arg-type]


def test_an_absurd_initial_estimate_is_a_parameter_error():
    with pytest.raises(ParameterError, match=r"initial_estimate .* 1e\+06 m"):
        DockingNavigator(FIG2D, [1e300, 1e300])
    with pytest.raises(ParameterError, match="initial_estimate"):
        DockingNavigator(FIG2D, [math.inf, 0.0])
