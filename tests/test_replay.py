"""Open-loop replay: equality with the closed-loop run, rejection and accumulation, noise, real data."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from shared_data import rcv_log_path

from rangedock import DockingParams, PaperEstimator, excitation, load_scenario, simulate
from rangedock.errors import LogError, ParameterError
from rangedock.io.logs import RangeLog, log_from_trajectory
from rangedock.replay import (
    DIVERGENCE_THRESHOLD_M,
    prepare_replay,
    replay,
    replay_params,
)

LIAS = Path(__file__).resolve().parent / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"


@pytest.fixture(scope="module")
def fig2d_log() -> RangeLog:
    return log_from_trajectory(simulate(load_scenario("fig2d")))


def _circle_log(n: int = 400, *, landmark=(3.0, -1.0), dt: float = 0.2, truth: bool = True) -> RangeLog:
    """A vehicle circling near a static landmark, exact ranges, uneven sample times."""
    rng = np.random.default_rng(0)
    t = np.cumsum(dt * rng.uniform(0.5, 1.5, n))
    theta = 0.3 * t
    p = np.column_stack([2.0 * np.cos(theta) + 0.02 * t, 2.0 * np.sin(theta)])
    lm = np.tile(np.asarray(landmark, dtype=float), (n, 1))
    r = np.linalg.norm(p - lm, axis=1)
    return RangeLog(
        t=t, range=r, odometry=p, odometry_kind="position",
        true_position=p if truth else None, landmark_position=lm if truth else None,
    )


def test_replay_params_follow_the_log() -> None:
    log = _circle_log()
    inputs = prepare_replay(log)
    params = replay_params(inputs)
    dt = np.diff(log.t)
    speed = np.linalg.norm(np.diff(log.odometry, axis=0), axis=1) / dt
    assert params.period == pytest.approx(float(np.median(dt)))
    assert params.max_speed == pytest.approx(float(speed.max()))
    assert params.estimator_gain == 10.0
    assert params.conditions().holds_9 and params.terminal_distance == 0.0
    # A coarse log with long steps: the gain is cut so that Gamma (T U)^2 = 1 < 2.
    coarse = RangeLog(log.t * 10, log.range, log.odometry * 10, "position")
    p2 = replay_params(prepare_replay(coarse))
    assert p2.estimator_gain == pytest.approx(1.0 / p2.step_length**2)
    assert p2.conditions().condition_9 == pytest.approx(1.0)


def test_exact_ranges_find_the_landmark() -> None:
    result = replay(_circle_log())
    s = result.summary()
    assert s.final_error_m < 0.01 and not s.diverged
    # q_hat_0 = 0: the landmark is first believed to be where the vehicle is
    assert result.error[0] == pytest.approx(np.linalg.norm(result.position[0] - [3.0, -1.0]))


def test_rejected_range_accumulates_the_displacement() -> None:
    # Through the navigator a rejected (negative) range keeps its displacement; the next good
    # range is paired with the sum. That is the same as never having logged the bad row.
    log = _circle_log()
    bad = log.range.copy()
    bad[[50, 51, 200]] = [-3.0, np.nan, 250.0 * -1]
    broken = RangeLog(log.t, bad, log.odometry, "position", true_position=log.true_position,
                      landmark_position=log.landmark_position)
    keep = np.ones(log.n_rows, dtype=bool)
    keep[[50, 51, 200]] = False
    removed = RangeLog(log.t[keep], log.range[keep], log.odometry[keep], "position")
    params = replay_params(prepare_replay(log))
    a = replay(broken, params=params)
    b = replay(removed, params=params)
    assert a.rejections == 3 and list(np.flatnonzero(~a.accepted)) == [50, 51, 200]
    np.testing.assert_allclose(a.estimate[keep], b.estimate, atol=1e-12)


def test_equals_the_closed_loop_run(fig2d_log: RangeLog) -> None:
    scenario = load_scenario("fig2d")
    traj = simulate(scenario)
    result = replay(fig2d_log, params=scenario.params)
    np.testing.assert_allclose(result.estimate, traj.estimate, atol=1e-9)
    np.testing.assert_allclose(result.error, np.linalg.norm(traj.error, axis=1), atol=1e-6)


def test_odometry_noise_is_seeded_and_has_the_requested_size(fig2d_log: RangeLog) -> None:
    clean = prepare_replay(fig2d_log)
    noisy = prepare_replay(fig2d_log, odometry_noise=0.01, seed=3)
    again = prepare_replay(fig2d_log, odometry_noise=0.01, seed=3)
    other = prepare_replay(fig2d_log, odometry_noise=0.01, seed=4)
    np.testing.assert_array_equal(noisy.displacement, again.displacement)
    assert not np.array_equal(noisy.displacement, other.displacement)
    added = (noisy.displacement - clean.displacement)[1:]
    assert np.std(added) == pytest.approx(0.01, rel=0.05)
    assert np.all(noisy.displacement[0] == 0.0)
    # Noise makes the estimate worse than the ideal replay, but it does not diverge.
    e_clean = replay(fig2d_log).summary().final_error_m
    e_noisy = replay(fig2d_log, odometry_noise=0.01, seed=3).summary()
    assert e_noisy.final_error_m > e_clean and not e_noisy.diverged
    with pytest.raises(ParameterError, match="odometry_noise must be a finite sigma >= 0"):
        prepare_replay(fig2d_log, odometry_noise=-1.0)


def test_summary_definitions() -> None:
    result = replay(_circle_log())
    s = result.summary()
    second = result.t >= 0.5 * (result.t[0] + result.t[-1])
    assert s.median_error_second_half_m == pytest.approx(float(np.median(result.error[second])))
    assert s.final_error_m == pytest.approx(float(result.error[-1]))
    assert s.n_ranges == 400 and s.divergence_threshold_m == DIVERGENCE_THRESHOLD_M
    d = result.to_dict()
    for key in ("median_error_second_half_m", "final_error_m", "rejections", "diverged"):
        assert key in d


def test_without_ground_truth_errors_are_nan() -> None:
    result = replay(_circle_log(truth=False))
    s = result.summary()
    assert math.isnan(s.final_error_m) and not s.diverged
    assert s.to_dict()["final_error_m"] is None
    # the landmark estimate is then in the odometry frame (relative to the first position)
    log = _circle_log()
    np.testing.assert_allclose(result.landmark_estimate[-1], [3.0, -1.0] - log.odometry[0], atol=0.02)


def test_estimator_object_name_and_errors(fig2d_log: RangeLog) -> None:
    params = load_scenario("fig2d").params
    by_name = replay(fig2d_log, params=params, estimator="paper")
    by_object = replay(fig2d_log, params=params, estimator=PaperEstimator(params))
    np.testing.assert_array_equal(by_name.estimate, by_object.estimate)
    by_default = replay(fig2d_log, params=params, estimator=None)
    np.testing.assert_array_equal(by_default.estimate, by_name.estimate)
    assert by_name.estimator == by_object.estimator == by_default.estimator == "paper"
    with pytest.raises(ParameterError, match="unknown estimator 'nonsense'; known: paper, .*or 'batch-fit'"):
        replay(fig2d_log, estimator="nonsense")
    p3 = DockingParams(0.1, 0.75, 10.0, 5.0, 4.0, excitation=excitation.spatial())
    with pytest.raises(ParameterError, match="params are 3D .* odometry is 2D"):
        replay(fig2d_log, params=p3)


def test_several_anchors_need_a_choice() -> None:
    with pytest.raises(LogError, match="holds anchors 1, 5; choose the one"):
        replay(LIAS)
    with pytest.raises(LogError, match="unknown anchor 2; the log holds anchors 1, 5"):
        replay(LIAS, anchor=2)


@pytest.mark.parametrize(("anchor", "paper_bound", "fit_bound"), [(1, 0.8, 0.3), (5, 1.5, 0.6)])
def test_real_lias_slice(anchor: int, paper_bound: float, fit_bound: float) -> None:
    # Real UWB (bias ~0.18 m, 1 cm quantisation) on a nearly planar trolley path, in CI.
    paper = replay(LIAS, anchor=anchor).summary()
    fit = replay(LIAS, anchor=anchor, estimator="batch-fit").summary()
    assert not paper.diverged and not fit.diverged
    assert paper.median_error_second_half_m < paper_bound
    assert fit.median_error_second_half_m < fit_bound
    assert fit.median_error_second_half_m < paper.median_error_second_half_m


@pytest.mark.skipif(rcv_log_path(6) is None, reason="../shared/data/uwb (RCV) is not available")
def test_rcv_gross_outlier_breaks_the_plain_estimator_not_the_batch_fit() -> None:
    path = rcv_log_path(6)
    paper = replay(path, anchor=4).summary()
    fit = replay(path, anchor=4, estimator="batch-fit").summary()
    assert paper.diverged and paper.final_error_m > 100.0
    assert not fit.diverged and fit.final_error_m < 1.0
