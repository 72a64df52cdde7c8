"""Range sources for a flight: where each control period's range (and relative height) comes from.

A source's :meth:`RangeSource.read` is called once per control period with the vehicle's
:class:`~rangedock.vehicle.contract.Sample` and returns a :class:`RangeReading`: the 3D range [m]
(None: no new reading this period; nan: a reading that failed), the relative height q_z =
p_z - p*_z [m] that reduces it to the planar distance (Section VI), and the landmark's true
position where it is known (for scoring only).

* :class:`SimRange` (``--range-source sim``): the true distance from the simulator's position
  of the vehicle (SIM_STATE) to a fixed landmark in the local NED frame, through rangedock's UWB
  sensor model (:class:`rangedock.sim.sensors.SensorChain`, e.g. a scenario's
  ``[[sensors.range]]`` table: bias, noise, outliers, dropouts, rate), seeded.
* :class:`MavlinkRange` (``--range-source mavlink``): the DISTANCE_SENSOR messages of one
  sensor, as a UWB bridge on a real vehicle publishes its range (``current_distance`` in cm),
  taken only from the sender (system and component id), sensor id and orientation named, and
  not when the message says its signal is invalid; every message not taken is counted by reason
  (:attr:`MavlinkRange.rejections`). The autopilot's own rangefinder (ArduCopter: system 1,
  component 1, id 0, orientation 25) is never read as the UWB range.
* :class:`TargetVehicleRange` (``--landmark-connect``): the landmark is a second vehicle (the
  paper's target UAV), on its own link; its true position (SIM_STATE) gives the range through
  the UWB model, and its altitude gives the relative height, as the paper's radio link did.

The relative height of the fixed-landmark forms is the vehicle's own height estimate (the
EKF's, from baro and rangefinder) less the landmark's height, as a real vehicle would know it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import LinkError, ParameterError
from ..sim.sensors import SensorChain
from .contract import MessageLink, Sample
from .frames import ned_from_global

__all__ = [
    "RangeReading", "RangeSource", "SimRange", "MavlinkRange", "TargetVehicleRange",
    "INTAKE_REASONS", "MAV_COMP_ID_ONBOARD_COMPUTER", "MAV_SENSOR_ROTATION_NONE", "MAV_SENSOR_ROTATION_CUSTOM",
]

#: The component id a UWB bridge on a companion computer sends from by default
#: (MAV_COMP_ID_ONBOARD_COMPUTER); the autopilot itself is component 1.
MAV_COMP_ID_ONBOARD_COMPUTER = 191
#: MAV_SENSOR_ORIENTATION of a sensor facing forward (0) and of one whose orientation the message's
#: quaternion gives (100, "custom"): a UWB range has no direction, and neither ArduPilot
#: (RNGFND_ORIENT: 0-7, 24, 25; proximity: 0-7, 24) nor PX4 (EKF2: 25; collision prevention:
#: the horizontal ones) fuses a custom-oriented DISTANCE_SENSOR as a height or an obstacle.
MAV_SENSOR_ROTATION_NONE = 0
MAV_SENSOR_ROTATION_CUSTOM = 100
#: Why a DISTANCE_SENSOR message is not taken, in the order they are checked.
INTAKE_REASONS = ("wrong sender", "wrong sensor id", "wrong orientation", "invalid signal")


class RangeReading(NamedTuple):
    """One period's reading: ``range`` [m] (None: none this period, nan: failed),
    ``relative_height`` q_z [m], ``landmark`` true position (NED) or None."""

    range: float | None
    relative_height: float
    landmark: NDArray[np.float64] | None = None


class RangeSource(ABC):
    """One range per control period; see the module docstring."""

    #: Short name for reports ("sim", "mavlink", "target").
    name: str = "source"

    @abstractmethod
    def read(self, sample: Sample, k: int) -> RangeReading:
        """The reading for control period ``k`` at ``sample`` (the vehicle's state at the tick)."""

    def close(self) -> None:  # noqa: B027 - optional
        """Release what the source holds (a second link)."""

    @property
    def intake_rejections(self) -> dict[str, int]:
        """Readings the source received but did not pass on, by reason (the flight's
        ``range_intake_rejections``); empty for a source that rejects none."""
        return {}


def _landmark(value: ArrayLike, name: str = "landmark (north, east, down) [m]") -> NDArray[np.float64]:
    return check.vector(np.asarray(value, dtype=float), 3, name, max_norm=check.MAX_LENGTH).copy()


class SimRange(RangeSource):
    """A simulated UWB range to a fixed landmark, from the simulator's truth.

    Parameters
    ----------
    landmark_ned : array_like, shape (3,)
        The landmark in the vehicle's local NED frame [m] (down negative: above the ground).
    sensor : SensorChain
        The UWB model (a scenario's ``range_sensor``); empty: the exact distance.
    seed : int
        Seed of the sensor model's random numbers.
    """

    name = "sim"

    def __init__(self, landmark_ned: ArrayLike, sensor: SensorChain | None = None, *, seed: int = 0) -> None:
        self.landmark = _landmark(landmark_ned)
        self.sensor = SensorChain() if sensor is None else sensor
        if not isinstance(self.sensor, SensorChain):
            raise ParameterError(f"sensor must be a SensorChain, got {type(self.sensor).__name__}")
        self.sensor.reset()
        self.rng = np.random.default_rng(check.seed(seed))

    def read(self, sample: Sample, k: int) -> RangeReading:
        if sample.true_position is None:
            raise LinkError(
                "range source 'sim' needs the simulator's true position (SIM_STATE) and the EKF origin; "
                "this vehicle sends neither (a real vehicle: use --range-source mavlink)"
            )
        true_range = float(np.linalg.norm(sample.true_position - self.landmark))
        r = self.sensor.measure_range(true_range, k, sample.t, self.rng)
        return RangeReading(r, float(sample.position[2] - self.landmark[2]), self.landmark)


class MavlinkRange(RangeSource):
    """The range of one sensor's DISTANCE_SENSOR messages, on the vehicle's link.

    A message is taken only when it comes from ``system``/``component``, carries ``sensor_id``
    and ``orientation``, and its ``signal_quality`` is not 1 (MAVLink: "1 = invalid signal"; 0
    is "unknown" and is taken). Each message not taken is counted in :attr:`rejections` under
    the first reason of :data:`INTAKE_REASONS` that applies: the autopilot's own downward
    rangefinder (ArduCopter: system 1, component 1, id 0, orientation 25, streamed once a ground
    station asks for DISTANCE_SENSOR) counts as "wrong sender" and never reaches the navigator.
    Readings are timed on the autopilot's clock at their arrival (a bridge stamps them with its
    own boot time).

    Parameters
    ----------
    link : MessageLink
        The vehicle's link (a :class:`~rangedock.vehicle.link.MavlinkLink`).
    sensor_id : int
        DISTANCE_SENSOR ``id``.
    landmark_height : float
        The landmark's height above the local origin [m] (for the relative height).
    landmark_ned : array_like, optional
        The landmark's true position, for scoring only.
    max_age : float
        A reading that arrived more than this many vehicle seconds before the sample is not new:
        the period gets None. A reading out of the sensor's own range (outside its
        ``min_distance``..``max_distance``) is a failed one: nan (the navigator counts it among
        its rejections).
    system : int or None
        The sender's MAVLink system id; None (default): the vehicle's own (the autopilot's, from
        its heartbeat), as a bridge on board uses.
    component : int
        The sender's component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER: a bridge on the
        companion computer). Never 1 unless the range really comes from the autopilot.
    orientation : int
        MAV_SENSOR_ORIENTATION of the UWB range (default 100, MAV_SENSOR_ROTATION_CUSTOM: no
        autopilot takes it for a height or an obstacle; see :data:`MAV_SENSOR_ROTATION_CUSTOM`).

    Attributes
    ----------
    rejections : dict of str to int
        Messages not taken, by reason (the keys of :data:`INTAKE_REASONS` that occurred).
    accepted : int
        Messages taken.
    """

    name = "mavlink"

    def __init__(self, link: MessageLink, sensor_id: int, *, landmark_height: float = 0.0,
                 landmark_ned: ArrayLike | None = None, max_age: float = 0.5, system: int | None = None,
                 component: int = MAV_COMP_ID_ONBOARD_COMPUTER,
                 orientation: int = MAV_SENSOR_ROTATION_CUSTOM) -> None:
        self.link = link
        self.sensor_id = _byte(sensor_id, "sensor id")
        self.system = None if system is None else _byte(system, "sensor system id", minimum=1)
        self.component = _byte(component, "sensor component id", minimum=1)
        self.orientation = _byte(orientation, "sensor orientation")
        self.landmark_height = check.real(landmark_height, "landmark height [m]")
        self.landmark = None if landmark_ned is None else _landmark(landmark_ned)
        self.max_age = check.real(max_age, "max_age [s]", minimum=0.0, strict=True)
        self.rejections: dict[str, int] = {}
        self.accepted = 0
        self._latest: tuple[float, float] | None = None
        self._last_t = -math.inf
        link.add_listener(self._listen)

    def _reason(self, msg: Any) -> str | None:
        system = self.link.target_system if self.system is None else self.system
        if msg.get_srcSystem() != system or msg.get_srcComponent() != self.component:
            return "wrong sender"
        if int(msg.id) != self.sensor_id:
            return "wrong sensor id"
        if int(msg.orientation) != self.orientation:
            return "wrong orientation"
        if int(getattr(msg, "signal_quality", 0)) == 1:
            return "invalid signal"
        return None

    def _listen(self, msg: Any) -> None:
        if msg.get_type() != "DISTANCE_SENSOR":
            return
        why = self._reason(msg)
        if why is not None:
            self.rejections[why] = self.rejections.get(why, 0) + 1
            return
        self.accepted += 1
        cm = msg.current_distance
        ok = msg.min_distance <= cm <= msg.max_distance or msg.max_distance <= msg.min_distance
        self._latest = (self.link.vehicle_time, cm / 100.0 if ok else math.nan)

    def read(self, sample: Sample, k: int) -> RangeReading:
        h = float(sample.position[2] + self.landmark_height)  # p_z - p*_z in NED: -height + landmark height
        got = self._latest
        if got is None or not got[0] > self._last_t or sample.t - got[0] > self.max_age:
            return RangeReading(None, h, self.landmark)
        self._last_t = got[0]
        return RangeReading(got[1], h, self.landmark)

    @property
    def intake_rejections(self) -> dict[str, int]:
        return dict(self.rejections)

    def close(self) -> None:
        self.link.remove_listener(self._listen)


def _byte(value: int, name: str, *, minimum: int = 0) -> int:
    v = check.count(value, name, minimum=minimum)
    if v > 255:
        raise ParameterError(f"{name} must be at most 255 (one byte of the MAVLink message), got {v}")
    return v


class TargetVehicleRange(RangeSource):
    """The landmark is a second (simulated) vehicle on its own link: the paper's target UAV.

    Its true position (its SIM_STATE, put in the flying vehicle's local frame through the
    flying vehicle's EKF origin) gives the range through the UWB model; the relative height is
    the difference of the two vehicles' altitudes (GLOBAL_POSITION_INT), as the paper sent the
    target's height over its radio link. When the target's heartbeat has been missing for its
    link's ``heartbeat_timeout``, the periods get no range (its last position is stale).

    Parameters
    ----------
    target : MessageLink
        The link to the target vehicle (SIM_STATE and GLOBAL_POSITION_INT requested).
    vehicle : MessageLink
        The flying vehicle's link (for its origin and altitude).
    sensor, seed
        As :class:`SimRange`.
    """

    name = "target"

    def __init__(self, target: MessageLink, vehicle: MessageLink, sensor: SensorChain | None = None, *,
                 seed: int = 0) -> None:
        self.target = target
        self.vehicle = vehicle
        self.sensor = SensorChain() if sensor is None else sensor
        self.sensor.reset()
        self.rng = np.random.default_rng(check.seed(seed))

    def landmark_ned(self) -> NDArray[np.float64] | None:
        """The target's true position in the flying vehicle's local NED frame, or None."""
        self.target.pump(0.0)
        where = self.target.true_global()
        if where is None or self.vehicle.origin is None:
            return None
        return ned_from_global(*where, self.vehicle.origin)

    def read(self, sample: Sample, k: int) -> RangeReading:
        lm = self.landmark_ned()
        if self.target.heartbeat_age() > self.target.heartbeat_timeout:
            # the target's link is lost: its last position is stale, so no range (the navigator's
            # range timeout then faults and the vehicle hovers), never a range to where it was
            return RangeReading(None, math.nan, lm)
        if lm is None or sample.true_position is None:
            raise LinkError("the target vehicle's true position (SIM_STATE) or the EKF origin is not known")
        true_range = float(np.linalg.norm(sample.true_position - lm))
        r = self.sensor.measure_range(true_range, k, sample.t, self.rng)
        h = self.target.global_altitude - self.vehicle.global_altitude  # p_z - p*_z = -(alt - alt*)
        return RangeReading(r, float(h), lm)

    def close(self) -> None:
        self.target.close()
