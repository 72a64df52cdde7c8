"""Where the suite's numba compiles go (JSON on stdout): CPU seconds per kernel and per test.

Runs pytest in this checkout (its .venv) on an empty numba cache, every suite process logging
each compile it makes (``tests/numba_once.py``, ``RANGEDOCK_COMPILE_LOG``), and adds the logs up:
the CPU seconds of all compiles, then per compiled function (its signatures and their own CPU
seconds, nested compiles not counted twice) and per test that first asked for them. What the
rangedock processes a test starts compile (a CLI command, a process pool, a Dask worker) is not
logged: only the suite's own processes are.

    python benchmarks/suite_compile.py [--numba-opt N] [--top 25] [--out F] [--update-doc] [-- PYTEST ARGS]
    python benchmarks/suite_compile.py --from-json --update-doc   # docs/testing.md's figures from the JSON

The default pytest arguments are the quick loop's (``-m "not sitl and not ros"``): the SITL
flights compile nothing of their own. ``--numba-opt N`` compiles at LLVM level N instead of the
suite's (``tests/numba_once.py`` SUITE_OPT). ``--update-doc`` writes docs/testing.md's block
(between its ``suite-compile`` markers) from a run of the quick loop at the suite's level.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from numba_once import LOG_VARIABLE  # noqa: E402 - the suite's own module
from suite_time import environment  # noqa: E402 - beside this script

QUICK = ["-m", "not sitl and not ros"]
RESULTS = REPO / "benchmarks" / "results" / "suite_compile.json"
DOC = REPO / "docs" / "testing.md"
START, END = "<!-- suite-compile:start -->", "<!-- suite-compile:end -->"


def read_logs(folder: Path) -> tuple[list[dict[str, Any]], int]:
    """Every compile line of every process's log in ``folder``, and how many lines could not be
    read (a process killed in the middle of one)."""
    rows, unreadable = [], 0
    for path in sorted(folder.glob("compile-*.jsonl")):
        for line in path.read_text(encoding="utf-8").splitlines():
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                unreadable += 1
    return rows, unreadable


def summarise(rows: Iterable[dict[str, Any]], top: int = 25) -> dict[str, Any]:
    """The compiles added up: in all, per function (largest first) and per test (largest first).
    A function's ``signatures`` are its compiles that succeeded; the CPU seconds count the failed
    attempts too (numba tries types that fail, an overload resolution, say)."""
    rows = list(rows)
    per_function: dict[str, dict[str, Any]] = collections.defaultdict(lambda: {"signatures": 0, "cpu_s": 0.0})
    per_test: collections.Counter[str] = collections.Counter()
    for r in rows:
        f = per_function[r["function"]]
        f["signatures"] += int(r.get("ok", True))
        f["cpu_s"] += r["own_s"]
        per_test[r["test"] or "(outside a test)"] += r["own_s"]
    functions = sorted(per_function.items(), key=lambda kv: -kv[1]["cpu_s"])
    return {
        "compiles": sum(int(r.get("ok", True)) for r in rows),
        "failed_attempts": sum(1 - int(r.get("ok", True)) for r in rows),
        "cpu_s": round(sum(r["own_s"] for r in rows), 1),
        "functions": len(per_function),
        "by_function": [{"function": name, "signatures": v["signatures"], "cpu_s": round(v["cpu_s"], 1)}
                        for name, v in functions[:top]],
        "by_test": [{"test": name, "cpu_s": round(s, 1)} for name, s in per_test.most_common(top)],
    }


def doc_block(report: dict[str, Any], shown: int = 5) -> str:
    """docs/testing.md's sentences from a passing run of the quick loop at the suite's level."""
    if report.get("pytest_args") != QUICK or report.get("numba_opt") is not None or report.get("exit_code") != 0:
        raise SystemExit("suite_compile: the docs' figures come from a passing run of the quick loop at the "
                         "suite's own level (no --numba-opt, no pytest arguments)")
    top = "; ".join(f"`{f['function'].rsplit('.', 1)[-1]}` {f['cpu_s']:.0f} s"
                    + (f" ({f['signatures']} signatures)" if f["signatures"] > 1 else "")
                    for f in report["by_function"][:shown])
    return (f"Measured by `benchmarks/suite_compile.py` ({report['cores']} cores, an empty cache): the quick "
            f"loop's own processes made {report['compiles']} compiles of {report['functions']} functions, "
            f"{report['cpu_s']:.0f} s of CPU in all, {report['wall_s']:.0f} s wall for the whole run. The "
            f"largest: {top}.")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="suite_compile.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--numba-opt", type=int, choices=range(4), metavar="N",
                    help="LLVM level of the compiles (NUMBA_OPT; default: the suite's own)")
    ap.add_argument("--top", type=int, default=25, help="how many functions and tests to list (default 25)")
    ap.add_argument("--out", type=Path, help=f"also write the JSON to this file (with --from-json: read it; "
                                              f"default {RESULTS.relative_to(REPO)})")
    ap.add_argument("--update-doc", action="store_true",
                    help=f"write docs/testing.md's block from the figures, and the JSON to --out (default "
                         f"{RESULTS.relative_to(REPO)}); neither when the run cannot give the docs' figures")
    ap.add_argument("--from-json", action="store_true", help="no run: the figures of --out")
    ap.add_argument("pytest_args", nargs="*", help=f"after --: pytest's arguments (default: {' '.join(QUICK)})")
    args = ap.parse_args(argv)
    if args.top < 1:
        ap.error(f"--top must be >= 1, got {args.top}")
    if args.from_json:
        args.out = args.out or RESULTS
        return args
    if not (REPO / ".venv" / "bin" / "python").exists():
        ap.error(f"needs the README's environment: no {REPO / '.venv' / 'bin' / 'python'}")
    if args.update_doc and args.out is None:
        args.out = RESULTS  # the block and the results it is made from, together
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    if args.from_json:
        from docblock import saved

        report = saved(args.out)
        if args.update_doc:
            _update_doc(doc_block(report))
        return report
    pytest_args = args.pytest_args or QUICK
    with tempfile.TemporaryDirectory(prefix="rangedock-suite-compile-") as tmp:
        env = {**environment(Path(tmp) / "cache", args.numba_opt), LOG_VARIABLE: str(Path(tmp) / "log")}
        start = time.monotonic()
        proc = subprocess.run([str(REPO / ".venv" / "bin" / "python"), "-m", "pytest", "-q", *pytest_args],
                              cwd=REPO, env=env, capture_output=True, text=True)
        report = {"benchmark": "suite_compile", "cores": os.cpu_count(), "pytest_args": pytest_args,
                  "numba_opt": args.numba_opt, "numba_cache": "empty", "exit_code": proc.returncode,
                  "wall_s": round(time.monotonic() - start, 1),
                  "closing_line": "".join([ln for ln in proc.stdout.splitlines() if ln.strip()][-1:]),
                  **_summary(Path(tmp) / "log", args.top)}
    text = json.dumps(report, indent=2)
    print(text)
    block = doc_block(report) if args.update_doc else None  # a refused run writes no file
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    if block is not None:
        _update_doc(block)
    return report


def _summary(folder: Path, top: int) -> dict[str, Any]:
    rows, unreadable = read_logs(folder)
    return {**summarise(rows, top), "unreadable_lines": unreadable}


def _update_doc(block: str) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from docblock import replace_block

    replace_block(DOC, START, END, block)


if __name__ == "__main__":
    sys.exit(0 if main()["exit_code"] == 0 else 1)
