"""One vocabulary across the sub-commands; outputs that describe themselves (issue 8, items 14-15)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rangedock import load_scenario, simulate
from rangedock.cli import _COMMANDS, build_parser

from ._run import assert_one_line_error, run_cli


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize("command", _COMMANDS)
def test_every_help_states_the_exit_codes(command, capsys) -> None:
    text = _help(command, capsys)
    assert "Exit code 0" in text and "2 for bad usage or input" in text


@pytest.mark.parametrize("command", _COMMANDS)
def test_no_short_options_beyond_help_and_verbose(command, capsys) -> None:
    parser = build_parser()._subparsers._group_actions[0].choices[command]  # type: ignore[union-attr]
    shorts = {s for a in parser._actions if a.help != "==SUPPRESS==" for s in a.option_strings
              if not s.startswith("--")}
    assert shorts <= {"-h", "-v"}, shorts


def test_montecarlo_old_short_options_still_work(capsys) -> None:
    code, out, _ = run_cli(["montecarlo", "fig2d", "-n", "2", "-s", "3", "--engine", "loop"], capsys)
    assert code == 0 and "runs 2  seed 3" in out


def test_simulate_csv_is_the_file_and_out_a_folder(tmp_path, capsys) -> None:
    assert "--csv FILE" in _help("simulate", capsys) and "--out DIR" in _help("simulate", capsys)
    path = tmp_path / "csv.csv"
    code, out, _ = run_cli(["simulate", "fig3", "--duration", "2", "--csv", str(path)], capsys)
    assert code == 0 and path.exists() and f"trajectory written to {path}" in out
    # --out names a folder, as in every other command: a file name is refused, pointing at --csv
    code, out, err = run_cli(["simulate", "fig3", "--duration", "2", "--out", str(tmp_path / "o.csv")], capsys)
    assert_one_line_error(code, err)
    assert f"--csv {tmp_path / 'o.csv'}" in err and not (tmp_path / "o.csv").exists()


def test_simulate_csv_epilog_documents_the_status_codes(capsys) -> None:
    text = _help("simulate", capsys)
    assert "status" in text and "0 WAITING" in text and "1 RUNNING" in text and "2 DOCKED" in text
    assert "3 FAULT" in text


def test_the_status_codes_in_the_epilog_are_the_library_codes() -> None:
    from rangedock.cli.simulate import STATUS_LEGEND
    from rangedock.sim.trajectory import STATUS_CODES

    assert STATUS_LEGEND == ", ".join(f"{v} {k.name}" for k, v in sorted(STATUS_CODES.items(), key=lambda kv: kv[1]))


def test_sweep_no_plots_needs_no_matplotlib(tmp_path, monkeypatch, capsys) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    out_dir = tmp_path / "sw"
    code, _, err = run_cli(["sweep", "fig2d", "--grid", "estimator_gain=10", "--runs-per-cell", "1",
                            "--kernel", "numpy", "--out", str(out_dir), "--no-plots"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out_dir.iterdir()) == ["sweep.csv", "sweep.json"]


def test_montecarlo_outside_the_proven_region_prints_a_note_not_a_warning(capsys) -> None:
    code, _, err = run_cli(["montecarlo", "fig2a", "--runs", "2", "--engine", "loop"], capsys)
    assert code == 0
    assert "note: scenario 'fig2a' is outside the region where Theorem IV.1 is proven" in err
    assert "ParameterWarning" not in err and ".py" not in err


def test_sweep_note_is_the_same_as_simulate(tmp_path, capsys) -> None:
    code, _, err = run_cli(["sweep", "fig2a", "--grid", "estimator_gain=10", "--runs-per-cell", "1",
                            "--kernel", "numpy", "--out", str(tmp_path), "--no-plots"], capsys)
    assert code == 0
    assert "note: scenario 'fig2a' is outside the region where Theorem IV.1 is proven: condition (10)" in err


def test_engine_error_names_the_option(capsys) -> None:
    code, _, err = run_cli(["montecarlo", "fig2d_realistic", "--runs", "2", "--engine", "batch", "--estimator", "rls"],
                           capsys)  # rls has no compiled core (the realistic sensors alone fly in the batch engine)
    assert_one_line_error(code, err)
    assert "--engine loop" in err and "engine=" not in err and "rangedock.simulate" not in err


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(load_scenario("fig2d")).to_csv(tmp_path_factory.mktemp("sim") / "fig2d.csv")


def test_replay_takes_params_from_a_scenario(sim_csv, tmp_path, capsys) -> None:
    out = tmp_path / "r.json"
    code, _, err = run_cli(["replay", str(sim_csv), "--scenario", "fig2d", "--json", str(out)], capsys)
    assert code == 0, err
    params = json.loads(out.read_text())["params"]
    sc = load_scenario("fig2d").params
    assert params["period"] == sc.period and params["estimator_gain"] == sc.estimator_gain
    assert params["terminal_distance"] == 0.0  # a replay never stops estimating


def test_replay_takes_the_gain_options_of_check(sim_csv, tmp_path, capsys) -> None:
    out = tmp_path / "r.json"
    code, _, err = run_cli(["replay", str(sim_csv), "--scenario", "fig2d", "--estimator-gain", "3",
                            "--json", str(out)], capsys)
    assert code == 0, err
    assert json.loads(out.read_text())["params"]["estimator_gain"] == 3.0
    text = _help("replay", capsys)
    assert "--estimator-gain ALPHA" in text and "--control-gain BETA" in text and "--scenario" in text


def test_replay_writes_its_time_series(sim_csv, tmp_path, capsys) -> None:
    out = tmp_path / "series.csv"
    code, printed, _ = run_cli(["replay", str(sim_csv), "--csv", str(out)], capsys)
    assert code == 0 and f"time series written to {out}" in printed
    header = out.read_text().splitlines()[0].split(",")
    for col in ("t_s", "range_m", "qhat_x_m", "qhat_y_m", "landmark_estimate_x_m", "true_landmark_x_m",
                "error_m", "accepted"):
        assert col in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == simulate(load_scenario("fig2d")).n_steps + 1


def test_replay_result_columns_and_dataframe(sim_csv) -> None:
    from rangedock.replay import replay

    res = replay(sim_csv)
    cols = res.columns()
    assert list(cols)[:2] == ["t_s", "range_m"]
    np.testing.assert_array_equal(cols["error_m"], res.error)
    np.testing.assert_array_equal(cols["qhat_y_m"], res.estimate[:, 1])
    pd = pytest.importorskip("pandas")
    df = res.to_dataframe()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == list(cols) and len(df) == res.t.shape[0]


def test_replay_of_a_simulate_csv_still_reads_it(tmp_path, capsys) -> None:
    csv = tmp_path / "t.csv"
    assert run_cli(["simulate", "fig2d", "--duration", "20", "--csv", str(csv)], capsys)[0] == 0
    code, out, err = run_cli(["replay", str(csv)], capsys)
    assert code == 0, err


def test_reproduce_report_names_the_command_actually_run(tmp_path, capsys) -> None:
    out = tmp_path / "elsewhere"
    code, _, _ = run_cli(["reproduce", "--out", str(out), "--no-figures"], capsys)
    assert code == 0
    report = (out / "reproduction.md").read_text()
    assert f"Generated by `rangedock reproduce --out {out} --no-figures`" in report
    assert json.loads((out / "summary.json").read_text())["command"] == f"rangedock reproduce --out {out} --no-figures"
