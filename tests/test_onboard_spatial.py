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
from rangedock.onboard import AltitudeBand, PlanarDockingLoop, SpatialDockingLoop, SpeedTracker, steering_time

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


def _lagging_vehicle(tracker: SpeedTracker | None, lag: float, drag: float, steps: int = 600, *,
                     delay: float = 0.0, jitter: float = 0.0, seed: int = 0) -> tuple[float, float]:
    """A velocity loop with a dead time ``delay`` [s], a first-order lag ``lag`` [s] and a static
    gain ``drag`` (1: none), commanded a rotating U (the excitation), each period lasting T plus
    up to +-``jitter`` [s] (a late or early sample); returns the mean measured and commanded
    speeds (after the start)."""
    T, U, w = 0.1, 0.75, 2 * math.pi / 3.6
    rng = np.random.default_rng(seed)
    h = 0.005
    v = np.zeros(2)
    queue = [np.zeros(2)] * max(int(round(delay / h)), 0)  # the setpoints in the dead time
    phi, dt = None, None
    moved = elapsed = 0.0
    for k in range(steps):
        u = U * np.array([math.cos(w * k * T), math.sin(w * k * T)])
        c = u if tracker is None else tracker.setpoint(u, phi, dt)
        dt = T + (rng.uniform(-jitter, jitter) if jitter else 0.0)
        phi = np.zeros(2)
        for _ in range(int(round(dt / h))):
            queue.append(c)
            v = v + (drag * queue.pop(0) - v) * h / lag
            phi = phi + v * h
        dt = h * int(round(dt / h))
        if k > 150:
            moved += float(np.linalg.norm(phi))
            elapsed += dt
    return moved / elapsed, U


@pytest.mark.parametrize(("lag", "drag", "delay", "jitter"),
                         [(0.3, 1.0, 0.0, 0.0), (0.5, 1.0, 0.0, 0.0), (0.3, 0.7, 0.0, 0.0),
                          (0.4, 1.0, 0.2, 0.0), (0.4, 1.0, 0.2, 0.04), (0.4, 0.7, 0.2, 0.04)])
@pytest.mark.parametrize("steer", [None, steering_time(P2.excitation, 0.1)])
def test_speed_tracking_brings_the_measured_speed_to_the_commanded_one_and_not_above(
        lag: float, drag: float, delay: float, jitter: float, steer: float | None) -> None:
    """ArduCopter SITL's velocity loop is some 0.2 s of dead time and a 0.4 s lag, its periods
    20-40 ms early or late under load; PX4 with three times the drag flies 68 % of its setpoint.
    The steering turns the setpoint and keeps its magnitude: the same bound with it."""
    plain, U = _lagging_vehicle(None, lag, drag, delay=delay, jitter=jitter)
    tracker = SpeedTracker(0.1, U, steering_time=steer)
    tracked, _ = _lagging_vehicle(tracker, lag, drag, delay=delay, jitter=jitter)
    assert (tracker.path_error is not None) == (steer is not None)  # the steering engaged
    assert plain < 0.9 * U  # the lag (and drag) lose speed: what the issue measured on SITL
    assert 0.98 * U <= tracked <= U * 1.005


