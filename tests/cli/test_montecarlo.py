"""``rangedock montecarlo`` in-process: files written, summary printed, jobs-independent output."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest

from rangedock.cli import main


@pytest.fixture
def short_scenario(tmp_path):
    text = resources.files("rangedock.scenarios").joinpath("fig2d_realistic.toml").read_text("utf-8")
    path = tmp_path / "short.toml"
    path.write_text(text.replace("duration = 150.0", "duration = 30.0"), "utf-8")
    return path


def test_montecarlo_writes_summary_runs_and_plots(short_scenario, tmp_path, capsys):
    out = tmp_path / "mc"
    code = main(
        [
            "montecarlo",
            str(short_scenario),
            "--runs",
            "4",
            "--seed",
            "5",
            "--start-radius",
            "20",
            "--window",
            "10",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    printed = capsys.readouterr()
    assert code == 0
    assert "docked" in printed.out and "runs 4" in printed.out and "95% Wilson" in printed.out
    # no progress bar when asked not to (a first compile in this process is announced, and only that)
    assert [ln for ln in printed.err.splitlines() if not ln.startswith("compiling the batch kernels, once")] == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 4 and summary["seed"] == 5 and summary["start_radius"] == 20.0
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 4 and set(runs["status"]) <= {"DOCKED", "NOT_DOCKED", "FAULT", "ERROR"}
    assert (out / "histograms.png").stat().st_size > 1000 and (out / "cdf.png").stat().st_size > 1000


def test_results_do_not_depend_on_the_executor(short_scenario, tmp_path):
    for j, executor in ((1, []), (2, ["--executor", "processes", "--workers", "2"])):
        assert (
            main(
                [
                    "montecarlo",
                    str(short_scenario),
                    "-n",
                    "4",
                    "-s",
                    "9",
                    "--start-radius",
                    "30",
                    *executor,
                    "--out",
                    str(tmp_path / f"j{j}"),
                    "--no-plots",
                    "--no-progress",
                ]
            )
            == 0
        )
    assert (tmp_path / "j1" / "runs.csv").read_text() == (tmp_path / "j2" / "runs.csv").read_text()
    assert not (tmp_path / "j1" / "histograms.png").exists()


def test_progress_bar_goes_to_stderr(short_scenario, capsys):
    assert main(["montecarlo", str(short_scenario), "-n", "2", "--progress"]) == 0
    err = capsys.readouterr().err
    assert "2/2 runs" in err


def test_bad_input_exits_2(capsys):
    assert main(["montecarlo", "no_such_scenario", "-n", "2"]) == 2
    assert "no scenario 'no_such_scenario'" in capsys.readouterr().err
    assert main(["montecarlo", "fig2d", "-n", "0"]) == 2
    assert "runs must be an integer >= 1" in capsys.readouterr().err


def test_engine_flag_selects_and_reports_the_engine(capsys):
    from rangedock.cli import main

    assert main(["montecarlo", "fig2d", "--runs", "50", "--start-radius", "40", "--engine", "batch"]) == 0
    out = capsys.readouterr().out
    assert "engine batch" in out and "docked        50/50" in out
    assert main(["montecarlo", "fig2d_realistic", "--runs", "2", "--engine", "batch", "--estimator", "rls"]) == 2
    err = capsys.readouterr().err
    assert "--engine batch cannot run scenario" in err and "'rls'" in err and len(err.strip().splitlines()) == 1
    # realistic sensors and a compiled estimator: the batch engine by default (the per-world kernel)
    assert main(["montecarlo", "fig2d_realistic", "--runs", "20", "--start-radius", "30"]) == 0
    assert "engine batch" in capsys.readouterr().out
    assert main(["montecarlo", "fig2d_realistic", "--runs", "20", "--estimator", "recommended"]) == 0
    out = capsys.readouterr().out
    assert "estimator recommended  engine batch" in out and "runs with NaN 0" in out
    assert main(["montecarlo", "fig2d_realistic", "--runs", "3", "--estimator", "recommended",
                 "--engine", "loop"]) == 0
    assert "engine loop" in capsys.readouterr().out


def test_bad_seed_and_directory_arguments_exit_2_with_a_message(capsys, tmp_path):
    from rangedock.cli import main

    assert main(["simulate", "fig2d", "--seed", "-1"]) == 2
    assert "seed must be an integer >= 0" in capsys.readouterr().err
    assert main(["montecarlo", "fig2d_realistic", "--runs", "2", "--seed", "-1"]) == 2
    assert "seed must be an integer >= 0" in capsys.readouterr().err
    assert main(["replay", str(tmp_path)]) == 2  # a directory, not a log
    assert "error" in capsys.readouterr().err


@pytest.mark.slow
def test_a_first_call_that_compiles_says_so(tmp_path):
    """On an empty numba cache the command line announces the compile (issue 11), once, on stderr."""
    import os
    import subprocess
    import sys

    src = Path(__file__).resolve().parents[2] / "src"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(src))
    done = subprocess.run([sys.executable, "-m", "rangedock", "montecarlo", "fig2d", "--runs", "3", "--no-progress"],
                          env=env, capture_output=True, text=True, check=True)
    notices = [ln for ln in done.stderr.splitlines() if ln.startswith("compiling the batch kernels, once")]
    assert len(notices) == 1 and "docked" in done.stdout
    again = subprocess.run([sys.executable, "-m", "rangedock", "montecarlo", "fig2d", "--runs", "3", "--no-progress"],
                           env=env, capture_output=True, text=True, check=True)
    assert "compiling" not in again.stderr  # loaded from the cache this time


@pytest.mark.parametrize("engine", ["batch", "auto", "loop"])
def test_montecarlo_unknown_estimator_says_so_whatever_the_engine(engine, capsys):
    # not "...; pass --engine loop", which fails the same way
    assert main(["montecarlo", "fig2d_realistic", "--runs", "2", "--engine", engine, "--estimator", "nosuch"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown estimator 'nosuch'" in err and "paper" in err
    assert "--engine" not in err
