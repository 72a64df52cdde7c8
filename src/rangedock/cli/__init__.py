"""The ``rangedock`` command-line tool: argument parsing and printing only, no mathematics.

Each sub-command lives in its own module of this package with a ``register(subparsers)``
function that adds its parser and sets ``func`` (called with the parsed arguments, returning
the exit code). Add a module's name to ``_COMMANDS`` to make it part of the tool.

Exit codes: 0 success, 1 a result that is "no" (``check``: a condition fails; ``reproduce``: a
claim is not shown), 2 bad usage or input, 3 an internal error (a bug). Every failure is one line
on stderr naming the problem; with ``RANGEDOCK_DEBUG=1`` in the environment the traceback comes
first, and the exit code is the same.

Bad input is told apart from a bug by its type, never by ``ValueError`` alone: the readers and
checks of the input raise rangedock's own errors (:mod:`rangedock.errors`: ``ParameterError``,
``LogError``, ...) at the boundary where the input is read, the command line its ``CLIError``, the
system an ``OSError``, a missing extra an ``ImportError``; anything else (a plain ``ValueError``
or ``ZeroDivisionError`` from inside numpy, say) is an internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from ..errors import LogError, MeasurementError, OutputError, ParameterError, ScenarioError
from . import _interrupt
from ._common import CLIError

__all__ = ["main", "build_parser"]

#: Sub-command modules, in the order ``--help`` lists them.
_COMMANDS: tuple[str, ...] = (
    "demo", "simulate", "reproduce", "check", "scenarios", "montecarlo", "sweep", "replay", "fly", "uwb", "ros2",
    "campaign", "signing",
)

#: Errors that are the user's input or environment: one line, exit 2. Anything else is a bug: exit 3.
_INPUT_ERRORS = (OutputError, ParameterError, ScenarioError, MeasurementError, LogError, CLIError, OSError, ImportError,
                 UnicodeError)


#: A comma-separated list of numbers whose first is negative ("-25,15,-5", "-35.36,149.17,584"):
#: the value of an option, not an option (argparse takes only a lone negative number for a value).
_NEGATIVE_LIST = r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:,\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)+$"


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors in one line (the usage is one ``--help`` away), and a
    negative-leading list of numbers taken as an option's value (``--landmark-ned -25,15,-5``,
    as ``--landmark-ned=-25,15,-5``): argparse reads a word starting with ``-`` as an option
    unless it is one negative number. Sub-command parsers are of this class too."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse's own test for "a negative number, hence a value" (no sub-command here has an
        # option that looks like a negative number, so the test applies), widened to lists
        plain = getattr(self, "_negative_number_matcher", None)
        pattern = _NEGATIVE_LIST if plain is None else f"(?:{plain.pattern})|(?:{_NEGATIVE_LIST})"
        self._negative_number_matcher = re.compile(pattern)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from .._version import __version__

    parser = _Parser(
        prog="rangedock",
        description="Dock a UAV onto a single landmark from distance and odometry alone "
        "(Nguyen et al., IROS 2018 / TCST 2020).",
        epilog="Exit code 0 on success, 1 for a negative verdict (check, reproduce), 2 for bad usage or "
        "input (one line on stderr), 3 for an internal error (a bug). RANGEDOCK_DEBUG=1 shows the traceback of an "
        "error instead.",
    )
    parser.add_argument("--version", action="version", version=f"rangedock {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _writable(folder: Path) -> bool:
    """Whether numba could cache into ``folder`` (its own test: create the folder and a file in it)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _ensure_numba_cache() -> None:
    """Give numba a writable cache folder when neither of its defaults is writable.

    The batch kernels are compiled with ``@njit(cache=True)``; numba caches next to the source
    (``sim/batch/__pycache__``) or in the user's cache (``$XDG_CACHE_HOME`` or ``~/.cache``,
    ``/numba``), and raises "cannot cache function" when it can write to neither (a read-only
    installation run by a user without a writable HOME). Then ``NUMBA_CACHE_DIR`` is set to a
    folder of the system's temporary directory. Must run before the kernels are imported; an
    explicit ``NUMBA_CACHE_DIR`` is left alone.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    in_tree = Path(__file__).resolve().parents[1] / "sim" / "batch" / "__pycache__"
    user = Path(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")) / "numba"
    if _writable(in_tree) or _writable(user):
        return
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    folder = Path(tempfile.gettempdir()) / f"rangedock-numba-cache-{uid}"
    if not _writable(folder):
        folder = Path(tempfile.mkdtemp(prefix="rangedock-numba-cache-"))
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba already imported: it read the environment then
        config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]


def _compiling(estimate_s: float | None) -> None:
    about = f": ~{estimate_s:.0f} s" if estimate_s is not None else " (a few seconds)"
    print(f"compiling the batch kernels, once{about}", file=sys.stderr, flush=True)


def _announce_compiling() -> None:
    """Say so on stderr when a batch call must compile a kernel (numba's cache had none for it);
    the estimate is the cold compile time measured by benchmarks/throughput.py."""
    from ..sim.batch import engine

    engine.on_compile(_compiling)


#: What needs less memory, in each command's own options (a hint names only options the command has).
_MEMORY_HINTS = {
    "simulate": "a shorter --duration needs less",
    "montecarlo": "fewer --runs, or a scenario with a shorter duration, needs less",
    "sweep": "fewer --runs-per-cell, a smaller --grid or a smaller --chunk-size needs less",
    "reproduce": "",
}


def _one_line(exc: BaseException, command: str = "") -> str:
    text = str(exc)
    if isinstance(exc, MemoryError):
        hint = _MEMORY_HINTS.get(command, "")
        hint = f" ({hint})" if hint and "--" not in text else ""
        return f"out of memory: {text or 'an array did not fit'}{hint}"
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    if isinstance(exc, UnicodeDecodeError):
        return f"a file given is not UTF-8 text ({text})"
    if not text:
        text = type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def _quiet_stdout() -> None:
    # The reader of our stdout has gone (``rangedock scenarios | head -1``): as the Python docs
    # recommend, point stdout at devnull so that the flush at exit does not fail again.
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # pragma: no cover - stdout without a descriptor
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; returns the exit code (0 success, 1 a negative verdict, 2 bad usage or input, 3 a bug)."""
    _ensure_numba_cache()
    _ignore_file_size_signal()
    _announce_compiling()
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    args.argv = list(sys.argv[1:] if argv is None else argv)
    debug = os.environ.get("RANGEDOCK_DEBUG", "") not in ("", "0")
    where = f"rangedock {args.command}"
    with _interrupt.installed():
        try:
            code = int(args.func(args))
            sys.stdout.flush()
            if code == 0:  # an interrupt Python swallowed (in a finalizer) still ends the command
                _interrupt.check()
            return code
        except BrokenPipeError:
            _quiet_stdout()
            return 0
        except KeyboardInterrupt as exc:
            _interrupt.ending()
            _show(exc, debug)
            terminated = isinstance(exc, _interrupt.Terminated)
            print(f"{where}: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
            return 143 if terminated else 130
        except _INPUT_ERRORS + (MemoryError,) as exc:
            _show(exc, debug)
            print(f"{where}: error: {_one_line(exc, args.command)}", file=sys.stderr)
            return 2
        except Exception as exc:
            _show(exc, debug)
            print(f"{where}: internal error: {type(exc).__name__}: {_one_line(exc)} (a bug: please report it; "
                  "RANGEDOCK_DEBUG=1 shows the traceback)", file=sys.stderr)
            return 3


def _show(exc: BaseException, debug: bool) -> None:
    """With ``RANGEDOCK_DEBUG=1``, the traceback on stderr before the one line (same exit code)."""
    if debug:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)


def _ignore_file_size_signal() -> None:
    # Past a file size limit (ulimit -f) the kernel sends SIGXFSZ, which kills the process before
    # the temporary file can be removed; ignored, the write fails with OSError EFBIG instead.
    import signal
    import threading

    if hasattr(signal, "SIGXFSZ") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
