"""Hypothesis strategies shared by the property tests: gains inside the proven region."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from rangedock import DockingParams, excitation

fractions = st.floats(0.05, 0.95)


@st.composite
def proven_params(draw: st.DrawFn, dimension: int, matrix_gain: bool = False, project: bool = False) -> DockingParams:
    """Random DockingParams satisfying (9) and (10) strictly."""
    T = draw(st.floats(0.02, 0.3))
    U = draw(st.floats(0.2, 3.0))
    beta = draw(fractions) / T
    C = draw(fractions) * beta
    alpha = draw(fractions) * 2.0 / (T * U) ** 2
    if matrix_gain:
        seed = draw(st.integers(0, 2**32 - 1))
        rng = np.random.default_rng(seed)
        basis, _ = np.linalg.qr(rng.standard_normal((dimension, dimension)))
        eig = alpha * np.concatenate([[1.0], rng.uniform(0.05, 1.0, dimension - 1)])
        gain: float | np.ndarray = (basis * eig) @ basis.T
        gain = 0.5 * (gain + gain.T)
    else:
        gain = alpha
    ex = excitation.planar(draw(st.sampled_from([4, 8, 36]))) if dimension == 2 else excitation.spatial(
        draw(st.sampled_from([16, 48, 96]))
    )
    return DockingParams(
        period=T, max_speed=U, estimator_gain=gain, control_gain=beta, excitation_gain=C, excitation=ex,
        project_estimate=project,
    )


def vectors(dimension: int, scale: float) -> st.SearchStrategy[np.ndarray]:
    return st.lists(st.floats(-scale, scale), min_size=dimension, max_size=dimension).map(np.array)
