import dataclasses
import re

import numpy as np
import pytest

import rangedock as rd
from rangedock import DockingParams, ParameterError, ParameterWarning, excitation

FIG2D = dict(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0)


def test_fig2d_params_hold_both_conditions():
    p = DockingParams(**FIG2D)
    report = p.conditions()
    assert report.holds and p.in_proven_region
    assert report.condition_9 == pytest.approx(10 * 0.075**2)
    assert report.estimator_gain_limit == pytest.approx(355.5555, rel=1e-5)  # (18): alpha < 355.56
    assert report.control_gain_limit == pytest.approx(10.0)  # (18): beta < 10
    assert report.margin_10 == pytest.approx(1.0)
    assert p.dimension == 2 and p.excitation.half_period == 18


def test_condition_9_names_the_limit():
    with pytest.raises(ParameterError, match=r"condition \(9\).*estimator_gain must be at most 355\.555"):
        DockingParams(**{**FIG2D, "estimator_gain": 400.0})


def test_condition_9_uses_the_largest_eigenvalue_of_a_matrix_gain():
    gain = np.diag([10.0, 360.0])
    with pytest.raises(ParameterError, match=r"condition \(9\).*360"):
        DockingParams(**{**FIG2D, "estimator_gain": gain})
    p = DockingParams(**{**FIG2D, "estimator_gain": np.diag([10.0, 350.0])})
    assert p.gain_matrix[1, 1] == 350.0


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"excitation_gain": 6.0}, r"condition \(10\).*excitation_gain must be < 5"),
        ({"excitation_gain": 5.0}, r"condition \(10\).*excitation_gain C = 5 is not below"),
        ({"control_gain": 12.0}, r"condition \(10\).*control_gain must be < 10"),
        ({"excitation_gain": 0.0}, r"excitation_gain must be > 0"),
    ],
)
def test_condition_10_messages(change, pattern):
    with pytest.raises(ParameterError, match=pattern):
        DockingParams(**{**FIG2D, **change})


def test_enforce_conditions_false_warns_instead():
    with pytest.warns(ParameterWarning, match=r"condition \(10\)"):
        p = DockingParams(**{**FIG2D, "control_gain": 1.0, "excitation_gain": 1.0, "enforce_conditions": False})
    assert not p.in_proven_region


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("period", 0.0, "period must be > 0"),
        ("period", float("nan"), "period must be finite"),
        ("max_speed", -1.0, "max_speed must be > 0"),
        ("control_gain", "5", "control_gain must be a real number"),
        ("estimator_gain", -1.0, "estimator_gain must be > 0"),
        ("estimator_gain", np.eye(3), r"shape \(2, 2\)"),
        ("estimator_gain", np.array([[10.0, 1.0], [0.0, 10.0]]), "symmetric"),
        ("estimator_gain", np.array([[1.0, 2.0], [2.0, 1.0]]), "positive definite"),
        ("excitation_gain", -1.0, "excitation_gain must be >= 0"),
        ("terminal_distance", -0.5, "terminal_distance must be >= 0"),
        ("excitation", "planar", "excitation must be an Excitation"),
        ("excitation_limit", 0.0, "excitation_limit must be > 0"),
        ("docking_offset", [1.0, 2.0, 3.0], r"docking_offset must have shape \(2,\)"),
        ("project_estimate", 1, "project_estimate must be True or False"),
    ],
)
def test_invalid_fields_raise_with_the_rule(field, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        DockingParams(**{**FIG2D, field: value})


def test_docking_offset_excludes_terminal_distance():
    with pytest.raises(ParameterError, match="terminal_distance must be 0 with a docking_offset"):
        DockingParams(**FIG2D, docking_offset=[1.0, 0.0], terminal_distance=1.0)


def test_params_are_frozen_and_replaceable():
    p = DockingParams(**FIG2D)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.period = 0.2  # type: ignore[misc]
    q = dataclasses.replace(p, excitation_gain=2.0)
    assert q.excitation_gain == 2.0 and p.excitation_gain == 4.0
    with pytest.raises(ParameterError, match=r"condition \(10\)"):
        dataclasses.replace(p, excitation_gain=7.0)


def test_dict_round_trip():
    p = DockingParams(**FIG2D, excitation=excitation.spatial(), project_estimate=True, excitation_limit=3.0)
    q = DockingParams.from_dict(p.to_dict())
    assert q == p and q.excitation.kind == "spatial" and q.excitation_limit == 3.0
    with pytest.raises(ParameterError, match=re.escape("unknown parameter(s) ['gamma']")):
        DockingParams.from_dict({**FIG2D, "gamma": 1.0})


def test_check_conditions_is_public():
    report = rd.check_conditions(0.1, 0.75, 400.0, 5.0, 4.0)
    assert not report.holds_9 and report.holds_10
    assert report.margin_9 == pytest.approx(2 - 400 * 0.075**2)


@pytest.mark.parametrize(
    "gains",
    [(400.0, 5.0, 4.0), (10.0, 1.0, 1.0), (10.0, 12.0, 4.0), (10.0, 5.0, 0.0), (10.0, 5.0, 11.0), (500.0, 20.0, 30.0)],
)
def test_suggested_gains_satisfy_both_conditions_and_keep_what_holds(gains):
    alpha, beta, C = gains
    s = rd.suggest_gains(0.1, alpha, beta, C, max_speed=0.75)
    assert rd.check_conditions(0.1, 0.75, s["estimator_gain"], s["control_gain"], s["excitation_gain"]).holds
    report = rd.check_conditions(0.1, 0.75, alpha, beta, C)
    if report.holds_9:
        assert s["estimator_gain"] == alpha
    if report.holds_10:
        assert (s["control_gain"], s["excitation_gain"]) == (beta, C)
