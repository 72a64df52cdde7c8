"""Sensor models: what the navigator reads instead of the true distance and displacement.

A range sensor and an odometry sensor are each a :class:`SensorChain`: an ordered list of
models, each taking the value the previous one produced. An empty chain is an ideal sensor.
Every random model draws from the one ``np.random.Generator`` the simulator passes in, so a
seed fixes a run. A model returns ``nan`` for "no valid reading" (a dropout); the navigator
rejects it and keeps the displacement.

New models register themselves with :func:`register` under the ``kind`` name that scenario
files use: ``[[sensors.range]] kind = "gaussian" std = 0.1``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..errors import ScenarioError

__all__ = [
    "RangeModel",
    "OdometryModel",
    "SensorChain",
    "GaussianRangeNoise",
    "GaussianOdometryNoise",
    "register",
    "range_model_from_dict",
    "odometry_model_from_dict",
    "RANGE_MODELS",
    "ODOMETRY_MODELS",
]

RANGE_MODELS: dict[str, type[RangeModel]] = {}
ODOMETRY_MODELS: dict[str, type[OdometryModel]] = {}

_M = TypeVar("_M", bound="type[Any]")


def register(kind: str) -> Callable[[_M], _M]:
    """Class decorator: make a sensor model available to scenario files as ``kind``."""

    def wrap(cls: _M) -> _M:
        registry: dict[str, Any] = RANGE_MODELS if issubclass(cls, RangeModel) else ODOMETRY_MODELS
        if kind in registry:
            raise ValueError(f"sensor model kind {kind!r} is registered twice")
        cls.kind = kind
        registry[kind] = cls
        return cls

    return wrap


class _Model:
    kind: ClassVar[str] = "model"

    def reset(self) -> None:
        """Forget internal state (biases that random-walk, burst counters); called per run."""

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}  # type: ignore[call-overload]


class RangeModel(_Model, ABC):
    """One stage of a range sensor."""

    @abstractmethod
    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        """Return the reading given the previous stage's ``value`` [m]."""


class OdometryModel(_Model, ABC):
    """One stage of an odometry (displacement) sensor."""

    @abstractmethod
    def apply(
        self, value: NDArray[np.float64], true_displacement: NDArray[np.float64], k: int, t: float,
        rng: np.random.Generator,
    ) -> NDArray[np.float64]:
        """Return the displacement reading given the previous stage's ``value`` [m]."""


def _nonneg(value: float, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0.0:
        raise ScenarioError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


@register("gaussian")
@dataclass
class GaussianRangeNoise(RangeModel):
    """Additive N(0, std^2) on every range (the journal's corrupted case: std = 0.1 m)."""

    std: float = 0.1

    def __post_init__(self) -> None:
        self.std = _nonneg(self.std, "range noise std")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return value + self.std * float(rng.standard_normal())


@register("gaussian")
@dataclass
class GaussianOdometryNoise(OdometryModel):
    """Additive N(0, std^2) on each axis of every displacement (journal: std = 0.01 m)."""

    std: float = 0.01

    def __post_init__(self) -> None:
        self.std = _nonneg(self.std, "odometry noise std")

    def apply(
        self, value: NDArray[np.float64], true_displacement: NDArray[np.float64], k: int, t: float,
        rng: np.random.Generator,
    ) -> NDArray[np.float64]:
        return value + self.std * rng.standard_normal(value.shape[0])


class SensorChain:
    """An ordered list of models applied one after the other; empty means ideal."""

    def __init__(self, models: Iterable[RangeModel | OdometryModel] = ()) -> None:
        self.models: tuple[RangeModel | OdometryModel, ...] = tuple(models)

    @property
    def ideal(self) -> bool:
        return not self.models

    def reset(self) -> None:
        for m in self.models:
            m.reset()

    def measure_range(self, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        value = true_distance
        for m in self.models:
            value = m.apply(value, true_distance, k, t, rng)  # type: ignore[arg-type]
        return value

    def measure_odometry(
        self, true_displacement: NDArray[np.float64], k: int, t: float, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        value = true_displacement
        for m in self.models:
            value = m.apply(value, true_displacement, k, t, rng)  # type: ignore[arg-type]
        return value

    def to_list(self) -> list[dict[str, Any]]:
        return [m.to_dict() for m in self.models]

    def __repr__(self) -> str:
        return f"SensorChain({list(self.models)!r})"

    def __len__(self) -> int:
        return len(self.models)


def _from_dict(table: dict[str, Any], registry: dict[str, Any], what: str) -> Any:
    table = dict(table)
    kind = table.pop("kind", None)
    if kind not in registry:
        raise ScenarioError(f"unknown {what} model kind {kind!r}; known: {sorted(registry)}")
    cls = registry[kind]
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise ScenarioError(f"{what} model {kind!r} has no option(s) {unknown}; it takes {sorted(names)}")
    return cls(**table)


def range_model_from_dict(table: dict[str, Any]) -> RangeModel:
    """Build a range model from ``{"kind": ..., **options}``."""
    return _from_dict(table, RANGE_MODELS, "range")  # type: ignore[no-any-return]


def odometry_model_from_dict(table: dict[str, Any]) -> OdometryModel:
    """Build an odometry model from ``{"kind": ..., **options}``."""
    return _from_dict(table, ODOMETRY_MODELS, "odometry")  # type: ignore[no-any-return]


def chain_from_list(items: Sequence[dict[str, Any]] | dict[str, Any], odometry: bool) -> SensorChain:
    """A chain from a scenario's list of tables (a single table is a one-model chain)."""
    if isinstance(items, dict):
        items = [items]
    make = odometry_model_from_dict if odometry else range_model_from_dict
    return SensorChain(make(t) for t in items)
