"""One simulated world: plant (2), landmark motion, sensor models, ``simulate`` -> ``Trajectory``."""

from .landmark import CallableLandmark, Landmark, OrbitingLandmark, StaticLandmark
from .scenario import Scenario, list_scenarios, load_scenario, scenario_from_dict
from .sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain
from .simulate import simulate
from .trajectory import Metrics, Trajectory

__all__ = [
    "CallableLandmark",
    "GaussianOdometryNoise",
    "GaussianRangeNoise",
    "Landmark",
    "Metrics",
    "OrbitingLandmark",
    "Scenario",
    "SensorChain",
    "StaticLandmark",
    "Trajectory",
    "list_scenarios",
    "load_scenario",
    "scenario_from_dict",
    "simulate",
]
