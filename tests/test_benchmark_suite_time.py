"""benchmarks/suite_time.py: it times the README's own test command and the quick loop the README
names, and reads pytest's closing line (the suite itself is timed by running the script)."""

import pytest
from suite_time import (
    QUICK_MARKERS,
    README,
    RESULTS,
    commands,
    doc_block,
    outcome,
    parse_args,
    readme_test_command,
    with_workers,
)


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
    assert args.workers is None and parse_args(["--workers", "3"]).workers == 3
    assert args.numba_opt is None and parse_args(["--numba-opt", "3"]).numba_opt == 3


@pytest.mark.parametrize("argv", [["--skip-full", "--skip-quick"], ["--minutes", "3"], ["--workers", "-1"],
                                  ["--workers", "2", "--update-doc"], ["--numba-opt", "4"],
                                  ["--numba-opt", "3", "--update-doc"]])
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


def _step(seconds: float, code: int = 0, passed: int = 10) -> dict:  # type: ignore[type-arg]
    return {"seconds": seconds, "exit_code": code, "counts": {"passed": passed}, "load_before": [1.5, 2.0, 2.5]}


def test_the_readme_block_says_each_time_from_a_passing_run() -> None:
    report = {"where": "a fresh clone of 0123456789ab", "cores": 2, "install": _step(40.6),
              "full": _step(285.4, passed=1669), "quick": _step(111.7, passed=1619)}
    text = doc_block(report)
    assert "a fresh clone, 2 cores, load average 1.5" in text
    assert "the install 41 s" in text and "the whole suite 4 min 45 s (1669 passed, numba" in text
    assert "the quick loop 1 min 52 s (1619 passed)" in text


@pytest.mark.parametrize("broken", ["full", "quick"])
def test_a_failed_test_is_said_and_a_missing_step_refused(broken: str) -> None:
    report = {"where": "this checkout (/x)", "cores": 2, "full": _step(300.0), "quick": _step(100.0)}
    report[broken]["counts"] = {"failed": 1, "passed": 9}
    assert "(1 failed, 9 passed" in doc_block(report)
    del report[broken]
    with pytest.raises(SystemExit, match="left out"):
        doc_block(report)
    report[broken] = _step(1.0)
    report["install"] = _step(1.0, code=1)
    with pytest.raises(SystemExit, match="install failed"):
        doc_block(report)


def test_from_json_needs_no_run(tmp_path) -> None:  # type: ignore[no-untyped-def]
    args = parse_args(["--from-json", "--update-doc", "--out", str(tmp_path / "s.json")])
    assert args.from_json and args.update_doc and str(args.out).endswith("s.json")
    assert parse_args(["--from-json"]).out == RESULTS


def test_workers_go_on_the_pytest_commands_only_and_never_into_the_readme() -> None:
    cmds = commands()
    assert with_workers(cmds, None) == cmds
    three = with_workers(cmds, 3)
    assert three["install"] == cmds["install"]
    assert three["full"] == f"{cmds['full']} -n 3" and three["quick"] == f"{cmds['quick']} -n 3"
    report = {"where": "this checkout (x)", "cores": 2, "workers": 3, "full": _step(300.0), "quick": _step(100.0)}
    with pytest.raises(SystemExit, match="3 workers"):
        doc_block(report)


def test_a_numba_level_reaches_the_suite_and_never_the_readme(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from suite_time import environment

    monkeypatch.setenv("NUMBA_OPT", "2")  # the caller's own is not passed on: the suite picks its level
    assert "NUMBA_OPT" not in environment(None)
    assert environment(None, 3)["NUMBA_OPT"] == "3"
    report = {"where": "this checkout (x)", "cores": 2, "numba_opt": 3, "full": _step(300.0), "quick": _step(100.0)}
    with pytest.raises(SystemExit, match="NUMBA_OPT=3"):
        doc_block(report)


def test_the_cpu_seconds_of_a_step_are_its_childrens() -> None:
    import os
    import shlex
    import sys
    from pathlib import Path

    from suite_time import timed

    python = shlex.quote(sys.executable)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
    busy = timed(f"{python} -c 'import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass'",
                 Path.cwd(), env)
    idle = timed("sleep 0.3", Path.cwd(), env)
    assert busy["exit_code"] == 0 and busy["cpu_seconds"] >= 0.25
    assert idle["seconds"] >= 0.25 and idle["cpu_seconds"] < 0.1


@pytest.mark.parametrize("script", ["suite_time", "suite_compile"])
def test_from_json_of_a_missing_or_wrong_file_is_one_line(script, tmp_path) -> None:  # type: ignore[no-untyped-def]
    import importlib

    main = importlib.import_module(script).main
    with pytest.raises(SystemExit, match=r"^--from-json: cannot read .*missing\.json: .*No such file"):
        main(["--from-json", "--out", str(tmp_path / "missing.json")])
    (tmp_path / "torn.json").write_text('{"seconds": ')
    with pytest.raises(SystemExit, match=r"^--from-json: cannot read .*torn\.json: "):
        main(["--from-json", "--out", str(tmp_path / "torn.json")])
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(SystemExit, match=r"^--from-json: .*list\.json holds no saved report"):
        main(["--from-json", "--update-doc", "--out", str(tmp_path / "list.json")])


def test_update_doc_writes_the_results_file_or_nothing(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """--update-doc defaults --out to benchmarks/results/suite_time.json, so the README block and the
    results it came from are written together; a report the README cannot take writes neither."""
    import suite_time

    assert parse_args(["--update-doc"]).out == suite_time.RESULTS
    assert str(parse_args(["--update-doc", "--out", "x.json"]).out) == "x.json"
    assert parse_args(["--skip-quick"]).out is None
    step = {"seconds": 1.0, "cpu_seconds": 1.0, "exit_code": 0, "counts": {"passed": 1}, "closing_line": "",
            "load_before": [0.0, 0.0, 0.0], "load_after": [0.0, 0.0, 0.0]}
    monkeypatch.setattr(suite_time, "timed", lambda command, cwd, env: dict(step))
    readme = tmp_path / "README.md"
    readme.write_text(f"{suite_time.START}\nold\n{suite_time.END}\n")
    monkeypatch.setattr(suite_time, "README", readme)
    out = tmp_path / "s.json"
    with pytest.raises(SystemExit, match="left out a step"):  # the quick loop alone: not the README's figures
        suite_time.main(["--here", "--skip-full", "--update-doc", "--out", str(out)])
    assert not out.exists() and "old" in readme.read_text()
