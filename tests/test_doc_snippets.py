"""Every python block of the docs listed here runs as written, and prints what the page shows.

A page's blocks run in order in one namespace (a later block may use an earlier one's names).
When a python block is followed directly by a ```text block, that text is the block's output:
what the block prints must equal it line for line, so a number on the page is the number the
code gives.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
import types
from collections.abc import Iterator
from pathlib import Path

import pytest

import rangedock.estimators as estimators
from rangedock.sim import sensors

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = ["batch-engine.md", "sensors.md", "log-format.md", "execution.md", "montecarlo.md", "estimators.md",
         "ros.md"]

_BLOCK = re.compile(r"```(\w*)\n(.*?)```", re.S)


def blocks(page: str) -> list[tuple[str, str | None]]:
    """(python code, expected output or None) for each python block of ``page``, in order."""
    text = (DOCS / page).read_text("utf-8")
    found = [(m.group(1), m.group(2), m.start(), m.end()) for m in _BLOCK.finditer(text)]
    out = []
    for i, (lang, body, _, end) in enumerate(found):
        if lang != "python":
            continue
        expected = None
        if i + 1 < len(found):
            nlang, nbody, nstart, _ = found[i + 1]
            if nlang == "text" and text[end:nstart].strip() == "":
                expected = nbody
        out.append((body, expected))
    return out


@pytest.fixture(autouse=True)
def _registries_as_shipped() -> Iterator[None]:
    """What a page registers (its own estimator or sensor model) goes with it."""
    with estimators._ESTIMATORS.restored(), sensors.RANGE_MODELS.restored(), sensors.ODOMETRY_MODELS.restored():
        yield


@pytest.mark.parametrize("page", PAGES)
def test_every_python_block_runs_and_prints_what_the_page_shows(
    page: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # blocks that write files write them here
    found = blocks(page)
    assert found, f"{page} has no python block"
    module = types.ModuleType(f"doc:{page}")  # a page's dataclasses look their module up
    monkeypatch.setitem(sys.modules, module.__name__, module)
    namespace = module.__dict__
    for n, (code, expected) in enumerate(found):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, f"{page} block {n + 1}", "exec"), namespace)  # noqa: S102
        if expected is not None:
            assert buf.getvalue().rstrip("\n").splitlines() == expected.rstrip("\n").splitlines(), (
                f"{page}, python block {n + 1}: the page shows other numbers than the code prints"
            )


def test_the_batch_engine_page_shows_its_outputs() -> None:
    # the page's numbers are checked only where an output block follows its code
    assert sum(expected is not None for _, expected in blocks("batch-engine.md")) >= 2
