"""Every sub-command turns bad input into one line on stderr and exit code 2 (issue 8, item 9), and
an internal error (a bug) into one line and exit code 3 (issue 23, item 6).

No traceback, whatever layer raised: argparse, the library's error classes, OSError, MemoryError,
UnicodeDecodeError for bad input; any other exception, a plain ValueError from inside numpy
included, is a bug. ``RANGEDOCK_DEBUG=1`` shows the traceback too, with the same exit code.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ._run import assert_one_line_error, run_cli

SRC = Path(__file__).resolve().parents[2] / "src"
PAPER = ["--period", "0.1", "--max-speed", "0.75", "--estimator-gain", "10", "--control-gain", "5",
         "--excitation-gain", "4"]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("bad")
    latin = d / "latin1.toml"
    latin.write_bytes(b"# caf\xe9\nduration = 10.0\n")
    log = d / "latin1.csv"
    log.write_bytes(b"t_s,range_m,dx_m,dy_m\n0,1,0,0\n# \xff\xfe\n1,1,0.1,0\n")
    notafolder = d / "plain-file"
    notafolder.write_text("x")
    good_log = d / "good.csv"
    good_log.write_text("t_s,range_m,dx_m,dy_m\n0,5,0,0\n1,4.9,0.1,0\n2,4.8,0.1,0\n3,4.7,0.1,0\n")
    return {"toml": str(latin), "log": str(log), "under_file": str(notafolder / "sub" / "x"),
            "good_log": str(good_log), "missing": str(d / "missing.csv")}


CASES = {
    "demo": [["--out", "{under_file}"], ["--bogus"]],
    "simulate": [
        ["no_such_case"], ["fig2d", "--duration", "abc"], ["fig2d", "--duration", "-1"], ["{toml}"],
        ["fig2d", "--duration", "1", "--csv", "{under_file}.csv"], ["fig2d", "--duration", "1", "--plot", "a.xyz"],
        ["fig2d", "--duration", "1e12"],
    ],
    "reproduce": [["--out", "{under_file}", "--no-figures"], ["--bogus"]],
    "check": [
        [*PAPER[:-1], "abc"], ["--period", "-1", *PAPER[2:]], [*PAPER[:2], "--max-speed", "1e300", *PAPER[4:]],
        [*PAPER, "--dimension", "4"], ["--period", "0.1"],
    ],
    "scenarios": [["--bogus"], ["extra"]],
    "montecarlo": [
        ["no_such_case"], ["fig2d", "--runs", "abc"], ["{toml}"], ["fig2d", "--runs", "2", "--estimator", "nope"],
        ["fig2d_realistic", "--runs", "2", "--engine", "batch", "--estimator", "rls"],
        ["fig2d", "--runs", "2", "--out", "{under_file}"],
    ],
    "sweep": [
        ["no_such_case", "--grid", "estimator_gain=10"], ["fig2d", "--grid", "gamma=1:2:3"], ["{toml}", "--grid",
        "estimator_gain=10"], ["fig2d", "--grid", "estimator_gain=10", "--runs-per-cell", "x"],
        ["fig2d", "--grid", "estimator_gain=10", "--out", "{under_file}"],
    ],
    "replay": [
        ["{missing}"], ["{log}"], ["{good_log}", "--anchor", "abc"], ["{good_log}", "--scenario", "no_such_case"],
        ["{good_log}", "--csv", "{under_file}.csv"], ["{good_log}", "--estimator", "nope"],
        ["{good_log}", "--max-speed", "1e300"], ["{good_log}", "--plot", "x.xyz"],
    ],
    # without rclpy: what to install; with it: the unknown parameter (both one line, exit 2)
    "ros2": [["--bogus"], ["--ros-args", "-p", "nonsense:=1"]],
    "fly": [
        ["--landmark-ned", "1,2,3"], ["--connect", "tcp:127.0.0.1:1", "--landmark-ned", "1,2"],
        ["--connect", "tcp:127.0.0.1:1", "--landmark-ned", "1,2,3", "--scenario", "{toml}"],
        ["--connect", "tcp:127.0.0.1:1", "--landmark-ned", "1,2,3", "--max-time", "-1"],
        ["--connect", "tcp:127.0.0.1:1", "--range-source", "radio"],
        ["--connect", "tcp:127.0.0.1:1", "--range-source", "uwb", "--uwb-port", "/dev/ttyUSB9"],
        ["--connect", "tcp:127.0.0.1:1", "--range-source", "uwb", "--uwb-port", "/dev/ttyUSB9", "--uwb-protocol",
         "nlink", "--anchor", "0", "--uwb-baud", "-9600"],
        ["--connect", "tcp:127.0.0.1:1", "--landmark-ned", "1,2,3", "--signing-key", "{missing}"],
    ],
    "signing": [
        ["setup", "--connect", "tcp:127.0.0.1:1", "--key-file", "{missing}"],
        ["setup", "--connect", "bogus:1", "--key-file", "{missing}"], ["bogus"],
    ],
    "campaign": [
        ["nowhere", "--flights", "2", "--out", "{under_file}"], ["section6_wind"], ["section6_wind", "--flights", "2"],
        ["section6_wind", "--flights", "0", "--out", "{under_file}"],
        ["{toml}", "--flights", "1", "--out", "{under_file}"],
        ["section6_wind", "--flights", "2", "--out", "{under_file}", "--no-plots"],
        ["section6_wind", "--flights", "2", "--out", "{under_file}", "--workers", "0"],
        ["section6_wind", "--flights", "2", "--out", "{under_file}", "--executor", "bogus"],
    ],
    "uwb": [
        ["decode", "{missing}", "--protocol", "nlink"], ["decode", "{log}", "--protocol", "zigbee"],
        ["decode", "{log}", "--protocol", "nlink", "--csv", "{under_file}.csv"],
        ["decode", "{log}", "--protocol", "nlink", "--json", "{log}"],
        ["record", "--port", "{missing}", "--protocol", "nlink", "--out", "{under_file}"],
        ["bridge", "--port", "{missing}", "--protocol", "dwm1001", "--anchor", "0x1g", "--connect", "tcp:127.0.0.1:1"],
        ["bridge", "--port", "{missing}", "--protocol", "nlink", "--anchor", "1", "--connect", "tcp:127.0.0.1:1"],
        ["bogus"],
    ],
}


def test_every_subcommand_is_covered() -> None:
    from rangedock.cli import _COMMANDS

    assert set(CASES) == set(_COMMANDS)


@pytest.mark.parametrize(
    "command, argv", [(c, a) for c, argvs in CASES.items() for a in argvs],
    ids=[f"{c}-{' '.join(a)}" for c, argvs in CASES.items() for a in argvs],
)
def test_bad_input_is_one_line_and_exit_2(command, argv, files, capsys) -> None:
    code, _, err = run_cli([command, *(a.format(**files) for a in argv)], capsys)
    assert_one_line_error(code, err)


def test_an_absurd_duration_names_the_problem(capsys) -> None:
    # the scenario layer bounds the duration (10^7 periods) before anything is allocated
    code, _, err = run_cli(["simulate", "fig2d", "--duration", "1e12"], capsys)
    assert_one_line_error(code, err)
    assert "duration" in err and "1e+12" in err


def test_memory_error_names_the_problem(capsys, monkeypatch) -> None:
    # a run that still does not fit in memory (e.g. a long duration on a small machine)
    import rangedock.cli.simulate as cli_simulate

    def out_of_memory(*args: object, **kwargs: object) -> None:
        raise MemoryError

    monkeypatch.setattr(cli_simulate, "simulate", out_of_memory)
    code, _, err = run_cli(["simulate", "fig2d", "--duration", "1e5"], capsys)
    assert_one_line_error(code, err)
    assert "memory" in err and "--duration" in err


def test_overflow_names_the_problem(capsys) -> None:
    code, _, err = run_cli(["check", *PAPER[:2], "--max-speed", "1e300", *PAPER[4:]], capsys)
    assert_one_line_error(code, err)


def test_debug_shows_the_traceback_and_keeps_the_exit_code(monkeypatch, capsys) -> None:
    monkeypatch.setenv("RANGEDOCK_DEBUG", "1")
    code, _, err = run_cli(["simulate", "no_such_case"], capsys)
    assert code == 2 and "Traceback (most recent call last)" in err and "ScenarioError" in err
    assert err.strip().splitlines()[-1].startswith("rangedock simulate: error: no scenario 'no_such_case'")


def test_an_unexpected_exception_is_one_line_saying_it_is_a_bug_and_exit_3(monkeypatch, capsys) -> None:
    import rangedock.cli.scenarios as mod

    def boom(*a, **k):
        raise TypeError("something internal")

    monkeypatch.setattr(mod, "list_scenarios", boom)
    code, _, err = run_cli(["scenarios"], capsys)
    assert code == 3, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "internal error: TypeError: something internal" in err and "a bug" in err and "RANGEDOCK_DEBUG=1" in err


#: ``python -c`` of a replay whose inside breaks as a bug in numpy would: numpy's own ValueError
#: (a broadcast of mismatched shapes), not one of rangedock's input errors.
_BUG = """
import sys
import numpy as np
import rangedock.replay

