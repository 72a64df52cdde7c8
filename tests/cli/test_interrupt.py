"""Ctrl-C is never lost (issue 22): real SIGINTs (and a SIGTERM) sent to a real ``rangedock``
process at several moments of every long command end it with exit 130 (143) and no file,
partial or staged; an interrupt Python swallows in a finalizer ("Exception ignored in ...
KeyboardInterrupt", as ``reproduce`` did) still ends the command with 130."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"

pytestmark = pytest.mark.slow


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RANGEDOCK_")}
    env.update(PYTHONPATH=str(SRC), PYTHONDONTWRITEBYTECODE="1")
    return env


def _everything(folder: Path) -> list[str]:
    """Every entry under ``folder``, hidden staging folders included."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _working(pid: int) -> bool:
    """True once the command has begun its work: ``main`` catches SIGTERM from there on
    (rangedock.cli._interrupt.installed), which /proc shows. Before it, the interpreter is still
    importing: on two busy cores that took past the first moment (1 s), and a Ctrl-C there is
    Python's own (a traceback, exit -2), not the command's. Without /proc: from the start."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True
    caught = next((line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), None)
    return caught is None or bool(int(caught, 16) >> (signal.SIGTERM - 1) & 1)


def _interrupt(argv: list[str], cwd: Path, after: float | str, sig: int = signal.SIGINT,
               folder: Path | None = None) -> subprocess.CompletedProcess:
    """``rangedock ARGV``, signalled ``after`` seconds into its work (see :func:`_working`), or, for
    ``after="writing"``, as soon as a first figure is in its staging folder under ``folder``."""
    proc = subprocess.Popen([sys.executable, "-m", "rangedock", *argv], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0
    while proc.poll() is None and not _working(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    if after == "writing":
        assert folder is not None
        while proc.poll() is None and not any(folder.rglob("*.png")) and time.monotonic() < deadline:
            time.sleep(0.005)
    else:
        time.sleep(after)
    assert proc.poll() is None, f"{argv[0]} ended before the signal at {after}: {proc.communicate()}"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


def _assert_interrupted(result: subprocess.CompletedProcess, out_dir: Path, code: int = 130) -> None:
    err = result.stderr
    assert result.returncode == code, err
    word = "terminated" if code == 143 else "interrupted"
    assert err.strip().splitlines()[-1] == f"rangedock {result.args[0]}: {word}", err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert _everything(out_dir) == []  # no output, partial or staged


@pytest.fixture(scope="module")
def long_log(tmp_path_factory) -> Path:
    """A 30000 s log (300,000 ranges): a 2000 s simulated run written fifteen times end to end,
    each copy later by the run's length, so replaying it takes many seconds while making it costs
    one short simulation. Reading it ends in numpy's parse, in C, where a Ctrl-C waits for the
    parse to return: with the log twice as long, as it was, a moment in the parse waited longer."""
    folder = tmp_path_factory.mktemp("log")
    subprocess.run([sys.executable, "-m", "rangedock", "simulate", "fig2d", "--duration", "2000", "--csv",
                    str(folder / "run.csv")], check=True, env=_env(), capture_output=True, timeout=300)
    header, *rows = (folder / "run.csv").read_text().splitlines()
    span = float(rows[-1].split(",", 1)[0]) + 0.1
    with (folder / "long.csv").open("w") as out:
        out.write(header + "\n")
        for copy in range(15):
            for row in rows:
                t, rest = row.split(",", 1)
                out.write(f"{float(t) + copy * span:.6f},{rest}\n")
    return folder / "long.csv"


# Each job runs well past its last moment on a fast machine (an uninterrupted run on the 2-core
# development machine: simulate 28 s, montecarlo 25 s, sweep 23 s, replay 11 s with a log twice as
# long as the one below, reproduce 8.5 s),
# so the signal always finds it working. An interrupted job costs only its moments, counted from
# the start of its work (_working), not of the interpreter: they are kept short (the suite pays
# for every second of them on its two cores). simulate, montecarlo, sweep and replay compute
# (replay first reads its log) for many seconds, then write their files at the end: two moments
# in their first seconds, as their work starts and a little later (a third, 3-4 s in, met the
# same computation again); their final write is not reached. reproduce computes its cases for
# a second or two, then writes a figure per case, the summary and the report into its staging
# folder: one moment meets the computation, the other the writing, as soon as its first figure
# is in the staging folder (a later one would meet the next figure's writing, the same code).
LONG = {
    # command: (argv with {o} the output folder, moments: seconds into its work, or "writing")
    "simulate": (["simulate", "fig2d", "--duration", "120000", "--csv", "{o}/run.csv"], (0.5, 2.0)),
    "montecarlo": (["montecarlo", "fig2d", "--runs", "1000", "--engine", "loop", "--out", "{o}/mc", "--no-plots"],
                   (0.5, 1.5)),
    "sweep": (["sweep", "fig2d", "--grid", "estimator_gain=1:300:30", "--grid", "excitation_gain=0.5:4:30",
               "--runs-per-cell", "300", "--kernel", "numpy", "--out", "{o}/sw", "--no-plots"], (0.5, 1.5)),
    "reproduce": (["reproduce", "--out", "{o}/rep"], (1.0, "writing")),
    "replay": (["replay", "{log}", "--json", "{o}/r.json", "--csv", "{o}/r.csv"], (0.5, 2.0)),
}


@pytest.mark.parametrize("command", LONG)
def test_ctrl_c_at_several_moments_exits_130_with_no_file(command, tmp_path, request) -> None:
    if command == "reproduce":
        pytest.importorskip("matplotlib")
    long_log = request.getfixturevalue("long_log") if command == "replay" else None  # made where replay runs
    argv, moments = LONG[command]
    for k, after in enumerate(moments):
        out = tmp_path / f"try{k}"
        out.mkdir()
        result = _interrupt([a.format(o=out, log=long_log) for a in argv], tmp_path, after, folder=out)
        _assert_interrupted(result, out)


def test_sigterm_exits_143_with_no_file(tmp_path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    result = _interrupt(["simulate", "fig2d", "--duration", "40000", "--csv", f"{out}/run.csv"], tmp_path, 1.5,
                        signal.SIGTERM)
    _assert_interrupted(result, out, code=143)


# A SIGINT that lands while Python runs a finalizer raises its KeyboardInterrupt there, where
# Python prints "Exception ignored in ..." and drops it. The object below raises the signal from
# its own __del__, so the interrupt lands in a finalizer every time.
_SWALLOWED = """
import signal, sys
import {module} as command
from rangedock.cli import main

