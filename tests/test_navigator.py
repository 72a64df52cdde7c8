import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import proven_params, vectors

import rangedock as rd
from rangedock import DockingNavigator, DockingParams, MeasurementError, NavigatorStatus, ParameterError
from rangedock.estimators import lyapunov

FIG2D = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0)


def fly(params, q0, steps, q_hat0=None, reading=None, gate=None):
    """Fly the plant (2) around a navigator (the paper's Algorithm 1: no physics gate unless
    given); returns q, q_hat, commands, displacements."""
    nav = DockingNavigator(params, q_hat0, gate=gate)
    q = np.array(q0, dtype=float)
    qs, qhs, us, phis = [q.copy()], [nav.estimate.copy()], [], [np.zeros_like(q)]
    u = nav.start(np.linalg.norm(q))
    for k in range(1, steps + 1):
        us.append(u)
        phi = params.period * u
        q = q + phi
        d = np.linalg.norm(q)
        if reading is not None:
            d, phi = reading(k, d, phi)
        u = nav.step(d, phi)
        qs.append(q.copy())
        qhs.append(nav.estimate.copy())
        phis.append(phi)
    us.append(u)
    return nav, np.array(qs), np.array(qhs), np.array(us), np.array(phis)


@given(st.data())
def test_closed_loop_invariants_2d_and_3d(data):
    """With ideal sensors: ||u_bar|| <= U, V_k <= V_{k-1} (12) and the recursion (11)."""
    m = data.draw(st.sampled_from([2, 3]))
    matrix = data.draw(st.booleans())
    params = data.draw(proven_params(m, matrix_gain=matrix))
    q0 = data.draw(vectors(m, 50.0))
    q_hat0 = data.draw(vectors(m, 50.0))
    nav, q, q_hat, u, phi = fly(params, q0, 300, q_hat0)
    U, G = params.max_speed, params.gain_matrix
    assert np.all(np.linalg.norm(u, axis=1) <= U)
    err = q_hat - q
    V = np.array([lyapunov(e, params.estimator_gain) for e in err])
    assert np.all(np.diff(V) <= 1e-9 * max(1.0, V[0]))
    for k in range(1, len(q)):
        expected = (np.eye(m) - G @ np.outer(phi[k], phi[k])) @ err[k - 1]
        np.testing.assert_allclose(err[k], expected, rtol=0, atol=1e-9 * max(1.0, np.abs(err[k - 1]).max()))
    assert nav.rejections == 0 and nav.status is NavigatorStatus.RUNNING


@given(st.data())
def test_lyapunov_never_increases_with_the_journal_projection(data):
    m = data.draw(st.sampled_from([2, 3]))
    params = data.draw(proven_params(m, project=True))
    nav, q, q_hat, u, phi = fly(params, data.draw(vectors(m, 50.0)), 300, data.draw(vectors(m, 80.0)))
    V = np.array([lyapunov(e, params.estimator_gain) for e in q_hat - q])
    assert np.all(np.diff(V[1:]) <= 1e-9 * max(1.0, V[1]))
    assert np.all(np.linalg.norm(q_hat[1:], axis=1) <= np.linalg.norm(q[1:], axis=1) * (1 + 1e-12))


def test_start_and_step_follow_algorithm_1():
    nav = DockingNavigator(FIG2D)
    assert nav.status is NavigatorStatus.WAITING
    u0 = nav.start(10.0)
    # q_hat_0 = 0: u = C f(d) sigma_0 = 4 * 10 * [1, 0], saturated to U
    np.testing.assert_allclose(u0, [0.75, 0.0])
    assert nav.status is NavigatorStatus.RUNNING and nav.step_index == 0
    u1 = nav.step(10.0, 0.1 * u0)
    assert nav.step_index == 1 and np.linalg.norm(u1) == pytest.approx(0.75)
    with pytest.raises(MeasurementError, match="already called"):
        nav.start(3.0)


def test_terminal_distance_docks_and_hovers():
    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0,
                           terminal_distance=1.5)
    nav, q, *_ = fly(params, [-6.0, 5.0], 600)
    assert nav.docked and nav.status is NavigatorStatus.DOCKED
    np.testing.assert_array_equal(nav.command, [0.0, 0.0])
    d = np.linalg.norm(q, axis=1)
    first = int(np.argmax(d < 1.5))
    assert np.all(d[first:] == d[first])  # hovering: it never moves again
    assert nav.step(float("nan"), [0.0, 0.0]).tolist() == [0.0, 0.0]


def test_docks_at_once_if_already_inside():
    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0,
                           terminal_distance=1.5)
    nav = DockingNavigator(params, gate=None)
    np.testing.assert_array_equal(nav.start(1.0), [0.0, 0.0])
    assert nav.docked


