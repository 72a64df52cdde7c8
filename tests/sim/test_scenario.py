import warnings

import numpy as np
import pytest

import rangedock as rd
from rangedock import ScenarioError
from rangedock.sim import scenario_from_dict

FIG2D_PARAMS = {"period": 0.1, "max_speed": 0.75, "estimator_gain": 10.0, "control_gain": 5.0, "excitation_gain": 4.0}


def test_shipped_scenarios():
    names = rd.list_scenarios()
    for expected in ("fig2a", "fig2b", "fig2c", "fig2d", "fig3", "journal_3d_ideal", "journal_3d_noisy",
                     "journal_relative", "section6_experiment"):
        assert expected in names
    sc = rd.load_scenario("fig2d")
    assert sc.name == "fig2d" and sc.reference == "IROS 2018 Fig. 2d"
    p = sc.params
    assert (p.period, p.max_speed, p.estimator_gain, p.control_gain, p.excitation_gain) == (0.1, 0.75, 10.0, 5.0, 4.0)
    assert p.excitation.kind == "planar" and p.excitation.options["n_steps"] == 36
    np.testing.assert_array_equal(sc.uav_start - sc.landmark.position(0, 0.0), [-25.0, -32.0])
    assert sc.n_steps == 1500


def test_paper_gains_of_fig2():
    gains = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rd.ParameterWarning)
        for n in "abcd":
            p = rd.load_scenario(f"fig2{n}").params
            gains[n] = (p.estimator_gain, p.control_gain, p.excitation_gain)
    assert gains == {"a": (5, 1, 1), "b": (10, 1, 1), "c": (10, 5, 1), "d": (10, 5, 4)}


def test_fig3_landmark_is_equation_19():
    sc = rd.load_scenario("fig3")
    w, T = 1.534e-3, 0.1
    for k in (0, 1, 777, 4000):
        expected = np.array([-5.0, 0.0]) + 5 * np.array([np.cos(k * w), np.sin(k * w)]) + k * T * np.array(
            [-0.01875, 0.00375]
        )
        np.testing.assert_allclose(sc.landmark.position(k, k * T), expected, atol=1e-12)
    np.testing.assert_allclose(sc.uav_start - sc.landmark.position(0, 0.0), [-25.0, -32.0], atol=1e-12)


def test_journal_noisy_landmark_motion():
    sc = rd.load_scenario("journal_3d_noisy")
    M, T = 4096, 0.1
    vL = 0.05 * np.array([-1, 1, 0.5])
    for k in (0, 5, 2000):
        expected = np.array([-5, 2, 10]) + np.diag([5, 5, 1.25]) @ np.array(
            [np.cos(2 * np.pi * k / M), np.sin(2 * np.pi * k / M), np.cos(6 * np.pi * k / M)]
        ) + k * T * vL
        np.testing.assert_allclose(sc.landmark.position(k, k * T), expected, atol=1e-12)
    assert sc.n_steps == 5500 and sc.metrics_radius == 3.0
    assert [m.kind for m in sc.range_sensor.models] == ["gaussian"] and sc.range_sensor.models[0].std == 0.1
    assert sc.odometry_sensor.models[0].std == 0.01


def test_user_file_and_round_trip(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        """
duration = 30.0
uav_start = [3.0, 4.0]
[params]
period = 0.1
max_speed = 0.75
estimator_gain = 10.0
control_gain = 5.0
excitation_gain = 4.0
"""
    )
    sc = rd.load_scenario(f)
    assert sc.name == "mine" and sc.n_steps == 300
    again = scenario_from_dict(sc.to_dict())
    assert again.params == sc.params and np.array_equal(again.uav_start, sc.uav_start)


@pytest.mark.parametrize(
    ("table", "pattern"),
    [
        ({"uav_start": [1.0, 2.0]}, r"needs at least \[params\]"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "durration": 3},
         r"unknown scenario key\(s\) \['durration'\]"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0, 3.0]}, "uav_start must be 2 finite numbers"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "landmark": {"kind": "teleporting"}},
         "unknown landmark kind 'teleporting'"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "landmark": {"kind": "static"}},
         r"needs the key\(s\) \['position'\]"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "landmark": {"kind": "static", "position": [0, 0], "x": 1}},
         r"unknown landmark key\(s\) \['x'\]"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "sensors": {"range": [{"kind": "laser"}]}},
         "unknown range model kind 'laser'"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "sensors": {"range": [{"kind": "gaussian", "sigma": 1}]}},
         r"has no option\(s\) \['sigma'\]"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "sensors": {"gps": []}}, r"unknown \[sensors\] key"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "duration": -1.0}, r"duration \[s\] must be > 0"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "duration": 1e-9},
         r"duration \[s\] must be at least one period T = 0.1 s .*got 1e-09 s"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "planar": True}, "uav_start must be 3 finite numbers"),
        ({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0],
          "landmark": {"kind": "orbiting", "initial": [0, 0], "amplitude": [1, 1], "angular_rate": ["import os"]}},
         "angle expression"),
    ],
)
def test_bad_scenarios_raise_with_the_rule(table, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        scenario_from_dict(table)


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.5}, "seed must be an integer >= 0"),
        ({"duration": "x"}, r"duration \[s\] must be a real number"),
        ({"docking_radius": "x"}, r"docking_radius \[m\] must be a real number"),
        ({"localization_threshold": -1.0}, r"localization_threshold \[m\] must be > 0"),
        ({"initial_estimate": "x"}, "initial_estimate must be 2 finite numbers"),
        ({"uav_start": ["a", "b"]}, "uav_start must be 2 finite numbers"),
        ({"planar": "yes"}, "planar must be true or false"),
        ({"max_rejections": 0}, "max_rejections must be an integer >= 1"),
        ({"name": 3}, "name must be a string"),
    ],
)
def test_wrong_types_in_a_scenario_file_raise_scenario_errors(change, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], **change})


def test_bad_parameters_in_a_scenario_name_it():
    with pytest.raises(rd.ParameterError, match=r"scenario 'x'.*condition \(9\)"):
        scenario_from_dict({"name": "x", "params": {**FIG2D_PARAMS, "estimator_gain": 1000.0}, "uav_start": [1, 2]})


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="not one of the shipped scenarios"):
        rd.load_scenario("fig9")
    bad = tmp_path / "bad.toml"
    bad.write_text("params = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        rd.load_scenario(bad)


def test_replace_with_parameter_changes():
    sc = rd.load_scenario("fig2d")
    other = sc.replace(params={"excitation_gain": 2.0}, seed=5)
    assert other.params.excitation_gain == 2.0 and other.seed == 5 and sc.params.excitation_gain == 4.0
