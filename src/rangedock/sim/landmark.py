"""Landmark motion: static, the paper's drifting landmark (19), the journal's moving one, any callable."""

from __future__ import annotations

import ast
import math
import operator
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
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


def _vec(value: ArrayLike, name: str, dim: int | None = None, limit: float = check.MAX_LENGTH) -> NDArray[np.float64]:
    arr = check.real_array(value, f"landmark {name}", error=ScenarioError)
    if arr is None:
        raise ScenarioError(f"landmark {name} must be a number or a list of real numbers, got {value!r}")
    v = arr.reshape(-1).copy()
    if dim is not None and v.shape == (1,) and dim > 1:
        v = np.full(dim, v[0])
    if dim is not None and v.shape != (dim,):
        raise ScenarioError(f"landmark {name} must have {dim} components, got {v.shape[0]}")
    if v.shape[0] == 0 or not np.all(np.isfinite(v)):
        raise ScenarioError(f"landmark {name} must be finite numbers, got {v}")
    if float(np.max(np.abs(v))) > limit:
        raise ScenarioError(f"landmark {name} must be within +-{limit:g} on every axis, got {v}")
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
            limit = MAX_ANGLE if name in ("angular_rate", "phase") else check.MAX_LENGTH
            object.__setattr__(self, name, _vec(getattr(self, name), name, p0.shape[0], limit))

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
    if not isinstance(table, dict):
        raise ScenarioError(f"[landmark] must be a table with a kind, got {table!r}")
    table = dict(table)
    kind = table.pop("kind", "static")
    expected = {
        "static": ({"position"}, set()),
        "orbiting": ({"initial", "amplitude", "angular_rate"}, {"phase", "velocity"}),
    }
    if not isinstance(kind, str) or kind not in expected:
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
        _angles(table["angular_rate"], "angular_rate"),
        _angles(table.get("phase", 0.0), "phase"),
        table.get("velocity", 0.0),
    )


#: Largest magnitude an angle expression, or any step of it, may reach [rad or rad/step].
MAX_ANGLE = 1e6
#: Longest angle expression read (a scenario needs "2*pi/4096", not a program).
MAX_EXPRESSION = 100


def _angles(value: Any, field: str) -> Any:
    """Allow strings such as "2*pi/4096" or "-pi/2" for angles in scenario files."""
    if isinstance(value, str):
        return _eval_angle(value, field)
    if isinstance(value, list):
        return [_eval_angle(v, field) if isinstance(v, str) else v for v in value]
    return value


_BINARY: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}


def _eval_angle(text: str, field: str = "angle") -> float:
    """Evaluate the small grammar of angle expressions: numbers, ``pi``, + - * /, unary minus
    and parentheses; every intermediate value within +-MAX_ANGLE. Anything else (``**``, names,
    calls) is a ScenarioError naming the field; nothing is ``eval``-ed."""
    where = f"landmark {field}: angle expression {text!r}"
    if len(text) > MAX_EXPRESSION:
        raise ScenarioError(f"{where[:60]}...: longer than {MAX_EXPRESSION} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise ScenarioError(
            f"{where} is not an expression; use numbers, pi, + - * / and parentheses"
        ) from None

    def value(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            v = float(node.value)
        elif isinstance(node, ast.Name) and node.id == "pi":
            v = math.pi
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = value(node.operand)
            v = -v if isinstance(node.op, ast.USub) else v
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left, right = value(node.left), value(node.right)
            if isinstance(node.op, ast.Div) and right == 0.0:
                raise ScenarioError(f"{where}: division by zero")
            v = _BINARY[type(node.op)](left, right)
        else:
            op = ast.get_source_segment(text.strip(), node) or type(node).__name__
            if isinstance(node, ast.BinOp):
                op = {ast.Pow: "**", ast.FloorDiv: "//", ast.Mod: "%"}.get(type(node.op), type(node.op).__name__)
            raise ScenarioError(f"{where}: {op!r} is not allowed; use numbers, pi, + - * / and parentheses")
        if not math.isfinite(v) or abs(v) > MAX_ANGLE:
            raise ScenarioError(f"{where}: a value is too large (|x| must stay <= {MAX_ANGLE:g})")
        return v

    try:
        return value(tree.body)
    except RecursionError:
        raise ScenarioError(f"{where} is nested too deeply") from None
