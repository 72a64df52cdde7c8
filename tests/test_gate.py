"""The navigator's physics gate (rangedock.gate): bad readings never reach an estimator or dock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import proven_params, vectors

import rangedock as rd
from rangedock import DockingNavigator, DockingParams, NavigatorStatus, ParameterError
from rangedock.estimators import available
from rangedock.gate import REJECTION_KINDS, RangeGate, flight_safety_problem, minimum_terminal_distance
from rangedock.navigator import DEFAULT_GATE

SECTION6 = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0,
                         terminal_distance=1.5)


def _approach(nav: DockingNavigator, q: np.ndarray, steps: int, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Fly the single integrator around ``nav`` for ``steps`` periods (started already)."""
    rng = np.random.default_rng(seed)
    u = nav.command
    for _ in range(steps):
        phi = SECTION6.period * u
        q = q + phi
        u = nav.step(float(np.linalg.norm(q)) + noise * rng.standard_normal(), phi)
    return q


@pytest.mark.parametrize("estimator", available())
@pytest.mark.parametrize("bad,kind", [(0.0, "floor"), (-0.37, "floor"), (250.0, "gate")])
def test_a_bad_reading_5_m_out_never_docks_never_moves_the_estimate_and_is_counted(estimator: str, bad: float,
                                                                                    kind: str) -> None:
    nav = DockingNavigator(SECTION6, estimator=estimator)
    q = np.array([-4.0, -3.0])  # 5 m from the landmark
    nav.start(5.0)
    q = _approach(nav, q, 30, noise=0.02)
    assert 3.0 < np.linalg.norm(q) < 7.0 and nav.status is NavigatorStatus.RUNNING
    before = nav.estimate
    phi = SECTION6.period * nav.command
    nav.step(bad, phi)
    assert not nav.last.accepted and nav.status is not NavigatorStatus.DOCKED
    # the estimate only moved by the displacement (dead reckoning): less than the sensor's noise
    assert np.linalg.norm(nav.estimate - (before + phi)) < DEFAULT_GATE.range_noise
    counts = nav.rejection_counts
    assert counts[kind] == 1 and sum(counts.values()) == nav.rejections == 1
    # and the next true readings are used again, the vehicle goes on
    q = _approach(nav, q + phi, 5, noise=0.02)
    assert nav.rejections == 1 and nav.last.accepted


def test_every_rejection_kind_is_counted_by_its_own_reason() -> None:
    nav = DockingNavigator(SECTION6)
    nav.start(20.0)
    step = [0.05, 0.0]
    for d in (math.nan, -1.0, 0.0, 2e4, 250.0):
        nav.step(d, step)
    nav.step(20.0, [math.inf, 0.0])
    nav.step(rd.navigator.RejectedRange("impossible geometry"), step)
    c = nav.rejection_counts
    assert set(c) == set(REJECTION_KINDS)
    assert (c["not finite"], c["floor"], c["too far"], c["gate"], c["displacement"], c["caller"]) == (1, 2, 1, 1, 1, 1)
    assert nav.rejections == sum(c.values()) == 7


@given(st.data())
def test_with_ideal_sensors_the_gate_never_fires_and_changes_nothing(data) -> None:
    """The triangle inequality holds exactly for true ranges: gated and ungated navigators fly
    the same commands and estimates to the bit (so the paper's results stand with the gate)."""
    m = data.draw(st.sampled_from([2, 3]))
    params = data.draw(proven_params(m))
    q0 = data.draw(vectors(m, 50.0))
    if np.linalg.norm(q0) < 1e-3:
        q0 = q0 + 1.0
    navs = [DockingNavigator(params, gate=None), DockingNavigator(params)]
    qs = [np.array(q0, dtype=float), np.array(q0, dtype=float)]
    us = [nav.start(float(np.linalg.norm(q))) for nav, q in zip(navs, qs, strict=True)]
    for _ in range(200):
        for i in (0, 1):
            phi = params.period * us[i]
            qs[i] = qs[i] + phi
            us[i] = navs[i].step(float(np.linalg.norm(qs[i])), phi)
        np.testing.assert_array_equal(us[0], us[1])
        np.testing.assert_array_equal(navs[0].estimate, navs[1].estimate)
        if navs[0].docked:
            break
    assert navs[1].rejections == 0 and navs[1].status is navs[0].status


def test_a_bad_first_reading_is_outvoted_by_two_that_agree_and_never_reaches_the_estimator() -> None:
    for estimator in ("paper", "recommended"):
        nav = DockingNavigator(SECTION6, estimator=estimator)
        q = np.array([12.0, 16.0])  # 20 m
        nav.start(250.0)  # a gross outlier first
        q = _approach(nav, q, 2)
        assert nav.anchor_replacements == 1 and nav.rejection_counts["gate"] == 1
        q = _approach(nav, q, 2000)
        assert nav.docked and np.linalg.norm(q) < 1.6
        assert np.all(np.isfinite(nav.estimate))


