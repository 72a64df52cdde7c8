"""Issue 8: DockingParams and check_conditions refuse values that are not physical numbers."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rangedock import DockingParams, ParameterError, check_conditions

BASE = dict(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0)


def test_complex_and_bool_gain_matrices_are_rejected():
    with pytest.raises(ParameterError, match="estimator_gain .*real"):
        DockingParams(**{**BASE, "estimator_gain": np.eye(2) * (10 + 1j)})
    with pytest.raises(ParameterError, match="estimator_gain .*real"):
        DockingParams(**{**BASE, "estimator_gain": np.eye(2, dtype=bool)})
    with pytest.raises(ParameterError, match="estimator_gain .*real"):
        DockingParams(**{**BASE, "estimator_gain": [["10", "0"], ["0", "10"]]})
    with pytest.raises(ParameterError, match="docking_offset .*real"):
        DockingParams(**{**BASE, "docking_offset": [True, False]})
    with pytest.raises(ParameterError, match="estimator_gain"):
        DockingParams(**{**BASE, "estimator_gain": [[1.0], [1.0, 2.0]]})


@pytest.mark.parametrize(
    "change",
    [{"max_speed": 1e300}, {"period": 1e300}, {"period": 1e-300, "max_speed": 1e-300}, {"estimator_gain": 1e300},
     {"control_gain": 1e300}, {"excitation_gain": 1e300}, {"terminal_distance": 1e300}],
)
def test_absurd_magnitudes_are_parameter_errors(change):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        with pytest.raises(ParameterError, match="must be <=|must be >="):
            DockingParams(**{**BASE, **change, "enforce_conditions": False})


def test_check_conditions_validates_its_inputs():
    with pytest.raises(ParameterError, match="period"):
        check_conditions(-1, 0.75, 10.0, 5.0, 4.0)
    with pytest.raises(ParameterError, match="max_speed"):
        check_conditions(0.1, float("nan"), 10.0, 5.0, 4.0)
    with pytest.raises(ParameterError, match="estimator_gain"):
        check_conditions(0.1, 0.75, np.eye(2) * (1 + 1j), 5.0, 4.0)
    with pytest.raises(ParameterError, match="control_gain"):
        check_conditions(0.1, 0.75, 10.0, "5", 4.0)
    assert check_conditions(0.1, 0.75, 10.0, 5.0, 4.0).holds
    assert check_conditions(0.1, 0.75, np.eye(2) * 10.0, 5.0, 4.0).holds
