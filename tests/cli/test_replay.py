"""``rangedock replay``, run in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rangedock import load_scenario, simulate
from rangedock.cli import main

LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(load_scenario("fig2d")).to_csv(tmp_path_factory.mktemp("sim") / "fig2d.csv")


def test_replay_a_simulated_run_writes_json_and_plot(sim_csv: Path, tmp_path: Path, capsys) -> None:
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    assert main(["replay", str(sim_csv), "--json", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert data["estimator"] == "paper" and data["rejections"] == 0 and data["diverged"] is False
    assert data["final_error_m"] < 0.01 and data["median_error_second_half_m"] < 0.01
    assert png.stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "median error, second half" in printed and "diverged                  : no" in printed


def test_replay_real_slice_with_batch_fit(tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    assert main(["replay", str(LIAS), "--anchor", "1", "--estimator", "batch-fit", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["anchor"] == 1 and data["median_error_second_half_m"] < 0.3
    assert 0.0 < data["info"]["bias_m"] < 0.3


def test_odometry_noise_is_reproducible_from_the_seed(sim_csv: Path, tmp_path: Path) -> None:
    runs = []
    for i, seed in enumerate(("5", "5", "6")):
        out = tmp_path / f"{i}.json"
        assert main(["replay", str(sim_csv), "--odometry-noise", "0.01", "--seed", seed, "--json", str(out)]) == 0
        runs.append(json.loads(out.read_text())["final_error_m"])
    assert runs[0] == runs[1] != runs[2]


def test_input_errors_exit_2_with_a_message(tmp_path: Path, capsys) -> None:
    assert main(["replay", str(LIAS)]) == 2
    assert "holds anchors 1, 5; choose" in capsys.readouterr().err
    assert main(["replay", str(LIAS), "--anchor", "3"]) == 2
    assert "unknown anchor 3" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,dx_m,dy_m\n0,0,0\n")
    assert main(["replay", str(bad)]) == 2
    assert "missing column(s) range_m" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "absent.csv")]) == 2
    assert main(["replay", str(LIAS), "--anchor", "1", "--estimator", "nonsense"]) == 2
    assert "unknown estimator 'nonsense'" in capsys.readouterr().err


def test_a_log_without_anchor_column_says_the_log_not_anchor_none(tmp_path: Path, capsys) -> None:
    from rangedock.cli import main

    log = tmp_path / "one.csv"
    log.write_text("t_s,range_m,x_m,y_m\n0.0,5.0,0,0\n0.0,5.1,0.1,0\n", encoding="utf-8")
    assert main(["replay", str(log)]) == 2
    err = capsys.readouterr().err
    assert "the log has fewer than two ranges" in err and "anchor None" not in err


def test_a_folder_that_is_not_a_bag_is_named_as_such(tmp_path, capsys):
    from ._run import assert_one_line_error, run_cli

    folder = tmp_path / "dir.bag"
    folder.mkdir()
    code, out, err = run_cli(["replay", str(folder)], capsys)
    assert_one_line_error(code, err)
    assert f"{folder}: a folder, and not a ROS 2 bag (no metadata.yaml in it)" in err
    assert "CSV log" not in err.split(";")[0] and out == ""
