"""``rangedock simulate``, in process."""

from __future__ import annotations

import numpy as np
import pytest

import rangedock as rd
from rangedock.cli import main


def test_simulate_writes_csv_with_units_and_the_run(tmp_path, capsys):
    out = tmp_path / "t.csv"
    assert main(["simulate", "fig2d", "--csv", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert f"trajectory written to {out}" in stdout
    assert "docking time (d stays < 1 m)" in stdout
    header = out.read_text().splitlines()[0].split(",")
    for col in ("t_s", "distance_m", "measured_distance_m", "q_x_m", "qhat_y_m", "qtilde_x_m", "u_x_mps",
                "uav_x_m", "landmark_y_m", "lyapunov"):
        assert col in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    tr = rd.simulate(rd.load_scenario("fig2d"))
    assert data.shape == (tr.n_steps + 1, len(header))
    col = {name: data[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["t_s"], tr.t, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(col["distance_m"], tr.distance, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(col["qhat_x_m"], tr.estimate[:, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(col["u_y_mps"], tr.command[:, 1], rtol=1e-9, atol=1e-12)
    assert np.all(np.hypot(col["u_x_mps"], col["u_y_mps"]) <= 0.75 + 1e-9)


def test_simulate_user_toml_with_overrides(tmp_path, capsys):
    toml = tmp_path / "mine.toml"
    toml.write_text(
        'uav_start = [3.0, 4.0]\nduration = 40.0\n[params]\nperiod = 0.1\nmax_speed = 0.75\n'
        'estimator_gain = 10.0\ncontrol_gain = 5.0\nexcitation_gain = 4.0\nterminal_distance = 0.5\n'
    )
    out = tmp_path / "mine.csv"
    assert main(["simulate", str(toml), "--duration", "20", "--csv", str(out)]) == 0
    assert "mine: 200 steps of T = 0.1 s" in capsys.readouterr().out
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == 201
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(20.0)


def test_simulate_outside_proven_region_prints_a_note_not_a_warning(capsys):
    # pytest turns warnings into errors: a leaked ParameterWarning would fail this test
    assert main(["simulate", "fig2a", "--duration", "5"]) == 0
    err = capsys.readouterr().err
    assert "note: scenario 'fig2a' is outside the region where Theorem IV.1 is proven" in err
    assert "condition (10)" in err


def test_simulate_unknown_scenario_exit_2(capsys):
    assert main(["simulate", "no_such_case"]) == 2
    err = capsys.readouterr().err
    assert "no scenario 'no_such_case'" in err and "fig2d" in err


def test_simulate_plot(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    png = tmp_path / "t.png"
    assert main(["simulate", "fig3", "--duration", "10", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"figure written to {png}" in capsys.readouterr().out


def test_a_duration_shorter_than_half_a_period_is_refused_not_run_as_one_step(tmp_path, capsys):
    from ._run import assert_one_line_error, run_cli

    code, out, err = run_cli(["simulate", "fig2d", "--duration", "1e-9", "--csv", str(tmp_path / "x.csv")], capsys)
    assert_one_line_error(code, err)
    assert "duration [s] must be at least one period T = 0.1 s" in err and "got 1e-09 s" in err
    assert out == "" and not (tmp_path / "x.csv").exists()
    code, out, _ = run_cli(["simulate", "fig2d", "--duration", "0.1"], capsys)
    assert code == 0 and ": 1 steps of T = 0.1 s" in out
