import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import KalmanEstimator, PaperEstimator, WindowedEstimator, available, by_name


def test_available_names():
    assert available() == ["paper", "gradient", "rls", "mig", "ekf", "recommended"]


@pytest.mark.parametrize("name", ["paper", "gradient", "rls", "mig", "ekf", "recommended"])
def test_by_name_builds_a_working_estimator(name, fig2d):
    est = by_name(name, fig2d.params)
    m = rd.simulate(fig2d, estimator=est).metrics()
    assert m.docked and m.final_error < 1e-2


def test_paper_is_the_faithful_estimator(fig2d):
    assert type(by_name("paper", fig2d.params)) is PaperEstimator
    with pytest.raises(ParameterError, match="takes no options"):
        by_name("paper", fig2d.params, gate=True)


def test_recommended_configuration(fig2d):
    est = by_name("recommended", fig2d.params)
    assert isinstance(est, WindowedEstimator) and est.estimate_bias
    fb = est.fallback
    assert isinstance(fb, KalmanEstimator)
    assert fb.estimate_bias and fb.drift and fb.gate is not None and fb.gate.sigmas == 4.0
    assert by_name("recommended", fig2d.params, drift=False).fallback.drift is False


def test_flat_options(fig2d):
    est = by_name("rls", fig2d.params, gate_sigmas=3.0, range_std=0.2, bias=True)
    assert est.gate.sigmas == 3.0 and est.noise.range_std == 0.2 and est.estimate_bias


def test_unknown_name_lists_the_names(fig2d):
    with pytest.raises(ParameterError, match="unknown estimator 'kalman'.*paper, gradient, rls, mig, ekf, recommended"):
        by_name("kalman", fig2d.params)
    with pytest.raises(ParameterError, match="estimator 'rls'.*nonsense"):
        by_name("rls", fig2d.params, nonsense=1)


def test_navigator_takes_it(fig2d):
    nav = rd.DockingNavigator(fig2d.params, estimator=by_name("ekf", fig2d.params))
    u = nav.start(10.0)
    assert np.all(np.isfinite(u))
