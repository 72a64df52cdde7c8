"""``rangedock reproduce``, in process (without figures, to stay fast)."""

from __future__ import annotations

import json

from rangedock.cli import main


def test_reproduce_writes_report_and_summary(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["reproduce", "--out", str(out), "--no-figures"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == (0 if summary["all_claims_hold"] else 1)
    assert code == 0
    stdout = capsys.readouterr().out
    n = len(summary["claims"])
    assert f"{n} of {n} claims shown" in stdout
    assert "outside the proven region of (9)-(10): fig2a, fig2b, journal_relative_c10" in stdout
    assert (out / "reproduction.md").read_text().startswith("# Reproduction")
    assert not (out / "figures").exists()
