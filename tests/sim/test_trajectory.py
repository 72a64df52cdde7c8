import numpy as np
import pytest

import rangedock as rd
from rangedock.sim.trajectory import settle_time


def test_settle_time():
    t = np.arange(6.0)
    assert settle_time(t, np.array([5, 4, 0.5, 2, 0.5, 0.1]), 1.0) == 4.0
    assert settle_time(t, np.zeros(6), 1.0) == 0.0
    assert np.isnan(settle_time(t, np.array([0, 0, 0, 0, 0, 3.0]), 1.0))


def test_save_load_round_trip(tmp_path):
    tr = rd.simulate(rd.load_scenario("fig2d").replace(duration=10.0))
    path = tr.save(tmp_path / "run.npz")
    back = rd.Trajectory.load(path)
    for name in ("t", "estimate", "error", "command", "lyapunov", "status", "accepted"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert back.name == "fig2d" and back.metrics() == tr.metrics()


def test_csv_has_units_in_the_header(tmp_path):
    tr = rd.simulate(rd.load_scenario("fig2d").replace(duration=5.0))
    path = tr.save(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["t_s", "measured_distance_m", "measured_dx_m", "measured_dy_m"]
    assert "u_x_mps" in header and "qhat_y_m" in header
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (tr.n_steps + 1, len(header))
    np.testing.assert_allclose(data[:, header.index("qhat_x_m")], tr.estimate[:, 0], rtol=1e-9)


def test_to_dataframe():
    pd = pytest.importorskip("pandas")
    tr = rd.simulate(rd.load_scenario("fig2d").replace(duration=5.0))
    df = tr.to_dataframe()
    assert isinstance(df, pd.DataFrame) and len(df) == 51
    np.testing.assert_array_equal(df["distance_m"].to_numpy(), tr.distance)


def test_shape_checks():
    tr = rd.simulate(rd.load_scenario("fig2d").replace(duration=1.0))
    with pytest.raises(ValueError, match="has 3 rows"):
        rd.Trajectory(**{**{f: getattr(tr, f) for f in tr.__dataclass_fields__}, "lyapunov": np.zeros(3)})


# -- one definition of "docked" (issue 8, item 4) ------------------------------------------------


def test_docked_with_terminal_distance_is_the_navigators_docked():
    """d_eps > 0: the navigator's DOCKED (measured range < d_eps, then it hovers) is docked, at the
    time it was declared, even when the noisy true distance hovers a hair above d_eps."""
    sc = rd.load_scenario("section6_experiment")
    tr = rd.simulate(sc, rng=np.random.default_rng(3))
    assert tr.final_status is rd.NavigatorStatus.DOCKED
    m = tr.metrics()
    k = int(np.flatnonzero(tr.status == 2)[0])
    assert m.docked and m.status == "DOCKED"
    assert m.docking_time == pytest.approx(tr.t[k])
    assert m.docking_radius == 1.5  # the criterion's radius: d_eps
    assert m.time_bound == pytest.approx((tr.distance[0] - 1.5) / sc.params.max_speed)
    assert m.time_ratio == pytest.approx(tr.t[k] / m.time_bound)
    assert "DOCKED" in m.docking_rule


def test_docked_with_terminal_distance_on_a_moving_landmark_counts_the_declaration():
    # the landmark orbits away once the UAV hovers: the distance does not stay below anything, but
    # the navigator declared DOCKED, which is what it was asked to do
    sc = rd.load_scenario("fig3").replace(params={"terminal_distance": 2.0})
    tr = rd.simulate(sc)
    k = np.flatnonzero(tr.status == 2)
    assert k.size and tr.distance[-1] > 2.0
    m = tr.metrics()
    assert m.docked and m.docking_time == pytest.approx(tr.t[k[0]])


def test_not_docked_with_terminal_distance_when_the_navigator_never_declares_it():
    sc = rd.load_scenario("fig2d").replace(params={"terminal_distance": 1.5}, duration=20.0)
    tr = rd.simulate(sc)
    assert not np.any(tr.status == 2)
    m = tr.metrics()
    assert not m.docked and np.isnan(m.docking_time) and np.isnan(m.time_ratio)


def test_docked_without_terminal_distance_is_the_settle_rule():
    tr = rd.simulate(rd.load_scenario("fig2d"))
    m = tr.metrics()
    assert m.docked and m.docking_time == settle_time(tr.t, tr.distance, 1.0)
    assert m.docking_radius == 1.0 and "settles below" in m.docking_rule
