"""Scenarios: everything one simulated world needs, and the TOML files that describe them."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as check
from ..errors import ParameterError, ScenarioError
from ..navigator import DEFAULT_RANGE_TIMEOUT
from ..params import DockingParams
from .landmark import Landmark, StaticLandmark, landmark_from_dict
from .sensors import SensorChain, chain_from_list

__all__ = ["Scenario", "load_scenario", "list_scenarios", "scenario_from_dict", "MAX_STEPS"]

#: Most control periods one scenario may simulate (10^7: 11.6 days at T = 0.1 s); the
#: simulator tables every step, so more would exhaust memory instead of failing clearly.
MAX_STEPS = 10_000_000


@dataclass(frozen=True, eq=False)
class Scenario:
    """One simulated world: parameters, start, landmark motion, sensors, duration.

    Parameters
    ----------
    params : DockingParams
    uav_start : array_like, shape (n,)
        p_0 [m]. n = m normally; n = 3 with m = 2 when ``planar`` is set.
    landmark : Landmark
        p*_k. Default: a static landmark at the origin.
    duration : float
        Simulated time [s]; the run has round(duration / T) steps.
    initial_estimate : array_like, shape (m,), optional
        q_hat_0 [m]; zero by default.
    range_sensor, odometry_sensor : SensorChain
        Default ideal (empty chains).
    seed : int
        Seed of the run's ``np.random.Generator`` (used only by noisy sensors).
    planar : bool
        Section VI: the vehicle flies in 3D at a constant height, the 2D navigator gets the
        planar distance sqrt(r^2 - dz^2) and the horizontal odometry, from the known relative
        height dz = p_z - p*_z.
    max_rejections : int
        The navigator's FAULT threshold (consecutive rejected readings). Default 50.
    range_timeout : float
        The navigator's range timeout [s]: with no accepted range for this long a RUNNING
        navigator enters FAULT and commands zero. Default 5 s
        (:data:`rangedock.navigator.DEFAULT_RANGE_TIMEOUT`; why, in :class:`DockingNavigator`);
        ``inf`` turns it off. Only the step-by-step simulator uses it: the batch engine models
        gaussian sensors only, whose readings arrive every period.
    docking_radius : float or None
        Radius used by :meth:`Trajectory.metrics` for the docking time; None: the terminal
        distance, or 0.5 m when that is 0.
    localization_threshold : float
        ||q_tilde|| below which the estimate counts as converged in the metrics [m].
    name, description, reference : str
        For reports: the scenario's name, a sentence, and the figure or section it reproduces.
    altitude_band : (floor, ceiling) or None
        For a 3D flight (``rangedock fly``): the heights above the take-off ground [m] the
        vehicle keeps within. Not used by the simulator.
    """

    params: DockingParams
    uav_start: NDArray[np.float64]
    landmark: Landmark = field(default_factory=lambda: StaticLandmark(np.zeros(2)))
    duration: float = 100.0
    initial_estimate: NDArray[np.float64] | None = None
    range_sensor: SensorChain = field(default_factory=SensorChain)
    odometry_sensor: SensorChain = field(default_factory=SensorChain)
    seed: int = 0
    planar: bool = False
    max_rejections: int = 50
    range_timeout: float = DEFAULT_RANGE_TIMEOUT
    docking_radius: float | None = None
    localization_threshold: float = 0.5
    name: str = "custom"
    description: str = ""
    reference: str = ""
    altitude_band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        E = ScenarioError
        if self.altitude_band is not None:
            band = check.real_array(self.altitude_band, "altitude_band", error=E)
            if band is None or band.shape != (2,) or not np.all(np.isfinite(band)) or not band[0] < band[1]:
                raise E(f"altitude_band must be [floor, ceiling] [m] with floor < ceiling, got {self.altitude_band!r}")
            if self.params.dimension != 3:
                raise E("altitude_band is for 3D (spatial) scenarios: a planar flight holds its height")
            object.__setattr__(self, "altitude_band", (float(band[0]), float(band[1])))
        if not isinstance(self.params, DockingParams):
            raise E("params must be a DockingParams")
        if not isinstance(self.landmark, Landmark):
            raise E(f"landmark must be a rangedock.sim Landmark, got {type(self.landmark).__name__}")
        for name in ("range_sensor", "odometry_sensor"):
            if not isinstance(getattr(self, name), SensorChain):
                raise E(f"{name} must be a SensorChain, got {type(getattr(self, name)).__name__}")
        object.__setattr__(self, "planar", check.flag(self.planar, "planar", error=E))
        m = self.params.dimension
        world = 3 if self.planar else m
        if self.planar and m != 2:
            raise E(f"planar reduction needs a 2D navigator (planar excitation), got m = {m}")
        hint = " (planar: x, y, z)" if self.planar else ""
        object.__setattr__(
            self,
            "uav_start",
            check.vector(self.uav_start, world, "uav_start", error=E, hint=hint, max_norm=check.MAX_LENGTH),
        )
        if self.landmark.dimension != world:
            raise E(f"landmark is {self.landmark.dimension}D but the world is {world}D")
        if self.initial_estimate is not None:
            q0 = check.vector(self.initial_estimate, m, "initial_estimate", error=E, max_norm=check.MAX_LENGTH)
            object.__setattr__(self, "initial_estimate", q0)
        object.__setattr__(self, "duration", check.real(self.duration, "duration [s]", minimum=0, strict=True, error=E))
        if self.docking_radius is not None:
            r = check.real(self.docking_radius, "docking_radius [m]", minimum=0, strict=True, error=E)
            object.__setattr__(self, "docking_radius", r)
        thr = check.real(self.localization_threshold, "localization_threshold [m]", minimum=0, strict=True, error=E)
        object.__setattr__(self, "localization_threshold", thr)
        object.__setattr__(self, "seed", check.seed(self.seed, error=E))
        object.__setattr__(self, "max_rejections", check.count(self.max_rejections, "max_rejections", error=E))
        timeout = self.range_timeout
        if not (isinstance(timeout, float) and timeout == math.inf):
            timeout = check.real(timeout, "range_timeout [s]", minimum=0, strict=True, error=E)
        object.__setattr__(self, "range_timeout", timeout)
        if self.duration / self.params.period > MAX_STEPS:
            raise E(
                f"duration [s] must be at most {MAX_STEPS:g} periods ({MAX_STEPS * self.params.period:g} s at "
                f"T = {self.params.period:g} s), got {self.duration:g} s"
            )
        if round(self.duration / self.params.period) < 1:  # the run has round(duration / T) steps
            raise E(
                f"duration [s] must be at least one period T = {self.params.period:g} s (the run has "
                f"round(duration / T) steps; below T / 2 it would have none), got {self.duration:g} s"
            )
        for name in ("name", "description", "reference"):
            if not isinstance(getattr(self, name), str):
                raise E(f"{name} must be a string, got {getattr(self, name)!r}")

    @property
    def n_steps(self) -> int:
        """Number of control periods simulated."""
        return max(1, int(round(self.duration / self.params.period)))

    @property
    def world_dimension(self) -> int:
        return 3 if self.planar else self.params.dimension

    @property
    def metrics_radius(self) -> float:
        """The docking radius the metrics use."""
        if self.docking_radius is not None:
            return float(self.docking_radius)
        d_eps = self.params.terminal_distance
        return d_eps if d_eps > 0 else 0.5

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``dataclasses.replace``); ``params`` may be a dict of
        parameter changes."""
        known = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ScenarioError(f"unknown scenario field(s) {unknown}; valid fields are {known}")
        if isinstance(changes.get("params"), dict):
            names = [f.name for f in dataclasses.fields(DockingParams)]
            bad = sorted(set(changes["params"]) - set(names))
            if bad:
                raise ParameterError(f"unknown parameter(s) {bad}; expected some of {sorted(names)}")
            changes["params"] = dataclasses.replace(self.params, **changes["params"])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the table a TOML file holds (inverse of :func:`scenario_from_dict`)."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "reference": self.reference,
            "duration": self.duration,
            "seed": self.seed,
            "planar": self.planar,
            "max_rejections": self.max_rejections,
            "range_timeout": self.range_timeout,
            "localization_threshold": self.localization_threshold,
            "uav_start": self.uav_start.tolist(),
            "params": self.params.to_dict(),
            "landmark": self.landmark.to_dict(),
            "sensors": {"range": self.range_sensor.to_list(), "odometry": self.odometry_sensor.to_list()},
        }
        if self.docking_radius is not None:
            out["docking_radius"] = self.docking_radius
        if self.initial_estimate is not None:
            out["initial_estimate"] = self.initial_estimate.tolist()
        if self.altitude_band is not None:
            out["altitude_band"] = list(self.altitude_band)
        return out


