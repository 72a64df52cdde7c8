"""Files the CLI writes: all or nothing, plot support checked before running (issue 8, items 10-11)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ._run import assert_one_line_error, run_cli

SRC = Path(__file__).resolve().parents[2] / "src"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def no_matplotlib(monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def test_simulate_without_matplotlib_fails_before_running_and_writes_nothing(tmp_path, no_matplotlib, capsys):
    code, out, err = run_cli(["simulate", "fig3", "--duration", "5", "--csv", str(tmp_path / "a.csv"),
                              "--plot", str(tmp_path / "a.png")], capsys)
    assert_one_line_error(code, err)
    assert "matplotlib" in err and out == ""
    assert _leftovers(tmp_path) == []


def test_montecarlo_without_matplotlib_fails_before_the_batch(tmp_path, no_matplotlib, capsys):
    out_dir = tmp_path / "mc"
    code, out, err = run_cli(["montecarlo", "fig2d", "--runs", "2", "--out", str(out_dir)], capsys)
    assert_one_line_error(code, err)
    assert "--no-plots" in err and out == "" and not out_dir.exists()


def test_reproduce_without_matplotlib_fails_before_running(tmp_path, no_matplotlib, capsys):
    code, out, err = run_cli(["reproduce", "--out", str(tmp_path / "rep")], capsys)
    assert_one_line_error(code, err)
    assert "--no-figures" in err and not (tmp_path / "rep").exists()


def test_montecarlo_summary_does_not_stay_behind_when_runs_csv_fails(tmp_path, monkeypatch, capsys):
    from rangedock.analysis.montecarlo import MonteCarloResult

    def full_disk(self, path):
        Path(path).write_text("partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(MonteCarloResult, "write_csv", full_disk)
    out_dir = tmp_path / "mc"
    code, _, err = run_cli(["montecarlo", "fig2d", "--runs", "2", "--out", str(out_dir), "--no-plots"], capsys)
    assert_one_line_error(code, err)
    assert "No space left on device" in err
    assert not out_dir.exists()


def test_sweep_json_does_not_stay_behind_when_the_csv_fails(tmp_path, monkeypatch, capsys):
    from rangedock.analysis.sweep import SweepResult

    def full_disk(self, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SweepResult, "to_csv", full_disk)
    out_dir = tmp_path / "sw"
    out_dir.mkdir()  # an existing folder keeps what it had, and gets nothing new
    (out_dir / "keep.txt").write_text("mine")
    code, _, err = run_cli(["sweep", "fig2d", "--grid", "estimator_gain=10", "--runs-per-cell", "1",
                            "--kernel", "numpy", "--out", str(out_dir), "--no-plots"], capsys)
    assert_one_line_error(code, err)
    assert _leftovers(out_dir) == ["keep.txt"]


def test_reproduce_leaves_no_folder_when_writing_fails(tmp_path, monkeypatch, capsys, reproduce_once):
    from rangedock.paper.reproduce import Reproduction

    def fails(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Reproduction, "metrics_table", fails)
    code, _, err = run_cli(["reproduce", "--out", str(tmp_path / "rep"), "--no-figures"], capsys)
    assert_one_line_error(code, err)
    assert _leftovers(tmp_path) == []


def test_simulate_csv_under_a_file_size_limit_leaves_no_truncated_file(tmp_path):
    resource = pytest.importorskip("resource")
    limit = 64 * 1024

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {k: v for k, v in os.environ.items() if not k.startswith("RANGEDOCK_")}
    env["PYTHONPATH"] = str(SRC)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    proc = subprocess.run([sys.executable, "-m", "rangedock", "simulate", "fig2d", "--csv", "big.csv"],
                          cwd=tmp_path, env=env, capture_output=True, preexec_fn=small_files, timeout=300)
    err = proc.stderr.decode()
    assert_one_line_error(proc.returncode, err)
    assert "big.csv" in err
    assert _leftovers(tmp_path) == []


@pytest.fixture
def mpl():
    return pytest.importorskip("matplotlib")


def test_plot_into_an_existing_folder_is_named_after_the_scenario(tmp_path, mpl, capsys):
    code, out, _ = run_cli(["simulate", "fig3", "--duration", "5", "--plot", str(tmp_path)], capsys)
    assert code == 0
    png = tmp_path / "fig3.png"
    assert png.read_bytes()[:8] == PNG
    assert f"figure written to {png}" in out
    assert not Path(str(tmp_path) + ".png").exists()


def test_plot_without_suffix_gets_png_and_reports_the_real_path(tmp_path, mpl, capsys):
    code, out, _ = run_cli(["simulate", "fig3", "--duration", "5", "--plot", str(tmp_path / "myfig")], capsys)
    assert code == 0
    assert (tmp_path / "myfig.png").read_bytes()[:8] == PNG
    assert f"figure written to {tmp_path / 'myfig.png'}" in out


def test_plot_with_another_supported_suffix_uses_that_format(tmp_path, mpl, capsys):
    code, _, _ = run_cli(["simulate", "fig3", "--duration", "5", "--plot", str(tmp_path / "f.svg")], capsys)
    assert code == 0
    assert b"<svg" in (tmp_path / "f.svg").read_bytes()[:500]


def test_plot_with_an_unsupported_suffix_lists_the_formats(tmp_path, mpl, capsys):
    code, out, err = run_cli(["simulate", "fig3", "--duration", "5", "--csv", str(tmp_path / "a.csv"),
                              "--plot", str(tmp_path / "x.xyz")], capsys)
    assert_one_line_error(code, err)
    assert "xyz" in err and "png" in err and "pdf" in err and "svg" in err
    assert out == "" and _leftovers(tmp_path) == []


def test_plot_into_a_missing_folder_fails_before_running(tmp_path, mpl, capsys):
    code, out, err = run_cli(["simulate", "fig3", "--plot", str(tmp_path / "nope" / "a.png")], capsys)
    assert_one_line_error(code, err)
    assert "nope" in err and out == ""


def test_written_files_have_normal_permissions(tmp_path, capsys):
    code, _, _ = run_cli(["simulate", "fig3", "--duration", "2", "--csv", str(tmp_path / "a.csv")], capsys)
    assert code == 0
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a.csv").stat().st_mode & 0o777 == 0o666 & ~mask
    assert _leftovers(tmp_path) == ["a.csv"]


def test_a_failing_figure_of_reproduce_is_named_by_its_place_in_out(tmp_path, mpl, monkeypatch, capsys,
                                                                   reproduce_once):
    from matplotlib.figure import Figure

    def full_disk(self, fname, *args, **kwargs):
        raise OSError(28, "No space left on device", str(fname))

    monkeypatch.setattr(Figure, "savefig", full_disk)
    out = tmp_path / "rep"
    code, _, err = run_cli(["reproduce", "--out", str(out)], capsys)
    assert_one_line_error(code, err)
    assert f"{out}/figures/fig2_states.png: No space left on device" in err
    assert ".tmp" not in err and _leftovers(tmp_path) == []
