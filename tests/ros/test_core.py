"""The ROS 2 node's logic without ROS (rangedock.ros.core): parameters, message checks, the tick."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from rangedock.errors import ParameterError, ScenarioError
from rangedock.io.logs import RangeLog
from rangedock.navigator import DockingNavigator, NavigatorStatus
from rangedock.onboard import planar_reading
from rangedock.replay import replay
from rangedock.ros.core import (
    GAIN_PARAMETERS,
    INPUT_LABELS,
    PARAMETERS,
    REASONS,
    DockingCore,
    NodeConfig,
    diagnostic_level,
)
from rangedock.sim.scenario import load_scenario

GAINS = {"period": 0.1, "max_speed": 0.75, "estimator_gain": 10.0, "control_gain": 5.0, "excitation_gain": 4.0}


def core(**parameters: object) -> DockingCore:
    return DockingCore(NodeConfig.from_parameters({**GAINS, **parameters}))


# -- parameters -----------------------------------------------------------------------------
def test_a_scenario_gives_the_gains_and_single_gains_override_it() -> None:
    config = NodeConfig.from_parameters({"scenario": "section6_experiment", "relative_height": -1.5})
    scenario = load_scenario("section6_experiment")
    assert config.params == scenario.params
    assert config.planar and config.relative_height == -1.5
    assert config.range_timeout == scenario.range_timeout
    over = NodeConfig.from_parameters({"scenario": "section6_experiment", "control_gain": 6.0, "period": 0.05})
    assert over.params == dataclasses.replace(scenario.params, control_gain=6.0, period=0.05)


def test_gains_one_by_one_make_a_2d_or_3d_navigator() -> None:
    assert NodeConfig.from_parameters(GAINS).dimension == 2
    three = NodeConfig.from_parameters({**GAINS, "dims": 3})
    assert three.dimension == 3 and three.params.excitation.period == 96
    assert NodeConfig.from_parameters({**GAINS, "excitation_steps": 20}).params.excitation.period == 20


@pytest.mark.parametrize(
    ("parameters", "match"),
    [
        ({"period": 0.1}, r"parameters max_speed, estimator_gain, control_gain, excitation_gain are missing"),
        ({**GAINS, "nonsense": 1}, r"unknown parameter nonsense; the node's parameters are scenario, period"),
        ({**GAINS, "period": "fast"}, r"parameter period must be a real number, got 'fast'"),
        ({**GAINS, "max_range_age": -1.0}, r"parameter max_range_age \[s\] must be > 0"),
        ({**GAINS, "max_range_age": 0}, r"parameter max_range_age \[s\] must be > 0"),
        ({**GAINS, "range_timeout": -2.0}, r"parameter range_timeout \[s\] \(or inf: never\) must be > 0"),
        ({**GAINS, "max_rejections": -3}, r"parameter max_rejections must be an integer >= 1"),
        ({**GAINS, "max_rejections": 2.5}, r"parameter max_rejections must be an integer >= 1"),
        ({**GAINS, "estimator": "nope"}, r"parameter estimator: .*nope"),
        ({**GAINS, "estimator_gain": 1e4}, r"\(9\)"),
        ({**GAINS, "control_gain": 20.0}, r"\(10\)"),
        ({**GAINS, "dims": 4}, r"parameter dims must be 2 or 3"),
        ({**GAINS, "dims": 3, "planar": True}, r"planar mode needs a 2D navigator"),
        ({**GAINS, "planar": "yes"}, r"parameter planar must be true or false"),
        ({**GAINS, "planar": True, "relative_height": math.inf}, r"parameter relative_height \[m\] must be finite"),
        ({**GAINS, "height_tolerance": -0.1}, r"parameter height_tolerance \[m\] must be >= 0"),
        ({**GAINS, "odom_frame": ""}, r"parameter odom_frame must name the odometry frame"),
        ({**GAINS, "range_frame": 3}, r"parameter range_frame must be a string"),
        ({"scenario": "fig2d", "dims": 3}, r"parameter dims = 3 but scenario fig2d is 2D"),
        ({**GAINS, "floor": 2.0}, r"parameter floor is for a 3D navigator \(dims:=3\)"),
        ({**GAINS, "dims": 3, "floor": 5.0, "ceiling": 2.0}, r"floor must be below its ceiling"),
        ({**GAINS, "dims": 3, "ceiling": "high"}, r"parameter ceiling \[m\] must be a real number"),
        ({"scenario": "fig2d", "excitation_steps": 12}, r"excitation_steps is for gains given one by one"),
        ({"scenario": "journal_3d_ideal", "planar": True}, r"planar mode needs a 2D navigator"),
    ],
)
def test_bad_parameters_are_refused_naming_the_rule(parameters: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        NodeConfig.from_parameters(parameters)


def test_an_unknown_scenario_is_refused() -> None:
    with pytest.raises(ScenarioError, match="no scenario 'nowhere.toml'"):
        NodeConfig.from_parameters({"scenario": "nowhere.toml"})


def test_every_parameter_has_a_default_and_a_description() -> None:
    assert set(GAIN_PARAMETERS) <= set(PARAMETERS)
    for name, (default, description) in PARAMETERS.items():
        assert isinstance(default, (str, float, int, bool)), name
        assert len(description) > 10, name
    defaults = {n: d for n, (d, _) in PARAMETERS.items() if n not in GAIN_PARAMETERS[:5]}
    assert NodeConfig.from_parameters({**defaults, **GAINS}).max_range_age == 0.5


# -- messages -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("value", "stamp", "kwargs", "reason"),
    [
        (math.nan, 10.0, {}, "range non-finite"),
        (math.inf, 10.0, {}, "range non-finite"),
        (-0.5, 10.0, {}, "range negative"),
        (12.0, 10.0, {"min_range": 0.1, "max_range": 10.0}, "range outside min/max"),
        (0.05, 10.0, {"min_range": 0.1, "max_range": 10.0}, "range outside min/max"),
        (5.0, 9.0, {}, "range stale"),
        (5.0, 11.0, {}, "range from the future"),
        (5.0, 10.0, {"frame_id": "other"}, "range wrong frame"),
    ],
)
def test_a_bad_range_is_counted_by_reason_and_not_kept(value: float, stamp: float, kwargs: dict, reason: str) -> None:
    c = core(range_frame="uwb")
    kwargs = {"frame_id": "uwb", **kwargs}
    assert c.on_range(value, stamp, 10.0, **kwargs) is False
    assert c.refused[reason] == 1 and c.refused_total == 1 and c.last_reason == reason
    c.on_odometry((0.0, 0.0, 0.0), 10.0, frame_id="odom")
    tick = c.tick(10.0)
    assert tick.fed and math.isnan(tick.distance)  # nothing usable reached the navigator


def test_good_ranges_are_kept_limits_of_zero_mean_none() -> None:
    c = core()
    assert c.on_range(12.0, 9.6, 10.0, frame_id="anything", min_range=0.0, max_range=0.0)
    assert c.on_range(12.0, 10.4, 10.0, min_range=0.1, max_range=math.inf)
    assert c.refused_total == 0


def test_bad_odometry_and_heights_are_counted() -> None:
    c = core(planar=True)
    assert not c.on_odometry((0.0, math.nan, 0.0), 1.0, frame_id="odom")
    assert not c.on_odometry((0.0, 0.0, 0.0), 1.0, frame_id="map")
    assert c.on_odometry((0.0, 0.0, 0.0), 2.0, frame_id="odom")
    assert not c.on_odometry((0.0, 0.0, 0.0), 1.5, frame_id="odom")
    assert not c.on_relative_height(math.nan)
    assert [c.refused[r] for r in ("odometry non-finite", "odometry wrong frame", "odometry out of order",
                                   "height non-finite")] == [1, 1, 1, 1]


# -- the tick -------------------------------------------------------------------------------
def test_no_odometry_no_feeding_and_a_zero_command() -> None:
    c = core()
    c.on_range(5.0, 1.0, 1.0)
    tick = c.tick(1.0)
    assert not tick.fed and np.all(tick.command == 0.0) and np.isnan(tick.landmark).all()
    assert c.ticks == 0 and c.navigator.status is NavigatorStatus.WAITING


def test_a_range_that_went_stale_before_the_tick_is_not_used() -> None:
    c = core(max_range_age=0.2)
    c.on_odometry((0.0, 0.0, 0.0), 1.0, frame_id="odom")
    assert c.on_range(5.0, 1.0, 1.05)
    tick = c.tick(1.3)
    assert math.isnan(tick.distance) and c.refused["range stale"] == 1 and c.ranges_used == 0


def test_each_range_is_used_once() -> None:
    c = core()
    c.on_odometry((0.0, 0.0, 0.0), 1.0, frame_id="odom")
    c.on_range(5.0, 1.0, 1.0)
    assert c.tick(1.0).distance == 5.0
    assert math.isnan(c.tick(1.1).distance)
    assert c.ranges_used == 1 and c.ticks == 2


def test_no_range_for_the_range_timeout_is_fault() -> None:
    c = core(range_timeout=1.0)
    c.on_odometry((0.0, 0.0, 0.0), 0.0, frame_id="odom")
    c.on_range(5.0, 0.0, 0.0)
    c.tick(0.0)
    assert c.navigator.status is NavigatorStatus.RUNNING
    for k in range(1, 10):
        c.on_odometry((0.01 * k, 0.0, 0.0), 0.1 * k, frame_id="odom")
        c.tick(0.1 * k)
    assert c.navigator.status is NavigatorStatus.RUNNING  # 9 periods without a range
    c.tick(1.0)
    assert c.navigator.status is NavigatorStatus.FAULT
    assert "range timeout" in c.navigator.fault_reason
    assert dict(c.status_values())["status"] == "FAULT"
    assert diagnostic_level(c.navigator.status) == 2


def test_the_displacement_is_taken_at_the_range_stamp() -> None:
    c = core(max_range_age=1.0)
    for k in range(11):  # 1 m/s along x, odometry every 0.1 s
        c.on_odometry((0.1 * k, 0.0, 0.0), 0.1 * k, frame_id="odom")
    c.on_range(5.0, 0.25, 1.0)  # measured at x = 0.25, between two odometry messages
    first = c.tick(1.0)
    assert first.displacement.tolist() == [0.0, 0.0]
    c.on_range(5.0, 0.95, 1.0)
    second = c.tick(1.05)
    np.testing.assert_allclose(second.displacement, [0.7, 0.0], rtol=0, atol=1e-12)
    # the landmark estimate is expressed from where the vehicle was at the range
    np.testing.assert_allclose(second.landmark[:2], np.array([0.95, 0.0]) - c.navigator.estimate, atol=1e-12)
    third = c.tick(1.1)  # no range: up to the newest odometry (x = 1.0)
    np.testing.assert_allclose(third.displacement, [0.05, 0.0], rtol=0, atol=1e-12)


def _fly(c: DockingCore, n: int, seed: int) -> tuple[list, list]:
    """Feed ``c`` a vehicle flying the commands at 2x the tick rate, ranges to (3, 4) with
    noise and dropouts; returns the ticks and what a plain navigator was given."""
    rng = np.random.default_rng(seed)
    landmark = np.array([3.0, 4.0, 0.0])
    p = np.array([-10.0, 6.0, 0.0])
    T = c.config.params.period
    ticks, fed = [], []
    command = np.zeros(3)
    for k in range(n):
        t = k * T
        for half in (0.5, 1.0):
            p = p + 0.5 * T * command
            c.on_odometry(p + rng.normal(0, 1e-3, 3) * [1, 1, 0], t + half * T - T, frame_id="odom")
        if rng.random() > 0.2:
            c.on_range(float(np.linalg.norm(p - landmark)) + rng.normal(0, 0.02), t - 0.01, t)
        if rng.random() < 0.05:
            c.on_range(-1.0, t, t)
        tick = c.tick(t)
        ticks.append(tick)
        command = tick.command
        fed.append((tick.distance, tick.displacement))
    return ticks, fed


def test_the_tick_feeds_the_navigator_what_input_says() -> None:
    """A plain DockingNavigator given each tick's (distance, displacement) from the input rows
    makes the same estimates: the input topic is the whole story."""
    c = core()
    ticks, fed = _fly(c, 300, seed=3)
    nav = DockingNavigator(c.config.params)
    for k, (d, phi) in enumerate(fed):
        distance = None if math.isnan(d) else d
        nav.start(distance) if k == 0 else nav.step(distance, phi)
    np.testing.assert_array_equal(nav.estimate, c.navigator.estimate)
    assert c.refused["range negative"] > 0


def test_replay_of_the_input_rows_reproduces_the_landmark_estimates() -> None:
    """What the bag replay does with ~/input, without the bag: to 1e-9 m."""
    c = core()
    ticks, _ = _fly(c, 300, seed=4)
    rows = np.array([t.input_row() for t in ticks])
    log = RangeLog(t=rows[:, 0], range=rows[:, 1], odometry=rows[:, 2:], odometry_kind="displacement")
    result = replay(log, params=dataclasses.replace(c.config.params, terminal_distance=0.0))
    landmarks = np.array([t.landmark[:2] for t in ticks])
    np.testing.assert_allclose(result.landmark_estimate, landmarks - landmarks[0], rtol=0, atol=1e-9)
    assert np.linalg.norm(landmarks[-1] - [3.0, 4.0]) < 0.5  # and it converged


def test_once_docked_nothing_is_fed() -> None:
    c = core(terminal_distance=1.0)
    c.on_odometry((0.0, 0.0, 0.0), 0.0, frame_id="odom")
    c.on_range(0.9, 0.0, 0.0)
    c.tick(0.0)
    assert not c.navigator.docked  # one reading is no evidence (the physics gate)
    c.on_range(0.8, 0.1, 0.1)
    assert c.tick(0.1).fed and c.navigator.docked
    c.on_range(0.4, 0.2, 0.2)
    tick = c.tick(0.2)
    assert not tick.fed and np.all(tick.command == 0.0) and c.ticks == 2
    assert diagnostic_level(c.navigator.status) == 0


def test_planar_mode_feeds_the_planar_distance() -> None:
    c = core(planar=True, relative_height=-1.5)
    c.on_odometry((0.0, 0.0, 1.5), 0.0, frame_id="odom")
    c.on_range(5.0, 0.0, 0.0)
    tick = c.tick(0.0)
    assert tick.distance == pytest.approx(math.sqrt(25.0 - 2.25), rel=1e-12)
    assert tick.distance == planar_reading(5.0, -1.5, c.config.height_tolerance)
    assert tick.landmark[2] == 3.0 and tick.command[2] == 0.0
    c.on_range(0.5, 0.1, 0.1)  # shorter than |q_z| by 1 m: impossible geometry
    tick = c.tick(0.1)
    assert math.isnan(tick.distance)
    assert c.navigator.rejections == 1 and c.last_reason.startswith("impossible geometry")
    assert len(tick.input_row()) == len(INPUT_LABELS[2].split(","))


def test_planar_mode_takes_the_height_from_its_topic_when_no_parameter() -> None:
    c = core(planar=True)
    c.on_odometry((0.0, 0.0, 1.0), 0.0, frame_id="odom")
    c.on_range(5.0, 0.0, 0.0)
    first = c.tick(0.0)
    assert math.isnan(first.distance) and c.navigator.rejections == 1  # no height yet
    assert c.on_relative_height(3.0)
    c.on_range(5.0, 0.1, 0.1)
    assert c.tick(0.1).distance == pytest.approx(4.0)
    fixed = core(planar=True, relative_height=0.0)
    fixed.on_relative_height(3.0)  # the parameter wins
    fixed.on_odometry((0.0, 0.0, 0.0), 0.0, frame_id="odom")
    fixed.on_range(5.0, 0.0, 0.0)
    assert fixed.tick(0.0).distance == 5.0


def test_3d_mode_rows_and_labels() -> None:
    c = core(dims=3)
    c.on_odometry((1.0, 2.0, 3.0), 0.0, frame_id="odom")
    c.on_range(5.0, 0.0, 0.0)
    tick = c.tick(0.0)
    assert len(tick.input_row()) == len(INPUT_LABELS[3].split(",")) == 5
    np.testing.assert_array_equal(tick.landmark, [1.0, 2.0, 3.0])  # q_hat_0 = 0


def test_the_status_lists_every_reason_and_the_last_one() -> None:
    c = core()
    c.on_range(math.nan, 0.0, 0.0)
    values = c.status_values()
    keys = [k for k, _ in values]
    assert keys[:6] == ["status", "fault_reason", "ticks", "ranges_used", "navigator_rejections", "refused_messages"]
    assert [k for k in keys if k.startswith("refused: ")] == [f"refused: {r}" for r in REASONS]
    d = dict(values)
    assert d["refused: range non-finite"] == "1" and d["refused_messages"] == "1"
    assert d["last_reason"] == "range non-finite" and d["status"] == "WAITING"
    assert diagnostic_level(NavigatorStatus.WAITING) == 1
    assert all(isinstance(v, str) for _, v in values)


def test_the_ros_page_documents_every_parameter() -> None:
    page = (Path(__file__).resolve().parents[2] / "docs" / "ros.md").read_text("utf-8")
    table = page.split("## Parameters", 1)[1].split("\n## ", 1)[0]
    for name in PARAMETERS:
        assert f"`{name}`" in table, name


def test_3d_mode_keeps_the_command_inside_the_altitude_band() -> None:
    assert NodeConfig.from_parameters({"scenario": "journal_3d_flight"}).band is not None
    band = NodeConfig.from_parameters({"scenario": "journal_3d_flight"}).band
    assert (band.floor, band.ceiling) == load_scenario("journal_3d_flight").altitude_band
    assert NodeConfig.from_parameters({**GAINS, "dims": 3}).band is None  # no scenario, no edges: no band
    one_sided = NodeConfig.from_parameters({**GAINS, "dims": 3, "floor": 2.0}).band
    assert one_sided is not None and one_sided.floor == 2.0 and one_sided.ceiling == math.inf
    for z, edge in ((2.0, "floor"), (25.0, "ceiling")):  # parked on an edge: never a command across it
        c = core(dims=3, floor=2.0, ceiling=25.0)
        free = core(dims=3)
        crossed = []
        for k in range(300):
            for node in (c, free):
                node.on_odometry((10.0, -5.0, z), 0.1 * k, frame_id="odom")
                node.on_range(20.0 + math.sin(0.05 * k), 0.1 * k, 0.1 * k)
            command, unbounded = c.tick(0.1 * k).command, free.tick(0.1 * k).command
            assert np.linalg.norm(command) <= 0.75 + 1e-12
            crossed.append(unbounded[2] < 0 if edge == "floor" else unbounded[2] > 0)
            assert (command[2] >= 0.0) if edge == "floor" else (command[2] <= 0.0)
        assert any(crossed)  # the free navigator would have crossed it: the band did the work