def broken(*args, **kwargs):
    return np.broadcast_to(np.zeros(2), (3,))

rangedock.replay.replay = broken
from rangedock.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_plain_value_error_from_inside_is_an_internal_error_not_bad_input(files) -> None:
    def run(*argv: str, **env: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-c", _BUG, *argv], capture_output=True, text=True, env=_env(**env),
                              timeout=300)

    bug = run("replay", files["good_log"])
    assert bug.returncode == 3, bug.stderr
    lines = bug.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in bug.stderr
    assert lines[0].startswith("rangedock replay: internal error: ValueError: ") and "a bug" in lines[0]
    shown = run("replay", files["good_log"], RANGEDOCK_DEBUG="1")
    assert shown.returncode == 3 and "Traceback (most recent call last)" in shown.stderr
    assert "broadcast_to" in shown.stderr and "ValueError" in shown.stderr
    # the same run on a crafted bad input: bad input, exit 2, one line naming the row and column
    bad = Path(files["good_log"]).with_name("not_a_number.csv")
    bad.write_text("t_s,range_m,dx_m,dy_m\n0,5,0,0\n1,4.9,0.1,0\n2,4,8,0.1,0\n")
    given = run("replay", str(bad))
    assert given.returncode == 2, given.stderr
    assert given.stderr.count("\n") == 1 and "Traceback" not in given.stderr
    assert "rangedock replay: error:" in given.stderr and "row 3" in given.stderr


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "RANGEDOCK_"))}
    env["PYTHONPATH"] = str(SRC)
    env.update(extra)
    return env


