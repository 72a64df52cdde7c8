"""RLS, multi-innovation gradient and EKF: converge on ideal data, known-answer cases."""

import numpy as np
import pytest

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import InnovationGate, KalmanEstimator, MultiInnovationEstimator, RLSEstimator

BUILDERS = {
    "rls": lambda p, **o: RLSEstimator(p, **o),
    "mig": lambda p, **o: MultiInnovationEstimator(p, **o),
    "ekf": lambda p, **o: KalmanEstimator(p, **o),
    "ekf-range": lambda p, **o: KalmanEstimator(p, switch_ratio=0.3, **o),
}


@pytest.mark.parametrize("name", list(BUILDERS))
def test_converges_and_docks_on_ideal_fig2d(name, fig2d):
    tr = rd.simulate(fig2d, estimator=BUILDERS[name](fig2d.params))
    m = tr.metrics()
    assert m.docked
    assert m.final_error < 1e-3
    assert np.all(np.linalg.norm(tr.command, axis=1) <= fig2d.params.max_speed + 1e-12)


@pytest.mark.parametrize("name", ["rls", "ekf", "ekf-range"])
def test_bias_known_answer_on_an_orbit(name, feed):
    params = rd.load_scenario("fig2d").params
    est = BUILDERS[name](params, estimate_bias=True)
    q = feed(est, bias=0.25)
    assert est.bias == pytest.approx(0.25, abs=0.03)
    assert np.linalg.norm(est.estimate - q) < 0.1


@pytest.mark.parametrize("name", list(BUILDERS))
def test_gate_rejects_planted_outliers(name, feed):
    params = rd.load_scenario("fig2d").params
    est = BUILDERS[name](params, gate=InnovationGate())
    q = feed(est, outliers=(500, 1500, 1501, 4000))
    assert est.gate.refused == 4
    assert np.linalg.norm(est.estimate - q) < 0.05


def test_rls_forgetting_one_recovers_q_from_noisy_steps(feed):
    params = rd.load_scenario("fig2d").params
    est = RLSEstimator(params, forgetting=1.0)
    q = feed(est, rng=np.random.default_rng(1), range_std=0.05)
    assert np.linalg.norm(est.estimate - q) < 0.3


def test_ekf_drift_state_tracks_a_moving_landmark(journal_moving_ideal):
    sc = journal_moving_ideal
    with_drift = KalmanEstimator(sc.params, drift=True, switch_ratio=0.0)
    static = KalmanEstimator(sc.params, drift=False, switch_ratio=0.0)
    a = rd.simulate(sc, estimator=with_drift).metrics(window=100.0)
    b = rd.simulate(sc, estimator=static).metrics(window=100.0)
    paper = rd.simulate(sc).metrics(window=100.0)
    assert a.rms_error_window < 0.6 * paper.rms_error_window
    assert a.rms_error_window < b.rms_error_window
    # the velocity state approaches the landmark's velocity (|v| ~ 0.1 m/s here)
    n = sc.n_steps
    v_true = (sc.landmark.position(n, n * 0.1) - sc.landmark.position(n - 10, (n - 10) * 0.1)) / 1.0
    assert np.linalg.norm(with_drift.velocity - v_true) < 0.05


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (RLSEstimator, {"forgetting": 0.0}, "forgetting"),
        (MultiInnovationEstimator, {"window": 0}, "window"),
        (MultiInnovationEstimator, {"step": -1.0}, "step"),
        (KalmanEstimator, {"drift_std": -1.0}, "drift_std"),
        (KalmanEstimator, {"switch_ratio": -1.0}, "switch_ratio"),
        (KalmanEstimator, {"max_drift_speed": 0.0}, "max_drift_speed"),
    ],
)
def test_bad_options_raise(cls, kwargs, match, fig2d):
    with pytest.raises(ParameterError, match=match):
        cls(fig2d.params, **kwargs)


def test_bounded_drift_speed_prevents_following_the_vehicle_away():
    """Seed 8 of journal_3d_noisy: with an unbounded velocity state the filter explained the
    UAV's own motion as the landmark's and the UAV left (RMS error 420 m); bounded at 0.3 m/s
    it docks."""
    from rangedock.estimators import RECOMMENDED_OPTIONS, by_name

    sc = rd.load_scenario("journal_3d_noisy").replace(seed=8)
    opts = dict(RECOMMENDED_OPTIONS)  # the EKF that ``recommended`` falls back on
    bounded = rd.simulate(sc, estimator=by_name("ekf", sc.params, **opts)).metrics(window=100.0)
    opts["max_drift_speed"] = None
    free = rd.simulate(sc, estimator=by_name("ekf", sc.params, **opts)).metrics(window=100.0)
    assert bounded.docked and bounded.rms_error_window < 0.5
    assert free.rms_error_window > 100.0


def test_ekf_restart_predicts_over_the_move_and_forgets_nothing(journal_moving_ideal):
    """A new pair of a running EKF: the state is predicted over the move (q + Phi - tau v), every
    variance grows, the bias and drift stay, and the next initialize keeps them (a reset
    would set the first reading's prior again)."""
    sc = journal_moving_ideal
    est = KalmanEstimator(sc.params, drift=True, estimate_bias=True, switch_ratio=0.0)
    rd.simulate(sc.replace(duration=60.0), estimator=est)
    q, v, b, P = est.estimate.copy(), est.velocity, est.bias, est.covariance
    phi = np.array([0.4, -0.2, 0.1])
    est.restart(phi, 5)
    assert np.allclose(est.estimate, q + phi - 5 * sc.params.period * v)
    assert np.array_equal(est.velocity, v) and est.bias == b
    grown = np.diag(est.covariance - P)  # each variance grows (q's by the odometry's, the drift's ...)
    assert grown.min() >= 0.0 and grown[:3].min() > 0
    after = est.covariance
    est.initialize(10.0)
    assert np.array_equal(est.covariance, after)