def test_a_persistent_jump_replaces_the_anchor_after_confirm_readings_in_a_row() -> None:
    nav = DockingNavigator(SECTION6, gate=RangeGate(range_noise=0.05, confirm=3))
    q = np.array([12.0, 16.0])
    nav.start(20.0)
    u = nav.command
    for k in range(60):
        phi = SECTION6.period * u
        q = q + phi
        d = float(np.linalg.norm(q)) + (2.0 if k >= 30 else 0.0)  # the beacon goes behind a wall: +2 m from k = 30
        u = nav.step(d, phi)
        if k in (30, 31):
            assert not nav.last.accepted and nav.rejection_counts["gate"] == k - 29
        if k == 32:
            assert nav.last.accepted and nav.anchor_replacements == 1
    assert nav.rejections == 2


def test_docking_needs_a_reading_that_agrees_with_the_one_before() -> None:
    nav = DockingNavigator(SECTION6)
    q = np.array([12.0, 16.0])
    nav.start(20.0)
    q = _approach(nav, q, 10)
    nav.step(0.3, SECTION6.period * nav.command)  # a short outlier inside d_eps: not a docking
    assert nav.status is NavigatorStatus.RUNNING and nav.rejection_counts["gate"] == 1


def test_the_gate_comes_from_the_sensor_models() -> None:
    realistic = rd.load_scenario("fig2d_realistic")
    g = RangeGate.from_sensors(realistic.range_sensor, realistic.odometry_sensor)
    assert g.range_noise == pytest.approx(0.1) and g.range_quantum == pytest.approx(0.01)
    assert g.odometry_noise == pytest.approx(0.01) and g.odometry_scale == DEFAULT_GATE.odometry_scale
    section6 = rd.load_scenario("section6_experiment")
    assert RangeGate.from_sensors(section6.range_sensor).range_noise == pytest.approx(0.05)
    assert RangeGate.from_sensors(rd.load_scenario("fig2d").range_sensor) == DEFAULT_GATE  # ideal: a real UWB
    assert RangeGate.from_sensors(section6.range_sensor, range_noise=0.3).range_noise == 0.3
    # the band: the triangle inequality plus the noise of two readings
    assert g.band(1.0, 10, 0.1, 2) == pytest.approx(1.1 + 0.05 + 0.01 + 5 * math.sqrt(2 * 0.01 + 20 * 1e-4), rel=1e-6)


@pytest.mark.parametrize("bad", [{"range_noise": -1.0}, {"sigmas": 0.0}, {"confirm": 1}, {"floor": math.nan},
                                 {"floor": -1.0}])
def test_a_bad_gate_setting_is_one_clear_error(bad: dict) -> None:
    with pytest.raises(ParameterError):
        RangeGate(**bad)
    with pytest.raises(ParameterError, match="RangeGate or None"):
        DockingNavigator(SECTION6, gate="on")  # type: ignore[arg-type]


def test_the_safety_minimum_of_the_terminal_distance() -> None:
    need = minimum_terminal_distance(0.1, 0.75, 0.1)
    assert need == pytest.approx(0.5 + 0.075 + 0.75 ** 2 / 5.0 + 0.3)
    assert flight_safety_problem(SECTION6, 0.1) is None
    fig2d = rd.load_scenario("fig2d").params
    assert "terminal distance 0 m is not above the safety minimum" in flight_safety_problem(fig2d, 0.1)
    text = flight_safety_problem(SECTION6, 0.1, unproven="outside the region")
    assert "(9)-(10)" in text and "--allow-unproven" in text
    assert flight_safety_problem(SECTION6, 0.1, unproven="outside the region", allow_unproven=True) is None


@pytest.mark.parametrize("planar", [2.0, 1.0, 0.3])
def test_planar_distances_carry_the_ranges_noise_times_r_over_d_and_the_gate_knows_it(planar: float) -> None:
    """d = sqrt(r^2 - h^2) amplifies the range noise by r / d near the landmark with a height
    offset: a vehicle holding still 5 m above and ``planar`` m beside it, 3000 noisy ranges, none
    refused by the gate (a fixed band refused 5.6 % at 2 m: found by a review)."""
    from rangedock.onboard import PlanarDockingLoop

    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0)
    nav = DockingNavigator(params, gate=RangeGate(range_noise=0.05))  # (d_eps = 0: it never docks here)
    loop = PlanarDockingLoop(nav)
    rng = np.random.default_rng(0)
    r = math.hypot(planar, 5.0)
    loop.start(r + 0.05 * rng.standard_normal(), 5.0)
    for _ in range(3000):
        loop.step(r + 0.05 * rng.standard_normal(), [0.0, 0.0, 0.0], 5.0)
    assert nav.rejection_counts["gate"] == 0 and nav.anchor_replacements == 0
    # and a gross outlier is still refused there
    loop.step(r + 30.0, [0.0, 0.0, 0.0], 5.0)
    assert nav.rejection_counts["gate"] == 1
