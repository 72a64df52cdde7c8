"""The offline robust batch fit: known answers, with outliers, bias and degenerate geometry."""

from __future__ import annotations

import numpy as np
import pytest

from rangedock.analysis.batch_fit import fit_landmark
from rangedock.errors import ParameterError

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
