"""The growing-window information-form estimator behind ``recommended`` (InformationEstimator)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock.errors import ParameterError
from rangedock.estimators import InformationEstimator, KalmanEstimator, by_name
from rangedock.estimators.info import effective_count, lean_gauss_newton
from rangedock.estimators.lsq import gauss_newton, start_bias
from rangedock.excitation import spatial
from rangedock.io.logs import read_log
from rangedock.replay import prepare_replay, replay_params


def _params(period):
    return rd.DockingParams(period, 1.0, 1.0, 0.5 / period, 0.25 / period, excitation=spatial(96))


def _feed(est, x, r, record=None):
    """Feed vehicle positions x (n, m) and ranges r (n,) straight to an estimator (one step each)."""
    est.reset(np.zeros(x.shape[1]))
    est.initialize(r[0])
    last, acc, steps, x_last = r[0], np.zeros(x.shape[1]), 0, x[0]
    for k in range(1, len(r)):
        acc = acc + (x[k] - x[k - 1])
        steps += 1
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps, x_last = r[k], np.zeros(x.shape[1]), 0, x[k]
        if record is not None:
            record.append((k, est.std, est.using_fit))
    return x_last


def _orbit(t, m=3, planar=False):
    """A wobbling 3D orbit of radius 4-6 m (height varying unless ``planar``), t in seconds."""
    w = 2 * np.pi / 60.0
    radius = 5 + np.sin(2 * np.pi * t / 17.0)
    x = np.column_stack([radius * np.cos(w * t), radius * np.sin(w * t)])
    if m == 3:
        z = np.zeros_like(t) if planar else 1.5 * np.sin(2 * np.pi * t / 23.0)
        x = np.column_stack([x, z])
    return x + 2.0


LANDMARK = np.array([-1.0, 3.0, 0.5])


def _ranges(x, p, rng, bias=0.0, std=0.05):
    return np.linalg.norm(x - p, axis=1) + bias + std * rng.standard_normal(x.shape[0])


def _recommended(period, **kw):
    return by_name("recommended", _params(period), **kw)


@pytest.mark.parametrize("bias", [0.0, 0.3])
def test_model_selection_finds_the_bias_only_when_there_is_one(bias):
    rng = np.random.default_rng(1)
    t = np.arange(0, 120, 0.2)
    x = _orbit(t)
    r = _ranges(x, LANDMARK, rng, bias=bias)
    est = _recommended(0.2)
    x_last = _feed(est, x, r)
    assert est.using_fit
    assert est.model == ("static+bias" if bias else "static")
    assert est.bias == pytest.approx(bias, abs=0.03)
    assert np.linalg.norm(est.estimate - (x_last - LANDMARK)) < 0.1


def _fallback_row(est, truth):
    fb = est.fallback.estimate + est._fb_disp
    return np.linalg.norm(est.estimate - truth), np.linalg.norm(fb - truth), est.using_fit


def _moving_feed(est, t, p, rng, std=0.05, row=_fallback_row):
    """Feed an orbit around a moving landmark p(t); returns row(est, true q) per reading (default:
    the errors of the estimate and of the fallback's, and whether the fit was in use)."""
    x = _orbit(t)
    r = np.linalg.norm(x - p, axis=1) + std * rng.standard_normal(t.size)
    est.reset(np.zeros(3))
    est.initialize(r[0])
    last, acc, steps, xl = r[0], np.zeros(3), 0, x[0]
    out = []
    for k in range(1, t.size):
        acc = acc + (x[k] - x[k - 1])
        steps += 1
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps, xl = r[k], np.zeros(3), 0, x[k]
        out.append(row(est, xl - p[k if steps == 0 else k - steps]))
    return np.array(out)


def test_moving_landmark_picks_the_drift_model_and_a_windowed_constant_velocity_fit():
    """A landmark drifting at 0.064 m/s: the drift model is chosen and, once its windows have
    predicted the readings better than the fallback, the constant-velocity fit of the best window
    is published (source "fit", model "moving"), with its own covariance; it beats the EKF."""
    rng = np.random.default_rng(2)
    t = np.arange(0, 120, 0.2)
    p = LANDMARK + np.outer(t, [0.05, -0.04, 0.0])
    est = _recommended(0.2)
    out = _moving_feed(est, t, p, rng)
    assert est.model == "moving"
    assert est.using_fit and est.quality["source"] == "fit" and est.quality["model"] == "moving"
    assert np.all(est.windows.has) and est.windows.best in (0, 1, 2)
    assert np.isfinite(est.std) and est.std < 0.5 and est.covariance.shape == (3, 3)
    last = out[-200:]  # the last 40 s
    assert last[:, 2].mean() > 0.5  # the fit is in use most of the time
    assert np.median(last[:, 0]) < 0.6 * np.median(last[:, 1])  # and better than the EKF there


def test_windowed_fit_of_an_accelerating_landmark_beats_the_ekf_and_is_determined():
    """A landmark on a circle (0.1 m/s, radius 3 m, beyond a constant velocity over any window):
    the window chosen is one whose fit determines the landmark (a short window predicts the
    ranges well while leaving it undetermined across them), and it beats the EKF."""
    rng = np.random.default_rng(5)
    t = np.arange(0, 240, 0.2)
    w = 0.1 / 3.0
    p = LANDMARK + np.column_stack([3 * np.cos(w * t), 3 * np.sin(w * t), np.zeros_like(t)])
    est = _recommended(0.2)
    out = _moving_feed(est, t, p, rng)
    assert est.model == "moving" and est.using_fit
    assert est.windows.worst[est.windows.best] < 1.0 < est.windows.worst[0]  # the 10 s window is undetermined here
    last = out[-300:]
    assert np.median(last[:, 0]) < 0.7 * np.median(last[:, 1])


def _walk_feed(est, t, walk_std, rng, std=0.05):
    """A static landmark seen through odometry that random-walks (walk_std per reading per axis):
    in the odometry's frame the landmark walks. Per reading: the error of the estimate, of the
    static fit's and whether a window was published."""
    steps = rng.normal(0.0, walk_std, (t.size, 3))
    steps[:, 2] = 0.0
    p = LANDMARK + np.cumsum(steps, axis=0)  # the landmark in the odometry's frame

    def row(est, truth):
        static = est._x_last - est.fit.landmark()  # the static fit's, in the estimator's frame
        return (np.linalg.norm(est.estimate - truth), np.linalg.norm(static - truth),
                est.model != "moving" and est._window_published() and est.using_fit)

    return _moving_feed(est, t, p, rng, std, row)


def test_static_landmark_through_drifting_odometry_publishes_a_window_that_follows_the_walk():
    """The growing-window fit takes the landmark as fixed in the odometry's frame, where it walks
    (5 mm per reading, 0.24 m in 240 s): it lags the walk. The constant-velocity windows, kept
    while the landmark is static too, are published while their expected squared error is below
    the static fit's, and then beat it (over eight runs: on one run either can be ahead)."""
    sse_window = sse_static = 0.0
    published = checked = 0
    for seed in range(20, 28):
        rng = np.random.default_rng(seed)
        est = _recommended(0.2)
        out = _walk_feed(est, np.arange(0, 240, 0.2), 0.005, rng)
        assert est.model in ("static", "static+bias")  # a random walk is no drift: not declared moving
        last = out[-600:]  # the last 120 s
        pub = last[:, 2] > 0
        sse_window += float(np.sum(last[pub, 0] ** 2))
        sse_static += float(np.sum(last[pub, 1] ** 2))
        published += int(pub.sum())
        if est._window_published() and est.using_fit:
            i = est.windows.best
            assert np.allclose(est.estimate, est._x_last - est.windows.landmark(i, est._t_last))
            assert est.bias == est.windows.b[i] and np.all(np.isfinite(est.covariance))
            checked += 1
    assert checked >= 1 and published > 0.1 * 8 * 600
    assert math.sqrt(sse_window / published) < 0.85 * math.sqrt(sse_static / published)


def test_while_static_the_published_window_is_refreshed_often_and_the_others_once_per_length():
    rng = np.random.default_rng(22)
    t = np.arange(0, 240, 0.2)
    est = _recommended(0.2)
    solves = []
    solve = est.windows._solve

    def spy(i, t_last, fallback_start):
        solves.append((est._t_last, i, est.windows.published and i == est.windows.best))
        solve(i, t_last, fallback_start)

    states = []  # (time, published, chosen window) after each reading
    decide = est._decide

    def spy_decide(d):
        decide(d)
        states.append((est._t_last, est.windows.published, est.windows.best))

    est.windows._solve = spy
    est._decide = spy_decide
    out = _walk_feed(est, t, 0.005, rng)
    assert out[:, 2].any() and not est.fit.moving
    ct = est.compare_time
    for i, f in enumerate((1.0, 2.0, 4.0)):
        times = [(ts, pub) for ts, j, pub in solves if j == i]
        assert len(times) >= 3
        # never sooner than 0.1 compare_time (the published window's cadence), and while not
        # published not sooner than its own length after the solve before (unless it was then)
        for (t0, pub0), (t1, pub) in zip(times, times[1:], strict=False):
            assert t1 - t0 >= 0.1 * ct - 1e-9
            if not (pub or pub0):
                assert t1 - t0 >= f * ct - 1e-9
        slow = [ts for ts, pub in times if not pub]
        assert len(slow) <= t[-1] / (f * ct) + 2
    # and the published window is refreshed every 0.1 compare_time (a period late at most, when
    # another window was due too) while it stays published and chosen
    fast = []
    for (t0, i0, p0), (t1, i1, p1) in zip(solves, solves[1:], strict=False):
        kept = [pub and best == i0 for ts, pub, best in states if t0 <= ts < t1]
        if p0 and p1 and i0 == i1 and kept and all(kept):
            fast.append(t1 - t0)
    assert len(fast) >= 5 and max(fast) <= 0.1 * ct + 2 * 0.2 + 1e-9


def test_static_landmark_with_gross_outliers():
    rng = np.random.default_rng(3)
    t = np.arange(0, 120, 0.2)
    x = _orbit(t)
    r = _ranges(x, LANDMARK, rng, bias=0.2)
    r[7::37] += 250.0
    est = _recommended(0.2)
    x_last = _feed(est, x, r)
    assert est.using_fit and est.model == "static+bias"
    assert np.linalg.norm(est.estimate - (x_last - LANDMARK)) < 0.1


def test_planar_trajectory_is_flagged_and_the_covariance_says_so():
    rng = np.random.default_rng(4)
    t = np.arange(0, 120, 0.2)
    x = _orbit(t, planar=True)
    p = np.array([-1.0, 3.0, 2.0])  # 2 m above the plane of the trajectory: a mirror at -2 m
    r = _ranges(x, p, rng)
    est = _recommended(0.2)
    x_last = _feed(est, x, r)
    assert est.planar_ambiguous
    landmark = x_last - est.estimate
    assert np.linalg.norm(landmark[:2] - p[:2]) < 0.1  # the plane locates it in-plane
    assert abs(abs(landmark[2]) - 2.0) < 0.2  # and its height up to the sign
    cov = est.covariance
    assert cov[2, 2] >= 0.9 * 2.0**2  # the published uncertainty covers the mirror image
    # the same landmark seen from a 3D trajectory: no ambiguity, a small covariance
    x3 = _orbit(t)
    est3 = _recommended(0.2)
    _feed(est3, x3, _ranges(x3, p, rng))
    assert not est3.planar_ambiguous and est3.std < 0.1


def test_quality_figure_shrinks_with_information():
    rng = np.random.default_rng(5)
    t = np.arange(0, 240, 0.2)
    x = _orbit(t)
    r = _ranges(x, LANDMARK, rng, bias=0.2)
    est = _recommended(0.2)
    record = []
    _feed(est, x, r, record)
    std = {k: s for k, s, used in record if used}
    ks = sorted(std)
    early, late = std[ks[len(ks) // 10]], std[ks[-1]]
    assert math.isfinite(early) and late < 0.6 * early
    q = est.quality
    assert q["source"] == "fit" and q["std_m"] == pytest.approx(late) and q["readings"] == t.size
    assert 1.0 <= q["effective_readings"] <= t.size


def _correlated_noise(t, tau, std, rng):
    """AR(1) noise of correlation time ``tau`` [s] sampled at the times t (a physical error process)."""
    e = np.empty(t.size)
    e[0] = std * rng.standard_normal()
    for k in range(1, t.size):
        a = math.exp(-(t[k] - t[k - 1]) / tau)
        e[k] = a * e[k - 1] + std * math.sqrt(1 - a * a) * rng.standard_normal()
    return e


def test_time_window_is_rate_independent():
    """The same trajectory and error process ranged at 5 Hz and 50 Hz: the same estimate and std."""
    rng = np.random.default_rng(6)
    t50 = np.arange(0, 150, 0.02)
    x50 = _orbit(t50)
    r50 = np.linalg.norm(x50 - LANDMARK, axis=1) + 0.2 + _correlated_noise(t50, 1.0, 0.08, rng)
    out = {}
    for hz, step in ((50, 1), (5, 10)):
        est = _recommended(1.0 / hz)
        x_last = _feed(est, x50[::step], r50[::step])
        assert est.using_fit
        out[hz] = (x_last - est.estimate, est.std, est.effective_readings)
    (p50, s50, n50), (p5, s5, n5) = out[50], out[5]
    assert np.linalg.norm(p50 - LANDMARK) < 0.15 and np.linalg.norm(p5 - LANDMARK) < 0.15
    assert np.linalg.norm(p50 - p5) < 0.1
    # ten times the readings, about the same information: n_eff and the std agree within 2x
    assert 0.5 < n50 / n5 < 2.0 and 0.5 < s50 / s5 < 2.0


@settings(max_examples=30, deadline=None)
@given(n=st.integers(50, 400), seed=st.integers(0, 2**16))
def test_effective_count_of_white_noise_is_about_n_and_never_more(n, seed):
    e = np.random.default_rng(seed).standard_normal(n)
    ne = effective_count(e)
    assert 1.0 <= ne <= n
    smooth = np.convolve(e, np.ones(10) / 10, mode="same")  # correlated: worth fewer readings
    assert effective_count(smooth) < ne


def test_lean_gauss_newton_equals_the_shared_one():
    rng = np.random.default_rng(7)
    x = _orbit(np.arange(0, 60, 0.2))
    r = _ranges(x, LANDMARK, rng, bias=0.2)
    r[5::40] += 50.0
    a = lean_gauss_newton(x, r, LANDMARK + 0.5, 0.0, with_bias=True, iterations=10, floor=0.01)
    b = gauss_newton(x, r, LANDMARK + 0.5, 0.0, with_bias=True, iterations=10, halvings=8)
    assert np.allclose(a.landmark, b.landmark, atol=1e-12) and a.bias == pytest.approx(b.bias, abs=1e-12)
    assert np.array_equal(a.weights > 0, b.weights > 0)


@pytest.mark.parametrize("precision", [0.0, 1.0, 30.0, 1e4])
def test_lean_gauss_newton_with_a_bias_prior_is_the_map_fit(precision):
    """With bias_precision the fit is stationary for sum w res^2 + lambda b^2 (lambda = precision
    s^2): J'W res + lambda b e_b = 0 at its weights; the bias shrinks towards 0 as the prior
    tightens, and a zero precision is the plain fit to the last bit."""
    rng = np.random.default_rng(11)
    x = _orbit(np.arange(0, 20, 0.2))[:40]  # a short arc: bias and distance trade off
    r = _ranges(x, LANDMARK, rng, bias=0.25, std=0.05)
    start = LANDMARK + 0.05
    b0 = start_bias(x, r, start)
    plain = lean_gauss_newton(x, r, start, b0, with_bias=True, iterations=50, floor=0.01,
                              tolerance=1e-13)
    fit = lean_gauss_newton(x, r, start, b0, with_bias=True, iterations=50, floor=0.01,
                            tolerance=1e-13, bias_precision=precision)
    if precision == 0.0:
        assert np.array_equal(fit.landmark, plain.landmark) and fit.bias == plain.bias
        return
    diff = x - fit.landmark
    dist = np.linalg.norm(diff, axis=1)
    J = np.column_stack([diff / dist[:, None], -np.ones(len(r))])
    lam = precision * fit.scale**2
    grad = J.T @ (fit.weights * fit.residuals)
    grad[-1] += lam * fit.bias
    assert np.max(np.abs(grad)) < 1e-8 * max(1.0, float(np.sum(fit.weights)))
    assert abs(fit.bias) < abs(plain.bias)
    if precision >= 1e4:
        assert abs(fit.bias) < 1e-2  # a tight prior: no bias


def test_the_bias_prior_is_in_the_criterion_the_trial_choice_and_the_covariance():
    """The MAP objective in loss units is loss + tau (b / bias_std)^2 / 2, and the information of
    the (p, b) fit carries the prior as s^2 tau / bias_std^2 on the bias diagonal."""
    rng = np.random.default_rng(3)
    x = _orbit(np.arange(0, 40, 0.1))
    r = _ranges(x, LANDMARK, rng, bias=0.2, std=0.08)
    est = _recommended(0.1, bias_std=0.25)
    _feed(est, x - x[0], r)
    assert est.fit.solved and est.fit.tau >= 1.0
    fit = lean_gauss_newton(x, r, LANDMARK, 0.2, with_bias=True, iterations=20, floor=0.01,
                            bias_precision=est.fit.tau / 0.25**2)
    loss = fit.loss(fit.scale, 1.345, 4.0)
    assert est.fit._map_loss(fit, fit.scale, True) == pytest.approx(loss + 0.5 * est.fit.tau * (fit.bias / 0.25) ** 2)
    assert est.fit._map_loss(fit, fit.scale, False) == loss
    est.fit.p, est.fit._k, est.fit.scale = fit.landmark.copy(), 4, fit.scale
    P = est.fit._information_inverse(x, r, fit)
    diff = x - fit.landmark
    J = np.column_stack([-diff / np.linalg.norm(diff, axis=1)[:, None], np.ones(len(r))])
    H = (J * fit.weights[:, None]).T @ J
    H[3, 3] += fit.scale**2 * est.fit.tau / 0.25**2
    H += 1e-9 * np.trace(H) * np.eye(4)
    assert np.allclose(P, np.linalg.inv(H), rtol=1e-10, atol=0)
    # without the prior the bias variance is larger
    H0 = (J * fit.weights[:, None]).T @ J
    assert P[3, 3] < np.linalg.inv(H0 + 1e-9 * np.trace(H0) * np.eye(4))[3, 3]


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_lean_gauss_newton_refuses_a_bias_precision_that_is_no_precision(bad):
    x = _orbit(np.arange(0, 10, 0.2))
    r = np.linalg.norm(x - LANDMARK, axis=1)
    with pytest.raises(ParameterError, match="bias_precision must be finite and >= 0"):
        lean_gauss_newton(x, r, LANDMARK, 0.0, with_bias=True, iterations=3, floor=0.01, bias_precision=bad)


def test_biased_fit_of_exact_ranges_is_insensitive_to_rounding():
    """The first fits over a handful of exact ranges far out: with the bias prior inside the fit
    (MAP) the biased model's degenerate valley is bounded, so ranges one ulp longer move the
    estimate by rounding only (1.3e-9 with the prior only in the criterion, 1e-12 with it)."""
    sc = rd.load_scenario("fig2d").replace(duration=3.0)
    ulp = 1.0 + 2.0**-52
    runs = []
    for scale in (1.0, ulp):
        est = by_name("recommended", sc.params)
        update, initialize = est.update, est.initialize
        est.initialize = lambda d, f=initialize, s=scale: f(d * s)
        est.update = lambda d, pd, phi, k, f=update, s=scale: f(d * s, pd * s, phi, k)
        runs.append(rd.simulate(sc, estimator=est).estimate)
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-10


def test_fallback_is_the_ekf_and_is_fed_at_the_decorrelation_rate():
    """A standby while the fit is published: one reading per decorrelation time; else every one."""
    rng = np.random.default_rng(8)
    t = np.arange(0, 60, 0.02)
    x = _orbit(t)
    r = np.linalg.norm(x - LANDMARK, axis=1) + _correlated_noise(t, 1.0, 0.08, rng)
    est = _recommended(0.02)
    assert isinstance(est.fallback, KalmanEstimator)
    fed = []
    update = est.fallback.update

    def spy(*a):
        fed[-1] = True
        return update(*a)

    est.fallback.update = spy
    est.reset(np.zeros(3))
    est.initialize(r[0])
    last, acc, steps, states = r[0], np.zeros(3), 0, []
    for k in range(1, t.size):
        acc, steps = acc + (x[k] - x[k - 1]), steps + 1
        using = est.using_fit
        fed.append(False)
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps = r[k], np.zeros(3), 0
        states.append(using)
    states, fed = np.array(states), np.array(fed)
    assert states.sum() > 0.3 * states.size  # the fit is published for much of the run
    assert fed[~states].all()  # the fallback's own estimate: it sees every reading
    assert fed[states].mean() < 0.3  # correlated 50 Hz errors: far fewer independent readings


def test_docks_on_fig2d_with_gross_outliers_and_dropouts(fig2d):
    from rangedock.sim.sensors import BurstDropout, GrossOutliers, SensorChain

    sc = fig2d.replace(seed=11, range_sensor=SensorChain([GrossOutliers(probability=0.05),
                                                          BurstDropout(rate=0.05, duration=2.0)]))
    est = by_name("recommended", sc.params)
    m = rd.simulate(sc, estimator=est).metrics(window=50.0)
    assert m.docked


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"criterion": "hqc"}, "criterion must be 'aic' or 'bic'"),
        ({"refit_growth": 0.0}, "refit_growth must be > 0"),
        ({"restart_growth": 1.0}, "restart_growth must be > 1"),
        ({"compare_time": -1.0}, "compare_time must be > 0"),
        ({"range_std": 0.0}, "range_std must be > 0"),
        ({"bias_std": 0.0}, "bias_std must be > 0"),
    ],
)
def test_bad_options_are_refused(kwargs, match, fig2d):
    with pytest.raises(ParameterError, match=match):
        by_name("recommended", fig2d.params, **kwargs)
    with pytest.raises(ParameterError, match="fallback must be an Estimator"):
        InformationEstimator(fig2d.params, fallback=None)


LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"


def _replay_decimated(inputs, step):
    """Feed every ``step``-th range of real inputs straight to ``recommended``; return it and the landmark."""
    x, r, t = inputs.odometry_position[::step], inputs.range[::step], inputs.t[::step]
    p0 = replay_params(inputs)
    period = float(np.median(np.diff(t)))
    params = dataclasses.replace(p0, period=period, control_gain=0.5 / period, excitation_gain=0.25 / period,
                                 estimator_gain=min(p0.estimator_gain, 1.0 / (period * p0.max_speed) ** 2))
    est = by_name("recommended", params)
    est.reset(np.zeros(3))
    est.initialize(r[0])
    last, acc, steps, x_last = r[0], np.zeros(3), 0, x[0]
    for k in range(1, len(r)):
        acc = acc + (x[k] - x[k - 1])
        steps += max(round((t[k] - t[k - 1]) / period), 1)
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps, x_last = r[k], np.zeros(3), 0, x[k]
    return est, x_last - est.estimate


@pytest.mark.parametrize("anchor", [1, 5])
def test_real_lias_slice_is_rate_independent_and_its_std_is_honest(anchor):
    """Real UWB (LIAS slice, 20 Hz) and every 4th range of it (5 Hz): the same landmark within the
    published std, and the true error within twice the published std."""
    inputs = prepare_replay(read_log(LIAS), anchor=anchor)
    true = inputs.true_landmark[0] - (inputs.true_position[0] - inputs.odometry_position[0])
    (e20, p20), (e5, p5) = _replay_decimated(inputs, 1), _replay_decimated(inputs, 4)
    assert e20.using_fit and e5.using_fit
    assert np.linalg.norm(p20 - p5) < max(e20.std, e5.std)
    for est, p in ((e20, p20), (e5, p5)):
        assert np.linalg.norm(p - true) < 2.0 * est.std


