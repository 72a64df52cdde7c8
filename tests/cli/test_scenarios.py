"""``rangedock scenarios`` and the tool's top level."""

from __future__ import annotations

import pytest

import rangedock as rd
from rangedock.cli import _COMMANDS, main


def test_scenarios_lists_every_shipped_one_with_its_reference(capsys):
    assert main(["scenarios"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert [ln.split()[0] for ln in lines] == rd.list_scenarios()
    by_name = {ln.split()[0]: ln for ln in lines}
    assert "IROS 2018 Fig. 2d" in by_name["fig2d"]
    assert "[outside (9)-(10)]" in by_name["fig2a"] and "[outside" not in by_name["fig2d"]
    assert captured.err == ""  # notes are not repeated for a listing


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


@pytest.mark.parametrize("command", _COMMANDS)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out) > 300
