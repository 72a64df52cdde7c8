"""Every command's words have one source, its module's docstring: the first line is the help of
``rangedock --help``, the paragraphs after it the description of ``rangedock NAME --help``."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from rangedock.cli import _COMMANDS, build_parser


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:  # type: ignore[type-arg]
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


@pytest.mark.parametrize("name", _COMMANDS)
def test_a_command_s_help_and_description_are_its_module_docstring(name: str) -> None:
    sub = _subparsers(build_parser())
    doc = importlib.import_module(f"rangedock.cli.{name}").__doc__
    head, _, body = doc.strip().partition("\n\n")
    assert head.startswith(f"``rangedock {name}``: ")
    shown = next(a.help for a in sub._choices_actions if a.dest == name)
    assert " ".join(head.split()) == f"``rangedock {name}``: {shown}."
    description = sub.choices[name].description
    assert description and len(description) > 40
    first_words = " ".join(body.split())[:40]
    if "{" not in first_words:  # a placeholder (simulate's scenario list) is filled in
        assert description.startswith(first_words)
    assert "Exit code" in sub.choices[name].epilog


def test_the_tool_runs_without_docstrings() -> None:
    # python -OO drops docstrings: the commands lose their words, not their function
    run = subprocess.run([sys.executable, "-OO", "-m", "rangedock", "check", "--period", "0.1", "--max-speed", "0.75",
                          "--estimator-gain", "10", "--control-gain", "5", "--excitation-gain", "4"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "(9) and (10) hold" in run.stdout, run.stderr
