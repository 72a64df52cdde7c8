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