def test_effective_count_of_rounding_level_residuals_is_n():
    """Residuals of a noise-free fit are the arithmetic's rounding: below the resolution their
    autocorrelation is no property of the sensor and n_eff is n; above it nothing changes."""
    rng = np.random.default_rng(3)
    smooth = np.sin(np.linspace(0, 6, 400))
    assert effective_count(1e-13 * smooth) < 50  # without a resolution, rounding noise is "correlated"
    assert effective_count(1e-13 * smooth, resolution=1e-6) == 400.0
    noisy = 0.05 * smooth + 0.01 * rng.standard_normal(400)
    assert effective_count(noisy, resolution=1e-6) == effective_count(noisy) < 400


def test_the_estimate_is_made_once_per_reading_read_only_and_always_current():
    """The navigator reads the estimate up to three times per reading: it is computed once, handed
    out read-only, and made afresh after every update (on the fit's, the window's and the
    fallback's path alike); ``using_fit`` is a plain bool on all of them."""
    rng = np.random.default_rng(5)
    t = np.arange(0, 90, 0.2)
    p = LANDMARK + np.outer(t, [0.05, -0.04, 0.0])
    est = _recommended(0.2)
    arrays, sources = [], set()

    def row(e, q):
        a = e.estimate
        assert a is e.estimate and not a.flags.writeable
        fresh = e._x_last - e._published_landmark() if e.using_fit else e.fallback.estimate + e._fb_disp
        assert np.array_equal(a, fresh)
        assert type(e.using_fit) is bool
        arrays.append(a)
        sources.add((e.using_fit, e._window_published()))
        return [0.0]

    _moving_feed(est, t, p, rng, row=row)
    assert len({id(a) for a in arrays[-50:]}) == 50  # a new array after every update
    assert {(True, True), (False, False)} <= sources  # the window's and the fallback's paths were both seen
    with pytest.raises(ValueError, match="read-only"):
        est.estimate[0] = 1.0
    est.reset(np.ones(3))  # and a reset is seen at once
    assert np.array_equal(est.estimate, np.ones(3))