class Finalized:
    def __del__(self):
        signal.raise_signal(signal.SIGINT)

work = command.{function}

def interrupted_in_a_finalizer(*args, **kwargs):
    Finalized()  # collected at once: the SIGINT arrives inside __del__
    return work(*args, **kwargs)

command.{function} = interrupted_in_a_finalizer
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize(("module", "function", "argv"), [
    ("rangedock.cli.simulate", "simulate", ["simulate", "fig2d", "--csv", "{o}/run.csv"]),
    ("rangedock.cli.reproduce", "reproduce", ["reproduce", "--no-figures", "--out", "{o}/rep"]),
    ("rangedock.analysis.montecarlo", "monte_carlo", ["montecarlo", "fig2d", "--runs", "2", "--out", "{o}/mc",
                                                       "--no-plots"]),
    ("rangedock.analysis.sweep", "sweep", ["sweep", "fig2d", "--grid", "estimator_gain=10", "--runs-per-cell", "1",
                                           "--kernel", "numpy", "--out", "{o}/sw", "--no-plots"]),
    ("rangedock.replay", "replay", ["replay", str(LIAS), "--anchor", "1", "--json", "{o}/r.json"]),
    ("rangedock.cli.demo", "simulate", ["demo", "--out", "{o}/demo"]),
])
def test_an_interrupt_swallowed_in_a_finalizer_is_not_lost(module, function, argv, tmp_path) -> None:
    if argv[0] == "demo":
        pytest.importorskip("matplotlib")
    out = tmp_path / "o"
    out.mkdir()
    script = _SWALLOWED.format(module=module, function=function)
    proc = subprocess.run([sys.executable, "-c", script, *(a.format(o=out) for a in argv)], cwd=tmp_path,
                          env=_env(), capture_output=True, text=True, timeout=300)
    result = subprocess.CompletedProcess(argv, proc.returncode, proc.stdout, proc.stderr)
    _assert_interrupted(result, out)
    assert proc.stdout == ""


_TAKEN_THEN_POSTED = """
import signal, sys, time
from rangedock.cli import _interrupt

class Finalized:
    def __del__(self):
        signal.raise_signal(signal.SIGINT)  # swallowed: the helper thread will post it again

with _interrupt.installed():
    try:
        Finalized()
        _interrupt.check()  # the command takes the interrupt itself first (as an output's check does)
    except KeyboardInterrupt:
        _interrupt.ending()
        time.sleep(0.2)  # the helper's post (20 ms later) must not land as a second interrupt
print("one interrupt")
"""


def test_an_interrupt_taken_before_its_repost_is_not_raised_twice() -> None:
    # CI once saw reproduce print "interrupted" and then die of SIGINT (exit -2): the swallowed
    # interrupt was taken by check() and the helper thread's post landed as a second one
    for _ in range(5):
        run = subprocess.run([sys.executable, "-c", _TAKEN_THEN_POSTED], capture_output=True, text=True,
                             env=_env(), timeout=60)
        assert run.returncode == 0 and run.stdout.strip() == "one interrupt", (run.returncode, run.stderr)
