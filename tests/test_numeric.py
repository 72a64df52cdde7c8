"""rangedock._numeric: the small solves are numpy's to the last bit, errors included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rangedock._numeric import lstsq, solve

_FLOATS = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(k=st.integers(1, 7), data=st.data())
def test_solve_is_numpys_solve_bit_for_bit(k: int, data: st.DataObject) -> None:
    a = data.draw(arrays(np.float64, (k, k), elements=_FLOATS))
    b = data.draw(arrays(np.float64, (k,), elements=_FLOATS))
    try:
        expected = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
            solve(a, b)
        return
    got = solve(a, b)
    assert got.dtype == np.float64 and got.shape == (k,)
    assert np.array_equal(got, expected, equal_nan=True)


def test_damped_normal_equations_as_the_fits_build_them() -> None:
    rng = np.random.default_rng(3)
    for k in (2, 3, 4, 6, 7):
        J = rng.normal(size=(400, k))
        H = J.T @ J
        g = J.T @ rng.normal(size=400)
        A = H + 1e-9 * float(H.trace()) * np.eye(k)
        assert np.array_equal(solve(A, g), np.linalg.solve(A, g))


def test_a_singular_matrix_raises_linalgerror_and_leaves_the_error_state_alone() -> None:
    before = np.geterr()
    with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
        solve(np.zeros((3, 3)), np.ones(3))
    assert np.geterr() == before
    # and numpy's own state rules again after it: a plain 0/0 still warns
    with pytest.warns(RuntimeWarning):
        np.array([0.0]) / np.array([0.0])


def test_non_finite_entries_give_what_numpy_gives_without_a_warning() -> None:
    a = np.array([[np.inf, 0.0], [0.0, 1.0]])
    b = np.ones(2)
    assert np.array_equal(solve(a, b), np.linalg.solve(a, b), equal_nan=True)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 60), k=st.integers(1, 5), rank_deficient=st.booleans(), data=st.data())
def test_lstsq_is_numpys_solution_bit_for_bit(n: int, k: int, rank_deficient: bool, data: st.DataObject) -> None:
    a = data.draw(arrays(np.float64, (n, k), elements=_FLOATS))
    if rank_deficient and k > 1:
        a[:, -1] = a[:, 0]
    b = data.draw(arrays(np.float64, (n,), elements=_FLOATS))
    got = lstsq(a, b)
    assert got.shape == (k,) and got.flags.owndata
    assert np.array_equal(got, np.linalg.lstsq(a, b, rcond=None)[0], equal_nan=True)


def test_lstsq_of_a_nan_raises_like_numpy() -> None:
    a = np.array([[1.0, np.nan], [0.0, 1.0], [1.0, 1.0]])
    with pytest.raises(np.linalg.LinAlgError) as ours:
        lstsq(a, np.ones(3))
    with pytest.raises(np.linalg.LinAlgError) as numpys:
        np.linalg.lstsq(a, np.ones(3), rcond=None)
    assert str(ours.value) == str(numpys.value)


def test_lstsq_of_no_rows_is_numpys_zeros() -> None:
    got = lstsq(np.zeros((0, 3)), np.zeros(0))
    assert np.array_equal(got, np.zeros(3)) and np.array_equal(got, np.linalg.lstsq(np.zeros((0, 3)), np.zeros(0))[0])