def test_a_window_faster_than_the_fallbacks_drift_bound_is_dropped_never_published():
    """A constant-velocity window whose landmark is faster than the EKF fallback's max_drift_speed
    (0.3 m/s in ``recommended``) is dropped like a failed solve: here the landmark really moves at
    0.8 m/s, so every window solve is too fast, none is ever kept or published, and the fallback
    carries the estimate. (In flight the too-fast solutions are the degenerate landmark that moves
    with the vehicle: benchmarks/robust_sim.py.)"""
    rng = np.random.default_rng(3)
    t = np.arange(0, 120, 0.2)
    p = LANDMARK + np.outer(t, [0.8, 0.0, 0.0])
    est = _recommended(0.2)
    bound = est.fallback.max_drift_speed
    assert bound == 0.3 and est.windows.max_speed == bound

    def row(est, truth):
        w = est.windows
        speeds = [float(np.linalg.norm(w.v[i])) for i in range(len(w.has)) if w.has[i]]
        return max(speeds, default=0.0), est._window_published() and est.using_fit

    out = _moving_feed(est, t, p, rng, row=row)
    assert est.model == "moving"
    assert est.windows.too_fast > 50
    assert out[:, 0].max() <= bound and not out[:, 1].any()


def _harsh_flight(i):
    """Run i of benchmarks/robust_sim.py's harsh row (the harsh UWB chain, drifting odometry, the gate):
    the docking time over the ideal-sensor single integrator's from the same start."""
    from rangedock.gate import RangeGate
    from rangedock.sim.landmark import StaticLandmark
    from rangedock.sim.sensors import SensorChain, drifting_odometry, realistic_uwb

    rng = np.random.default_rng([7, i])
    d, b = rng.uniform(20.0, 40.0), rng.uniform(0.0, 2 * math.pi)
    start = np.array([-d * math.cos(b), -d * math.sin(b), 4.0])  # take-off 4 m, the landmark 2.5 m up
    sc = dataclasses.replace(rd.load_scenario("section6_uwb"), uav_start=start,
                             landmark=StaticLandmark(np.array([0.0, 0.0, 2.5])), duration=600.0)
    ideal = rd.simulate(dataclasses.replace(sc, range_sensor=SensorChain(), odometry_sensor=SensorChain()),
                        stop_when_docked=True)
    uwb = realistic_uwb(gross_probability=0.02, nlos_probability=0.05, dropout_probability=0.1, rate_hz=6.0)
    odo = drifting_odometry(std=0.005, scale_error=0.04, drift_step_std=3e-4, dropout_probability=0.01)
    tr = rd.simulate(dataclasses.replace(sc, range_sensor=uwb, odometry_sensor=odo, seed=5000 + i),
                     estimator="recommended", stop_when_docked=True, gate=RangeGate.from_sensors(uwb))
    assert int(ideal.status[-1]) == int(tr.status[-1]) == 2
    return float(tr.t[-1] / ideal.t[-1])


