import math

import numpy as np

from rangedock import planar_displacement, planar_distance


def test_planar_distance_section_vi():
    assert planar_distance(5.0, 3.0) == 4.0
    assert planar_distance(2.8, 3.0) == 0.0  # a noisy range a little shorter than the height
    assert math.isnan(planar_distance(2.0, 3.0))  # 1 m short: impossible, not docked
    assert math.isnan(planar_distance(float("nan"), 1.0)) and math.isnan(planar_distance(-1.0, 0.0))


def test_planar_displacement():
    np.testing.assert_array_equal(planar_displacement([1.0, 2.0, 3.0]), [1.0, 2.0])
