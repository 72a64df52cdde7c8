"""The Estimator interface: what it declares for every estimator (name, bias, options)."""

import numpy as np
import pytest

from rangedock.estimators import Estimator, EstimatorUpdate, PaperEstimator, by_name


class _Minimal(Estimator):
    """The least an estimator has to implement."""

    def __init__(self) -> None:
        self._q = np.zeros(2)

    @property
    def estimate(self):
        return self._q

    def reset(self, initial_estimate):
        self._q = np.array(initial_estimate, dtype=float)

    def update(self, distance, previous_distance, displacement, steps):
        self._q = self._q + displacement
        return EstimatorUpdate(True)


def test_defaults_of_the_interface():
    est = _Minimal()
    assert est.name == "estimator" and est.bias == 0.0 and est.options() == {}
    assert EstimatorUpdate(True) == (True, 0.0, "")


def test_paper_estimator_has_no_bias_and_no_options(fig2d):
    est = PaperEstimator(fig2d.params)
    assert est.bias == 0.0 and est.options() == {}


def test_a_minimal_estimator_can_be_a_fallback(fig2d):
    """The windowed estimator reads its fallback's bias and options through the interface."""
    est = by_name("recommended", fig2d.params)
    assert est.bias == est.fallback.bias
    from rangedock.estimators import WindowedEstimator

    w = WindowedEstimator(fig2d.params, fallback=_Minimal())
    assert w.bias == 0.0 and w.options()["fallback"] == {"name": "estimator"}


@pytest.mark.parametrize("name", ["paper", "ekf", "rls", "recommended"])
def test_the_initial_estimate_is_the_constructors_and_a_copy(fig2d, name):
    """What a compiled twin starts from: the q_hat_0 given to the constructor, whatever the
    estimator did since (a reset to another start, updates), and never the live array."""
    est = by_name(name, fig2d.params, initial_estimate=[1.0, -2.0])
    est.reset(np.array([5.0, 5.0]))
    est.initialize(10.0)
    est.update(10.1, 10.0, np.array([0.1, 0.0]), 1)
    q0 = est.initial_estimate
    np.testing.assert_array_equal(q0, [1.0, -2.0])
    q0[:] = 9.0
    np.testing.assert_array_equal(est.initial_estimate, [1.0, -2.0])
    np.testing.assert_array_equal(by_name(name, fig2d.params).initial_estimate, [0.0, 0.0])


def test_an_estimator_that_keeps_no_initial_estimate_says_none():
    assert _Minimal().initial_estimate is None


def test_the_default_restart_is_a_reset_at_the_estimate_moved_by_the_displacement(fig2d):
    """An estimator whose state is its estimate (the paper's (6)) restarts a pair as the navigator
    always did: reset(estimate + displacement)."""
    est, ref = PaperEstimator(fig2d.params), PaperEstimator(fig2d.params)
    for e in (est, ref):
        e.reset(np.array([3.0, -4.0]))
        e.initialize(6.0)
        e.update(5.5, 6.0, np.array([0.2, 0.1]), 1)
    q = est.estimate.copy()
    est.restart(np.array([0.5, -0.25]), 3)
    ref.reset(q + np.array([0.5, -0.25]))
    assert np.array_equal(est.estimate, ref.estimate) and np.allclose(est.estimate, q + [0.5, -0.25])
