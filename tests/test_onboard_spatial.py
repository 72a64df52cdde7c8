"""The 3D on-board loop (the journal's scheme in flight), its altitude band, and speed tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import rangedock as rd
from rangedock import DockingNavigator, ParameterError
from rangedock.errors import MeasurementError
from rangedock.onboard import AltitudeBand, PlanarDockingLoop, SpatialDockingLoop, SpeedTracker

P3 = rd.load_scenario("journal_3d_flight").params
P2 = rd.load_scenario("section6_experiment").params


@given(st.floats(-5.0, 40.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_the_band_limits_the_vertical_command_turns_back_outside_and_keeps_u_within_U(alt, n, e, d) -> None:
    band = AltitudeBand(2.0, 25.0)
    u = np.array([n, e, d])
    u *= min(1.0, 0.75 / max(float(np.linalg.norm(u)), 1e-12))
    c = band.clip(u, alt, 0.75)
    assert np.linalg.norm(c) <= 0.75 + 1e-12
    if 2.0 <= alt <= 25.0:
        assert c[0] == u[0] and c[1] == u[1]
        # descending at most (alt - floor) / time, climbing at most (ceiling - alt) / time
        assert -(25.0 - alt) - 1e-12 <= c[2] <= (alt - 2.0) + 1e-12
        assert abs(c[2]) <= abs(u[2]) + 1e-12
    elif alt < 2.0:
        assert c[2] < 0.0  # climbs back (down is positive in NED)
    else:
        assert c[2] > 0.0


def test_a_vehicle_flown_by_the_band_never_leaves_it() -> None:
    band = AltitudeBand(2.0, 25.0)
    alt, T = 2.3, 0.1
    for _ in range(200):  # always asked to dive at U
        alt -= T * band.clip(np.array([0.0, 0.0, 0.75]), alt, 0.75)[2]
        assert alt >= 2.0
    assert alt == pytest.approx(2.0, abs=0.01)


def test_the_band_refuses_a_floor_above_its_ceiling() -> None:
    with pytest.raises(ParameterError, match="below its ceiling"):
        AltitudeBand(5.0, 2.0)


def test_the_spatial_loop_flies_the_3d_navigator_in_all_three_axes() -> None:
    loop = SpatialDockingLoop(DockingNavigator(P3), band=AltitudeBand(2.0, 25.0))
    q = np.array([-24.0, -18.0, 8.0])  # NED: the landmark 8 m higher
    alt = 5.0
    u = loop.start(float(np.linalg.norm(q)), altitude=alt)
    for _ in range(3000):
        phi = P3.period * u
        q = q + phi
        alt -= phi[2]
        u = loop.step(float(np.linalg.norm(q)), phi, altitude=alt)
        assert 2.0 - 1e-9 <= alt <= 25.0 + 1e-9
        if loop.navigator.docked:
            break
    assert loop.navigator.docked and np.linalg.norm(q) < 1.6
    with pytest.raises(MeasurementError, match=r"shape \(3,\)"):
        loop.step(10.0, [0.0, 0.0], altitude=alt)
    with pytest.raises(ParameterError, match="3D navigator"):
        SpatialDockingLoop(DockingNavigator(P2))
    with pytest.raises(ParameterError, match="planar loop needs a 2D"):
        PlanarDockingLoop(DockingNavigator(P3))


def _lagging_vehicle(tracker: SpeedTracker | None, lag: float, drag: float, steps: int = 600) -> tuple[float, float]:
    """A velocity loop with a first-order lag ``lag`` [s] and a static gain ``drag`` (1: none),
    commanded a rotating U (the excitation); returns the mean measured and commanded speeds."""
    T, U, w = 0.1, 0.75, 2 * math.pi / 3.6
    v = np.zeros(2)
    phi = None
    meas = []
    for k in range(steps):
        u = U * np.array([math.cos(w * k * T), math.sin(w * k * T)])
        c = u if tracker is None else tracker.setpoint(u, phi)
        pos0 = np.zeros(2)
        pos = pos0.copy()
        for _ in range(10):  # 10 ms integration inside the period
            v = v + (drag * c - v) * (T / 10) / lag
            pos = pos + v * T / 10
        phi = pos - pos0
        if k > 100:
            meas.append(float(np.linalg.norm(phi)) / T)
    return float(np.mean(meas)), U


@pytest.mark.parametrize(("lag", "drag"), [(0.3, 1.0), (0.5, 1.0), (0.3, 0.7)])
def test_speed_tracking_brings_the_measured_speed_to_the_commanded_one_and_not_above(lag: float, drag: float) -> None:
    plain, U = _lagging_vehicle(None, lag, drag)
    tracked, _ = _lagging_vehicle(SpeedTracker(0.1, U), lag, drag)
    assert plain < 0.9 * U  # the lag (and drag) lose speed: what the issue measured on SITL
    assert tracked > plain and tracked <= U * 1.005
    if drag == 1.0:
        assert tracked >= 0.98 * U


def test_speed_tracking_leaves_a_hold_a_hold_and_a_perfect_vehicle_alone() -> None:
    tr = SpeedTracker(0.1, 0.75)
    u = np.array([0.5, 0.2])
    assert np.array_equal(tr.setpoint(u, None), u)
    for _ in range(50):  # a vehicle that flies exactly what it was sent
        c = tr.setpoint(u, 0.1 * u)
        np.testing.assert_allclose(c, u, atol=1e-12)
    np.testing.assert_array_equal(tr.setpoint(np.zeros(2), 0.1 * u), np.zeros(2))
    assert tr.mean_measured_speed == pytest.approx(float(np.linalg.norm(u)))
    with pytest.raises(ParameterError):
        SpeedTracker(0.1, 0.75, boost=0.5)


def test_a_one_sided_band_limits_only_its_edge() -> None:
    floor_only = AltitudeBand(2.0, math.inf)
    assert floor_only.clip(np.array([0.0, 0.0, 0.75]), 2.0, 0.75)[2] == 0.0  # no descent at the floor
    np.testing.assert_array_equal(floor_only.clip(np.array([0.0, 0.0, -0.75]), 1e4, 0.75), [0.0, 0.0, -0.75])
    ceiling_only = AltitudeBand(-math.inf, 25.0)
    assert ceiling_only.clip(np.array([0.0, 0.0, -0.75]), 25.0, 0.75)[2] == 0.0  # no climb at the ceiling
    for edges in ((-math.inf, -math.inf), (math.inf, math.inf), (math.inf, 2.0)):  # open only outwards
        with pytest.raises(ParameterError, match="must be finite"):
            AltitudeBand(*edges)
