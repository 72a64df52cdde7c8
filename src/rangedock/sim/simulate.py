"""simulate(scenario) -> Trajectory: the integrator plant (2) closed around a DockingNavigator."""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioError
from ..estimators import Estimator, lyapunov_series
from ..gate import RangeGate
from ..navigator import DockingNavigator, NavigatorStatus, RejectedRange
from ..onboard import planar_reading
from ..planar import DEFAULT_HEIGHT_TOLERANCE
from .scenario import Scenario
from .trajectory import STATUS_CODES, Trajectory

__all__ = ["simulate"]


def simulate(
    scenario: Scenario,
    *,
    rng: np.random.Generator | None = None,
    estimator: Estimator | str | None = None,
    stop_when_docked: bool = False,
    gate: RangeGate | None = None,
) -> Trajectory:
    """Fly one world: plant (2), landmark motion, sensors, and Algorithm 1 in the loop.

    Each period: the navigator's command u_bar_k moves the UAV by T u_bar_k (2); the sensors
    turn the true distance d_{k+1} and displacement phi_k into readings; the navigator gets
    them through ``step`` and returns u_bar_{k+1}.

    Parameters
    ----------
    scenario : Scenario
    rng : numpy.random.Generator, optional
        Noise source for the sensors; default ``np.random.default_rng(scenario.seed)``.
    estimator : Estimator or str, optional
        Replaces the paper's estimator (6) inside the navigator: an instance, or a registered
        name (``rangedock.estimators.make_estimator``).
    stop_when_docked : bool
        End the run at the step the navigator docks (default: fly the whole duration,
        hovering once docked).
    gate : RangeGate, optional
        The navigator's physics gate (:mod:`rangedock.gate`; e.g.
        ``RangeGate.from_sensors(scenario.range_sensor, scenario.odometry_sensor)``, what
        ``rangedock fly`` flies). Default None: Algorithm 1 as the paper states it, as the batch
        engine and the reproduction of the paper fly it.

    Returns
    -------
    Trajectory
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(
            f"simulate needs a Scenario, got {type(scenario).__name__} {scenario!r}; "
            "load one with rangedock.load_scenario(name_or_path)"
        )
    p = scenario.params
    T = p.period
    m = p.dimension
    n = scenario.n_steps
    rng = np.random.default_rng(scenario.seed) if rng is None else rng
    scenario.range_sensor.reset()
    scenario.odometry_sensor.reset()
    nav = DockingNavigator(
        p, scenario.initial_estimate, estimator=estimator, max_rejections=scenario.max_rejections,
        range_timeout=scenario.range_timeout, gate=gate,
    )
    gain = p.estimator_gain
    planar = scenario.planar
    w = scenario.world_dimension

    uav = np.empty((n + 1, w))
    landmark = scenario.landmark.positions(n, T)
    q = np.empty((n + 1, m))
    q_hat = np.empty((n + 1, m))
    cmd = np.empty((n + 1, m))
    d_true = np.empty(n + 1)
    d_meas = np.empty(n + 1)
    phi_meas = np.zeros((n + 1, m))
    status = np.empty(n + 1, dtype=np.int64)
    accepted = np.empty(n + 1, dtype=bool)

    def read_range(k: int) -> float | RejectedRange | None:
        # None: the range sensor has no new reading this period (stored as nan in d_meas);
        # a RejectedRange: a planar reading of impossible geometry (nan in d_meas too).
        rel = uav[k] - landmark[k]
        true_range = float(np.sqrt(rel @ rel))
        r = scenario.range_sensor.measure_range(true_range, k, k * T, rng)
        if planar:
            d_true[k] = float(np.hypot(rel[0], rel[1]))
            q[k] = rel[:2]
            return None if r is None else planar_reading(r, rel[2], DEFAULT_HEIGHT_TOLERANCE)
        d_true[k] = true_range
        q[k] = rel
        return r

    uav[0] = scenario.uav_start
    r0 = read_range(0)
    d_meas[0] = _measured(r0)
    cmd[0] = nav.start(r0)
    q_hat[0] = nav.estimate
    status[0] = STATUS_CODES[nav.status]
    accepted[0] = nav.last.accepted
    last = n
    for k in range(1, n + 1):
        move = T * cmd[k - 1]
        if planar:
            uav[k] = uav[k - 1]
            uav[k, :2] += move
        else:
            uav[k] = uav[k - 1] + move
        r = read_range(k)
        d_meas[k] = _measured(r)
        phi_meas[k] = scenario.odometry_sensor.measure_odometry(move, k, k * T, rng)
        cmd[k] = nav.step(r, phi_meas[k])
        q_hat[k] = nav.estimate
        status[k] = STATUS_CODES[nav.status]
        accepted[k] = nav.last.accepted
        if stop_when_docked and nav.status is NavigatorStatus.DOCKED:
            last = k
            break

    sl = slice(0, last + 1)
    err = q_hat[sl] - q[sl]
    with np.errstate(over="ignore"):  # a diverged run's V overflows to inf, which is what it is
        V = lyapunov_series(err, gain)
    return Trajectory(
        t=np.arange(last + 1, dtype=np.float64) * T,
        uav_position=uav[sl],
        landmark_position=landmark[sl],
        relative_position=q[sl],
        estimate=q_hat[sl],
        error=err,
        command=cmd[sl],
        distance=d_true[sl],
        measured_distance=d_meas[sl],
        measured_displacement=phi_meas[sl],
        lyapunov=V,
        status=status[sl],
        accepted=accepted[sl],
        max_speed=p.max_speed,
        terminal_distance=p.terminal_distance,
        docking_radius=scenario.metrics_radius,
        localization_threshold=scenario.localization_threshold,
        name=scenario.name,
        meta={"fault_reason": nav.fault_reason} if nav.fault_reason else {},
    )


def _measured(reading: float | RejectedRange | None) -> float:
    """What the trajectory records as the measured distance: nan for no reading or a refused one."""
    return np.nan if reading is None or isinstance(reading, RejectedRange) else float(reading)
