"""How long the test suite takes (JSON on stdout): the README's test command, and the quick loop.

By default in a fresh clone of this checkout's HEAD (a temporary folder, removed after), as CI
runs it (.ci/run): the README's second command verbatim, timed in its two parts (the install,
then ``.venv/bin/python -m pytest``: every test, numba compiling its kernels from nothing), then
the quick loop of an edit, ``.venv/bin/python -m pytest -m "not sitl and not ros"``, in the same
clone (its kernels now cached, as on a developer's second run). ``--here`` times this checkout
and its .venv instead, without cloning or installing; ``--fresh-cache`` gives the quick loop an
empty numba cache too. The clone finds the SITL firmware and the shared data where this checkout
does (``RANGEDOCK_SHARED``, ``RANGEDOCK_ARDUPILOT_SITL``), so no test skips for want of them.

Each figure is wall time, with the machine's load average (``os.getloadavg``) before and after
it: on a shared machine other work adds to it, never subtracts. Each step also records the CPU
seconds of everything it ran (``cpu_seconds``), which others' load changes much less.

    python benchmarks/suite_time.py [--here] [--skip-full] [--skip-quick] [--fresh-cache] \\
        [--workers N] [--numba-opt N] [--out benchmarks/results/suite_time.json] [--update-doc]
    python benchmarks/suite_time.py --from-json --update-doc   # the README's figures from the JSON

``--update-doc`` writes the README's block (between its ``suite-time`` markers) from a run with
every step; a test that failed is said in it, beside the times. ``--workers N`` appends ``-n N``
to both pytest commands (not to the install): its figures are not the README's command's, and
are never written into the README; nor are those of ``--numba-opt N``, which compiles the suite's
numba kernels at LLVM level N instead of the suite's own (``tests/numba_once.py``). Each step
also records ``cpu_seconds``, the CPU time of everything it ran: on a shared machine the wall
time grows with others' load, the CPU time much less.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
RESULTS = REPO / "benchmarks" / "results" / "suite_time.json"
START, END = "<!-- suite-time:start -->", "<!-- suite-time:end -->"
QUICK_MARKERS = "not sitl and not ros"


def readme_test_command(readme: Path = README) -> str:
    """The README's test command: the line of its first code block that runs pytest."""
    text = readme.read_text(encoding="utf-8")
    block = re.search(r"```\n(.*?)```", text, re.S)
    lines = [line for line in (block.group(1).splitlines() if block else []) if "pytest" in line]
    if len(lines) != 1:
        raise SystemExit(f"suite_time: expected one pytest line in the first code block of {readme}, found {lines}")
    return lines[0].strip()


def commands(readme: Path = README) -> dict[str, str]:
    """The commands timed: ``install`` and ``full`` (the README's command, split before pytest)
    and ``quick`` (the quick loop), each run with ``bash -c`` in the checkout."""
    line = readme_test_command(readme)
    install, sep, test = line.rpartition(" && ")
    if not sep or "pytest" not in test or "pytest" in install:
        raise SystemExit(f"suite_time: the README's test command does not end in '&& ... pytest': {line!r}")
    return {"install": install, "full": test, "quick": f"{test} -m {shlex.quote(QUICK_MARKERS)}"}


def outcome(output: str) -> dict[str, int]:
    """The counts of pytest's closing line ("3 failed, 1400 passed, 2 skipped in 300.00s")."""
    lines = [ln for ln in output.splitlines() if re.search(r"\b(passed|failed|error|errors)\b", ln) and " in " in ln]
    counts: dict[str, int] = {}
    if lines:
        for n, what in re.findall(r"(\d+) (passed|failed|skipped|deselected|errors?|xfailed|xpassed|warnings?)",
                                  lines[-1]):
            counts[what.rstrip("s") if what in ("errors", "warnings") else what] = int(n)
    return counts


