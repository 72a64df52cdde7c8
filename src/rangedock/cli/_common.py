"""Helpers shared by the sub-commands: loading a scenario with its warning turned into a note,
printing metrics as an aligned table, the shared option definitions and exit-code epilogs, and
writing output files all or nothing (:class:`Outputs`). Printing and files only; no mathematics."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from ..errors import ParameterWarning
from ..sim.scenario import Scenario, load_scenario
from ..sim.trajectory import Metrics


def load_with_note(name_or_path: str, *, quiet: bool = False) -> Scenario:
    """Load a scenario; a ParameterWarning (outside the proven region) is printed as a note
    on stderr (not at all when ``quiet``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        scenario = load_scenario(name_or_path)
    for w in caught:
        if issubclass(w.category, ParameterWarning):
            if quiet:
                continue
            print(f"note: scenario {scenario.name!r} is {w.message}", file=sys.stderr)
        else:  # pragma: no cover - nothing else warns today
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return scenario


def _value(x: Any, unit: str = "", digits: int = 2) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if math.isnan(x):
            return "not reached"
        return f"{x:.{digits}f}{(' ' + unit) if unit else ''}"
    return str(x)


def metrics_rows(m: Metrics) -> list[tuple[str, str]]:
    """The metrics a person reads first, as (label, value) pairs.

    The labels say which rule ``Metrics.docked`` follows (docs/user-guide.md, "What docked
    means"): with d_eps > 0 the navigator's DOCKED; with d_eps = 0 "settled within the docking
    radius", which a navigator still RUNNING can show, so the label cannot contradict the final
    status printed below it.
    """
    radius = f"{m.docking_radius:g}"
    if m.terminal_distance > 0:
        docked = (f"docked (navigator DOCKED: range < d_eps = {radius} m)", _value(m.docked))
        when = ("docking time (navigator declared DOCKED)", _value(m.docking_time, "s", 1))
    else:
        docked = (f"within docking radius (d stays < {radius} m)", _value(m.docked))
        when = (f"docking time (d stays < {radius} m)", _value(m.docking_time, "s", 1))
    return [
        docked,
        when,
        (f"localization time (|q_tilde| stays < {m.localization_threshold:g} m)", _value(m.localization_time, "s", 1)),
        ("initial distance", _value(m.initial_distance, "m")),
        ("final distance", _value(m.final_distance, "m", 3)),
        ("final estimation error", _value(m.final_error, "m", 3)),
        ("path length", _value(m.path_length, "m", 1)),
        ("docking time / speed-limited bound", _value(m.time_ratio, "", 2)),
        ("rejected readings", _value(m.rejections)),
        ("final navigator status", m.status),
    ]


def print_table(rows: Sequence[tuple[str, str]], title: str = "") -> None:
    if title:
        print(title)
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


class CLIError(Exception):
    """A usage or input error found by the command line itself; ``main`` prints it in one line."""


def check_executor_options(executor: str | None, workers: int | None) -> None:
    """The command-line words for what ``rangedock.analysis.executor`` would refuse."""
    if workers is not None and executor not in ("processes", "local"):
        raise CLIError("--workers applies to --executor processes or --executor local "
                       "(in this process the engine uses every core; an existing Dask cluster has its own workers)")
    if workers is not None and workers < 1:
        raise CLIError(f"--workers must be >= 1, got {workers}")


def exit_codes(one: str | None = None) -> str:
    """The epilog sentence that states a command's exit codes (``one``: when it returns 1)."""
    middle = f", 1 {one}" if one else ""
    return f"Exit code 0 on success{middle}, 2 for bad usage or input (one line on stderr)."


def add_gain_arguments(p: argparse.ArgumentParser, *, required: bool) -> None:
    """The options of T, U, alpha, beta and C (check requires them; replay takes them as overrides)."""
    p.add_argument("--period", type=float, required=required, metavar="T", help="sampling period T [s]")
    p.add_argument("--max-speed", type=float, required=required, metavar="U", help="speed limit U [m/s]")
    p.add_argument("--estimator-gain", type=float, required=required, metavar="ALPHA",
                   help="estimator gain alpha, Gamma = alpha I [1/m^2] (journal: gamma)")
    p.add_argument("--control-gain", type=float, required=required, metavar="BETA",
                   help="control gain beta [1/s] (journal: B)")
    p.add_argument("--excitation-gain", type=float, required=required, metavar="C",
                   help="excitation gain C [1/s] (journal: alpha)")


#: DockingParams field of each option of :func:`add_gain_arguments`.
GAIN_FIELDS = {"period": "period", "max_speed": "max_speed", "estimator_gain": "estimator_gain",
               "control_gain": "control_gain", "excitation_gain": "excitation_gain"}


def gain_overrides(args: argparse.Namespace) -> dict[str, float]:
    """The gain options given on the command line, as DockingParams keywords."""
    return {f: getattr(args, a) for a, f in GAIN_FIELDS.items() if getattr(args, a, None) is not None}


def require_plotting(hint: str = "") -> None:
    """Fail now (CLIError, one line) when matplotlib is missing, before anything runs."""
    from ..plotting import _mpl

    try:
        _mpl.require()
    except ImportError as exc:
        raise CLIError(f"{exc}{'; ' + hint if hint else ''}") from None


def plot_target(spec: str | Path, default_stem: str) -> Path:
    """Where ``--plot SPEC`` writes, checked before anything runs.

    * an existing folder: ``SPEC/<default_stem>.png``;
    * no suffix: ``SPEC.png``;
    * a suffix matplotlib's canvas can write (png, pdf, svg, ...): as given;
    * any other suffix, or a folder that does not exist: CLIError listing the formats.
    """
    from ..plotting import _mpl

    require_plotting()
    path = Path(spec)
    if path.is_dir():
        path = path / f"{default_stem}.png"
    elif not path.suffix:
        path = path.with_name(path.name + ".png")
    formats = _mpl.supported_formats()
    fmt = path.suffix[1:].lower()
    if fmt not in formats:
        raise CLIError(f"--plot {spec}: matplotlib cannot write '.{fmt}' files; supported: "
                       f"{', '.join(sorted(formats))}")
    if not path.parent.is_dir():
        raise CLIError(f"--plot {spec}: the folder {path.parent} does not exist")
    return path


def save_figure(fig: Any, path: Path, dpi: int) -> None:
    """Save and close a figure, the format from the suffix."""
    from ..plotting._mpl import pyplot

    try:
        fig.savefig(path, dpi=dpi, format=path.suffix[1:].lower() or "png")
    finally:
        pyplot().close(fig)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class Outputs:
    """Files written together, all or nothing.

    ``out.folder(path)`` creates an output folder now (so that an unwritable one fails before
    the work), remembering what it created; ``out.file(path)`` returns a temporary name beside
    ``path`` for the library to write to. When the ``with`` block ends without an error each
    temporary file is renamed to its name (os.replace, atomic within a folder); on any error
    the temporary files and the folders created are removed, so no partial output stays behind.
    """

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []
        self._made: list[Path] = []

    def folder(self, path: str | Path) -> Path:
        path = Path(path)
        missing = [p for p in (path, *path.parents) if not p.exists()]
        path.mkdir(parents=True, exist_ok=True)
        self._made.extend(missing)  # deepest first
        return path

    def file(self, path: str | Path) -> Path:
        path = Path(path)
        self.folder(path.parent)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
        os.close(fd)
        self._pending.append((Path(tmp), path))
        return Path(tmp)

    def write(self, path: str | Path, writer: Any) -> Path:
        """``writer(tmp)`` writes ``path``'s content to its temporary name; an OSError names ``path``."""
        tmp = self.file(path)
        try:
            writer(tmp)
        except OSError as exc:
            if exc.filename is not None and str(exc.filename) != str(tmp):
                raise
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        return Path(path)

    def place(self, src: str | Path, path: str | Path) -> Path:
        """Move an already written file ``src`` (same file system) to be renamed to ``path`` at the end."""
        os.replace(src, self.file(path))
        return Path(path)

    def __enter__(self) -> Outputs:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            try:
                mode = 0o666 & ~_umask()
                for tmp, final in self._pending:
                    os.chmod(tmp, mode)  # mkstemp makes 0600; give the file the usual permissions
                    os.replace(tmp, final)
                self._pending = []
                return
            except BaseException:
                self._discard()
                raise
        self._discard()

    def _discard(self) -> None:
        for tmp, _ in self._pending:
            with contextlib.suppress(OSError):
                if tmp.is_dir():
                    shutil.rmtree(tmp)
                else:
                    tmp.unlink()
        self._pending = []
        for d in self._made:
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty
        self._made = []


@contextlib.contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """``with atomic_write(p) as tmp: write(tmp)``: ``p`` appears complete or not at all."""
    with Outputs() as out:
        yield out.file(path)
