import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import vectors

from rangedock import DockingParams, PaperEstimator, estimator_update, lyapunov
from rangedock.estimators import project_onto_ball, regression_target


@given(vectors(3, 50.0), vectors(3, 0.1))
def test_parametric_model_5(q_prev, phi):
    d_prev = np.linalg.norm(q_prev)
    d = np.linalg.norm(q_prev + phi)
    assert regression_target(d, d_prev, phi) == pytest.approx(phi @ q_prev, abs=1e-9)


@given(vectors(2, 50.0), vectors(2, 50.0), vectors(2, 0.1), st.floats(0.1, 300.0))
def test_update_6_and_recursion_11(q_prev, q_hat_prev, phi, alpha):
    d_prev, d = np.linalg.norm(q_prev), np.linalg.norm(q_prev + phi)
    q_hat, eps = estimator_update(q_hat_prev, phi, d, d_prev, alpha)
    assert eps == pytest.approx(-phi @ (q_hat_prev - q_prev), abs=1e-8)
    expected_error = (np.eye(2) - alpha * np.outer(phi, phi)) @ (q_hat_prev - q_prev)
    np.testing.assert_allclose(q_hat - (q_prev + phi), expected_error, atol=1e-8)


def test_matrix_gain_equals_scalar_gain_times_identity():
    q_hat_prev, phi = np.array([1.0, 2.0]), np.array([0.05, -0.02])
    a, _ = estimator_update(q_hat_prev, phi, 10.0, 10.1, 7.0)
    b, _ = estimator_update(q_hat_prev, phi, 10.0, 10.1, 7.0 * np.eye(2))
    np.testing.assert_allclose(a, b, rtol=1e-15)


def test_projection_onto_the_d_ball():
    v = np.array([3.0, 4.0])
    np.testing.assert_allclose(project_onto_ball(v, 2.5), [1.5, 2.0])
    assert project_onto_ball(v, 6.0) is v
    q_hat, _ = estimator_update(np.array([30.0, 40.0]), np.zeros(2), 5.0, 5.0, 1.0, project=True)
    assert np.linalg.norm(q_hat) == pytest.approx(5.0)


def test_lyapunov_12():
    e = np.array([1.0, 2.0])
    assert lyapunov(e, 4.0) == pytest.approx(5.0 / 4.0)
    g = np.diag([1.0, 4.0])
    assert lyapunov(e, g) == pytest.approx(1.0 + 1.0)


def test_paper_estimator_reduces_gain_for_long_displacements():
    p = DockingParams(period=0.1, max_speed=0.75, estimator_gain=300.0, control_gain=5.0, excitation_gain=4.0)
    est = PaperEstimator(p)
    q = np.array([-10.0, 4.0])
    phi = np.array([0.5, 0.3])  # 0.58 m, far beyond T U = 0.075 m: (9) would fail with the full gain
    est.update(np.linalg.norm(q + phi), np.linalg.norm(q), phi, 8)
    v_before = lyapunov(np.zeros(2) - q, 300.0)
    v_after = lyapunov(est.estimate - (q + phi), 300.0)
    assert v_after <= v_before
    # with the full gain the same update would blow the error up
    raw, _ = estimator_update(np.zeros(2), phi, np.linalg.norm(q + phi), np.linalg.norm(q), 300.0)
    assert lyapunov(raw - (q + phi), 300.0) > v_before


def test_lyapunov_series_matches_the_scalar_form():
    from rangedock.estimators import lyapunov_series

    rng = np.random.default_rng(0)
    e = rng.standard_normal((20, 3))
    g = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
    np.testing.assert_allclose(lyapunov_series(e, g), [lyapunov(x, g) for x in e], rtol=1e-12)
    np.testing.assert_allclose(lyapunov_series(e, 7.0), [lyapunov(x, 7.0) for x in e], rtol=1e-12)