def test_with_the_gate_a_first_reading_inside_holds_and_the_next_one_docks():
    """One reading is no evidence: inside d_eps the navigator hovers (zero command) until a
    second reading agrees, then docks; a second reading that disagrees does not dock."""
    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0,
                           terminal_distance=1.5)
    nav = DockingNavigator(params)
    np.testing.assert_array_equal(nav.start(1.0), [0.0, 0.0])
    assert nav.status is NavigatorStatus.RUNNING
    np.testing.assert_array_equal(nav.step(1.02, [0.0, 0.0]), [0.0, 0.0])
    assert nav.docked
    nav = DockingNavigator(params)
    nav.start(1.0)  # a bad first reading: the vehicle is really 20 m away
    nav.step(20.0, [0.0, 0.0])
    assert not nav.docked and nav.rejection_counts["gate"] == 1


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0, -np.inf])
def test_bad_distances_are_rejected_and_counted(bad):
    rejected = set(range(40, 60))

    def reading(k, d, phi):
        return (bad if k in rejected else d), phi

    nav, q, q_hat, u, phi = fly(FIG2D, [-25.0, -32.0], 1500, reading=reading)
    assert nav.rejections == len(rejected)
    assert np.all(np.isfinite(u)) and np.all(np.linalg.norm(u, axis=1) <= 0.75)
    assert np.linalg.norm(q[-1]) < 0.5  # still docks: the displacement was not lost
    # while rejected, the estimate moves by the displacement (dead reckoning)
    for k in range(41, 60):
        np.testing.assert_allclose(q_hat[k] - q_hat[k - 1], phi[k], atol=1e-12)


def test_accumulated_displacement_pairs_with_the_next_accepted_range():
    """zeta = Phi' q_i for the pair (d_i, d_j): the update after a gap equals (6) with Phi."""
    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0)
    nav = DockingNavigator(params)
    q = np.array([-8.0, 3.0])
    u = nav.start(np.linalg.norm(q))
    q_i, est_i = q.copy(), nav.estimate.copy()
    total = np.zeros(2)
    for _ in range(3):  # three rejected ranges
        phi = 0.1 * u
        q, total = q + phi, total + phi
        u = nav.step(float("nan"), phi)
    phi = 0.1 * u
    q, total = q + phi, total + phi
    nav.step(np.linalg.norm(q), phi)
    step2 = (0.1 * 0.75) ** 2
    gain = 10.0 * min(1.0, step2 / (total @ total))
    expected, _ = rd.estimator_update(est_i, total, np.linalg.norm(q), np.linalg.norm(q_i), gain)
    np.testing.assert_allclose(nav.estimate, expected, atol=1e-12)
    assert lyapunov(nav.estimate - q, 10.0) <= lyapunov(est_i - q_i, 10.0)


def test_fault_after_consecutive_rejections_then_zero_command():
    nav = DockingNavigator(FIG2D, max_rejections=5)
    nav.start(20.0)
    for i in range(4):
        nav.step(float("nan"), [0.01, 0.0])
        assert nav.status is NavigatorStatus.RUNNING, i
    u = nav.step(float("nan"), [0.01, 0.0])
    assert nav.status is NavigatorStatus.FAULT and nav.rejections == 5
    np.testing.assert_array_equal(u, [0.0, 0.0])
    np.testing.assert_array_equal(nav.step(19.0, [0.0, 0.0]), [0.0, 0.0])  # latched
    nav.recover()
    assert nav.status is NavigatorStatus.RUNNING
    assert np.linalg.norm(nav.step(19.0, [0.0, 0.0])) > 0


def test_nonfinite_displacement_dead_reckons_with_the_command():
    nav = DockingNavigator(FIG2D)
    u = nav.start(20.0)
    before = nav.estimate.copy()
    nav.step(19.9, [np.nan, 0.0])
    assert nav.rejections == 1 and nav.last.reason == "non-finite displacement"
    np.testing.assert_allclose(nav.estimate, before + 0.1 * u)
    # the next valid range starts a new pair instead of updating with an unknown regressor
    est = nav.estimate.copy()
    nav.step(19.8, [0.0, 0.0])
    np.testing.assert_allclose(nav.estimate, est)
    assert nav.rejections == 1


def test_waiting_until_the_first_valid_range():
    nav = DockingNavigator(FIG2D)
    np.testing.assert_array_equal(nav.start(float("nan")), [0.0, 0.0])
    assert nav.status is NavigatorStatus.WAITING and nav.rejections == 1
    u = nav.step(20.0, [0.0, 0.0])
    assert nav.status is NavigatorStatus.RUNNING and np.linalg.norm(u) == pytest.approx(0.75)


@pytest.mark.parametrize(
    ("distance", "displacement", "pattern"),
    [
        ("3", [0.0, 0.0], "distance must be a real scalar"),
        (np.array([3.0]), [0.0, 0.0], "distance must be a real scalar"),
        (True, [0.0, 0.0], "distance must be a real number"),
        (3.0, [0.0, 0.0, 0.0], r"displacement must have shape \(2,\)"),
        (3.0, [[0.0, 0.0]], r"displacement must have shape \(2,\)"),
        (3.0, ["a", "b"], "displacement must hold real numbers"),
        (3.0, [1j, 0], "displacement must hold real numbers"),
    ],
)
def test_wrong_shapes_and_types_raise(distance, displacement, pattern):
    nav = DockingNavigator(FIG2D)
    nav.start(10.0)
    with pytest.raises(MeasurementError, match=pattern):
        nav.step(distance, displacement)