def test_broken_pipe_exits_quietly() -> None:
    r, w = os.pipe()
    os.close(r)  # every write to stdout fails with EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "rangedock", "scenarios", "-v"], stdout=w,
                              stderr=subprocess.PIPE, env=_env(), timeout=120)
    finally:
        os.close(w)
    assert proc.stderr.decode() == ""
    assert proc.returncode == 0


def test_unwritable_home_and_cache_still_runs_the_numba_kernel(tmp_path) -> None:
    pytest.importorskip("numba")
    import shutil

    pkg = tmp_path / "pkg"
    shutil.copytree(SRC / "rangedock", pkg / "rangedock", ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "rangedock" / "sim" / "batch" / "__pycache__").write_text("not a folder")  # no in-tree cache
    blocker = tmp_path / "blocker"
    blocker.write_text("a file: nothing can be created below it, not even by root")
    home = tmp_path / "ro-home"
    home.mkdir()
    home.chmod(0o500)
    if os.geteuid() == 0:  # root writes into read-only folders: point below a file instead
        home = blocker / "home"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = _env(HOME=str(home), XDG_CACHE_HOME=str(home / ".cache"), TMPDIR=str(tmp), PYTHONPATH=str(pkg))
    if "NUMBA_OPT" in os.environ:  # the suite's level: its cache is this test's own, in tmp
        env["NUMBA_OPT"] = os.environ["NUMBA_OPT"]
    proc = subprocess.run(
        [sys.executable, "-m", "rangedock", "sweep", "fig2d", "--grid", "estimator_gain=10", "--runs-per-cell",
         "1", "--out", str(tmp_path / "out"), "--no-plots"],
        capture_output=True, env=env, timeout=600, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr.decode()
    assert "Traceback" not in proc.stderr.decode()
    assert (tmp_path / "out" / "sweep.json").exists()