@pytest.mark.parametrize(("run", "before"), [(993, 2.09), (360, 6.19), (135, 1.81)])
def test_the_harsh_chains_worst_runs_dock_in_time(run, before):
    """The worst runs of the harsh row measured before the fix (``before``: with windows free to
    settle on a landmark that moves with the vehicle, and every new pair wiping the estimator; 360
    with the readings kept but the windows unbounded) now dock within 1.5x."""
    assert _harsh_flight(run) < 1.5 < before


def test_restart_keeps_the_readings_and_carries_the_estimate_over_the_move():
    """A new pair (the navigator's gate replaced the anchor, or a move was dead-reckoned): the
    stored readings stay and the estimate moves by the displacement, where a reset would start
    over; after it the fit goes on from all of them."""
    rng = np.random.default_rng(5)
    t = np.arange(0, 90, 0.2)
    x = _orbit(t)
    r = _ranges(x, LANDMARK, rng)
    cut = 300
    est, fresh = _recommended(0.2), _recommended(0.2)
    _feed(est, x[:cut], r[:cut])
    n, before = est.fit.readings.n, est.estimate.copy()
    assert est.using_fit and n > 250
    phi = x[cut + 5] - x[cut - 1]
    est.restart(phi, 6)
    assert est.fit.readings.n == n
    assert np.allclose(est.estimate, before + phi, atol=1e-12)
    fresh.reset(before + phi)
    err = {}
    for e in (est, fresh):
        e.initialize(r[cut + 5])
        last, acc, steps = r[cut + 5], np.zeros(3), 0
        for k in range(cut + 6, cut + 30):
            acc, steps = acc + x[k] - x[k - 1], steps + 1
            if e.update(r[k], last, acc, steps).accepted:
                last, acc, steps = r[k], np.zeros(3), 0
        err[e] = np.linalg.norm(e.estimate + acc - (x[cut + 29] - LANDMARK))
    assert est.fit.readings.n == n + 25
    assert err[est] < 0.1 and err[fresh] > 10 * err[est]  # measured: 0.01 and 1.2 m


