"""Sensor models: what the navigator reads instead of the true distance and displacement.

A range sensor and an odometry sensor are each a :class:`SensorChain`: an ordered list of
models, each taking the value the previous one produced. An empty chain is an ideal sensor.
Every random model draws from the one ``np.random.Generator`` the simulator passes in, so a
seed fixes a run. A model returns ``nan`` for "no valid reading" (a dropout); the navigator
rejects it (counting a rejection) and keeps the displacement. A model returns ``None`` for
"no new reading expected" (a range sensor slower than the control loop, :class:`RangeRate`):
the navigator then accumulates the displacement without counting a rejection.

Defaults and where they come from are tabled in ``docs/sensors.md``; the real-data numbers are
printed by ``python benchmarks/uwb_sensor_stats.py`` from ``../shared/data/uwb/*/*_meta.json``
and the range files next to them.

New models register themselves with :func:`register_sensor` under the ``kind`` name that
scenario files use: ``[[sensors.range]] kind = "gaussian" std = 0.1``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import NDArray

from .. import _validate as check
from .._registry import Registry
from ..errors import ParameterError, ScenarioError

#: A displacement or velocity, one entry per axis.
Vector = NDArray[np.float64]

__all__ = [
    "RangeModel",
    "OdometryModel",
    "SensorChain",
    "GaussianRangeNoise",
    "RangeBias",
    "RangeScale",
    "RangeQuantisation",
    "NLOSOutliers",
    "GrossOutliers",
    "RangeDropout",
    "BurstDropout",
    "RangeRate",
    "GaussianOdometryNoise",
    "OdometryScale",
    "OdometryBiasDrift",
    "OdometryDropout",
    "realistic_uwb",
    "drifting_odometry",
    "register_sensor",
    "range_model_from_dict",
    "odometry_model_from_dict",
    "chain_from_list",
    "RANGE_MODELS",
    "ODOMETRY_MODELS",
    "UWB_DEFAULTS",
]

#: Range models by ``kind`` (read-only mapping; :func:`register_sensor` adds to it).
RANGE_MODELS: Registry[type[RangeModel]] = Registry("range model kind", unknown=ScenarioError)
#: Odometry models by ``kind``.
ODOMETRY_MODELS: Registry[type[OdometryModel]] = Registry("odometry model kind", unknown=ScenarioError)

_M = TypeVar("_M", bound="type[Any]")

#: Real-data defaults of the UWB models [m, 1/s, Hz] (see docs/sensors.md for the table and
#: ``python benchmarks/uwb_sensor_stats.py`` for the numbers they are read from).
UWB_DEFAULTS: dict[str, float] = {
    # median over RCV 1-6, LIAS fast and libRSF of the inlier mean(range - truth): 0.118-0.284 m
    "bias": 0.23,
    # median over the same files of the inlier std(range - truth): 0.060-0.182 m
    "std": 0.10,
    # RCV and LIAS ranges are all multiples of 1 cm (LIAS meta: "1 cm resolution")
    "step": 0.01,
    # RCV 1-6 pooled: fraction of ranges <= 0 or more than 10 m off (0.02-0.8 % per sequence)
    "gross_probability": 0.004,
    # RCV 1-6 pooled: share of those gross outliers that read short (mostly negative values)
    "gross_negative_fraction": 0.86,
    "gross_min_error": 10.0,
    # largest |range - truth| in RCV 1-6: 267 m (sequence 2)
    "gross_max_error": 270.0,
    # RCV 1-6 per anchor: fraction of sample intervals longer than twice the median (3.2-4.9 %, median 3.7 %)
    "dropout_probability": 0.04,
    # RCV 1-6 per anchor: gaps longer than 1 s per second of recording (median; 0.002-0.025 /s)
    "burst_rate": 0.007,
    # the issue's stress case (2 s dropouts); RCV's longest gaps are 2-27 s
    "burst_duration": 2.0,
    # RCV per-anchor median sample interval 0.165 s
    "rate_hz": 6.0,
}


def register_sensor(kind: str) -> Callable[[_M], _M]:
    """Class decorator: make a :class:`RangeModel` or :class:`OdometryModel` subclass (a
    dataclass) available to scenario files as ``kind`` (and set its ``kind``).

    A kind registered already for that sensor raises :class:`~rangedock.errors.ParameterError`.
    """

    def wrap(cls: _M) -> _M:
        if not (isinstance(cls, type) and issubclass(cls, (RangeModel, OdometryModel))):
            raise ParameterError(f"register_sensor({kind!r}) takes a RangeModel or OdometryModel subclass, got {cls!r}")
        registry: Registry[Any] = RANGE_MODELS if issubclass(cls, RangeModel) else ODOMETRY_MODELS
        registry.register(kind, cls)
        cls.kind = kind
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
    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float | None:
        """Return the reading given the previous stage's ``value`` [m].

        ``nan`` is a dropout (a reading that should have come and did not: the navigator
        rejects it); ``None`` is "no new reading at this step" (not a rejection).
        """


class OdometryModel(_Model, ABC):
    """One stage of an odometry (displacement) sensor."""

    @abstractmethod
    def apply(self, value: Vector, true_displacement: Vector, k: int, t: float, rng: np.random.Generator) -> Vector:
        """Return the displacement reading given the previous stage's ``value`` [m]."""