def test_constructor_errors():
    with pytest.raises(ParameterError, match="params must be a DockingParams"):
        DockingNavigator({"period": 0.1})  # type: ignore[arg-type]
    with pytest.raises(MeasurementError, match=r"initial_estimate must have shape \(2,\)"):
        DockingNavigator(FIG2D, [0.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match="max_rejections must be an integer >= 1"):
        DockingNavigator(FIG2D, max_rejections=0)
    nav = DockingNavigator(FIG2D)
    with pytest.raises(MeasurementError, match="call start"):
        nav.step(1.0, [0.0, 0.0])


def test_commands_stay_bounded_under_random_garbage():
    rng = np.random.default_rng(3)
    garbage = [np.nan, np.inf, -np.inf, -5.0, 1e300, 0.0]

    def reading(k, d, phi):
        if rng.random() < 0.3:
            d = garbage[rng.integers(len(garbage))]
        if rng.random() < 0.05:
            phi = np.array([np.nan, 1.0])
        return d, phi

    nav, q, q_hat, u, _ = fly(FIG2D, [30.0, -10.0], 3000, reading=reading)
    assert np.all(np.isfinite(u)) and np.all(np.linalg.norm(u, axis=1) <= 0.75)
    assert nav.rejections > 0 and not np.isnan(nav.estimate).any()


def test_relative_docking_offset_changes_the_target():
    params = DockingParams(period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=1.0,
                           docking_offset=[3.0, 4.0])
    nav, q, *_ = fly(params, [-20.0, 10.0], 3000)
    rel = np.linalg.norm(q[-600:] - [3.0, 4.0], axis=1)
    alpha_bar = (1.0 / 5.0) * (1 + abs(1 - 0.5)) / (2 - 0.5)
    assert rel.max() <= alpha_bar


def test_an_impossible_displacement_is_rejected_and_dead_reckoned():
    nav = DockingNavigator(FIG2D)
    u = nav.start(40.0)
    before = nav.estimate.copy()
    nav.step(40.0, [1e5, 0.0])  # 100 km in one period of 0.1 s
    assert nav.rejections == 1 and nav.last.reason == "impossible displacement"
    np.testing.assert_allclose(nav.estimate, before + 0.1 * u)
    assert np.linalg.norm(nav.estimate) < 41.0
    nav.step(40.0, [7.4, 0.0])  # just under 100 T U = 7.5 m: accepted (gain reduced by (9))
    assert nav.rejections == 1
    with pytest.raises(ParameterError, match="max_displacement must be a number > 0"):
        DockingNavigator(FIG2D, max_displacement=0.0)
    wide = DockingNavigator(FIG2D, max_displacement=math.inf)
    wide.start(40.0)
    wide.step(40.0, [1e5, 0.0])
    assert wide.rejections == 0


def test_a_reading_s_noise_gain_widens_the_gate_and_is_checked() -> None:
    params = rd.load_scenario("section6_experiment").params
    accepted = {}
    for gain in (1.0, 20.0):  # a planar distance 20x as noisy as the range it came from
        nav = DockingNavigator(params)
        nav.start(10.0, noise_gain=gain)
        for _ in range(2):
            nav.step(10.0, [0.0, 0.0], noise_gain=gain)
        nav.step(11.5, [0.0, 0.0], noise_gain=gain)  # 1.5 m without moving
        accepted[gain] = (nav.last.accepted, nav.rejection_counts["gate"])
    assert accepted == {1.0: (False, 1), 20.0: (True, 0)}
    nav = DockingNavigator(params)
    for bad in (0.5, math.nan, math.inf, True, "2"):
        with pytest.raises(MeasurementError, match="noise_gain must be"):
            nav.step(10.0, [0.0, 0.0], noise_gain=bad)  # checked before anything else
    assert not nav.reduced and rd.onboard.PlanarDockingLoop(DockingNavigator(params)).navigator.reduced


@pytest.mark.parametrize("gated", [True, False])
def test_a_new_pair_keeps_what_the_estimator_learnt_with_the_gate(gated):
    """A displacement lost in flight (nan) breaks the pair. With the gate the estimator restarts the
    pair and keeps what it learnt (``recommended``: every stored reading); without it the navigator
    starts it afresh, as Algorithm 1 is stated (and the batch engine flies)."""
    from rangedock.gate import RangeGate

    nav = DockingNavigator(FIG2D, estimator="recommended", gate=RangeGate() if gated else None)
    q = np.array([12.0, -9.0])
    u = nav.start(float(np.linalg.norm(q)))
    held = None
    for k in range(1, 400):
        phi = FIG2D.period * u
        q = q + phi
        lost = k == 300
        if lost:
            held = nav.estimator.fit.readings.n
        u = nav.step(float(np.linalg.norm(q)), np.full(2, np.nan) if lost else phi)
        if k == 305:
            n_after = nav.estimator.fit.readings.n
    assert held > 250
    if gated:
        assert held < n_after <= nav.estimator.fit.readings.n
    else:
        assert n_after < 10
    assert np.linalg.norm(nav.estimate - q) < 0.5
