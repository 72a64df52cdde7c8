"""Printed lines that must not contradict each other (issue 8, item 7)."""

from __future__ import annotations

from ._run import run_cli


def test_check_with_zero_excitation_names_the_failing_condition(capsys) -> None:
    code, out, _ = run_cli(["check", "--period", "0.1", "--max-speed", "0.75", "--estimator-gain", "10",
                            "--control-gain", "5", "--excitation-gain", "0"], capsys)
    assert code == 1
    line10 = next(ln for ln in out.splitlines() if ln.startswith("condition (10)"))
    assert "0 < 5 < 10" in line10 and "FAILS" not in line10  # the inequality itself holds
    assert any("C > 0" in ln and "FAILS" in ln for ln in out.splitlines()), out


def test_check_names_which_inequality_of_10_fails(capsys) -> None:
    code, out, _ = run_cli(["check", "--period", "0.1", "--max-speed", "0.75", "--estimator-gain", "10",
                            "--control-gain", "12", "--excitation-gain", "4"], capsys)
    assert code == 1
    line10 = next(ln for ln in out.splitlines() if ln.startswith("condition (10)"))
    assert "FAILS" in line10 and "beta < 1/T" in line10.split("FAILS")[1]


def test_simulate_without_terminal_distance_does_not_say_docked(tmp_path, capsys) -> None:
    toml = tmp_path / "noterm.toml"
    toml.write_text(
        'uav_start = [3.0, 4.0]\nduration = 30.0\n[params]\nperiod = 0.1\nmax_speed = 0.75\n'
        'estimator_gain = 10.0\ncontrol_gain = 5.0\nexcitation_gain = 4.0\nterminal_distance = 0.0\n'
    )
    code, out, _ = run_cli(["simulate", str(toml)], capsys)
    assert code == 0
    assert "RUNNING" in out
    labels = [ln.split("  ")[1].strip() if ln.startswith("  ") else "" for ln in out.splitlines()]
    assert "docked" not in labels
    assert any(ln.strip().startswith("within docking radius (d stays < ") for ln in out.splitlines()), out


def test_montecarlo_without_start_radius_says_scenario_start(capsys) -> None:
    code, out, _ = run_cli(["montecarlo", "fig2d", "--runs", "2", "--engine", "loop"], capsys)
    assert code == 0
    assert "nan" not in out.splitlines()[0] and "start scenario start" in out.splitlines()[0]
    code, out, _ = run_cli(["montecarlo", "fig2d", "--runs", "2", "--engine", "loop", "--start-radius", "5"],
                           capsys)
    assert "start radius 5 m" in out.splitlines()[0]


def test_simulate_with_terminal_distance_says_the_navigator_docked(capsys) -> None:
    # section6_experiment has d_eps = 1.5 m: "docked" is the navigator's DOCKED, by the one rule
    code, out, _ = run_cli(["simulate", "section6_experiment"], capsys)
    assert code == 0
    assert "docked (navigator DOCKED: range < d_eps = 1.5 m)  yes" in out
    assert "docking time (navigator declared DOCKED)" in out and "DOCKED" in out.splitlines()[-1]


def test_executor_options_are_named_as_options(tmp_path, capsys) -> None:
    out = str(tmp_path / "sw")
    sweep = ["sweep", "fig2d", "--grid", "excitation_gain=2:4:2", "--no-plots", "--out", out]
    code, _, err = run_cli([*sweep, "--workers", "2"], capsys)
    assert code == 2 and "--workers applies to --executor processes or --executor local" in err
    assert "executor='" not in err
    code, _, err = run_cli([*sweep, "--chunk-size", "0"], capsys)
    assert code == 2 and "--chunk-size must be >= 1" in err
    code, _, err = run_cli(["montecarlo", "fig2d", "--runs", "2", "--workers", "2"], capsys)
    assert code == 2 and "--workers applies to --executor" in err
    code, _, err = run_cli(["montecarlo", "fig2d", "--runs", "2", "--start-radius", "1e300"], capsys)
    assert code == 2 and "max_distance" in err


def test_montecarlo_says_what_docked_means(capsys) -> None:
    code, out, _ = run_cli(["montecarlo", "fig2d", "--runs", "3", "--start-radius", "10"], capsys)
    assert code == 0 and "docked means  true distance settles below 1 m" in out
    code, out, _ = run_cli(["montecarlo", "section6_experiment", "--runs", "2"], capsys)
    assert code == 0 and "docked means  navigator DOCKED: measured range < d_eps = 1.5 m" in out
