"""Sensor models: each model's effect as a number, seeded chains, order, TOML round trip."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ScenarioError
from rangedock.sim.scenario import scenario_from_dict
from rangedock.sim.sensors import (
    ODOMETRY_MODELS,
    RANGE_MODELS,
    BurstDropout,
    GaussianOdometryNoise,
    GaussianRangeNoise,
    GrossOutliers,
    NLOSOutliers,
    OdometryBiasDrift,
    OdometryDropout,
    OdometryScale,
    RangeBias,
    RangeDropout,
    RangeQuantisation,
    RangeRate,
    RangeScale,
    SensorChain,
    chain_from_list,
    drifting_odometry,
    odometry_model_from_dict,
    range_model_from_dict,
    realistic_uwb,
)

T = 0.1
N = 20_000


def readings(model, n=N, seed=1, d=10.0, period=T):
    rng = np.random.default_rng(seed)
    model.reset()
    out = [model.apply(d, d, k, k * period, rng) for k in range(n)]
    return np.array([np.nan if v is None else v for v in out], dtype=float), out


def binomial_ok(count, n, p, z=4.0):
    return abs(count - n * p) <= z * math.sqrt(n * p * (1 - p)) + 1


# -- range models --------------------------------------------------------------------------
def test_gaussian_range_noise_has_its_std():
    r, _ = readings(GaussianRangeNoise(0.2))
    assert abs(np.mean(r) - 10.0) < 3 * 0.2 / math.sqrt(N)
    assert abs(np.std(r) / 0.2 - 1.0) < 0.03


def test_bias_shifts_the_mean_by_b():
    chain = SensorChain([RangeBias(0.23), GaussianRangeNoise(0.1)])
    rng = np.random.default_rng(2)
    r = np.array([chain.measure_range(5.0, k, k * T, rng) for k in range(N)])
    assert abs(np.mean(r) - 5.23) < 3 * 0.1 / math.sqrt(N)


def test_scale_error_multiplies():
    r, _ = readings(RangeScale(0.02), n=5, d=50.0)
    np.testing.assert_allclose(r, 51.0, rtol=0, atol=1e-12)


def test_quantisation_gives_multiples_of_the_step():
    chain = SensorChain([GaussianRangeNoise(0.3), RangeQuantisation(0.05)])
    rng = np.random.default_rng(3)
    true = rng.uniform(1, 30, 2000)
    noisy = SensorChain([GaussianRangeNoise(0.3)])
    r = np.array([chain.measure_range(d, k, k * T, np.random.default_rng(k)) for k, d in enumerate(true)])
    raw = np.array([noisy.measure_range(d, k, k * T, np.random.default_rng(k)) for k, d in enumerate(true)])
    steps = r / 0.05
    assert np.max(np.abs(steps - np.round(steps))) < 1e-9
    assert np.max(np.abs(r - raw)) <= 0.025 + 1e-12
    assert len(np.unique(np.round(r - np.floor(r), 6))) <= 20  # at most 1 / 0.05 distinct fractions


@pytest.mark.parametrize("distribution", ["exponential", "uniform"])
def test_nlos_outlier_rate_and_excess(distribution):
    r, _ = readings(NLOSOutliers(probability=0.05, scale=0.8, distribution=distribution))
    excess = r - 10.0
    hit = excess > 0
    assert binomial_ok(hit.sum(), N, 0.05)
    assert np.all(excess >= 0)
    e = excess[hit]
    if distribution == "exponential":
        assert abs(np.mean(e) - 0.8) < 4 * 0.8 / math.sqrt(e.size)
    else:
        assert e.max() <= 0.8 and abs(np.mean(e) - 0.4) < 4 * 0.8 / math.sqrt(12 * e.size)


def test_gross_outliers_rate_size_and_sign():
    r, _ = readings(GrossOutliers(probability=0.02, negative_fraction=0.7, min_error=10.0, max_error=300.0), n=50_000)
    err = r - 10.0
    hit = err != 0
    assert binomial_ok(hit.sum(), 50_000, 0.02)
    assert np.all((np.abs(err[hit]) >= 10.0) & (np.abs(err[hit]) <= 300.0))
    short = err[hit] < 0
    assert binomial_ok(short.sum(), hit.sum(), 0.7)
    assert np.all(r[hit][short] < 0)  # short by >= 10 m from 10 m: negative readings


def test_random_dropout_rate():
    r, _ = readings(RangeDropout(0.04))
    assert binomial_ok(np.isnan(r).sum(), N, 0.04)


def test_burst_dropouts_have_the_given_length_and_rate():
    model = BurstDropout(rate=0.05, duration=2.0)
    r, _ = readings(model, n=100_000)
    miss = np.isnan(r).astype(int)
    edges = np.diff(np.concatenate([[0], miss, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    lengths = ends - starts
    # every burst is 2 s = 20 readings long (a burst may start right after another one ends:
    # a gap of 40); only a burst cut by the end of the record may be shorter
    assert np.all(lengths[:-1] % 20 == 0) and np.mean(lengths[:-1] == 20) > 0.95
    bursts = int(np.sum(lengths[:-1] // 20)) + 1
    free = 100_000 - miss.sum()  # readings at which a burst could start
    assert binomial_ok(bursts, free, -math.expm1(-0.05 * T))


def test_burst_dropout_statistics_do_not_depend_on_the_period():
    counts = []
    for period in (0.1, 0.02):
        n = int(20_000 / period)
        r, _ = readings(BurstDropout(rate=0.02, duration=1.0), n=n, period=period, seed=4)
        counts.append(np.isnan(r).mean())
    expected = 0.02 * 1.0 / (1 + 0.02 * 1.0)  # fraction of time in a burst
    for c in counts:
        assert abs(c - expected) < 0.25 * expected


@pytest.mark.parametrize(
    ("kwargs", "fraction"), [({"every": 3}, 1 / 3), ({"rate_hz": 6.0}, 0.6), ({"rate_hz": 2.5}, 0.25)]
)
def test_lower_range_rate_gives_the_right_fraction(kwargs, fraction):
    r, raw = readings(RangeRate(**kwargs), n=3000)
    assert sum(v is None for v in raw) == round(3000 * (1 - fraction))
    assert not any(v is not None and math.isnan(v) for v in raw)  # None, never nan
    assert raw[0] == 10.0


# -- odometry models -----------------------------------------------------------------------
def odo(model, n, m=2, seed=5, value=None):
    rng = np.random.default_rng(seed)
    model.reset()
    v = np.full(m, 0.05) if value is None else value
    return np.array([model.apply(v, v, k, k * T, rng) for k in range(n)])


def test_gaussian_odometry_noise_std_per_axis():
    out = odo(GaussianOdometryNoise(0.01), N)
    assert np.all(np.abs(np.std(out, axis=0) / 0.01 - 1) < 0.03)


def test_odometry_scale_common_and_per_axis():
    np.testing.assert_allclose(odo(OdometryScale(0.1), 1)[0], [0.055, 0.055])
    np.testing.assert_allclose(odo(OdometryScale([0.1, -0.2]), 1)[0], [0.055, 0.04])
    with pytest.raises(ScenarioError, match="has 3 entries but the odometry has 2 axes"):
        odo(OdometryScale([0.1, 0.1, 0.1]), 1)


def test_odometry_scale_follows_a_changed_error_and_axis_count():
    """The factor 1 + error is made once and kept, but never stale: a new error (or a list edited
    in place) or another number of axes is used from the next reading on."""
    scale = OdometryScale([0.1, -0.2])
    v = np.array([0.05, 0.05])
    np.testing.assert_array_equal(scale.apply(v, v, 0, 0.0, None), (1.0 + np.array([0.1, -0.2])) * v)
    scale.error[1] = 0.3
    np.testing.assert_array_equal(scale.apply(v, v, 1, T, None), (1.0 + np.array([0.1, 0.3])) * v)
    scale.error = 0.5
    np.testing.assert_array_equal(scale.apply(v, v, 2, 2 * T, None), 1.5 * v)
    w = np.array([0.05, 0.05, 0.05])
    np.testing.assert_array_equal(scale.apply(w, w, 3, 3 * T, None), 1.5 * w)
    scale.error = np.float32(0.25)  # set by hand: numpy scalars and arrays too
    np.testing.assert_array_equal(scale.apply(w, w, 4, 4 * T, None), (1.0 + np.float64(np.float32(0.25))) * w)
    scale.error = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(scale.apply(w, w, 5, 5 * T, None), (1.0 + np.array([0.1, 0.2, 0.3])) * w)
    scale.error = 0.5
    assert scale == OdometryScale(0.5) and scale.to_dict() == {"kind": "scale", "error": 0.5}


def test_random_walk_bias_variance_grows_linearly():
    step_std, m, n = 1e-3, 4000, 400  # m independent axes = m independent walks
    out = odo(OdometryBiasDrift(step_std=step_std), n, m=m, value=np.zeros(m))
    var = out.var(axis=1)
    k = np.arange(1, n + 1)
    slope = np.polyfit(k, var, 1)[0]
    assert abs(slope / step_std**2 - 1) < 0.1
    assert abs(var[399] / var[99] - 4.0) < 0.6


def test_odometry_bias_drift_reset_restarts_from_initial():
    model = OdometryBiasDrift(step_std=0.0, initial=[0.01, -0.02])
    a = odo(model, 3)
    np.testing.assert_allclose(a - 0.05, [[0.01, -0.02]] * 3)
    assert model.bias is not None
    model.reset()
    assert model.bias is None


def test_odometry_dropout_rate_and_nan_on_every_axis():
    out = odo(OdometryDropout(0.03), N)
    lost = np.isnan(out)
    assert np.all(lost[:, 0] == lost[:, 1])
    assert binomial_ok(lost[:, 0].sum(), N, 0.03)


# -- chains, seeds, order ------------------------------------------------------------------
def test_chain_order_matters():
    a = SensorChain([RangeBias(1.0), RangeScale(0.5)]).measure_range(10.0, 0, 0.0, np.random.default_rng())
    b = SensorChain([RangeScale(0.5), RangeBias(1.0)]).measure_range(10.0, 0, 0.0, np.random.default_rng())
    assert (a, b) == (16.5, 16.0)


def test_missing_readings_stay_missing_through_later_stages():
    rng = np.random.default_rng(0)
    assert math.isnan(SensorChain([RangeDropout(1.0), RangeBias(1.0), RangeQuantisation()]).measure_range(3, 0, 0, rng))
    assert SensorChain([RangeRate(every=2), RangeBias(1.0)]).measure_range(3.0, 1, 0.1, rng) is None


def test_same_seed_same_readings_and_reset_replays_state():
    chain = realistic_uwb(burst_rate=0.5, gross_probability=0.05)

    def run():
        chain.reset()
        rng = np.random.default_rng(42)
        return np.array([chain.measure_range(7.0, k, k * T, rng) for k in range(3000)], dtype=float)

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    assert np.isnan(a).any() and (a < 0).any()
    c = np.array([chain.measure_range(7.0, k, k * T, np.random.default_rng(43)) for k in range(50)], dtype=float)
    assert not np.array_equal(np.nan_to_num(c), np.nan_to_num(a[:50]))


def test_realistic_uwb_defaults_and_shipped_scenario_agree():
    s = rd.load_scenario("fig2d_realistic")
    assert s.range_sensor == realistic_uwb()
    kinds = [m.kind for m in s.range_sensor.models]
    assert kinds == ["bias", "gaussian", "gross_outliers", "quantise", "dropout", "burst_dropout"]
    assert [m.kind for m in realistic_uwb(rate_hz=6.0, nlos_probability=0.01).models][-1] == "rate"
    assert [m.kind for m in drifting_odometry().models] == ["scale", "bias_drift", "gaussian", "dropout"]


# -- scenario files ------------------------------------------------------------------------
ALL_KINDS_TOML = """
[[sensors.range]]
kind = "bias"
bias = 0.3
[[sensors.range]]
kind = "scale"
error = 0.01
[[sensors.range]]
kind = "gaussian"
std = 0.05
[[sensors.range]]
kind = "nlos"
probability = 0.02
scale = 1.0
distribution = "uniform"
[[sensors.range]]
kind = "gross_outliers"
probability = 0.01
[[sensors.range]]
kind = "quantise"
step = 0.02
[[sensors.range]]
kind = "dropout"
probability = 0.1
[[sensors.range]]
kind = "burst_dropout"
rate = 0.1
duration = 1.5
[[sensors.range]]
kind = "rate"
every = 2