def test_the_scale_is_the_inverse_of_the_vehicles_speed_gain_measured_over_a_cycle() -> None:
    """A vehicle that flies g times its setpoint: once it moves (at once: g >= 1/2) and half a
    window has been measured, s = 1 / g, whether it flies short (drag) or long; before, s = 1; a
    vehicle that flies long (above U) is cut until its mean measured speed is back under U."""
    T, U, n = 0.1, 0.75, 36
    for g in (0.7, 1.3):
        tr = SpeedTracker(T, U, window=n)
        u = np.array([0.6, 0.3])
        c = tr.setpoint(u, None)
        scales = []
        for _ in range(4 * n):
            c = tr.setpoint(u, g * T * c)
            scales.append(tr.scale)
        assert scales[: n // 2] == [1.0] * (n // 2) and scales[n // 2] != 1.0  # the moving period, then n / 2
        if g < 1:
            assert scales[n // 2] == pytest.approx(1.0 / g)
        else:  # 1.3 |u| > U: cut by the measured speed, below 1 / g, until the mean is back under U
            assert scales[n // 2] == pytest.approx(U / (g * float(np.linalg.norm(u))) / g)
        assert tr.gain == pytest.approx(g) and tr.scale == pytest.approx(1.0 / g)
        assert tr.mean_measured_speed <= U
        np.testing.assert_allclose(c, u / g)
        assert g * float(np.linalg.norm(c)) == pytest.approx(float(np.linalg.norm(u)))  # measured = commanded


def test_a_vehicle_that_has_not_started_moving_is_not_yet_measured() -> None:
    """The start from a hover: periods in which the vehicle moved less than half of its setpoint
    teach no gain (its acceleration is not a lag of the swing); after one window it is measured
    whatever its speed (a vehicle with heavy drag never reaches half the setpoint)."""
    T, U, n = 0.1, 0.75, 20
    u = np.array([U, 0.0])
    for slow, g, start in ((5, 0.8, 5), (n + 5, 0.8, n - 1), (0, 0.3, n - 1)):
        tr = SpeedTracker(T, U, window=n)
        c = tr.setpoint(u, None)
        scales = []
        for k in range(3 * n):
            c = tr.setpoint(u, (0.2 if k < slow else g) * T * c)
            scales.append(tr.scale)
        first = scales.index(next(s for s in scales if s != 1.0))
        assert first == start + n // 2, (slow, g)  # the moving period, then half a window measured
        assert tr.scale == pytest.approx(min(1.0 / g, tr.boost))


def test_a_cycle_measured_above_u_scales_the_next_down_and_the_cuts_do_not_compound() -> None:
    """The drag goes (the vehicle flew 0.7 of its setpoint, now all of it): the boosted setpoint
    carries it above U until the window has seen the change; the cut by U / the measured speed is
    taken from 1 / G, not from the last s, so s never ratchets down to its floor, and once the
    window holds only the new vehicle s = 1 and it flies U."""
    T, U, n = 0.1, 0.75, 10
    tr = SpeedTracker(T, U, window=n)
    u = np.array([U, 0.0])
    c = tr.setpoint(u, None)
    for _ in range(4 * n):
        c = tr.setpoint(u, 0.7 * T * c)
    assert tr.scale == pytest.approx(1.0 / 0.7)
    scales, speeds = [], []
    for _ in range(3 * n):
        speeds.append(float(np.linalg.norm(c)))
        c = tr.setpoint(u, T * c)
        scales.append(tr.scale)
    assert max(speeds) > U and min(scales) > 0.85  # above U for one window only; no ratchet to 1 / boost
    assert tr.scale == pytest.approx(1.0) and float(np.linalg.norm(c)) == pytest.approx(U)


def test_the_measured_speed_uses_the_time_the_period_lasted() -> None:
    """A vehicle that flies its setpoints exactly, sampled 40 ms early or late: no correction."""
    T, U = 0.1, 0.75
    tr = SpeedTracker(T, U, window=12)
    u = np.array([0.5, -0.4])
    rng = np.random.default_rng(3)
    c = tr.setpoint(u, None)
    for _ in range(100):
        dt = T + rng.choice([-0.04, -0.02, 0.0, 0.02, 0.04])
        c = tr.setpoint(u, dt * c, dt)
    assert tr.scale == pytest.approx(1.0, abs=1e-12) and tr.gain == pytest.approx(1.0)


def test_speed_tracking_leaves_a_hold_a_hold_and_a_perfect_vehicle_alone() -> None:
    tr = SpeedTracker(0.1, 0.75)
    u = np.array([0.5, 0.2])
    assert np.array_equal(tr.setpoint(u, None), u)
    for _ in range(150):  # a vehicle that flies exactly what it was sent
        c = tr.setpoint(u, 0.1 * u)
        np.testing.assert_allclose(c, u, atol=1e-12)
    np.testing.assert_array_equal(tr.setpoint(np.zeros(2), 0.1 * u), np.zeros(2))
    assert tr.mean_measured_speed == pytest.approx(float(np.linalg.norm(u)))
    assert np.linalg.norm(SpeedTracker(0.1, 0.75, boost=1.0).setpoint(np.array([0.75, 0.0]), None)) <= 0.75
    for bad in ({"boost": 0.5}, {"window": 0}, {"window": 2.5}, {"window": True}):
        with pytest.raises(ParameterError):
            SpeedTracker(0.1, 0.75, **bad)  # type: ignore[arg-type]


def test_a_one_sided_band_limits_only_its_edge() -> None:
    floor_only = AltitudeBand(2.0, math.inf)
    assert floor_only.clip(np.array([0.0, 0.0, 0.75]), 2.0, 0.75)[2] == 0.0  # no descent at the floor
    np.testing.assert_array_equal(floor_only.clip(np.array([0.0, 0.0, -0.75]), 1e4, 0.75), [0.0, 0.0, -0.75])
    ceiling_only = AltitudeBand(-math.inf, 25.0)
    assert ceiling_only.clip(np.array([0.0, 0.0, -0.75]), 25.0, 0.75)[2] == 0.0  # no climb at the ceiling
    for edges in ((-math.inf, -math.inf), (math.inf, math.inf), (math.inf, 2.0)):  # open only outwards
        with pytest.raises(ParameterError, match="must be finite"):
            AltitudeBand(*edges)


@pytest.mark.parametrize("n", [20, 36])
@pytest.mark.parametrize("g", [2.5, 3.0, 4.0, 5.0])
def test_a_vehicle_flying_more_than_boost_times_its_setpoint_is_still_brought_under_u(g: float, n: int) -> None:
    """The U bound has no floor: a vehicle that flies g > boost times its setpoint (a velocity loop
    overshooting whole cycles, as PX4 SIH's did) flew g / 2 U at the old floor of 1 / boost; now
    s = 1 / g, the start at scale 1 (before the gain is known) is paid back by the budget's fixed
    deadline, by a hover if it must (never a hover for good: the periods sent as zero teach no
    gain), and the flight's mean measured speed stays at most U from then on."""
    T, U = 0.1, 0.75
    tr = SpeedTracker(T, U, window=n)
    u = np.array([U, 0.0])
    c = tr.setpoint(u, None)
    means = []
    for _ in range(400):
        c = tr.setpoint(u, g * T * c)
        means.append(tr.mean_measured_speed)
    assert tr.scale == pytest.approx(1.0 / g) and tr.scale < 1.0 / tr.boost
    assert max(means[200:]) <= U * (1 + 1e-9)  # back under U, and kept there
    assert means[-1] == pytest.approx(U, rel=0.05)  # not parked: it flies U on average


def test_a_gain_measured_on_the_odometrys_noise_does_not_shrink_the_setpoint_to_nothing() -> None:
    """A small command (the vertical part of a 3D flight near its height) whose displacements are
    mostly the odometry's noise reads as a large gain; 1 / G is clipped at 1 / boost, and the U
    bound, scaled by the window's mean command, does not bite at a speed far below U: when the
    command grows the vehicle flies it (an unclipped 1 / G had shrunk to 1e-4 of it)."""
    T, U = 0.1, 0.75
    rng = np.random.default_rng(5)
    tr = SpeedTracker(T, U, window=36)
    v = 0.0  # a first-order lag of 0.7 s
    scales = []
    for k in range(700):
        u = np.array([0.02 if k < 400 else 0.4])
        c = tr.setpoint(u, None if k == 0 else np.array([v * T + rng.normal(0.0, 0.01)]))
        v += (T / 0.7) * (float(c[0]) - v)
        scales.append(tr.scale)
    assert min(scales) >= 1.0 / tr.boost
    assert tr.mean_measured_speed > 0.1  # a collapsed scale left it near 0.02 m/s
    assert v > 0.9 * 0.4


def test_the_steering_time_is_half_the_excitations_turn_rate() -> None:
    """2 / omega: the planar signal turns 2 pi / 36 a period, the spatial one's horizontal part
    3 x 2 pi / 96; a one-axis signal has no horizontal part to steer; the period is checked."""
    assert steering_time(P2.excitation, 0.1) == pytest.approx(2.0 / (2 * math.pi / 3.6))
    assert steering_time(P3.excitation, 0.1) == pytest.approx(2.0 / (3 * 2 * math.pi / 9.6))
    assert steering_time(P2.excitation, 0.2) == pytest.approx(2 * steering_time(P2.excitation, 0.1))
    one_axis = rd.excitation.general(lambda r: -r, lambda r: r, [1.0])
    assert steering_time(one_axis, 0.1) is None
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ParameterError):
            steering_time(P2.excitation, bad)


def _offset_vehicle(tracker: SpeedTracker | None, offset: np.ndarray, steps: int = 600) -> np.ndarray:
    """A vehicle that flies its setpoint plus a constant velocity ``offset`` (PX4 SIH's EKF2
    velocity off its position, a crosswind the velocity loop leaves), commanded U east; the
    measured path's end point [m]."""
    T, U = 0.1, 0.75
    u = np.array([0.0, U])
    p, phi = np.zeros(2), None
    for _ in range(steps):
        c = u if tracker is None else tracker.setpoint(u, phi, T)
        phi = (c + offset) * T
        p = p + phi
    return p


def test_the_steering_holds_the_commanded_path_against_a_vector_offset_that_a_speed_scale_cannot() -> None:
    """A crosswise offset of 0.2 m/s over a minute: without steering the vehicle crabs 12 m off
    the commanded line (the speed scale only corrects the magnitude); with it, it stays within
    U tau of the line, at a mean measured speed of U. (Not for good: the steering keeps the
    setpoint's magnitude, so the along-track part of e, which the turn itself makes, grows to
    the cap, and from then on a cross-track offset drifts slowly: docs/flight.md.)"""
    T, U = 0.1, 0.75
    tau = steering_time(P2.excitation, T)
    offset = np.array([0.2, 0.0])
    plain = _offset_vehicle(SpeedTracker(T, U), offset)
    tr = SpeedTracker(T, U, steering_time=tau)
    steered = _offset_vehicle(tr, offset)
    assert plain[0] > 10.0
    assert abs(steered[0]) < U * tau
    assert tr.mean_measured_speed == pytest.approx(U, rel=0.01) and tr.mean_measured_speed <= U * (1 + 1e-9)


def test_the_steering_leaves_a_perfect_vehicle_alone_resets_at_a_hold_and_skips_one_axis() -> None:
    T, U = 0.1, 0.75
    tr = SpeedTracker(T, U, steering_time=1.0)
    u = np.array([0.5, 0.2])
    c = tr.setpoint(u, None)
    for _ in range(150):
        c = tr.setpoint(u, T * c, T)
        np.testing.assert_allclose(c, u, atol=1e-12)
    assert tr.path_error is not None and float(np.linalg.norm(tr.path_error)) < 1e-12
    np.testing.assert_array_equal(tr.setpoint(np.zeros(2), T * c, T), np.zeros(2))
    assert tr.path_error is None
    tr.setpoint(u, np.zeros(2), T)  # the first period after the hold: no setpoint of it to compare
    assert tr.path_error is None
    vertical = SpeedTracker(T, U, steering_time=1.0)
    z = vertical.setpoint(np.array([0.3]), None)
    for _ in range(50):
        z = vertical.setpoint(np.array([0.3]), 0.5 * T * z, T)
    assert vertical.path_error is None and z[0] > 0.0
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParameterError):
            SpeedTracker(T, U, steering_time=bad)
