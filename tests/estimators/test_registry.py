"""One estimator factory (make_estimator) over one registry (register_estimator), used by the navigator,
simulate, replay, the batch engine and Monte Carlo alike."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import rangedock as rd
import rangedock.estimators as estimators
from rangedock.analysis.montecarlo import batch_unsupported, monte_carlo
from rangedock.errors import ParameterError
from rangedock.estimators import (
    InformationEstimator,
    KalmanEstimator,
    PaperEstimator,
    available,
    by_name,
    make_estimator,
    recommended,
    register_estimator,
)
from rangedock.io.logs import log_from_trajectory
from rangedock.replay import replay
from rangedock.sim.batch import simulate_batch

SHIPPED = ["paper", "gradient", "rls", "mig", "ekf", "recommended"]


class HalfGain(PaperEstimator):
    """A user's estimator: the paper's (6) at half the scenario's gain Gamma (it has no compiled core)."""

    name = "half-gain"

    def __init__(self, params: rd.DockingParams, initial_estimate=None) -> None:
        super().__init__(dataclasses.replace(params, estimator_gain=0.5 * params.estimator_gain), initial_estimate)


@pytest.fixture
def fresh() -> Iterator[None]:
    """What a test registers goes with it (registrations are process-wide: the other tests must see
    the shipped names alone)."""
    with estimators._ESTIMATORS.restored():
        yield


@pytest.fixture
def registered(fresh) -> None:
    """``half-gain`` registered for this test only."""
    register_estimator("half-gain", HalfGain)


def test_the_shipped_names_in_order_and_each_builds_its_own_name(fig2d) -> None:
    assert available() == SHIPPED
    for name in SHIPPED:
        est = make_estimator(name, fig2d.params)
        assert est.name == name and type(est) is type(by_name(name, fig2d.params))


def test_none_is_the_papers_estimator_and_an_instance_is_used_as_it_is(fig2d) -> None:
    est = make_estimator(None, fig2d.params)
    assert type(est) is PaperEstimator and est.params is fig2d.params
    mine = KalmanEstimator(fig2d.params)
    assert make_estimator(mine, fig2d.params) is mine
    nav = rd.DockingNavigator(fig2d.params)
    assert type(nav.estimator) is PaperEstimator
    # the default flies the same numbers as the name and as an instance
    by_default = rd.simulate(fig2d).estimate
    np.testing.assert_array_equal(by_default, rd.simulate(fig2d, estimator="paper").estimate)
    np.testing.assert_array_equal(by_default, rd.simulate(fig2d, estimator=PaperEstimator(fig2d.params)).estimate)


def test_an_unknown_name_lists_the_registered_ones_everywhere(fig2d) -> None:
    names = ", ".join(SHIPPED)
    match = rf"^unknown estimator 'kalman'; known: {names} \(rangedock.estimators.register_estimator adds your own\)"
    for build in (
        lambda: make_estimator("kalman", fig2d.params),
        lambda: by_name("kalman", fig2d.params),
        lambda: rd.DockingNavigator(fig2d.params, estimator="kalman"),
        lambda: simulate_batch(fig2d, estimator="kalman"),
        lambda: monte_carlo(fig2d, 2, estimator="kalman"),
    ):
        with pytest.raises(ParameterError, match=match):
            build()
    with pytest.raises(ParameterError, match=f"unknown estimator 'kalman'; known: {names}.*or 'batch-fit'"):
        replay(log_from_trajectory(rd.simulate(fig2d)), estimator="kalman")


@pytest.mark.parametrize("spec", [3, 1.5, ["paper"], PaperEstimator])
def test_anything_else_is_refused_naming_what_is_taken(spec, fig2d) -> None:
    with pytest.raises(ParameterError, match=rf"estimator must be a registered name \({', '.join(SHIPPED)}\), "
                                             r"an Estimator or None, got "):
        make_estimator(spec, fig2d.params)