[[sensors.odometry]]
kind = "scale"
error = [0.02, -0.01]
[[sensors.odometry]]
kind = "bias_drift"
step_std = 0.0002
initial = 0.001
[[sensors.odometry]]
kind = "gaussian"
std = 0.01
[[sensors.odometry]]
kind = "dropout"
probability = 0.02
"""


def test_toml_round_trip_of_every_kind():
    table = tomllib.loads(ALL_KINDS_TOML)
    base = rd.load_scenario("fig2d").to_dict()
    base["sensors"] = table["sensors"]
    s = scenario_from_dict(base)
    assert {m.kind for m in s.range_sensor.models} == set(RANGE_MODELS)
    assert {m.kind for m in s.odometry_sensor.models} == set(ODOMETRY_MODELS)
    again = scenario_from_dict(s.to_dict())
    assert again.range_sensor == s.range_sensor and again.odometry_sensor == s.odometry_sensor
    for given, written in zip(table["sensors"]["range"], s.range_sensor.to_list(), strict=True):
        assert {k: written[k] for k in given} == given
    t1 = rd.simulate(s.replace(duration=20.0))
    t2 = rd.simulate(again.replace(duration=20.0))
    np.testing.assert_array_equal(t1.measured_distance, t2.measured_distance)


@pytest.mark.parametrize(
    ("table", "odometry", "match"),
    [
        ({"kind": "laser"}, False, r"unknown range model kind 'laser'"),
        ({"kind": "bias", "offset": 1.0}, False, r"range model 'bias' has no option\(s\) \['offset'\]"),
        ({"kind": "dropout", "probability": 1.5}, False, r"probability in \[0, 1\], got 1.5"),
        ({"kind": "rate"}, False, r"exactly one of rate_hz > 0 \[Hz\] or every > 0"),
        ({"kind": "rate", "every": 2, "rate_hz": 5.0}, False, "exactly one of"),
        ({"kind": "rate", "every": 1.5}, False, r"'every' must be an integer"),
        ({"kind": "nlos", "distribution": "cauchy"}, False, r"'exponential' or 'uniform', got 'cauchy'"),
        ({"kind": "gross_outliers", "min_error": 5.0, "max_error": 1.0}, False, r"must be >= min_error"),
        ({"kind": "quantise", "step": 0.0}, False, r"quantisation step must be > 0"),
        ({"kind": "gaussian", "std": "big"}, False, r"bad option value"),
        ({"kind": "drift"}, True, r"unknown odometry model kind 'drift'"),
        ({"kind": "bias_drift", "sigma": 1.0}, True, r"has no option\(s\) \['sigma'\]"),
        ({"kind": "scale", "error": []}, True, r"must not be an empty list"),
        ({"kind": "scale", "error": -1.0}, True, r"> -1 on every axis"),
    ],
)
def test_bad_tables_raise_scenario_error(table, odometry, match):
    make = odometry_model_from_dict if odometry else range_model_from_dict
    with pytest.raises(ScenarioError, match=match):
        make(table)


def test_single_table_is_a_one_model_chain():
    assert chain_from_list({"kind": "bias", "bias": 0.1}, odometry=False) == SensorChain([RangeBias(0.1)])


# -- in the loop ---------------------------------------------------------------------------
def test_slow_range_sensor_in_the_loop_counts_no_rejections():
    s = rd.load_scenario("fig2d").replace(range_sensor=SensorChain([RangeRate(rate_hz=2.0)]))
    tr = rd.simulate(s)
    got = np.isfinite(tr.measured_distance)
    assert got.sum() == 301  # 2 Hz at t = 0, 0.5, ..., 150 s; control at 10 Hz
    assert tr.rejections == 0 and tr.final_status is rd.NavigatorStatus.RUNNING
    m = tr.metrics()
    assert m.docked and m.final_distance < 0.1  # ideal sensor: docks at 67.8 s; 2 Hz: 85.5 s


def test_realistic_scenario_keeps_commands_finite_and_bounded():
    tr = rd.simulate(rd.load_scenario("fig2d_realistic").replace(duration=60.0))
    speed = np.linalg.norm(tr.command, axis=1)
    assert np.all(np.isfinite(tr.command)) and speed.max() <= 0.75 + 1e-12
    frac_missing = np.isnan(tr.measured_distance).mean()
    assert 0.01 < frac_missing < 0.2
    assert tr.rejections >= np.isnan(tr.measured_distance).sum()
