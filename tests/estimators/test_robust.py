import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import (
    GradientEstimator,
    InnovationGate,
    PaperEstimator,
    biased_regression,
    project_biased,
    range_step_consistent,
)
from rangedock.sim.sensors import GrossOutliers, SensorChain

coord = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(coord, min_size=3, max_size=3), st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(-1, 1))
def test_biased_regression_is_exact(q, phi, b):
    q, phi = np.array(q), np.array(phi)
    r_i = float(np.linalg.norm(q)) + b
    r_j = float(np.linalg.norm(q + phi)) + b
    zeta, h = biased_regression(r_j, r_i, phi)
    assert zeta == pytest.approx(float(h @ np.append(q, b)), abs=1e-8 * (1 + r_i * r_i))
    assert h[-1] == pytest.approx(r_j - r_i)


def test_biased_regression_without_bias_is_model_5():
    zeta, h = biased_regression(5.0, 4.0, np.array([0.3, 0.4]))
    assert zeta == pytest.approx(0.5 * (25 - 16 - 0.25))
    np.testing.assert_allclose(h, [0.3, 0.4, 1.0])


@settings(max_examples=200, deadline=None)
@given(st.lists(coord, min_size=2, max_size=2), st.floats(0, 60), st.floats(-1, 1))
def test_projection_bounds_norm(v, d, b):
    out = project_biased(np.array(v), d, b)
    assert np.linalg.norm(out) <= max(d - b, 0.0) + 1e-9 or np.linalg.norm(out) == pytest.approx(np.linalg.norm(v))
    assert np.linalg.norm(out) <= np.linalg.norm(v) + 1e-12


def test_range_step_consistent_known_answer():
    phi = np.array([0.06, 0.08])  # ||phi|| = 0.1
    assert range_step_consistent(10.1, 10.0, phi, 0.05)
    assert range_step_consistent(10.14, 10.0, phi, 0.05)
    assert not range_step_consistent(10.2, 10.0, phi, 0.05)
    assert not range_step_consistent(310.0, 10.0, phi, 0.5)


def test_gate_counts_and_forces_after_max_consecutive():
    gate = InnovationGate(sigmas=3.0, max_consecutive=2)
    assert gate.check(2.9, 1.0).accept
    a, b, c = gate.check(10.0, 1.0), gate.check(10.0, 1.0), gate.check(10.0, 1.0)
    assert (a.accept, b.accept) == (False, False)
    assert c.accept and c.forced
    assert (gate.refused, gate.forced) == (2, 1)
    assert gate.check(math.nan, 1.0).accept is False


@pytest.mark.parametrize("kwargs, match", [({"sigmas": 0}, "sigmas"), ({"max_consecutive": 0}, "max_consecutive")])
def test_gate_rejects_bad_options(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        InnovationGate(**kwargs)


def test_gradient_without_options_equals_paper(fig2d):
    a = rd.simulate(fig2d, estimator=PaperEstimator(fig2d.params))
    b = rd.simulate(fig2d, estimator=GradientEstimator(fig2d.params))
    np.testing.assert_allclose(a.estimate, b.estimate, atol=1e-9)


def _outlier_world(fig2d):
    return fig2d.replace(range_sensor=SensorChain([GrossOutliers(probability=0.05)]), seed=3)


def test_gate_rejects_gross_outliers_that_break_the_paper(fig2d):
    world = _outlier_world(fig2d)
    plain = rd.simulate(world).metrics()
    gated = rd.simulate(world, estimator=GradientEstimator(world.params, gate=InnovationGate())).metrics()
    n = round(world.duration / world.params.period)
    # the paper's estimator is thrown off by the outliers; the gated one docks
    assert gated.docked and gated.final_error < 0.05
    assert plain.final_error > 10 * gated.final_error
    # every outlier is counted: ~5 % of the readings (negatives by the navigator, the rest by the gate)
    assert 0.03 * n < gated.rejections < 0.08 * n


def test_bias_estimation_finds_the_bias(feed):
    params = rd.load_scenario("fig2d").params
    est = GradientEstimator(params, estimate_bias=True)
    plain = GradientEstimator(params)
    q = feed(est, bias=0.3)
    feed(plain, bias=0.3)
    assert est.bias == pytest.approx(0.3, abs=0.02)
    assert np.linalg.norm(est.estimate - q) < 0.05
    assert np.linalg.norm(plain.estimate - q) > 0.2


def test_projection_keeps_estimate_inside_the_ball(fig2d):
    est = GradientEstimator(fig2d.params, project=True)
    tr = rd.simulate(fig2d.replace(duration=20.0), estimator=est)
    ok = tr.accepted & np.isfinite(tr.measured_distance)
    norms = np.linalg.norm(tr.estimate[ok], axis=1)
    assert np.all(norms <= tr.measured_distance[ok] + 1e-9)
    # and without the projection the initial transient leaves the ball at some step
    free = rd.simulate(fig2d.replace(duration=20.0), estimator=GradientEstimator(fig2d.params, project=False))
    assert np.any(np.linalg.norm(free.estimate, axis=1) > free.measured_distance + 1e-6)
