import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import (
    InformationEstimator,
    KalmanEstimator,
    PaperEstimator,
    WindowedEstimator,
    available,
    by_name,
    windowed,
)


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
    assert isinstance(est, InformationEstimator) and est.estimate_bias and est.test_drift
    assert est.options()["criterion"] == "aic" and est.range_std == 0.1
    fb = est.fallback
    assert isinstance(fb, KalmanEstimator)
    assert fb.estimate_bias and fb.drift and fb.gate is not None and fb.gate.sigmas == 4.0
    assert by_name("recommended", fig2d.params, drift=False).fallback.drift is False
    # range_std is the sensor's: it reaches both the fit and the EKF
    both = by_name("recommended", fig2d.params, range_std=0.2)
    assert both.range_std == 0.2 and both.fallback.noise.range_std == 0.2


def test_windowed_is_the_previous_recommended(fig2d):
    est = windowed(fig2d.params)
    assert isinstance(est, WindowedEstimator) and est.name == "window" and est.window == 1500
    assert isinstance(est.fallback, KalmanEstimator) and est.fallback.drift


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


@pytest.mark.parametrize("name", available())
def test_name_is_the_registry_key(name, fig2d):
    """What a report shows (``est.name``) is what ``by_name`` takes back."""
    assert by_name(name, fig2d.params).name == name


def test_window_class_with_another_fallback_is_not_called_recommended(fig2d):
    est = WindowedEstimator(fig2d.params, fallback=PaperEstimator(fig2d.params))
    assert est.name == "window" and by_name("recommended", fig2d.params).name == "recommended"
    assert est.options()["fallback"] == {"name": "paper"}


def test_the_package_imports_only_downward():
    """estimators/ may use errors, _validate, _numeric, _registry, params, excitation, controller and itself: never the
    navigator, the simulator, replay or analysis (which all use it)."""
    import ast
    from pathlib import Path

    import rangedock.estimators as pkg

    allowed = {"errors", "_validate", "_numeric", "_registry", "params", "excitation", "controller"}
    for path in Path(pkg.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                top = (node.module or "").split(".")[0]
                names = {a.name for a in node.names} if not top else {top}
                assert names <= allowed, f"{path.name} imports {names - allowed}"
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(m.startswith("rangedock") for m in mods), f"{path.name}: absolute import {mods}"
