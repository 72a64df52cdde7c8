"""``rangedock sweep`` in-process: files written, summary printed, bad grids rejected with exit 2."""

from __future__ import annotations

import json

import pytest

from rangedock.cli import main


def test_sweep_writes_maps_json_csv_and_prints_a_summary(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    code = main([
        "sweep", "fig2d", "--grid", "estimator_gain=10,400", "--grid", "excitation_gain=2:6:3",
        "--runs-per-cell", "2", "--start-radius", "3", "--seed", "5", "--chunk-size", "5", "--out", str(out),
        "--progress",
    ])
    assert code == 0
    for name in ("success_rate.png", "time_ratio.png", "final_error.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = json.loads((out / "sweep.json").read_text())
    assert table["parameters"] == ["estimator_gain", "excitation_gain"]
    assert table["values"] == [[10.0, 400.0], [2.0, 4.0, 6.0]]
    assert table["runs_per_cell"] == 2 and table["seed"] == 5 and table["start_radius"] == 3.0
    assert table["cells"]["holds_conditions"] == [[True, True, False], [False, False, False]]
    assert len((out / "sweep.csv").read_text().splitlines()) == 1 + 6
    captured = capsys.readouterr()
    assert "6 cells x 2 runs = 12 worlds" in captured.out
    assert "(9)-(10) hold in 2 of 6 cells" in captured.out
    assert "12/12 runs" in captured.err  # the progress bar, forced on


def test_unknown_parameter_is_a_usage_error(tmp_path, capsys) -> None:
    code = main(["sweep", "fig2d", "--grid", "gamma=1:2:3", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "unknown sweep parameter 'gamma'" in err and "estimator_gain" in err and "control_gain" in err
    assert not (tmp_path / "sweep.json").exists()


def test_malformed_spec_and_bad_scheduler(tmp_path, capsys) -> None:
    assert main(["sweep", "fig2d", "--grid", "estimator_gain=1:300", "--out", str(tmp_path)]) == 2
    assert "START:STOP:COUNT" in capsys.readouterr().err
    assert main(["sweep", "fig2d", "--grid", "estimator_gain=10", "--executor", "http://x", "--out",
                 str(tmp_path)]) == 2
    assert "tcp://HOST:PORT" in capsys.readouterr().err


def test_help_explains_the_grid_syntax(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "NAME=START:STOP:COUNT" in text and "--executor" in text and "--runs-per-cell" in text


def test_out_of_memory_names_only_options_sweep_has(tmp_path, monkeypatch, capsys):
    from rangedock.analysis import sweep as sweep_module

    from ._run import assert_one_line_error, run_cli

    def too_big(*args, **kwargs):
        raise MemoryError("Unable to allocate 9.3 TiB for an array with shape (1250000000000,)")

    monkeypatch.setattr(sweep_module, "sweep", too_big)
    code, _, err = run_cli(["sweep", "fig2d", "--grid", "estimator_gain=10", "--out", str(tmp_path / "sw"),
                            "--no-plots"], capsys)
    assert_one_line_error(code, err)
    assert "out of memory" in err and "--runs-per-cell" in err and "--chunk-size" in err
    assert "--duration" not in err  # sweep has no --duration
    assert not (tmp_path / "sw").exists()
