"""The layering of docs/architecture.md, checked on the source: imports run downward only, and
no two modules import each other, directly or through others.

Every ``import`` and ``from ... import`` under src/rangedock counts, including those inside
functions (a lazy import is still a dependency).
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "rangedock"

#: Layer of each top-level module or subpackage of rangedock, lowest first. A module may import
#: from its own unit and from units of a lower layer only.
LAYERS: dict[str, int] = {
    "errors": 0,
    "_validate": 1, "_numeric": 1, "_jsonutil": 1, "_outputs": 1, "_version": 1, "_registry": 1,
    "_tables": 2,  # writes its CSV under _outputs' rule
    "excitation": 2, "controller": 2, "planar": 2, "gate": 2,
    "params": 3,
    "estimators": 4,
    "navigator": 5,
    "onboard": 6,
    "sim": 7,
    "io": 7,
    "replay": 8,
    "vehicle": 8,
    "ros": 8,
    "analysis": 9,
    "plotting": 10,
    "paper": 11,
    "cli": 12,
    "__init__": 13, "__main__": 13,
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


MODULES = _modules()


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> list[str]:
    """The rangedock modules an ``ImportFrom`` node pulls in."""
    if node.level:
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        base_parts = package.split(".")
        if node.level > 1:
            base_parts = base_parts[: len(base_parts) - (node.level - 1)]
        base = ".".join(base_parts + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    if not base.startswith("rangedock"):
        return []
    out = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        out.append(sub if sub in MODULES else base)
    return out


@functools.cache
def _tree(path: Path) -> tuple[str, ast.Module]:
    """A source file's text and syntax tree, read once per process (not at collection: every
    worker collects this module, one runs it)."""
    text = path.read_text(encoding="utf-8")
    return text, ast.parse(text)


def _imports(module: str, path: Path) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(_tree(path)[1]):
        if isinstance(node, ast.ImportFrom):
            found.update(_resolve(module, path, node))
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("rangedock"))
    return {m for m in found if m != module}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


@functools.cache
def _graph() -> dict[str, set[str]]:
    """Each module of the package to the package's modules it imports."""
    return {m: _imports(m, p) for m, p in MODULES.items()}


def test_every_unit_has_a_layer() -> None:
    units = {_unit(m) for m in MODULES} - {"scenarios"}  # the scenario TOML files' package
    assert units <= set(LAYERS), f"give these a layer in tests/test_layers.py: {sorted(units - set(LAYERS))}"


def upward_imports(graph: dict[str, set[str]], module: str) -> list[str]:
    mine = _unit(module)
    return sorted(
        f"{module} -> {target}"
        for target in graph[module]
        if _unit(target) != mine and LAYERS.get(_unit(target), 99) >= LAYERS[mine]
    )


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if t not in graph:
                continue
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_run_downward(module: str) -> None:
    bad = upward_imports(_graph(), module)
    assert not bad, "upward or sideways import between layers: " + "; ".join(bad)


def test_no_import_circles() -> None:
    cycles = find_cycles(_graph())
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_checks_can_fail() -> None:
    """A planted upward import (estimators -> cli) and a planted circle are both caught, and a
    lazy import inside a function is seen."""
    path = SRC / "estimators" / "window.py"
    tree = ast.parse("def f():\n    from ..cli import main\n")
    found = {m for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
             for m in _resolve("rangedock.estimators.window", path, node)}
    assert found == {"rangedock.cli"}
    planted = {"rangedock.estimators.window": found}
    assert upward_imports(planted, "rangedock.estimators.window") == ["rangedock.estimators.window -> rangedock.cli"]
    circle = {
        "rangedock.a.x": {"rangedock.a.y"}, "rangedock.a.y": {"rangedock.a.z"}, "rangedock.a.z": {"rangedock.a.x"}
    }
    assert find_cycles(circle) == [["rangedock.a.x", "rangedock.a.y", "rangedock.a.z", "rangedock.a.x"]]


#: The size limits of issue 23: a file or a class past them is a room that wants cutting.
MAX_FILE_LINES, MAX_CLASS_LINES = 900, 400


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_file_or_class_outgrows_its_room(module: str) -> None:
    text, tree = _tree(MODULES[module])
    assert len(text.splitlines()) <= MAX_FILE_LINES, f"{module}: {len(text.splitlines())} lines"
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            size = node.end_lineno - node.lineno + 1  # type: ignore[operator]
            assert size <= MAX_CLASS_LINES, f"{module}.{node.name}: {size} lines"
