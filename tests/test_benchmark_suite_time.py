"""benchmarks/suite_time.py: it times the README's own test command and the quick loop the README
names, and reads pytest's closing line (the suite itself is timed by running the script)."""

import pytest
from suite_time import QUICK_MARKERS, README, commands, outcome, parse_args, readme_test_command


def test_the_timed_commands_are_the_readmes() -> None:
    line = readme_test_command()
    cmds = commands()
    assert f"{cmds['install']} && {cmds['full']}" == line  # the README's second command, verbatim
    assert cmds["full"] == ".venv/bin/python -m pytest"
    assert cmds["quick"] == f".venv/bin/python -m pytest -m '{QUICK_MARKERS}'"
    assert f'pytest -m "{QUICK_MARKERS}"' in README.read_text(encoding="utf-8")  # the quick loop is documented


def test_a_readme_without_one_test_command_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    page = tmp_path / "README.md"
    page.write_text("# x\n\n```\npip install .\n```\n")
    with pytest.raises(SystemExit, match="expected one pytest line"):
        readme_test_command(page)
    page.write_text("```\n.venv/bin/python -m pytest\n```\n")
    with pytest.raises(SystemExit, match="does not end in"):
        commands(page)


def test_options() -> None:
    args = parse_args([])
    assert not (args.here or args.skip_full or args.skip_quick or args.fresh_cache) and args.out is None
    args = parse_args(["--skip-full", "--fresh-cache", "--out", "t.json"])
    assert args.skip_full and args.fresh_cache and str(args.out) == "t.json"


@pytest.mark.parametrize("argv", [["--skip-full", "--skip-quick"], ["--minutes", "3"]])
def test_bad_options_exit_2(argv, capsys) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert "suite_time.py" in capsys.readouterr().err


def test_the_counts_are_read_from_pytests_closing_line() -> None:
    out = ("....\n=== short test summary info ===\nFAILED tests/x.py::t\n"
           "1 failed, 1400 passed, 2 skipped, 3 deselected in 301.22s (0:05:01)\n")
    assert outcome(out) == {"failed": 1, "passed": 1400, "skipped": 2, "deselected": 3}
    assert outcome("12 passed, 1 error in 3.0s") == {"passed": 12, "error": 1}
    assert outcome("no tests ran in 0.01s") == {}