def test_monte_carlo_takes_names_only(fig2d) -> None:
    with pytest.raises(ParameterError, match="registered name .each run builds its own. or None, got PaperEstimator"):
        monte_carlo(fig2d, 2, estimator=PaperEstimator(fig2d.params))  # type: ignore[arg-type]


def test_a_name_is_registered_once(registered, fig2d) -> None:
    with pytest.raises(ParameterError, match=r"estimator 'paper' is registered already \(as _paper\)"):
        register_estimator("paper", HalfGain)
    with pytest.raises(ParameterError, match=r"estimator 'half-gain' is registered already \(as HalfGain\)"):
        register_estimator("half-gain")(HalfGain)
    assert type(by_name("paper", fig2d.params)) is PaperEstimator  # the shipped one stands
    assert available() == [*SHIPPED, "half-gain"]


def test_the_decorator_form_and_a_builder_function(fresh, fig2d) -> None:
    @register_estimator("wide-ekf")
    def wide_ekf(params: rd.DockingParams, **options: object) -> KalmanEstimator:
        return by_name("ekf", params, range_std=0.3, **options)  # type: ignore[return-value]

    assert wide_ekf.__name__ == "wide_ekf"  # returned unchanged
    est = make_estimator("wide-ekf", fig2d.params)
    assert type(est) is KalmanEstimator and est.noise.range_std == 0.3
    assert by_name("wide-ekf", fig2d.params, bias=True).estimate_bias  # options reach the builder
    with pytest.raises(ParameterError, match="estimator 'ekf'.*'nonsense'"):
        by_name("wide-ekf", fig2d.params, nonsense=1)
    register_estimator("not-one", lambda params: object())
    with pytest.raises(ParameterError, match="estimator 'not-one': its builder returned a object, not an Estimator"):
        make_estimator("not-one", fig2d.params)


def test_a_users_estimator_by_name_in_the_navigator_and_simulate(registered, fig2d) -> None:
    nav = rd.DockingNavigator(fig2d.params, estimator="half-gain")
    assert type(nav.estimator) is HalfGain
    assert nav.estimator.params.estimator_gain == pytest.approx(0.5 * fig2d.params.estimator_gain)
    by_name_ = rd.simulate(fig2d, estimator="half-gain")
    by_object = rd.simulate(fig2d, estimator=HalfGain(fig2d.params))
    np.testing.assert_array_equal(by_name_.estimate, by_object.estimate)
    paper = rd.simulate(fig2d)
    # it is the user's estimator that flew: half the gain converges more slowly
    assert by_name_.metrics().docking_time > paper.metrics().docking_time
    assert np.max(np.abs(by_name_.estimate - paper.estimate)) > 1.0


def test_a_users_estimator_by_name_in_replay(registered, fig2d) -> None:
    log = log_from_trajectory(rd.simulate(fig2d))
    by_name_ = replay(log, params=fig2d.params, estimator="half-gain")
    by_object = replay(log, params=fig2d.params, estimator=HalfGain(fig2d.params))
    assert by_name_.estimator == by_object.estimator == "half-gain"
    np.testing.assert_array_equal(by_name_.estimate, by_object.estimate)
    paper = replay(log, params=fig2d.params)
    assert np.max(np.abs(by_name_.estimate - paper.estimate)) > 1.0


def test_a_users_estimator_by_name_in_the_batch_engine(registered, fig2d) -> None:
    # no compiled core: the batch engine says so, naming it, and Monte Carlo flies it in the loop engine
    reason = "estimator 'half-gain' (HalfGain) has no compiled core; compiled: paper, ekf, recommended"
    assert batch_unsupported(fig2d, "half-gain") == reason
    with pytest.raises(ParameterError, match=reason.replace("(", r"\(").replace(")", r"\)")):
        simulate_batch(fig2d, estimator="half-gain")
    with pytest.raises(ParameterError, match="cannot run this Monte Carlo: estimator 'half-gain'"):
        monte_carlo(fig2d, 2, estimator="half-gain", engine="batch")


