"""rangedock: dock a UAV onto a single landmark from distance and odometry alone.

An implementation of the integrated localization-navigation scheme of Nguyen, Qiu, Cao,
Nguyen and Xie (IROS 2018) and of its journal version (IEEE TCST 2020).
"""

from typing import Any

from . import excitation
from ._version import __version__
from .controller import control, excitation_scale, saturate
from .errors import MeasurementError, ParameterError, ParameterWarning, ScenarioError
from .estimators import Estimator, EstimatorUpdate, PaperEstimator, estimator_update, lyapunov
from .navigator import DockingNavigator, NavigatorStatus
from .onboard import PlanarDockingLoop
from .params import ConditionReport, DockingParams, check_conditions, suggest_gains
from .planar import planar_displacement, planar_distance
from .sim import Scenario, Trajectory, list_scenarios, load_scenario, simulate

__all__ = [
    "__version__",
    "ConditionReport",
    "DockingNavigator",
    "DockingParams",
    "Estimator",
    "EstimatorUpdate",
    "MeasurementError",
    "NavigatorStatus",
    "PaperEstimator",
    "PlanarDockingLoop",
    "ParameterError",
    "ParameterWarning",
    "Scenario",
    "ScenarioError",
    "Trajectory",
    "check_conditions",
    "control",
    "estimator_update",
    "excitation",
    "excitation_scale",
    "list_scenarios",
    "load_scenario",
    "lyapunov",
    "planar_displacement",
    "planar_distance",
    "saturate",
    "simulate",
    "suggest_gains",
]

#: Subpackages reachable as ``rangedock.<name>`` without importing them (and matplotlib, numba
#: or dask behind them) when ``rangedock`` is imported: PEP 562 loads one on first access.
_SUBPACKAGES = ("analysis", "cli", "estimators", "io", "paper", "plotting", "replay", "scenarios", "sim", "vehicle")


def __getattr__(name: str) -> Any:
    if name in _SUBPACKAGES:
        import importlib

        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    # the public names, the subpackages and the module's own dunders; not what it imported to work
    # (``Any``)
    return sorted({*__all__, *_SUBPACKAGES, *(n for n in globals() if n.startswith("__"))})
