"""The offline robust batch fit: known answers, with outliers, bias and degenerate geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rangedock.errors import ParameterError
from rangedock.estimators.lsq import (
    OFFLINE,
    OFFLINE_LINEAR_ITERATIONS,
    _exact_median,
    fit_landmark,
    gauss_newton,
    start_bias,
    starts,
)

LANDMARK = np.array([2.0, -1.0, 0.5])
BIAS = 0.25


def _trajectory(n: int = 800, flat: bool = False) -> np.ndarray:
    s = np.linspace(0.0, 6.0 * np.pi, n)
    z = np.zeros(n) if flat else 1.0 + 0.8 * np.sin(0.37 * s)
    return np.column_stack([3.0 * np.cos(s) + 0.1 * s, 2.5 * np.sin(s), z])


def _ranges(p: np.ndarray, rng: np.random.Generator, *, noise: float = 0.05, outliers: float = 0.05):
    r = np.linalg.norm(p - LANDMARK, axis=1) + BIAS + rng.normal(0, noise, p.shape[0])
    n_out = int(outliers * p.shape[0])
    idx = rng.choice(p.shape[0], n_out, replace=False)
    gross, nlos = idx[: n_out // 2], idx[n_out // 2 :]
    r[gross] = rng.choice([-5.0, -120.0, 250.0, 480.0], gross.size)  # UWB gross errors
    r[nlos] += rng.uniform(1.0, 3.0, nlos.size)  # positive NLOS excess
    return r, gross, nlos


def test_exact_data_is_fitted_exactly() -> None:
    p = _trajectory()
    r = np.linalg.norm(p - LANDMARK, axis=1) + BIAS
    fit = fit_landmark(p, r)
    np.testing.assert_allclose(fit.landmark, LANDMARK, atol=1e-6)
    assert fit.bias == pytest.approx(BIAS, abs=1e-6)
    assert fit.converged and fit.n_outliers == 0


def test_outliers_and_bias_known_answer() -> None:
    rng = np.random.default_rng(7)
    p = _trajectory()
    r, gross, nlos = _ranges(p, rng)
    fit = fit_landmark(p, r)
    assert np.linalg.norm(fit.landmark - LANDMARK) < 0.03
    assert fit.bias == pytest.approx(BIAS, abs=0.01)
    assert fit.scale == pytest.approx(0.05, rel=0.2)
    # every gross and NLOS outlier gets zero weight; almost no good range does
    assert np.all(fit.weights[gross] == 0) and np.all(fit.weights[nlos] == 0)
    assert fit.n_outliers <= gross.size + nlos.size + 5


def test_robustness_is_what_makes_the_difference() -> None:
    rng = np.random.default_rng(7)
    p = _trajectory()
    r, _, _ = _ranges(p, rng)
    ok = r > 0  # a plain least-squares fit would need the negative ones removed at least
    plain = fit_landmark(p[ok], r[ok], huber=np.inf, outlier_threshold=np.inf)
    robust = fit_landmark(p, r)
    e_plain = np.linalg.norm(plain.landmark - LANDMARK)
    e_robust = np.linalg.norm(robust.landmark - LANDMARK)
    assert e_plain > 20 * e_robust


def test_bias_must_be_estimated_to_be_unbiased() -> None:
    rng = np.random.default_rng(1)
    p = _trajectory()
    r, _, _ = _ranges(p, rng, outliers=0.0, noise=0.01)
    with_b = fit_landmark(p, r)
    without = fit_landmark(p, r, estimate_bias=False)
    assert np.linalg.norm(with_b.landmark - LANDMARK) < 0.01
    assert np.linalg.norm(without.landmark - LANDMARK) > 0.05
    assert without.bias == 0.0


def test_flat_trajectory_recovers_the_height_up_to_its_mirror_image() -> None:
    # Ranges from a plane cannot tell p* from its reflection: the fit finds one of the two.
    rng = np.random.default_rng(2)
    p = _trajectory(flat=True)
    r, _, _ = _ranges(p, rng, noise=0.02, outliers=0.02)
    fit = fit_landmark(p, r)
    np.testing.assert_allclose(fit.landmark[:2], LANDMARK[:2], atol=0.05)
    assert abs(fit.landmark[2]) == pytest.approx(LANDMARK[2], abs=0.15)


def test_planar_problem() -> None:
    rng = np.random.default_rng(3)
    p = _trajectory()[:, :2]
    r = np.linalg.norm(p - LANDMARK[:2], axis=1) + BIAS + rng.normal(0, 0.03, p.shape[0])
    r[::40] = -1.0
    fit = fit_landmark(p, r)
    np.testing.assert_allclose(fit.landmark, LANDMARK[:2], atol=0.02)
    assert fit.n_outliers >= p.shape[0] // 40


def test_too_few_ranges_and_bad_shapes() -> None:
    p = _trajectory(10)
    with pytest.raises(ParameterError, match="needs at least 5 valid ranges, got 3"):
        fit_landmark(p[:3], np.ones(3))
    with pytest.raises(ParameterError, match="positions must have shape"):
        fit_landmark(p, np.ones(4))


# -- the shared Gauss-Newton (the windowed estimator's per-reading settings) -------------


def test_lsq_known_answer_static_and_constant_velocity():
    rng = np.random.default_rng(1)
    x = rng.uniform(-20, 20, (300, 3))
    p, b, v = np.array([3.0, -2.0, 1.0]), 0.2, np.array([0.05, -0.03, 0.01])
    r = np.linalg.norm(x - p, axis=1) + b
    fit = gauss_newton(x, r, np.zeros(3), 0.0, iterations=30)
    np.testing.assert_allclose(fit.landmark, p, atol=1e-6)
    assert fit.bias == pytest.approx(b, abs=1e-6) and fit.sigma_min > 0.1
    t = np.linspace(-100, 0, 300)
    r = np.linalg.norm(x - p - t[:, None] * v, axis=1) + b
    cv = gauss_newton(x, r, p + 1.0, 0.0, t=t, iterations=40)
    np.testing.assert_allclose(cv.velocity, v, atol=1e-6)
    np.testing.assert_allclose(cv.landmark, p, atol=1e-5)


def test_lsq_rejects_gross_outliers_and_finds_the_mirror():
    rng = np.random.default_rng(2)
    x = np.column_stack([rng.uniform(-20, 20, (400, 2)), 0.3 * rng.standard_normal(400)])  # nearly flat
    p = np.array([4.0, 1.0, -6.0])
    r = np.linalg.norm(x - p, axis=1) + 0.25 + 0.05 * rng.standard_normal(400)
    r[::20] += 300.0
    best = min(
        (gauss_newton(x, r, s, 0.0, iterations=40) for s in starts(x, r)),
        key=lambda f: f.loss(0.05, 1.345, 4.0),
    )
    assert np.linalg.norm(best.landmark - p) < 0.3
    assert best.bias == pytest.approx(0.25, abs=0.05)
    assert np.all(best.weights[::20] == 0)


# -- one least squares: the offline fit is the shared Gauss-Newton started cold -----------


def _cold(p, r, *, estimate_bias=True, **settings):
    """The shared least squares from its robust starts, best candidate on a common scale."""
    linear = settings.pop("linear_iterations", 20)
    fits = [
        gauss_newton(p, r, c, start_bias(p, r, c) if estimate_bias else 0.0, with_bias=estimate_bias,
                     iterations=100, tolerance=1e-7, **settings)
        for c in starts(p, r, linear_iterations=linear)
    ]
    s_ref = min(f.scale for f in fits)
    return min(fits, key=lambda f: f.loss(s_ref, 1.345, 4.0))


@pytest.mark.parametrize("flat", [False, True])
@pytest.mark.parametrize("estimate_bias", [True, False])
def test_offline_fit_equals_the_shared_least_squares_started_cold(flat: bool, estimate_bias: bool) -> None:
    rng = np.random.default_rng(11)
    p = _trajectory(600, flat=flat)
    r, gross, _ = _ranges(p, rng)
    valid = r > 0
    fit = fit_landmark(p, r, estimate_bias=estimate_bias)
    cold = _cold(p[valid], r[valid], estimate_bias=estimate_bias, linear_iterations=OFFLINE_LINEAR_ITERATIONS,
                 **OFFLINE)
    np.testing.assert_allclose(fit.landmark, cold.landmark, rtol=0, atol=1e-9)
    assert fit.bias == pytest.approx(cold.bias, abs=1e-9) and fit.scale == pytest.approx(cold.scale, abs=1e-9)
    np.testing.assert_allclose(fit.residuals[valid], cold.residuals, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fit.weights[valid], cold.weights)
    assert (fit.iterations, fit.converged) == (cold.iterations, cold.converged) and fit.converged


def test_per_reading_settings_reach_the_offline_fit() -> None:
    """With an odd number of ranges the partition median is the exact one, so the windowed
    estimator's settings, iterated to convergence, land on the offline fit's minimum."""
    rng = np.random.default_rng(12)
    p = _trajectory(701)
    r = np.linalg.norm(p - LANDMARK, axis=1) + BIAS + rng.normal(0, 0.05, p.shape[0])
    r[::25] += 40.0
    fit = fit_landmark(p, r)
    cold = _cold(p, r)
    np.testing.assert_allclose(fit.landmark, cold.landmark, rtol=0, atol=1e-9)
    assert fit.bias == pytest.approx(cold.bias, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    arrays(np.float64, st.integers(1, 41),
           elements=st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from([0.0, -0.0, 1.0, -np.inf]))),
)
def test_exact_median_is_np_median_to_the_bit(a: np.ndarray) -> None:
    expected = float(np.median(a))
    got = _exact_median(a)
    assert got == expected and math.copysign(1.0, got) == math.copysign(1.0, expected)  # -0.0 included


def test_exact_median_leaves_a_nan_or_an_infinity_to_np_median() -> None:
    assert math.isnan(_exact_median(np.array([1.0, np.nan, 2.0])))
    assert _exact_median(np.array([np.inf, 1.0, 2.0])) == 2.0
    with pytest.warns(RuntimeWarning):  # np.median's own warning for inf - inf
        assert math.isnan(_exact_median(np.array([np.inf, -np.inf])))


def test_exact_median_leaves_other_dtypes_shapes_and_overflow_to_np_median() -> None:
    a32 = np.array([1.0, 1.0 + 2.0**-23], np.float32)
    assert _exact_median(a32) == float(np.median(a32))  # averaged in float32, as numpy does
    a2 = np.array([[1.0, 2.0], [3.0, 7.0]])
    assert _exact_median(a2) == float(np.median(a2))
    with pytest.warns(RuntimeWarning, match="overflow"):
        assert _exact_median(np.array([1.7e308, 1.7e308])) == math.inf


def test_starts_without_mirrors_is_the_linear_start_alone() -> None:
    rng = np.random.default_rng(4)
    x = _trajectory(300, flat=True)
    r, _, _ = _ranges(x, rng)
    with_mirrors = starts(x, r)
    assert len(with_mirrors) == 4  # flat: the mirror images are added
    alone = starts(x, r, mirrors=False)
    assert len(alone) == 1 and np.array_equal(alone[0], with_mirrors[0])
    # in 2D there are no mirror images to leave out
    assert np.array_equal(starts(x[:, :2], r, mirrors=False)[0], starts(x[:, :2], r)[0])
