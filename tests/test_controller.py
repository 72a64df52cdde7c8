import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import vectors

from rangedock import control, excitation_scale, saturate


@given(vectors(3, 100.0), st.floats(0.01, 10.0))
def test_saturate_is_projection_3(u, U):
    u_bar, s = saturate(u, U)
    norm = np.linalg.norm(u)
    assert np.linalg.norm(u_bar) <= U  # exactly, not within a tolerance
    assert np.sqrt(u_bar @ u_bar) <= U
    assert 0 < s <= 1
    if norm <= U:
        np.testing.assert_array_equal(u_bar, u)
        assert s == 1.0
    else:
        assert s == pytest.approx(U / norm, rel=1e-14)
        np.testing.assert_allclose(u_bar, u * U / norm)


def test_excitation_scale_assumption_iii1():
    assert excitation_scale(0.0) == 0.0
    assert excitation_scale(3.0) == 3.0
    assert excitation_scale(3.0, 2.0) == 2.0 and excitation_scale(1.0, 2.0) == 1.0


def test_control_paper_and_relative_forms():
    q_hat = np.array([1.0, -2.0])
    sigma = np.array([0.0, 1.0])
    np.testing.assert_allclose(control(q_hat, 4.0, sigma, 5.0, 2.0), [-5.0, 10.0 + 8.0])
    np.testing.assert_allclose(control(q_hat, 4.0, sigma, 5.0, 2.0, excitation_limit=1.0), [-5.0, 12.0])
    off = np.array([1.0, 1.0])
    # relative docking: the excitation is not scaled by f(d)
    np.testing.assert_allclose(control(q_hat, 4.0, sigma, 5.0, 2.0, docking_offset=off), [0.0, 15.0 + 2.0])
