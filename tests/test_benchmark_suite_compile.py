"""benchmarks/suite_compile.py and the compile log it reads (tests/numba_once.py log_compiles):
a real compile in a child process is logged once, with its nested compile apart, and the logs
add up per function and per test."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from suite_compile import QUICK, doc_block, parse_args, read_logs, summarise

pytest.importorskip("numba")

KERNELS = """
from numba import njit

@njit(cache=False)
def inner(x):
    return x * 2

@njit(cache=False)
def outer(x):
    return inner(x) + 1
"""

CALL = """
import sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import numba_once
numba_once.log_compiles(sys.argv[3])
import kernels
assert kernels.outer(3) == 7 and kernels.outer(4) == 9  # one compile: the second call reuses it
"""


def test_a_compile_is_logged_once_with_its_nested_one_apart(tmp_path: Path) -> None:
    (tmp_path / "kernels.py").write_text(textwrap.dedent(KERNELS))
    log = tmp_path / "log"
    env = {**os.environ, "PYTEST_CURRENT_TEST": "tests/x.py::test_y (call)"}
    subprocess.run([sys.executable, "-c", CALL, str(tmp_path), str(Path(__file__).parent), str(log)],
                   check=True, env=env, timeout=300)
    rows, unreadable = read_logs(log)
    assert unreadable == 0
    names = [r["function"] for r in rows]
    assert names.count("kernels.outer") == 1 and names.count("kernels.inner") == 1
    outer = next(r for r in rows if r["function"] == "kernels.outer")
    inner = next(r for r in rows if r["function"] == "kernels.inner")
    assert outer["types"] == "(int64,)" and outer["test"] == "tests/x.py::test_y"
    assert outer["ok"] is True and inner["ok"] is True
    # the nested compile is inside the outer's, and counted once: the outer's own time is the rest
    assert inner["own_s"] == inner["with_nested_s"] > 0
    assert outer["own_s"] == pytest.approx(outer["with_nested_s"] - inner["with_nested_s"], abs=3e-4)
    assert outer["own_s"] > 0


def test_the_logs_add_up_per_function_and_per_test(tmp_path: Path) -> None:
    rows = [{"function": "k.a", "types": "(int64,)", "own_s": 2.0, "with_nested_s": 3.0, "test": "t1"},
            {"function": "k.a", "types": "(float64,)", "own_s": 4.0, "with_nested_s": 4.0, "test": "t2"},
            {"function": "k.b", "types": "(int64,)", "own_s": 1.0, "with_nested_s": 1.0, "test": "t1"},
            {"function": "k.c", "types": "()", "own_s": 0.5, "with_nested_s": 0.5, "test": ""}]
    (tmp_path / "compile-1.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows[:2]))
    (tmp_path / "compile-2.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows[2:]) + "\n"
                                              + '{"function": "k.d", "own')  # a process killed mid-line
    read, unreadable = read_logs(tmp_path)
    assert len(read) == 4 and unreadable == 1
    s = summarise(read, top=2)
    assert s["compiles"] == 4 and s["failed_attempts"] == 0 and s["cpu_s"] == 7.5 and s["functions"] == 3
    assert s["by_function"] == [{"function": "k.a", "signatures": 2, "cpu_s": 6.0},
                                {"function": "k.b", "signatures": 1, "cpu_s": 1.0}]
    assert s["by_test"] == [{"test": "t2", "cpu_s": 4.0}, {"test": "t1", "cpu_s": 3.0}]
    assert summarise([], top=3)["cpu_s"] == 0
    failed = summarise([*rows, {**rows[2], "ok": False, "own_s": 0.25}], top=3)  # a failed try: CPU, no signature
    assert failed["compiles"] == 4 and failed["failed_attempts"] == 1 and failed["cpu_s"] == 7.8
    assert failed["by_function"][1] == {"function": "k.b", "signatures": 1, "cpu_s": 1.2}


def test_options(capsys: pytest.CaptureFixture[str]) -> None:
    args = parse_args(["--numba-opt", "3", "--", "tests/test_gate.py"])
    assert args.numba_opt == 3 and args.pytest_args == ["tests/test_gate.py"] and args.top == 25
    for bad in (["--numba-opt", "5"], ["--top", "0"]):
        with pytest.raises(SystemExit) as exc:
            parse_args(bad)
        assert exc.value.code == 2
    assert "suite_compile.py" in capsys.readouterr().err


def test_the_docs_block_comes_from_a_passing_quick_loop_at_the_suites_level() -> None:
    s = summarise([{"function": "m.run_batch", "types": "(a,)", "own_s": 9.6, "with_nested_s": 9.6, "test": "t"},
                   {"function": "m.run_batch", "types": "(b,)", "own_s": 5.0, "with_nested_s": 5.0, "test": "t"},
                   {"function": "m._gn", "types": "(c,)", "own_s": 2.2, "with_nested_s": 2.2, "test": "u"}])
    report = {"cores": 2, "pytest_args": QUICK, "numba_opt": None, "exit_code": 0, "wall_s": 250.0, **s}
    text = doc_block(report)
    assert "3 compiles of 2 functions, 17 s of CPU in all, 250 s wall" in text
    assert "`run_batch` 15 s (2 signatures); `_gn` 2 s." in text
    for bad in ({"numba_opt": 3}, {"exit_code": 1}, {"pytest_args": ["tests/x.py"]}):
        with pytest.raises(SystemExit, match="passing run of the quick loop"):
            doc_block({**report, **bad})


def test_the_docs_block_is_the_stored_runs() -> None:
    """docs/testing.md says what benchmarks/results/suite_compile.json holds (--from-json --update-doc)."""
    from suite_compile import DOC, END, RESULTS, START

    report = json.loads(RESULTS.read_text(encoding="utf-8"))
    text = DOC.read_text(encoding="utf-8")
    assert text.split(START, 1)[1].split(END, 1)[0].strip() == doc_block(report)


def test_update_doc_writes_the_results_file_or_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--update-doc defaults --out to benchmarks/results/suite_compile.json, so the docs block and the
    results it came from are written together; a run the docs cannot take (a failing one) writes neither."""
    import suite_compile

    assert parse_args(["--update-doc"]).out == suite_compile.RESULTS
    assert parse_args([]).out is None
    monkeypatch.setattr(suite_compile.subprocess, "run",
                        lambda *a, **k: subprocess.CompletedProcess(a, 1, "1 failed in 1.0s\n", ""))
    doc = tmp_path / "testing.md"
    doc.write_text(f"{suite_compile.START}\nold\n{suite_compile.END}\n")
    monkeypatch.setattr(suite_compile, "DOC", doc)
    out = tmp_path / "c.json"
    with pytest.raises(SystemExit, match="passing run"):
        suite_compile.main(["--update-doc", "--out", str(out)])
    assert not out.exists() and "old" in doc.read_text()
