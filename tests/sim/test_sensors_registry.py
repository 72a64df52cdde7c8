"""A user's sensor model: register_sensor, the same registry style as estimators and autopilots."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ParameterError, ScenarioError
from rangedock.sim import sensors as S
from rangedock.sim.scenario import scenario_from_dict

RANGE_KINDS = ["gaussian", "bias", "scale", "quantise", "nlos", "gross_outliers", "dropout", "burst_dropout", "rate"]
ODOMETRY_KINDS = ["gaussian", "scale", "bias_drift", "dropout"]


@pytest.fixture
def fresh() -> Iterator[None]:
    """What a test registers goes with it (registrations are process-wide)."""
    with S.RANGE_MODELS.restored(), S.ODOMETRY_MODELS.restored():
        yield


def test_the_shipped_kinds_in_order() -> None:
    assert list(S.RANGE_MODELS) == RANGE_KINDS and S.ODOMETRY_MODELS.names() == ODOMETRY_KINDS
    assert S.RANGE_MODELS["bias"] is S.RangeBias and S.RangeBias.kind == "bias"
    assert S.ODOMETRY_MODELS["gaussian"] is S.GaussianOdometryNoise  # one kind name per sensor


def test_a_users_model_in_a_scenario_file(fresh) -> None:
    @S.register_sensor("offset_every_other")
    @dataclass
    class OffsetEveryOther(S.RangeModel):
        """Reads ``offset`` long on odd steps."""

        offset: float = 0.5

        def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
            return value + (self.offset if k % 2 else 0.0)

    assert OffsetEveryOther.kind == "offset_every_other"
    assert S.RANGE_MODELS.names() == [*RANGE_KINDS, "offset_every_other"]
    table = rd.load_scenario("fig2d").replace(duration=10.0).to_dict()
    table["sensors"] = {"range": [{"kind": "offset_every_other", "offset": 0.25}]}
    sc = scenario_from_dict(table)
    assert sc.range_sensor.models == (OffsetEveryOther(0.25),)
    assert scenario_from_dict(sc.to_dict()).range_sensor == sc.range_sensor  # round trip by kind
    tr = rd.simulate(sc)
    excess = tr.measured_distance[1:] - tr.distance[1:]
    np.testing.assert_allclose(excess[0::2], 0.25, atol=1e-12)  # step 1, 3, ...
    np.testing.assert_allclose(excess[1::2], 0.0, atol=1e-12)
    with pytest.raises(ScenarioError, match="no option.*'offset_m'.*takes \\['offset'\\]"):
        S.range_model_from_dict({"kind": "offset_every_other", "offset_m": 1.0})


def test_a_kind_is_registered_once_per_sensor(fresh) -> None:
    @dataclass
    class Another(S.RangeModel):
        def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
            return value

    with pytest.raises(ParameterError, match=r"range model kind 'gaussian' is registered already \(as GaussianRange"):
        S.register_sensor("gaussian")(Another)
    assert S.RANGE_MODELS["gaussian"] is S.GaussianRangeNoise and Another.kind == "model"  # untouched


def test_only_sensor_models_register(fresh) -> None:
    class NotAModel:
        pass

    with pytest.raises(ParameterError, match="register_sensor\\('x'\\) takes a RangeModel or OdometryModel subclass"):
        S.register_sensor("x")(NotAModel)  # type: ignore[type-var]
    assert "x" not in S.RANGE_MODELS and "x" not in S.ODOMETRY_MODELS


def test_an_unknown_kind_lists_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match=f"^unknown range model kind 'laser'; known: {', '.join(RANGE_KINDS)}$"):
        S.range_model_from_dict({"kind": "laser"})
    with pytest.raises(ScenarioError, match=f"^unknown odometry model kind None; known: {', '.join(ODOMETRY_KINDS)}$"):
        S.odometry_model_from_dict({"std": 0.1})