def test_a_registered_builder_of_a_compiled_estimator_flies_in_the_batch_engine(fresh, fig2d) -> None:
    pytest.importorskip("numba")
    register_estimator("wide-ekf", lambda params, **o: by_name("ekf", params, range_std=0.3, **o))
    sc = fig2d.replace(duration=20.0)
    q0s = np.array([[-25.0, -32.0], [30.0, 10.0]])
    named = simulate_batch(sc, q0s, estimator="wide-ekf", record="trajectory")
    instance = simulate_batch(sc, q0s, estimator=by_name("ekf", sc.params, range_std=0.3), record="trajectory")
    plain = simulate_batch(sc, q0s, estimator="ekf", record="trajectory")
    assert named.meta["per_world"] and named.meta["estimator"] == "ekf"
    np.testing.assert_array_equal(named.estimate, instance.estimate)
    assert np.max(np.abs(named.estimate - plain.estimate)) > 1e-3  # its own options flew


def test_a_users_estimator_by_name_in_monte_carlo(registered, fig2d) -> None:
    result = monte_carlo(fig2d, 2, seed=3, start_radius=30.0, estimator="half-gain")
    assert result.meta["engine"] == "loop" and result.estimator == "half-gain"
    for row in result.rows:  # each row is the user's estimator flown from that row's start (ideal sensors)
        assert row.status == "DOCKED"
        tr = rd.simulate(fig2d.replace(uav_start=np.array(row.start)), estimator=HalfGain(fig2d.params))
        assert row.docking_time == tr.metrics().docking_time
    paper = monte_carlo(fig2d, 2, seed=3, start_radius=30.0, engine="loop")
    assert [r.start for r in paper.rows] == [r.start for r in result.rows]
    assert all(h.docking_time > p.docking_time for h, p in zip(result.rows, paper.rows, strict=True))


SCRIPT = """
    import dataclasses
    import json

    import rangedock as rd
    from rangedock.analysis.montecarlo import monte_carlo
    from rangedock.estimators import PaperEstimator, register_estimator


    class HalfGain(PaperEstimator):
        name = "half-gain"

        def __init__(self, params, initial_estimate=None):
            super().__init__(dataclasses.replace(params, estimator_gain=0.5 * params.estimator_gain), initial_estimate)


    {top}register_estimator("half-gain", HalfGain)

    if __name__ == "__main__":
        {guarded}register_estimator("half-gain", HalfGain)
        r = monte_carlo(rd.load_scenario("fig2d"), 2, estimator="half-gain", executor="processes", workers=2)
        print(json.dumps([[row.status, row.docking_time, row.message] for row in r.rows]))
"""


@pytest.mark.parametrize("where", ["top level", "under __main__"])
def test_spawned_workers_know_a_name_registered_at_the_scripts_top_level(where: str, tmp_path: Path) -> None:
    """As register_estimator's docstring says: the workers of executor="processes" re-run the
    script's top level, not its ``if __name__ == "__main__":`` block."""
    top = where == "top level"
    script = tmp_path / "mine.py"
    script.write_text(textwrap.dedent(SCRIPT).format(top="" if top else "# ", guarded="# " if top else ""))
    out = subprocess.run([sys.executable, "-W", "error", str(script)], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path, check=True)
    rows = json.loads(out.stdout)
    if top:
        assert rows == [["DOCKED", 72.0, ""], ["DOCKED", 72.0, ""]]
    else:  # the parent knows the name, the workers do not: each run records it
        assert all(status == "ERROR" and "unknown estimator 'half-gain'" in message for status, _, message in rows)


def test_recommended_is_built_with_its_name(fig2d) -> None:
    est = recommended(fig2d.params)
    assert type(est) is InformationEstimator and est.name == "recommended"
    assert InformationEstimator.name == "information"  # the class keeps its own
    plain = InformationEstimator(fig2d.params, fallback=KalmanEstimator(fig2d.params))
    assert plain.name == "information"
    named = InformationEstimator(fig2d.params, fallback=KalmanEstimator(fig2d.params), name="mine")
    assert named.name == "mine" and recommended(fig2d.params).name == "recommended"
