"""``rangedock demo``: prints the Fig. 2d summary and writes its PNG where it says."""

from __future__ import annotations

import pytest

from rangedock.cli import main


def test_demo_writes_png_and_says_where(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    png = out / "rangedock-demo-fig2d.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    stdout = capsys.readouterr().out
    assert str(png.resolve()) in stdout
    assert "fig2d (IROS 2018 Fig. 2d)" in stdout
    line = next(ln for ln in stdout.splitlines() if "docking time" in ln)
    assert float(line.split()[-2]) < 150.0  # docked within the run