def with_workers(cmds: dict[str, str], workers: int | None) -> dict[str, str]:
    """``cmds`` with ``-n workers`` appended to the two pytest commands (None: as they are)."""
    if workers is None:
        return dict(cmds)
    return {**cmds, **{k: f"{cmds[k]} -n {workers}" for k in ("full", "quick")}}


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _children_cpu() -> float:
    """CPU seconds (user and system) of the children this process has waited for."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(command: str, cwd: Path, env: dict[str, str]) -> dict[str, Any]:
    """Run ``command`` (bash) in ``cwd``; its wall seconds, the CPU seconds of everything it ran
    (``cpu_seconds``: what a machine's cores must give it, whatever the load), exit code, counts and
    load."""
    before = _load()
    cpu = _children_cpu()
    start = time.monotonic()
    proc = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True, text=True)
    seconds = time.monotonic() - start
    cpu = _children_cpu() - cpu
    closing = [ln for ln in proc.stdout.splitlines() if ln.strip()][-1:]
    return {"command": command, "seconds": round(seconds, 1), "minutes": round(seconds / 60, 2),
            "cpu_seconds": round(cpu, 1),
            "exit_code": proc.returncode, "counts": outcome(proc.stdout), "closing_line": "".join(closing),
            "load_before": before, "load_after": _load(),
            **({"stdout_tail": proc.stdout[-3000:], "stderr_tail": proc.stderr[-2000:]} if proc.returncode else {})}


def environment(fresh_cache: Path | None, numba_opt: int | None = None) -> dict[str, str]:
    """The suite's environment: this process's, without its venv, PYTHONPATH and numba settings;
    ../shared's data and SITL where they are and none is given; ``fresh_cache`` as the numba
    cache and ``numba_opt`` as the level where given (else the suite's own, tests/numba_once.py)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONPATH", "NUMBA_CACHE_DIR", "NUMBA_OPT")}
    if numba_opt is not None:
        env["NUMBA_OPT"] = str(numba_opt)
    shared = REPO.parent / "shared"
    if "RANGEDOCK_SHARED" not in env and shared.is_dir():
        env["RANGEDOCK_SHARED"] = str(shared)
    sitl = Path(env.get("RANGEDOCK_SHARED", shared)) / "tools" / "ardupilot-sitl"
    if "RANGEDOCK_ARDUPILOT_SITL" not in env and sitl.is_dir():
        env["RANGEDOCK_ARDUPILOT_SITL"] = str(sitl)
    if fresh_cache is not None:
        env["NUMBA_CACHE_DIR"] = str(fresh_cache)
    return env


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="suite_time.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--here", action="store_true",
                    help="time this checkout and its .venv (no clone, no install)")
    ap.add_argument("--skip-full", action="store_true", help="do not time the whole suite")
    ap.add_argument("--skip-quick", action="store_true", help="do not time the quick loop")
    ap.add_argument("--fresh-cache", action="store_true",
                    help="an empty numba cache for every run (the full run of a clone always has one)")
    ap.add_argument("--out", type=Path, help=f"also write the JSON to this file (with --from-json: read it; "
                                              f"default {RESULTS.relative_to(REPO)})")
    ap.add_argument("--workers", type=int, metavar="N",
                    help="pytest-xdist workers (-n N appended to the timed commands; default: the README's -n auto)")
    ap.add_argument("--numba-opt", type=int, choices=range(4), metavar="N",
                    help="compile the suite's kernels at LLVM level N (NUMBA_OPT; default: the suite's own, "
                         "tests/numba_once.py SUITE_OPT); its figures are never written into the README")
    ap.add_argument("--update-doc", action="store_true",
                    help=f"write the README's block from the figures, and the JSON to --out (default "
                         f"{RESULTS.relative_to(REPO)}); neither when the figures are not the README's")
    ap.add_argument("--from-json", action="store_true", help="no run: the figures of --out")
    args = ap.parse_args(argv)
    if args.from_json:
        args.out = args.out or RESULTS
        return args
    if args.skip_full and args.skip_quick:
        ap.error("nothing to time: --skip-full and --skip-quick together")
    if args.workers is not None and args.workers < 0:
        ap.error(f"--workers must be >= 0, got {args.workers}")
    if args.workers is not None and args.update_doc:
        ap.error("--update-doc writes the README's command's figures: not with --workers")
    if args.numba_opt is not None and args.update_doc:
        ap.error("--update-doc writes the README's command's figures: not with --numba-opt")
    if args.here and not (REPO / ".venv" / "bin" / "python").exists():
        ap.error(f"--here needs the README's environment: no {REPO / '.venv' / 'bin' / 'python'}")
    if args.update_doc and args.out is None:
        args.out = RESULTS  # the block and the results it is made from, together
    return args


def _minutes(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s:02d} s" if m else f"{s} s"


def _counts(step: dict[str, Any]) -> str:
    c = step["counts"]
    return ", ".join(f"{c[k]} {k}" for k in ("failed", "error", "passed", "skipped") if c.get(k))


def doc_block(report: dict[str, Any]) -> str:
    """The README's sentences from a report with every step (a failed test is said, not hidden)."""
    if report.get("workers") is not None:
        raise SystemExit(f"suite_time: a run on {report['workers']} workers (--workers) is not the README's command")
    if report.get("numba_opt") is not None:
        raise SystemExit(f"suite_time: a run at NUMBA_OPT={report['numba_opt']} (--numba-opt) "
                         "is not the README's command")
    missing = [k for k in ("full", "quick") if k not in report]
    if missing or report.get("install", {}).get("exit_code", 0) != 0:
        raise SystemExit(f"suite_time: no README figures from a run that left out a step ({missing}) "
                         "or whose install failed")
    full, quick = report["full"], report["quick"]
    install = f"the install {_minutes(report['install']['seconds'])}, then " if "install" in report else ""
    return (f"Measured by `benchmarks/suite_time.py` ({report['where'].split(' of ')[0]}, {report['cores']} cores, "
            f"load average {full['load_before'][0]:g} at the start): {install}the whole suite "
            f"{_minutes(full['seconds'])} ({_counts(full)}, numba compiling from an empty cache), the quick loop "
            f"{_minutes(quick['seconds'])} ({_counts(quick)}).")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    if args.from_json:
        from docblock import saved

        report = saved(args.out)
        if args.update_doc:
            _update_readme(doc_block(report))
        return report
    cmds = with_workers(commands(), args.workers)
    report: dict[str, Any] = {"benchmark": "suite_time", "cores": os.cpu_count(), "python": sys.version.split()[0]}
    if args.workers is not None:
        report["workers"] = args.workers
    if args.numba_opt is not None:
        report["numba_opt"] = args.numba_opt
    with tempfile.TemporaryDirectory(prefix="rangedock-suite-time-") as tmp:
        work = Path(tmp)
        cache = work / "numba-cache"
        if args.here:
            where = REPO
            report["where"] = f"this checkout ({REPO})"
        else:
            where = work / "clone"
            subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(REPO), str(where)], check=True)
            head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], check=True, capture_output=True,
                                  text=True).stdout.strip()
            subprocess.run(["git", "-C", str(where), "checkout", "--quiet", head], check=True)
            report["where"] = f"a fresh clone of {head[:12]}"
            report["install"] = timed(cmds["install"], where, environment(None))
        runs = [name for name, skip in (("full", args.skip_full), ("quick", args.skip_quick)) if not skip]
        for name in runs:
            fresh = args.fresh_cache  # a clone's own cache (its .numba_cache) starts empty anyway
            if fresh:
                shutil.rmtree(cache, ignore_errors=True)
                cache.mkdir()
            report[name] = timed(cmds[name], where, environment(cache if fresh else None, args.numba_opt))
            report[name]["numba_cache"] = ("empty" if fresh or (name == runs[0] and not args.here)
                                           else "as left by the runs before")
    report["seconds"] = {name: report[name]["seconds"] for name in ("install", "full", "quick") if name in report}
    report["cpu_seconds"] = {name: report[name]["cpu_seconds"] for name in ("install", "full", "quick")
                             if name in report}
    text = json.dumps(report, indent=2)
    print(text)
    block = doc_block(report) if args.update_doc else None  # a refused report writes no file
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    if block is not None:
        _update_readme(block)
    return report


def _update_readme(block: str) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from docblock import replace_block

    replace_block(README, START, END, block)


if __name__ == "__main__":
    rep = main()
    sys.exit(max((rep[k]["exit_code"] for k in ("install", "full", "quick") if k in rep), default=0))
