"""Issue 8: scenario files cannot hang or crash the program; only ScenarioError or
ParameterError come out of loading one."""

from __future__ import annotations

import math
import time
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock import ParameterError, ParameterWarning, ScenarioError
from rangedock.sim import load_scenario, scenario_from_dict

FIG2D_PARAMS = rd.load_scenario("fig2d").params.to_dict()


def _orbiting(rate):
    return {"kind": "orbiting", "initial": [0, 0], "amplitude": [1, 1], "angular_rate": rate}


def test_angle_expressions_use_a_safe_grammar():
    sc = scenario_from_dict(
        {"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "landmark": _orbiting(["2*pi/4096", "-(pi/2) + 1.5e-3"])}
    )
    assert sc.landmark.angular_rate[0] == pytest.approx(2 * math.pi / 4096)
    assert sc.landmark.angular_rate[1] == pytest.approx(-math.pi / 2 + 1.5e-3)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("9**9**9**9", r"landmark angular_rate.*'\*\*'"),
        ("9e9*9e9*9e9", "landmark angular_rate.*too large"),
        ("1/0", "landmark angular_rate.*division by zero"),
        ("pi(2)", "landmark angular_rate"),
        ("__import__('os')", "landmark angular_rate"),
        ("1e400", "landmark angular_rate"),
        ("(" * 300 + "1" + ")" * 300, "landmark angular_rate"),
        ("", "landmark angular_rate"),
    ],
)
def test_bad_angle_expressions_are_scenario_errors_naming_the_field(text, pattern):
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=pattern):
        scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "landmark": _orbiting([text, 0.1])})
    assert time.perf_counter() - start < 1.0


def test_a_huge_excitation_table_is_refused():
    with pytest.raises(ParameterError, match="n_steps must be <= "):
        rd.excitation.planar(n_steps=10**9)
    with pytest.raises(ParameterError, match="n_steps must be <= "):
        rd.excitation.spatial(n_steps=10**9)
    with pytest.raises(ParameterError, match="max_half_period must be an integer"):
        rd.excitation.general([[0, -1], [1, 0]], None, [1, 0], max_half_period=10**9)
    params = {**FIG2D_PARAMS, "excitation": {"kind": "planar", "n_steps": 10**9}}
    with pytest.raises(ParameterError, match="n_steps must be <= "):
        scenario_from_dict({"params": params, "uav_start": [1.0, 2.0]})
    with pytest.raises(ParameterError, match="phase must be a real number"):
        rd.excitation.planar(36, phase="x")  # type: ignore[arg-type]


def test_replace_with_an_unknown_field_is_a_scenario_error():
    sc = rd.load_scenario("fig2d")
    with pytest.raises(ScenarioError, match=r"unknown scenario field\(s\) \['foo'\].*max_rejections"):
        sc.replace(foo=1)
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['bar'\]"):
        sc.replace(params={"bar": 1})


def test_an_absurd_initial_estimate_or_duration_is_a_scenario_error():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError, match=r"initial_estimate .*1e\+06 m"):
            scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "initial_estimate": [1e300, 1e300]})
    with pytest.raises(ScenarioError, match=r"uav_start .*1e\+06 m"):
        scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1e300, 2.0]})
    with pytest.raises(ScenarioError, match="duration"):
        scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "duration": 1e300})


def test_range_timeout_is_a_scenario_key():
    sc = scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "range_timeout": 2.0})
    assert sc.range_timeout == 2.0 and sc.to_dict()["range_timeout"] == 2.0
    assert rd.load_scenario("fig2d").range_timeout == 5.0
    with pytest.raises(ScenarioError, match=r"range_timeout \[s\] must be > 0"):
        scenario_from_dict({"params": FIG2D_PARAMS, "uav_start": [1.0, 2.0], "range_timeout": 0.0})
    # a range sensor that stops answering faults the simulated navigator
    lost = rd.sim.SensorChain([rd.sim.RangeRate(every=10**6)])
    tr = rd.simulate(sc.replace(range_sensor=lost, duration=5.0))
    assert tr.status[-1] == 3  # FAULT