def test_a_landmark_that_really_moves_is_followed_in_the_gated_loop():
    """The landmark jumps 5 m sideways mid-approach (a beacon carried elsewhere): the physics gate
    replaces its anchor and the estimator starts afresh there (the ranges before and after are not
    of one fixed landmark), so the vehicle docks at the new place, about as soon as before the
    readings were kept over lost displacements."""
    from rangedock.gate import RangeGate
    from rangedock.sim.landmark import CallableLandmark
    from rangedock.sim.sensors import drifting_odometry

    def position(k, t):
        return np.array([0.0, 0.0, 2.5]) + (np.array([3.0, 4.0, 0.0]) if t >= 25.0 else 0.0)

    sc = rd.load_scenario("section6_uwb")
    sc = dataclasses.replace(sc, uav_start=np.array([-18.0, 16.0, 4.0]), landmark=CallableLandmark(position, 3),
                             odometry_sensor=drifting_odometry(std=0.005, scale_error=0.04, drift_step_std=3e-4),
                             seed=3, duration=300.0)
    nav_gate = RangeGate.from_sensors(sc.range_sensor)
    tr = rd.simulate(sc, estimator="recommended", stop_when_docked=True, gate=nav_gate)
    assert int(tr.status[-1]) == 2 and tr.distance[-1] < 2.0
    assert np.linalg.norm(tr.landmark_position[-1] - position(0, 30.0)) == 0.0  # docked at the new place
    assert tr.t[-1] < 60.0  # measured 49.7 s (48 s when every new pair reset the estimator)
