"""Issue 8: impossible planar geometry is rejected, not read as docked; planar inputs checked."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rangedock as rd
import rangedock.planar as planar_mod
from rangedock import DockingNavigator, MeasurementError, NavigatorStatus
from rangedock.onboard import PlanarDockingLoop
from rangedock.planar import planar_displacement, planar_distance

FIG2D = rd.load_scenario("fig2d").params


def test_a_range_shorter_than_the_height_is_rejected_not_docked():
    sc = rd.load_scenario("section6_experiment")
    loop = PlanarDockingLoop(DockingNavigator(sc.params))
    loop.start(20.0, 50.0)
    nav = loop.navigator
    assert nav.status is NavigatorStatus.WAITING
    assert not nav.last.accepted and "impossible geometry" in nav.last.reason
    assert nav.rejections == 1
    v = loop.step(20.0, [0.0, 0.0, 0.0], 50.0)
    assert nav.status is NavigatorStatus.WAITING and nav.rejections == 2
    np.testing.assert_array_equal(v, [0.0, 0.0, 0.0])


def test_a_small_shortfall_is_clipped_as_noise():
    assert getattr(planar_mod, "DEFAULT_HEIGHT_TOLERANCE", None) == 0.3
    assert planar_distance(2.9, 3.0) == 0.0
    assert math.isnan(planar_distance(2.0, 3.0))
    assert planar_distance(2.0, 3.0, tolerance=1.5) == 0.0
    loop = PlanarDockingLoop(DockingNavigator(FIG2D), height_tolerance=1.0)
    loop.start(2.5, 3.0)
    assert loop.navigator.last.accepted


def test_planar_loop_passes_no_range_and_a_range_timeout():
    loop = PlanarDockingLoop(DockingNavigator(FIG2D), range_timeout=0.5)
    loop.start(20.0, 1.0)
    for _ in range(5):
        loop.step(None, [0.0, 0.0, 0.0], 1.0)
    assert loop.navigator.status is NavigatorStatus.FAULT


def test_planar_helpers_check_their_inputs():
    with pytest.raises(MeasurementError, match="2 or 3 components"):
        planar_displacement([1, 2, 3, 4])
    with pytest.raises(MeasurementError, match="2 or 3 components"):
        planar_displacement([1])
    with pytest.raises(MeasurementError, match="real number"):
        planar_distance("5", 3)  # type: ignore[arg-type]
    with pytest.raises(MeasurementError, match="real number"):
        planar_distance(5.0, True)  # type: ignore[arg-type]
    np.testing.assert_array_equal(planar_displacement(np.array([1, 2])), [1.0, 2.0])
