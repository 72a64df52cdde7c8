"""The physics gate of the navigator: a range that the geometry rules out never reaches an estimator.

Between two positions p_j and p_k of the UAV, the distances to a fixed landmark obey the
triangle inequality |d_k - d_j| <= ||p_k - p_j||. The navigator knows the measured displacement
Phi between the two readings (the odometry accumulated since the last accepted range), so a new
reading d_k is physically possible only if

    |d_k - d_j| <= (1 + s_r)(1 + s_o) ||Phi|| + v_o t + q + n_sigma sqrt(2 sigma_r^2 + m n sigma_o^2)

where s_r is the range sensor's scale error, s_o, v_o and sigma_o the odometry's scale error,
drift [m/s] and per-axis per-step noise over the n periods (t = n T) since d_j, q the range
quantum and sigma_r the range noise (a common bias cancels in the difference). A reading at or
below the sensor's floor (0 m by default: a UWB module reports 0 or a negative number when it
has no distance) is not a distance at all. Every number comes from the sensor models, never
from a fit to flights: :meth:`RangeGate.from_sensors` reads them off a scenario's sensor chains.

Two readings that agree outvote one that does not: the first reading of a chain (at the start,
or after an unknown displacement) is held as *pending* and reaches the estimator only once the
next one agrees with it; readings the gate refuses are kept as a *candidate* chain, and when
``confirm`` of them in a row agree with each other (two for a pending anchor) the anchor is
replaced. So a single bad reading can neither steer the estimator nor dock the vehicle.
Replacing an anchor that has reached the estimator starts a new pair, as after an unknown
displacement: the estimator restarts from its current estimate (the price of a persistent jump
in the ranges, such as a beacon that went behind a wall and stays there).
See :class:`rangedock.DockingNavigator` (``gate=``) and docs/flight.md, "Trusting no reading".
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from . import _validate as check

__all__ = ["RangeGate", "REJECTION_KINDS", "minimum_terminal_distance", "flight_safety_problem",
           "VEHICLE_RADIUS", "DECELERATION"]

#: The reasons a navigator counts a rejected reading by (``DockingNavigator.rejection_counts``).
REJECTION_KINDS = (
    "floor",          # at or below the sensor's floor (0, negative)
    "too far",        # above max_distance
    "not finite",     # nan, inf
    "gate",           # ruled out by the triangle inequality over the measured displacement
    "displacement",   # the displacement itself was not finite or impossible
    "estimator",      # refused by the estimator's own gate, or its update overflowed
    "caller",         # a RejectedRange from the caller (impossible geometry, ...)
)


@dataclass(frozen=True)
class RangeGate:
    """Settings of the navigator's physics gate (see the module docstring for the bound).

    Parameters
    ----------
    range_noise : float
        1-sigma noise of one range [m]. Default 0.1 m: the median inlier spread of the real UWB
        recordings (``rangedock.sim.sensors.UWB_DEFAULTS``, docs/sensors.md).
    range_quantum : float
        Resolution of the ranges [m] (0: continuous).
    range_scale : float
        Largest relative scale error of the ranges (0.01: 1 %).
    floor : float
        A reading at or below this is not a distance [m]. Default 0.
    odometry_noise : float
        1-sigma error of one period's displacement, per axis [m]. Default 0.01 m (the journal's
        odometry noise).
    odometry_scale : float
        Largest relative scale error of the odometry. Default 0.1 (optical flow's scale follows
        the height estimate; ArduCopter's GPS-less EKF reads a path 3.5-5 % long on SITL).
    odometry_drift : float
        Largest drift of the odometry [m/s]. Default 0.05 (a few cm/s, docs/sensors.md).
    sigmas : float
        Width of the noise part of the band, in sigmas of the difference. Default 5: a Gaussian
        reading is refused wrongly about once in 1.7 million.
    confirm : int
        Refused readings in a row that must agree with each other to replace an anchor that has
        reached the estimator (a pending anchor is replaced by two). Default 3.
    """

    range_noise: float = 0.1
    range_quantum: float = 0.0
    range_scale: float = 0.0
    floor: float = 0.0
    odometry_noise: float = 0.01
    odometry_scale: float = 0.1
    odometry_drift: float = 0.05
    sigmas: float = 5.0
    confirm: int = 3

    def __post_init__(self) -> None:
        for name in ("range_noise", "range_quantum", "range_scale", "odometry_noise", "odometry_scale",
                     "odometry_drift"):
            object.__setattr__(self, name, check.real(getattr(self, name), f"gate {name}", minimum=0.0))
        object.__setattr__(self, "floor", check.real(self.floor, "gate floor [m]", minimum=0.0))
        object.__setattr__(self, "sigmas", check.real(self.sigmas, "gate sigmas", minimum=0.0, strict=True))
        object.__setattr__(self, "confirm", check.count(self.confirm, "gate confirm (readings that agree)",
                                                        minimum=2))

    def band(self, travel: float, steps: int, period: float, dimension: int, noise_gain: float = 1.0) -> float:
        """The largest |d_k - d_j| [m] that the physics allows after a measured displacement of
        length ``travel`` [m] over ``steps`` periods of ``period`` [s] in ``dimension`` axes.
        ``noise_gain`` multiplies the range noise: a distance reduced from the range, as the planar
        d = sqrt(r^2 - q_z^2), carries the range's noise times dd/dr = r / d."""
        sigma = self.range_noise * noise_gain
        noise = math.sqrt(2.0 * sigma ** 2 + dimension * steps * self.odometry_noise ** 2)
        return ((1.0 + self.range_scale) * (1.0 + self.odometry_scale) * travel
                + self.odometry_drift * steps * period + self.range_quantum + self.sigmas * noise
                + 1e-9 * (1.0 + travel))  # rounding: an ideal reading on the bound always passes

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_sensors(cls, range_sensor: Any, odometry_sensor: Any = None, **overrides: Any) -> RangeGate:
        """The gate for readings that come through these sensor chains
        (:class:`rangedock.sim.sensors.SensorChain`, or their ``to_list()``).

        Gaussian noise, quantisation and scale stages set the band; a bias cancels; outliers,
        NLOS, dropouts and rates are what the gate is for and leave it alone. A chain with no
        stage (ideal, as the paper's cases) keeps this class's defaults, which describe a real
        UWB module and optical-flow odometry: the readings a flight really gets. ``overrides``
        set fields directly (``range_noise=0.2``).
        """
        fields: dict[str, Any] = {}
        ranges = _stages(range_sensor)
        if ranges:
            var = sum(float(s.get("std", 0.0)) ** 2 for s in ranges if s.get("kind") == "gaussian")
            fields["range_noise"] = math.sqrt(var)
            fields["range_quantum"] = max([float(s.get("step", 0.0)) for s in ranges if s.get("kind") == "quantise"]
                                          or [0.0])
            fields["range_scale"] = max([abs(float(s.get("error", 0.0))) for s in ranges if s.get("kind") == "scale"]
                                        or [0.0])
        odometry = _stages(odometry_sensor)
        if odometry:
            noise = [_largest(s.get("std", 0.0)) for s in odometry if s.get("kind") == "gaussian"]
            fields["odometry_noise"] = max(noise or [0.0])
            scale = [_largest(s.get("error", 0.0)) for s in odometry if s.get("kind") == "scale"]
            fields["odometry_scale"] = max(scale or [cls.odometry_scale])
        fields.update(overrides)
        return cls(**fields)


def _stages(chain: Any) -> list[dict[str, Any]]:
    if chain is None:
        return []
    items = chain.to_list() if hasattr(chain, "to_list") else list(chain)
    return [dict(s) for s in items]


def _largest(value: Any) -> float:
    if isinstance(value, (list, tuple)):
        return max((abs(float(v)) for v in value), default=0.0)
    return abs(float(value))


#: Defaults of :func:`minimum_terminal_distance`: a quadcopter's half span with its guards [m],
#: and the braking deceleration [m/s^2] (ArduCopter's WPNAV_ACCEL default, 2.5 m/s^2; PX4's
#: MPC_ACC_HOR is 3).
VEHICLE_RADIUS = 0.5
DECELERATION = 2.5


def minimum_terminal_distance(period: float, max_speed: float, range_noise: float, *,
                              vehicle_radius: float = VEHICLE_RADIUS, deceleration: float = DECELERATION,
                              sigmas: float = 3.0) -> float:
    """The smallest terminal distance d_eps [m] at which a flying vehicle stops short of the
    landmark: its own radius, the period it flies on at up to U after the docking reading (the
    zero command goes out at the next tick), the braking distance U^2 / (2 a), and ``sigmas`` of
    range noise (a reading that is short by that much docks that much closer).

    ``rangedock fly`` and the ROS 2 node refuse a scenario whose d_eps is not above it.
    """
    period = check.real(period, "period [s]", minimum=0.0, strict=True)
    max_speed = check.real(max_speed, "max_speed [m/s]", minimum=0.0, strict=True)
    range_noise = check.real(range_noise, "range noise [m]", minimum=0.0)
    vehicle_radius = check.real(vehicle_radius, "vehicle radius [m]", minimum=0.0)
    deceleration = check.real(deceleration, "deceleration [m/s^2]", minimum=0.0, strict=True)
    return vehicle_radius + period * max_speed + max_speed ** 2 / (2.0 * deceleration) + sigmas * range_noise


def flight_safety_problem(params: Any, range_noise: float, *, unproven: str = "", allow_unproven: bool = False,
                          vehicle_radius: float = VEHICLE_RADIUS, deceleration: float = DECELERATION) -> str | None:
    """Why these docking parameters may not fly a vehicle (None: they may), in one sentence.

    A terminal distance not above :func:`minimum_terminal_distance` would fly into the landmark
    (d_eps = 0, the paper's Fig. 2 cases, circles it at a few decimetres); gains outside the
    proven region (9)-(10) (``unproven``: the warning's text) fly only with ``allow_unproven``.
    """
    problems = []
    if unproven and not allow_unproven:
        problems.append(f"{unproven.rstrip('.')}; its convergence is not guaranteed by conditions (9)-(10): "
                        "pass --allow-unproven to fly it anyway")
    need = minimum_terminal_distance(params.period, params.max_speed, range_noise, vehicle_radius=vehicle_radius,
                                     deceleration=deceleration)
    d_eps = float(params.terminal_distance)
    if not d_eps > need:
        problems.append(
            f"terminal distance {d_eps:g} m is not above the safety minimum {need:.2f} m (vehicle radius "
            f"{vehicle_radius:g} m + one period at U {params.period * params.max_speed:.2f} m + braking "
            f"{params.max_speed ** 2 / (2 * deceleration):.2f} m + 3 sigma of range noise {3 * range_noise:.2f} m): "
            "a vehicle would hit the landmark; use a scenario with a larger terminal_distance, such as "
            "section6_experiment")
    return "; and its ".join(problems) or None
