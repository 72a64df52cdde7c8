"""The suite keeps its bytecode where PYTHONDONTWRITEBYTECODE is set (tests/conftest.py).

Without it pytest rewrites the assertions of every test module again in every worker on every
run (about half of a worker's collection), and the suite's own processes (rangedock's command
line, SITL's helpers) compile their sources again. The README installs with pip's
``--no-compile``, so the packages' bytecode is written by the suite, for the modules it
imports: by every process of the suite (:func:`keep` drops the variable for its children; a
test that sets it for its own children, as ``tests/cli/test_interrupt.py`` does, keeps it
there), and, for the modules imported before conftest (pytest and its plugins), by
:func:`write_missing`. What is written is ``__pycache__``, which git ignores.
"""

from __future__ import annotations

import contextlib
import os
import py_compile
import sys


def keep() -> None:
    """Let this process and its children write bytecode, and write what is missing."""
    sys.dont_write_bytecode = False
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    write_missing()


def write_missing() -> None:
    """Write the missing bytecode of the modules already imported (once: later runs find it).
    Modules pytest loaded through its assertion rewriter are left alone: it keeps its own."""
    from _pytest.assertion.rewrite import AssertionRewritingHook

    for module in list(sys.modules.values()):
        spec = getattr(module, "__spec__", None)
        origin, cached = getattr(spec, "origin", None), getattr(spec, "cached", None)
        if not (isinstance(origin, str) and origin.endswith(".py") and isinstance(cached, str)):
            continue
        if isinstance(getattr(spec, "loader", None), AssertionRewritingHook) or os.path.exists(cached):
            continue
        with contextlib.suppress(OSError, py_compile.PyCompileError):
            py_compile.compile(origin, cfile=cached, quiet=2,
                               invalidation_mode=py_compile.PycInvalidationMode.TIMESTAMP)  # as the importer