# -- validation -----------------------------------------------------------------------------
def _nonneg(value: float, name: str) -> float:
    return check.real(value, name, minimum=0.0, error=ScenarioError)


def _finite(value: float, name: str) -> float:
    return check.real(value, name, error=ScenarioError)


def _probability(value: float, name: str) -> float:
    v = check.real(value, name, error=ScenarioError)
    if not (0.0 <= v <= 1.0):
        raise ScenarioError(f"{name} must be a probability in [0, 1], got {value!r}")
    return v


def _per_axis(value: float | Sequence[float], name: str) -> float | list[float]:
    """A number, or a list of numbers (one per axis); kept in the form TOML can hold."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return _finite(value, name)
    try:
        out = [_finite(v, name) for v in value]  # type: ignore[union-attr]
    except TypeError:
        raise ScenarioError(f"{name} must be a number or a list of numbers (one per axis), got {value!r}") from None
    if not out:
        raise ScenarioError(f"{name} must not be an empty list")
    return out


def _axis_array(value: float | list[float], m: int, name: str) -> NDArray[np.float64]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (m,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (m,):
        raise ScenarioError(f"{name} has {arr.shape[0]} entries but the odometry has {m} axes; give one per axis")
    return arr


def _missing(value: float | None) -> bool:
    return value is None or not math.isfinite(value)


# -- range models ---------------------------------------------------------------------------
@register_sensor("gaussian")
@dataclass
class GaussianRangeNoise(RangeModel):
    """Additive N(0, std^2) on every range [m].

    Default 0.1 m: the journal's corrupted case, and also the median real UWB error spread
    (``UWB_DEFAULTS["std"]``: inlier std of range - truth over RCV 1-6, LIAS, libRSF).
    """

    std: float = 0.1

    def __post_init__(self) -> None:
        self.std = _nonneg(self.std, "range noise std")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return value + self.std * float(rng.standard_normal())


@register_sensor("bias")
@dataclass
class RangeBias(RangeModel):
    """A constant offset: reading = value + bias [m].

    Default 0.23 m: real UWB two-way ranging reads long; the inlier mean of range - truth is
    0.28, 0.21, 0.23, 0.28, 0.23, 0.25 m on RCV sequences 1-6, 0.18 m on LIAS, 0.12 m on libRSF
    (``../shared/data/uwb/*/*_meta.json``, ``range_minus_gt_inliers.mean``); 0.23 m is their median.
    """

    bias: float = UWB_DEFAULTS["bias"]

    def __post_init__(self) -> None:
        self.bias = _finite(self.bias, "range bias")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return value + self.bias


@register_sensor("scale")
@dataclass
class RangeScale(RangeModel):
    """A scale error: reading = (1 + error) value (clock-rate or antenna-delay mismatch).

    Default 0 (off): a straight-line fit of range against truth on the real data gives slopes
    1 - 2 % to 1 + 6 % (RCV 1, 2, 3, 5, 6, LIAS; ``benchmarks/uwb_sensor_stats.py``), but over
    the few metres those recordings span the fit cannot separate scale from bias.
    """

    error: float = 0.0

    def __post_init__(self) -> None:
        self.error = _finite(self.error, "range scale error")
        if self.error <= -1.0:
            raise ScenarioError(f"range scale error must be > -1 (a positive scale), got {self.error}")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return (1.0 + self.error) * value


@register_sensor("quantise")
@dataclass
class RangeQuantisation(RangeModel):
    """Round to a multiple of ``step`` [m]: reading = step * round(value / step).

    Default 0.01 m: every range in RCV 1-6 and LIAS is a multiple of 1 cm (LIAS meta:
    "1 cm resolution").
    """

    step: float = UWB_DEFAULTS["step"]

    def __post_init__(self) -> None:
        self.step = _nonneg(self.step, "quantisation step")
        if self.step == 0.0:
            raise ScenarioError("quantisation step must be > 0 m (remove the model for no quantisation)")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return self.step * round(value / self.step)


@register_sensor("nlos")
@dataclass
class NLOSOutliers(RangeModel):
    """Non-line-of-sight: with probability ``probability`` the range reads long by an excess
    e >= 0 [m] drawn from ``distribution``: ``"exponential"`` (mean ``scale``) or
    ``"uniform"`` (on [0, ``scale``]).

    Default probability 0.01 and scale 0.5 m are *assumptions* (a stress value): the real
    recordings in ../shared were flown in line of sight and have fewer than 0.05 % of ranges
    between 1 and 10 m long (``benchmarks/uwb_sensor_stats.py``).
    """

    probability: float = 0.01
    scale: float = 0.5
    distribution: str = "exponential"

    def __post_init__(self) -> None:
        self.probability = _probability(self.probability, "NLOS outlier probability")
        self.scale = _nonneg(self.scale, "NLOS excess scale")
        if self.distribution not in ("exponential", "uniform"):
            raise ScenarioError(
                f"NLOS excess distribution must be 'exponential' or 'uniform', got {self.distribution!r}"
            )

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        if rng.random() >= self.probability:
            return value
        if self.distribution == "exponential":
            return value + self.scale * float(rng.standard_exponential())
        return value + self.scale * float(rng.random())


@register_sensor("gross_outliers")
@dataclass
class GrossOutliers(RangeModel):
    """Gross errors: with probability ``probability`` the reading is off by |e| uniform in
    [``min_error``, ``max_error``] [m], short (often negative) with probability
    ``negative_fraction``, long otherwise.

    Defaults from RCV 1-6 (``benchmarks/uwb_sensor_stats.py``): 0.40 % of ranges (86 of 21397)
    are <= 0 or more than 10 m off (0.02-0.8 % per sequence), 86 % of them short (values such as
    -14 m, -147 m), the largest 267 m off.
    """

    probability: float = UWB_DEFAULTS["gross_probability"]
    negative_fraction: float = UWB_DEFAULTS["gross_negative_fraction"]
    min_error: float = UWB_DEFAULTS["gross_min_error"]
    max_error: float = UWB_DEFAULTS["gross_max_error"]

    def __post_init__(self) -> None:
        self.probability = _probability(self.probability, "gross outlier probability")
        self.negative_fraction = _probability(self.negative_fraction, "gross outlier negative_fraction")
        self.min_error = _nonneg(self.min_error, "gross outlier min_error")
        self.max_error = _nonneg(self.max_error, "gross outlier max_error")
        if self.max_error < self.min_error:
            raise ScenarioError(
                f"gross outlier max_error ({self.max_error} m) must be >= min_error ({self.min_error} m)"
            )

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        if rng.random() >= self.probability:
            return value
        size = self.min_error + (self.max_error - self.min_error) * float(rng.random())
        return value - size if rng.random() < self.negative_fraction else value + size


@register_sensor("dropout")
@dataclass
class RangeDropout(RangeModel):
    """Independent dropouts: each reading is lost (nan) with probability ``probability``.

    Default 0.04: on RCV 1-6, 3.2-4.9 % (median 3.7 %) of each anchor's sample intervals are
    longer than twice the median interval, i.e. about one expected reading in 25 is missing.
    """

    probability: float = UWB_DEFAULTS["dropout_probability"]

    def __post_init__(self) -> None:
        self.probability = _probability(self.probability, "range dropout probability")

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        return math.nan if rng.random() < self.probability else value


@register_sensor("burst_dropout")
@dataclass
class BurstDropout(RangeModel):
    """Dropouts in bursts: bursts start as a Poisson process of ``rate`` [1/s]; a burst that
    starts at time t0 loses every reading (nan) with t0 <= t < t0 + ``duration`` [s].

    The start probability at a reading is 1 - exp(-rate dt), dt the time since the previous
    reading this model saw (so the burst statistics do not depend on the control period).
    Defaults: 0.007 bursts/s (RCV 1-6: 0.002-0.025 gaps longer than 1 s per anchor per second,
    median 0.007)
    and 2 s (the issue's stress case; RCV's longest gaps are 2-27 s).
    """

    rate: float = UWB_DEFAULTS["burst_rate"]
    duration: float = UWB_DEFAULTS["burst_duration"]

    def __post_init__(self) -> None:
        self.rate = _nonneg(self.rate, "burst dropout rate [1/s]")
        self.duration = _nonneg(self.duration, "burst dropout duration [s]")
        self.reset()

    def reset(self) -> None:
        self._end = -math.inf
        self._last_t: float | None = None

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float:
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        if t < self._end - 1e-9:
            return math.nan
        if dt > 0.0 and self.rate > 0.0 and rng.random() < -math.expm1(-self.rate * dt):
            self._end = t + self.duration
            return math.nan if self.duration > 0.0 else value
        return value


@register_sensor("rate")
@dataclass
class RangeRate(RangeModel):
    """A range sensor slower than the control loop: a new reading at ``rate_hz`` [Hz] (the
    first control step at or after each tick of a 1/rate_hz grid), or every ``every``-th
    control period; between them ``None`` (no new reading: the navigator accumulates the
    displacement and does not count a rejection). Give exactly one of the two (> 0).

    Real per-anchor rates: about 6 Hz on RCV (median interval 0.165 s), 100 Hz on LIAS.
    """

    rate_hz: float = 0.0
    every: int = 0

    def __post_init__(self) -> None:
        self.rate_hz = _nonneg(self.rate_hz, "range rate_hz")
        every = self.every
        if isinstance(every, (float, np.floating)) and float(every).is_integer():
            every = int(every)  # 2.0 is 2 periods
        self.every = check.count(every, "range rate 'every'", minimum=0, error=ScenarioError)
        if (self.rate_hz > 0) == (self.every > 0):
            raise ScenarioError(
                f"range rate needs exactly one of rate_hz > 0 [Hz] or every > 0 [periods], "
                f"got rate_hz={self.rate_hz}, every={self.every}"
            )
        self.reset()

    def reset(self) -> None:
        self._next = -math.inf

    def apply(self, value: float, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float | None:
        if self.every:
            return value if k % self.every == 0 else None
        if t < self._next - 1e-9:
            return None
        self._next = (math.floor(t * self.rate_hz + 1e-9) + 1.0) / self.rate_hz
        return value


# -- odometry models ------------------------------------------------------------------------
@register_sensor("gaussian")
@dataclass
class GaussianOdometryNoise(OdometryModel):
    """Additive N(0, std^2) on each axis of every displacement [m] (journal: std = 0.01 m).

    No odometry statistics are in ../shared (the recordings carry mocap, not optical flow), so
    the default is the journal's value.
    """

    std: float = 0.01

    def __post_init__(self) -> None:
        self.std = _nonneg(self.std, "odometry noise std")

    def apply(self, value: Vector, true_displacement: Vector, k: int, t: float, rng: np.random.Generator) -> Vector:
        return value + self.std * rng.standard_normal(value.shape[0])


@register_sensor("scale")
@dataclass
class OdometryScale(OdometryModel):
    """A scale error: reading = (1 + error) value, ``error`` common or one per axis.

    Default 0.02 (2 %): an assumption for optical flow with a height estimate a few percent off
    (flow scales with the height); no odometry statistics are in ../shared.
    """

    error: float | list[float] = 0.02

    def __post_init__(self) -> None:
        self.error = _per_axis(self.error, "odometry scale error")
        if np.any(np.asarray(self.error) <= -1.0):
            raise ScenarioError(f"odometry scale error must be > -1 on every axis, got {self.error}")

    def apply(self, value: Vector, true_displacement: Vector, k: int, t: float, rng: np.random.Generator) -> Vector:
        # 1 + error per axis, made once per (error, axes) rather than every period (numpy's
        # broadcast was about 40 % of a simulated run with drifting odometry): the same array, so
        # the same products
        error = self.error
        key = (value.shape[0], error if isinstance(error, (int, float)) else tuple(np.ravel(error).tolist()))
        cached = self.__dict__.get("_factor")
        if cached is None or cached[0] != key:
            cached = (key, 1.0 + _axis_array(error, value.shape[0], "odometry scale error"))
            self.__dict__["_factor"] = cached
        return cached[1] * value


@register_sensor("bias_drift")
@dataclass
class OdometryBiasDrift(OdometryModel):
    """A slowly drifting bias: reading_k = value_k + b_k, b_k = b_{k-1} + w_k,
    w_k ~ N(0, step_std^2 I) per axis (a random walk; Var b_k = Var b_0 + k step_std^2).

    ``step_std`` is in metres of displacement bias per step, per step; ``initial`` is b_0 [m]
    (common or one per axis). Default 1e-4 m: after 100 s at T = 0.1 s (1000 steps) the bias
    has a std of 3.2 mm per step, i.e. 3 cm/s of velocity bias, an assumption for optical flow
    (no odometry statistics are in ../shared).
    """

    step_std: float = 1e-4
    initial: float | list[float] = 0.0

    def __post_init__(self) -> None:
        self.step_std = _nonneg(self.step_std, "odometry bias random-walk step_std")
        self.initial = _per_axis(self.initial, "odometry initial bias")
        self.reset()

    def reset(self) -> None:
        self._bias: NDArray[np.float64] | None = None

    @property
    def bias(self) -> NDArray[np.float64] | None:
        """The current b_k [m] (None before the first reading of a run)."""
        return None if self._bias is None else self._bias.copy()

    def apply(self, value: Vector, true_displacement: Vector, k: int, t: float, rng: np.random.Generator) -> Vector:
        m = value.shape[0]
        if self._bias is None:
            self._bias = _axis_array(self.initial, m, "odometry initial bias").copy()
        self._bias = self._bias + self.step_std * rng.standard_normal(m)
        return value + self._bias


@register_sensor("dropout")
@dataclass
class OdometryDropout(OdometryModel):
    """Lost displacements: with probability ``probability`` the reading is nan on every axis
    (the navigator then dead-reckons with its own command for that step).

    Default 0.01: an assumption (an optical-flow frame dropped now and then).
    """

    probability: float = 0.01

    def __post_init__(self) -> None:
        self.probability = _probability(self.probability, "odometry dropout probability")

    def apply(self, value: Vector, true_displacement: Vector, k: int, t: float, rng: np.random.Generator) -> Vector:
        if rng.random() < self.probability:
            return np.full(value.shape[0], math.nan)
        return value


# -- chains ---------------------------------------------------------------------------------
class SensorChain:
    """An ordered list of models applied one after the other; empty means ideal.

    A missing range (nan or None) stays missing: later stages are skipped, so a dropout is
    not turned into a number by a later bias or quantisation.
    """

    def __init__(self, models: Iterable[RangeModel | OdometryModel] = ()) -> None:
        self.models: tuple[RangeModel | OdometryModel, ...] = tuple(models)

    @property
    def ideal(self) -> bool:
        return not self.models

    def reset(self) -> None:
        for m in self.models:
            m.reset()

    def measure_range(self, true_distance: float, k: int, t: float, rng: np.random.Generator) -> float | None:
        value: float | None = true_distance
        for m in self.models:
            value = m.apply(value, true_distance, k, t, rng)  # type: ignore[arg-type,assignment]
            if _missing(value):
                return value
        return value

    def measure_odometry(
        self, true_displacement: NDArray[np.float64], k: int, t: float, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        value = true_displacement
        for m in self.models:
            value = m.apply(value, true_displacement, k, t, rng)  # type: ignore[arg-type,assignment]
        return value

    def to_list(self) -> list[dict[str, Any]]:
        return [m.to_dict() for m in self.models]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SensorChain) and self.models == other.models

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"SensorChain({list(self.models)!r})"

    def __len__(self) -> int:
        return len(self.models)


def realistic_uwb(
    *,
    bias: float = UWB_DEFAULTS["bias"],
    std: float = UWB_DEFAULTS["std"],
    step: float = UWB_DEFAULTS["step"],
    nlos_probability: float = 0.0,
    nlos_scale: float = 0.5,
    gross_probability: float = UWB_DEFAULTS["gross_probability"],
    dropout_probability: float = UWB_DEFAULTS["dropout_probability"],
    burst_rate: float = UWB_DEFAULTS["burst_rate"],
    burst_duration: float = UWB_DEFAULTS["burst_duration"],
    rate_hz: float | None = None,
) -> SensorChain:
    """A UWB range sensor as the real recordings in ../shared behave (defaults: ``UWB_DEFAULTS``).

    The chain, in order: bias, Gaussian noise, NLOS excess (off by default: not seen in the
    line-of-sight recordings), gross outliers, 1 cm quantisation, i.i.d. dropouts, burst
    dropouts and, when ``rate_hz`` is given, a sensor rate below the control rate. A stage
    whose rate or probability is 0 is left out. No randomness here: the chain draws from the
    generator the simulator passes in.

    Parameters
    ----------
    bias, std, step : float
        [m] Constant offset, noise std and quantisation step (``step = 0``: none).
    nlos_probability, nlos_scale : float
        Probability [-] and mean exponential excess [m] of NLOS readings.
    gross_probability : float
        Probability of a gross outlier [-] (other parameters as :class:`GrossOutliers`).
    dropout_probability : float
        I.i.d. dropout probability [-].
    burst_rate, burst_duration : float
        Bursts per second [1/s] and their length [s].
    rate_hz : float, optional
        The sensor's rate [Hz]; None: one reading per control period.

    Returns
    -------
    SensorChain
    """
    stages: list[tuple[bool, Callable[[], RangeModel]]] = [  # (in the chain, the stage), in order
        (bias != 0.0, lambda: RangeBias(bias)),
        (std > 0.0, lambda: GaussianRangeNoise(std)),
        (nlos_probability > 0.0, lambda: NLOSOutliers(nlos_probability, nlos_scale)),
        (gross_probability > 0.0, lambda: GrossOutliers(gross_probability)),
        (step > 0.0, lambda: RangeQuantisation(step)),
        (dropout_probability > 0.0, lambda: RangeDropout(dropout_probability)),
        (burst_rate > 0.0 and burst_duration > 0.0, lambda: BurstDropout(burst_rate, burst_duration)),
        (rate_hz is not None, lambda: RangeRate(rate_hz=rate_hz)),
    ]
    return SensorChain([make() for wanted, make in stages if wanted])


def drifting_odometry(
    *,
    std: float = 0.01,
    scale_error: float | list[float] = 0.02,
    drift_step_std: float = 1e-4,
    dropout_probability: float = 0.01,
) -> SensorChain:
    """Optical-flow-like odometry: scale error, drifting bias, per-step noise, dropouts.

    Parameters
    ----------
    std : float
        Per-step noise std per axis [m] (the journal's 0.01 m).
    scale_error : float or list of float
        Common or per-axis scale error [-].
    drift_step_std : float
        Random-walk step of the bias [m per step, per step].
    dropout_probability : float
        Probability of a lost displacement [-].
    """
    stages: list[tuple[bool, Callable[[], OdometryModel]]] = [  # (in the chain, the stage), in order
        (bool(np.any(np.asarray(scale_error) != 0.0)), lambda: OdometryScale(scale_error)),
        (drift_step_std > 0.0, lambda: OdometryBiasDrift(drift_step_std)),
        (std > 0.0, lambda: GaussianOdometryNoise(std)),
        (dropout_probability > 0.0, lambda: OdometryDropout(dropout_probability)),
    ]
    return SensorChain([make() for wanted, make in stages if wanted])


def _from_dict(table: dict[str, Any], registry: Registry[Any], what: str) -> Any:
    if not isinstance(table, dict):
        raise ScenarioError(f"a {what} model must be a table such as {{kind = \"gaussian\"}}, got {table!r}")
    table = dict(table)
    kind = table.pop("kind", None)
    cls = registry.lookup(kind)
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(map(str, table)) - names)
    if unknown:
        raise ScenarioError(f"{what} model {kind!r} has no option(s) {unknown}; it takes {sorted(names)}")
    try:
        return cls(**table)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{what} model {kind!r}: bad option value: {exc}") from None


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
    if not isinstance(items, (list, tuple)):
        raise ScenarioError(
            f"a {'odometry' if odometry else 'range'} sensor must be a list of model tables "
            f"([[sensors.{'odometry' if odometry else 'range'}]] in TOML), got {items!r}"
        )
    make = odometry_model_from_dict if odometry else range_model_from_dict
    return SensorChain(make(t) for t in items)