def test_non_utf8_and_bom_scenario_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = \"\xff\xfe\"\n")
    with pytest.raises(ScenarioError, match="bad.toml.*UTF-8"):
        load_scenario(bad)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbfname = \"x\"\n")
    with pytest.raises(ScenarioError, match="a scenario needs at least"):
        load_scenario(bom)


# -- fuzz ---------------------------------------------------------------------------------
ALLOWED = (ScenarioError, ParameterError)

_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**12), 10**12), st.integers(), st.floats(), st.text(max_size=12),
    st.sampled_from(["pi", "2*pi/4096", "-pi/2", "9**9**9**9", "planar", "spatial", "samples", "gaussian",
                     "static", "orbiting", "rate", "dropout", "burst_dropout"]),
)
_values = st.recursive(
    _scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
_param_keys = ["period", "max_speed", "estimator_gain", "control_gain", "excitation_gain", "excitation",
               "terminal_distance", "project_estimate", "excitation_limit", "docking_offset", "enforce_conditions"]
_top_keys = ["name", "description", "reference", "duration", "seed", "planar", "max_rejections", "range_timeout",
             "docking_radius", "localization_threshold", "initial_estimate"]
_excitation = st.fixed_dictionaries(
    {"kind": st.sampled_from(["planar", "spatial", "samples", "nope"])},
    optional={"n_steps": st.one_of(st.integers(-4, 200), st.integers(), _scalars), "phase": _values,
              "r1": _values, "r2": _values, "samples": _values, "half_period": _values},
)
_params = st.one_of(
    st.just({k: v for k, v in FIG2D_PARAMS.items() if k != "excitation"}),
    _values,
    st.fixed_dictionaries({}, optional={k: st.one_of(_values, st.floats(-1e3, 1e3)) for k in _param_keys}),
    st.fixed_dictionaries({k: st.just(v) for k, v in FIG2D_PARAMS.items() if k not in ("excitation", "estimator_gain")},
                          optional={"excitation": _excitation, "estimator_gain": _values,
                                    "docking_offset": _values}),
)
_landmark = st.one_of(
    _values,
    st.fixed_dictionaries({"kind": st.sampled_from(["static", "orbiting", "x"])},
                          optional={k: _values for k in ("position", "initial", "amplitude", "angular_rate",
                                                         "phase", "velocity")}),
)
_sensor = st.fixed_dictionaries(
    {"kind": st.one_of(st.sampled_from(["gaussian", "bias", "scale", "quantise", "nlos", "gross_outliers",
                                        "dropout", "burst_dropout", "rate", "bias_drift"]), _values)},
    optional={k: _values for k in ("std", "bias", "error", "step", "probability", "scale", "distribution", "rate",
                                   "duration", "rate_hz", "every", "step_std", "initial", "negative_fraction")},
)
_sensors = st.one_of(
    _values, st.fixed_dictionaries({}, optional={"range": st.lists(_sensor, max_size=3) | _values,
                                                 "odometry": st.lists(_sensor, max_size=3) | _values}),
)
_tables = st.fixed_dictionaries(
    {"params": _params,
     "uav_start": st.one_of(st.lists(st.floats(-100, 100), min_size=2, max_size=3), st.lists(st.floats(), max_size=3),
                            _values)},
    optional={**{k: _values for k in _top_keys}, "landmark": _landmark, "sensors": _sensors},
)


def _call_quietly(fn, *args):
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ParameterWarning)  # documented: enforce_conditions = false warns
        try:
            fn(*args)
        except ALLOWED:
            pass
    assert time.perf_counter() - start < 1.0


@settings(deadline=1000, max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(table=st.one_of(_tables, _values))
def test_fuzz_scenario_from_dict_raises_only_documented_errors(table):
    _call_quietly(scenario_from_dict, table)


@settings(deadline=1000, max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.one_of(st.binary(max_size=300), st.text(max_size=300).map(str.encode)))
def test_fuzz_load_scenario_from_random_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_bytes(data)
    _call_quietly(load_scenario, path)
