"""Landmark motion: static, the paper's drifting landmark (19), the journal's moving one, any callable."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ScenarioError

__all__ = ["Landmark", "StaticLandmark", "OrbitingLandmark", "CallableLandmark", "landmark_from_dict"]


class Landmark(ABC):
    """Where the landmark p*_k is at step k (time t = k T)."""

    kind: str = "landmark"

    @property
    @abstractmethod
    def dimension(self) -> int:
        """Dimension of the world the landmark lives in."""

    @abstractmethod
    def position(self, k: int, t: float) -> NDArray[np.float64]:
        """p*_k [m], shape (dimension,)."""

    def positions(self, n_steps: int, period: float) -> NDArray[np.float64]:
        """p*_0 ... p*_n, shape (n + 1, dimension) [m]."""
        return np.array([self.position(k, k * period) for k in range(n_steps + 1)])

    def to_dict(self) -> dict[str, Any]:
        raise ScenarioError(f"a {type(self).__name__} cannot be written to a scenario file")


def _vec(value: ArrayLike, name: str, dim: int | None = None) -> NDArray[np.float64]:
    v = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.array([float(value)])  # type: ignore[arg-type]
    if dim is not None and v.shape == (1,) and dim > 1:
        v = np.full(dim, v[0])
    if dim is not None and v.shape != (dim,):
        raise ScenarioError(f"landmark {name} must have {dim} components, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ScenarioError(f"landmark {name} must be finite, got {v}")
    v.setflags(write=False)
    return v


@dataclass(frozen=True, eq=False)
class StaticLandmark(Landmark):
    """A landmark that does not move (Section V-1, the experiments)."""

    location: NDArray[np.float64]
    kind = "static"

    def __post_init__(self) -> None:
        object.__setattr__(self, "location", _vec(self.location, "position"))

    @property
    def dimension(self) -> int:
        return int(self.location.shape[0])

    def position(self, k: int, t: float) -> NDArray[np.float64]:
        return self.location

    def positions(self, n_steps: int, period: float) -> NDArray[np.float64]:
        return np.tile(self.location, (n_steps + 1, 1))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "static", "position": self.location.tolist()}


@dataclass(frozen=True, eq=False)
class OrbitingLandmark(Landmark):
    """p*_k = p*_0 + a * cos(w k + phase) + t v, per axis (t = k T).

    This one form covers the paper's slowly drifting landmark (19) (a = [5, 5],
    w = 1.534e-3 rad/step on both axes, phase = [0, -pi/2], v = [-0.01875, 0.00375] m/s) and
    the journal's moving landmark (a = [5, 5, 1.25], w = 2 pi [1, 1, 3] / 4096,
    phase = [0, -pi/2, 0], v = 0.05 [-1, 1, 0.5] m/s).

    Parameters
    ----------
    initial : array_like, shape (n,)
        p*_0 of the formula [m] (the landmark is at p*_0 + a cos(phase) at k = 0).
    amplitude : array_like, shape (n,)
        a [m].
    angular_rate : array_like, shape (n,)
        w [rad per step].
    phase : array_like, shape (n,)
        [rad].
    velocity : array_like, shape (n,)
        v, the linear drift [m/s].
    """

    initial: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    angular_rate: NDArray[np.float64]
    phase: NDArray[np.float64]
    velocity: NDArray[np.float64]
    kind = "orbiting"

    def __post_init__(self) -> None:
        p0 = _vec(self.initial, "initial")
        object.__setattr__(self, "initial", p0)
        for name in ("amplitude", "angular_rate", "phase", "velocity"):
            object.__setattr__(self, name, _vec(getattr(self, name), name, p0.shape[0]))

    @property
    def dimension(self) -> int:
        return int(self.initial.shape[0])

    def position(self, k: int, t: float) -> NDArray[np.float64]:
        return self.initial + self.amplitude * np.cos(self.angular_rate * k + self.phase) + t * self.velocity

    def positions(self, n_steps: int, period: float) -> NDArray[np.float64]:
        k = np.arange(n_steps + 1, dtype=float)[:, None]
        return self.initial + self.amplitude * np.cos(self.angular_rate * k + self.phase) + (k * period) * self.velocity

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "orbiting",
            "initial": self.initial.tolist(),
            "amplitude": self.amplitude.tolist(),
            "angular_rate": self.angular_rate.tolist(),
            "phase": self.phase.tolist(),
            "velocity": self.velocity.tolist(),
        }


class CallableLandmark(Landmark):
    """Any user function ``position(k, t) -> array (n,)`` [m]."""

    kind = "callable"

    def __init__(self, function: Callable[[int, float], ArrayLike], dimension: int) -> None:
        if not callable(function):
            raise ScenarioError("CallableLandmark needs a callable position(k, t)")
        self._function = function
        self._dimension = int(dimension)

    @property
    def dimension(self) -> int:
        return self._dimension

    def position(self, k: int, t: float) -> NDArray[np.float64]:
        p = np.asarray(self._function(k, t), dtype=float).reshape(-1)
        if p.shape != (self._dimension,):
            raise ScenarioError(f"landmark function returned shape {p.shape}, expected ({self._dimension},)")
        return p


def landmark_from_dict(table: dict[str, Any]) -> Landmark:
    """Build a landmark from a scenario table (``kind`` = "static" or "orbiting")."""
    table = dict(table)
    kind = table.pop("kind", "static")
    expected = {
        "static": ({"position"}, set()),
        "orbiting": ({"initial", "amplitude", "angular_rate"}, {"phase", "velocity"}),
    }
    if kind not in expected:
        raise ScenarioError(f"unknown landmark kind {kind!r}; expected 'static' or 'orbiting'")
    required, optional = expected[kind]
    missing = sorted(required - set(table))
    if missing:
        raise ScenarioError(f"landmark of kind {kind!r} needs the key(s) {missing}")
    unknown = sorted(set(table) - required - optional)
    if unknown:
        raise ScenarioError(f"unknown landmark key(s) {unknown} for kind {kind!r}")
    if kind == "static":
        return StaticLandmark(table["position"])
    return OrbitingLandmark(
        table["initial"],
        table["amplitude"],
        _angles(table["angular_rate"]),
        _angles(table.get("phase", 0.0)),
        table.get("velocity", 0.0),
    )


def _angles(value: Any) -> Any:
    """Allow strings such as "2*pi/4096" or "-pi/2" for angles in scenario files."""
    if isinstance(value, str):
        return _eval_angle(value)
    if isinstance(value, list):
        return [_eval_angle(v) if isinstance(v, str) else v for v in value]
    return value


def _eval_angle(text: str) -> float:
    allowed = set("0123456789.+-*/() epi")
    if not set(text) <= allowed:
        raise ScenarioError(f"angle expression {text!r} may only use numbers, pi, + - * / and parentheses")
    try:
        return float(eval(text, {"__builtins__": {}}, {"pi": math.pi}))  # noqa: S307 - filtered above
    except Exception:  # noqa: BLE001
        raise ScenarioError(f"cannot read the angle expression {text!r}") from None