_TOP_KEYS = {
    "name", "description", "reference", "duration", "seed", "planar", "max_rejections", "range_timeout",
    "docking_radius", "altitude_band",
    "localization_threshold", "uav_start", "initial_estimate", "params", "landmark", "sensors",
}


def scenario_from_dict(table: dict[str, Any], *, name: str = "custom") -> Scenario:
    """Build a :class:`Scenario` from a table with the keys of a scenario file."""
    if not isinstance(table, dict):
        raise ScenarioError(f"a scenario must be a table of keys, got {type(table).__name__}")
    table = dict(table)
    unknown = sorted(set(map(str, table)) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(f"unknown scenario key(s) {unknown}; expected some of {sorted(_TOP_KEYS)}")
    if "params" not in table or "uav_start" not in table:
        raise ScenarioError("a scenario needs at least [params] and uav_start")
    if not isinstance(table["params"], dict):
        raise ScenarioError(f"[params] must be a table of parameters, got {table['params']!r}")
    try:
        params = DockingParams.from_dict(table.pop("params"))
    except ParameterError as exc:
        raise ParameterError(f"scenario {table.get('name', name)!r}: {exc}") from None
    sensors = table.pop("sensors", {})
    if not isinstance(sensors, dict):
        raise ScenarioError(f"[sensors] must be a table with 'range' and/or 'odometry', got {sensors!r}")
    sensors = dict(sensors)
    unknown_s = sorted(set(sensors) - {"range", "odometry"})
    if unknown_s:
        raise ScenarioError(f"unknown [sensors] key(s) {unknown_s}; expected 'range' and/or 'odometry'")
    kwargs: dict[str, Any] = {
        "params": params,
        "range_sensor": chain_from_list(sensors.get("range", []), odometry=False),
        "odometry_sensor": chain_from_list(sensors.get("odometry", []), odometry=True),
    }
    if "landmark" in table:
        kwargs["landmark"] = landmark_from_dict(table.pop("landmark"))
    else:
        dim = 3 if table.get("planar") is True else params.dimension
        kwargs["landmark"] = StaticLandmark(np.zeros(dim))
    kwargs.setdefault("name", name)
    kwargs.update(table)
    return Scenario(**kwargs)


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped with rangedock (the paper's and the journal's cases)."""
    files = resources.files("rangedock.scenarios")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (``"fig2d"``) or a user's TOML file by path.

    Raises
    ------
    ScenarioError
        If neither a shipped name nor a readable file, or if the TOML is malformed.
    ParameterError
        If its parameters break a rule (with ``enforce_conditions = false`` a broken (9)/(10)
        only warns).
    """
    text: str
    path = Path(name_or_path)
    shipped = str(name_or_path) in list_scenarios()
    if shipped and not path.exists():
        text = resources.files("rangedock.scenarios").joinpath(f"{name_or_path}.toml").read_text("utf-8")
        default_name = str(name_or_path)
    elif path.is_file():
        try:
            text = path.read_bytes().decode("utf-8-sig")  # a BOM (Windows editors) is harmless
        except UnicodeDecodeError as exc:
            raise ScenarioError(
                f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); save the scenario as UTF-8"
            ) from None
        default_name = path.stem
    else:
        raise ScenarioError(
            f"no scenario {str(name_or_path)!r}: not a file, and not one of the shipped scenarios "
            f"{list_scenarios()}"
        )
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{name_or_path}: not valid TOML: {exc}") from None
    return scenario_from_dict(table, name=default_name)
