"""One simulated world: plant (2), landmark motion, sensor models, ``simulate`` -> ``Trajectory``."""

from .landmark import CallableLandmark, Landmark, OrbitingLandmark, StaticLandmark
from .scenario import Scenario, list_scenarios, load_scenario, scenario_from_dict
from .sensors import (
    BurstDropout,
    GaussianOdometryNoise,
    GaussianRangeNoise,
    GrossOutliers,
    NLOSOutliers,
    OdometryBiasDrift,
    OdometryDropout,
    OdometryScale,
    RangeBias,
    RangeDropout,
    RangeQuantisation,
    RangeRate,
    RangeScale,
    SensorChain,
    drifting_odometry,
    realistic_uwb,
)
from .simulate import simulate
from .trajectory import Metrics, Trajectory

__all__ = [
    "BurstDropout",
    "CallableLandmark",
    "GaussianOdometryNoise",
    "GaussianRangeNoise",
    "GrossOutliers",
    "NLOSOutliers",
    "OdometryBiasDrift",
    "OdometryDropout",
    "OdometryScale",
    "RangeBias",
    "RangeDropout",
    "RangeQuantisation",
    "RangeRate",
    "RangeScale",
    "Landmark",
    "Metrics",
    "OrbitingLandmark",
    "Scenario",
    "SensorChain",
    "StaticLandmark",
    "Trajectory",
    "drifting_odometry",
    "list_scenarios",
    "load_scenario",
    "realistic_uwb",
    "scenario_from_dict",
    "simulate",
]
