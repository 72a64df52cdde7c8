"""Simulated worlds: plant (2), landmark motion, sensor models, ``simulate`` -> ``Trajectory`` for
one world, and its vectorised twin ``simulate_batch`` -> ``BatchResult`` for many (:mod:`.batch`)."""

from .batch import BatchResult, simulate_batch  # noqa: I001 - after the modules it uses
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
    "BatchResult",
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
    "simulate_batch",
]
