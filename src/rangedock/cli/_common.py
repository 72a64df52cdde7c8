"""Helpers shared by the sub-commands: loading a scenario with its warning turned into a note,
printing metrics as an aligned table, the shared option definitions and exit-code epilogs, and
writing output files all or nothing (:class:`Outputs`). Printing and files only; no mathematics."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import _outputs
from ..params import unproven_notes
from ..sim.scenario import Scenario, load_scenario
from ..sim.trajectory import Metrics
from . import _interrupt


def load_with_note(name_or_path: str, *, quiet: bool = False) -> Scenario:
    """Load a scenario; a ParameterWarning (outside the proven region) is printed as a note
    on stderr (not at all when ``quiet``)."""
    with unproven_notes() as notes:
        scenario = load_scenario(name_or_path)
    for note in [] if quiet else notes:
        print(f"note: scenario {scenario.name!r} is {note}", file=sys.stderr)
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
    return f"Exit code 0 on success{middle}, 2 for bad usage or input (one line on stderr), 3 for an internal error."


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


def gain_overrides(args: argparse.Namespace) -> dict[str, Any]:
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
    * an existing file, device or FIFO: as given (PNG unless its suffix names another format);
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
        if path.exists():
            return path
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
        fmt = path.suffix[1:].lower()
        fig.savefig(path, dpi=dpi, format=fmt if fmt in _mpl_formats() else "png")
    finally:
        pyplot().close(fig)


def _mpl_formats() -> Any:
    from ..plotting import _mpl

    return _mpl.supported_formats()


def default_output(path: str | Path, given: bool) -> Path:
    """An output location: as given, or (a default) the first free numbered one, so that a default
    never overwrites an earlier run (``sweep-out``, ``sweep-out-2``, ...)."""
    return Path(path) if given else _outputs.numbered(path)


def check_flight_outputs(log: str | Path | None, json_path: str | Path | None, scenario: str) -> None:
    """``fly --log`` and ``--json`` under the output rule, checked before connecting: neither is
    the scenario file or the other, each one's folder exists and can be written to, neither is a
    folder or a socket (the log is written as the flight goes, the JSON atomically at the end)."""
    with _outputs.Outputs() as out:  # declared and dropped: only the checks, no file is made
        if Path(scenario).exists():
            out.input("--scenario", scenario)
        for path, label in ((log, "--log"), (json_path, "--json")):
            if path is not None:
                out.file(path, label)
        out.discard()


class Outputs(_outputs.Outputs):
    """The outputs of one command, all or nothing, under the rule of :mod:`rangedock._outputs`;
    an interrupt that arrived during the command (even one Python swallowed) discards them."""

    def __init__(self) -> None:
        super().__init__(commit_check=_interrupt.check)


def command(sub: argparse._SubParsersAction, name: str, doc: str | None, *,  # type: ignore[type-arg]
            failure: str | None = None, example: str | None = None, epilog: str | None = None,
            **options: Any) -> argparse.ArgumentParser:
    """The sub-command ``name``, described by its module's docstring ``doc`` (one source for its
    words): the first line, "``rangedock NAME``: HELP.", gives the one-line help of ``rangedock
    --help``, the paragraphs after it the description of ``rangedock NAME --help`` (both empty
    under ``python -OO``, which drops docstrings). The epilog states the exit codes
    (``failure``: when it returns 1), then ``example``; a command with more to say gives its
    whole ``epilog`` instead."""
    head, _, body = (doc or "").strip().partition("\n\n")
    summary = " ".join(head.removeprefix(f"``rangedock {name}``: ").removesuffix(".").split())
    if epilog is None:
        epilog = exit_codes(failure) + (f" Example: {example}" if example else "")
    return sub.add_parser(name, help=summary, description=" ".join(body.split()), epilog=epilog, **options)
