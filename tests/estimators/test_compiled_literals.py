"""No compiled core is compiled twice for one model because of a bare constant argument.

numba types a constant argument as its literal value (``Literal[int](0)``, ``Literal[bool](False)``)
and compiles the called core once per such value, and once more for a variable: a parameter
that one call site gives a bare constant and another a variable (or another constant) costs a
compile of the core per site. The cores pass such values as ``np.int64(...)`` /
``np.bool_(...)``, except to the parameters whose branches are meant to be compiled out (``cv``:
the static or the constant-velocity model); see :mod:`rangedock.estimators.compiled`. Read from
the sources, so it costs no compile.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

import rangedock.estimators.compiled as compiled

#: Parameters that may be given several literals: each value is a model compiled on its own.
SPECIALISED = {"cv"}

PACKAGE = Path(compiled.__file__).resolve().parent


def _is_njit(node: ast.FunctionDef) -> bool:
    for dec in node.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        if isinstance(target, ast.Name) and target.id == "njit":
            return True
    return False


def _trees(package: Path) -> list[tuple[str, ast.Module]]:
    return [(p.name, ast.parse(p.read_text(encoding="utf-8"))) for p in sorted(package.glob("*.py"))]


def cores(package: Path = PACKAGE) -> dict[str, list[str]]:
    """Every ``@njit`` function of the package, by name, with its parameter names."""
    return {node.name: [a.arg for a in node.args.args]
            for _, tree in _trees(package) for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef) and _is_njit(node)}


def _constant(node: ast.expr | None) -> bool:
    """A bare int or bool (``-1`` too)."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        node = node.operand
    return isinstance(node, ast.Constant) and isinstance(node.value, (bool, int))


def _kind(node: ast.expr) -> str:
    """A bare int or bool as its value, anything else as "a variable"."""
    return ast.unparse(node) if _constant(node) else "a variable"


def widened_constants(package: Path = PACKAGE) -> list[str]:
    """``file:line callee(param=name)`` for every name a core passes to another core that it set to a
    bare constant above the call and elsewhere to something else (``n = 0`` then ``n += 1``): numba
    types the call with the constant's literal first, then with the widened type, and compiles the
    callee twice. (Read by line, not by flow: a constant set below the call, as a clamp after it, is
    not the call's.)"""
    known = cores(package)
    found = []
    for name, tree in _trees(package):
        for fn in ast.walk(tree):
            if not (isinstance(fn, ast.FunctionDef) and fn.name in known):
                continue
            constant: dict[str, int] = {}  # name: the first line that sets it to a constant
            other = set()
            for node in ast.walk(fn):
                if isinstance(node, ast.Assign):
                    for target in node.targets:
                        if isinstance(target, ast.Name) and _constant(node.value):
                            constant[target.id] = min(constant.get(target.id, node.lineno), node.lineno)
                        elif isinstance(target, ast.Name):
                            other.add(target.id)
                elif isinstance(node, ast.AugAssign | ast.For) and isinstance(node.target, ast.Name):
                    other.add(node.target.id)
            for node in ast.walk(fn):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in known:
                    params = known[node.func.id]
                    for i, arg in enumerate(node.args):
                        if isinstance(arg, ast.Name) and arg.id in other and constant.get(arg.id, node.lineno) \
                                < node.lineno and i < len(params) and params[i] not in SPECIALISED:
                            found.append(f"{name}:{node.lineno} {node.func.id}({params[i]}={arg.id})")
    return found


def respecialised(package: Path = PACKAGE) -> list[str]:
    """``callee(param): kinds at file:line, ...`` for every parameter that a literal at one call
    site and something else at another compile twice."""
    known = cores(package)
    seen: dict[tuple[str, str], dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for name, tree in _trees(package):
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in known):
                continue
            params = known[node.func.id]
            args = [(params[i] if i < len(params) else f"#{i}", a) for i, a in enumerate(node.args)]
            args += [(k.arg or "**", k.value) for k in node.keywords]
            for param, arg in args:
                seen[(node.func.id, param)][_kind(arg)].append(f"{name}:{node.lineno}")
    return [
        f"{callee}({param}): " + "; ".join(f"{kind} at {', '.join(where)}" for kind, where in sorted(kinds.items()))
        for (callee, param), kinds in sorted(seen.items())
        if param not in SPECIALISED and len(kinds) > 1 and any(k != "a variable" for k in kinds)
    ]


def test_the_cores_are_found():
    known = cores()
    assert {"_gn", "_solve", "est_update", "_pairwise", "_cv_solve"} <= set(known)
    assert known["_gn"][9] == "cv"


def test_no_core_parameter_gets_a_literal_and_another_value():
    assert respecialised() == []


def test_no_core_passes_a_counter_that_starts_at_a_bare_constant():
    assert widened_constants() == []


def test_the_check_sees_a_counter_that_starts_at_a_constant(tmp_path):
    (tmp_path / "m.py").write_text(
        "from numba import njit\n"
        "@njit\ndef f(a, n):\n    return a\n"
        "@njit\ndef g(a, w):\n    ne = 0\n    k = -1\n    j = 3\n"
        "    for i in range(4):\n        ne += 1\n        k = i\n"
        "    return f(a, ne) + f(a, k) + f(a, j) + f(a, -1)\n"
        "@njit\ndef h(a, w):\n    c = w\n    t = f(a, c)\n    c = 1\n    return t\n"  # the clamp below: not flagged
    )
    assert widened_constants(tmp_path) == ["m.py:13 f(n=ne)", "m.py:13 f(n=k)"]
    assert respecialised(tmp_path) == ["f(n): -1 at m.py:13; a variable at m.py:17, m.py:13, m.py:13, m.py:13"]


def test_the_check_sees_a_literal_beside_a_variable(tmp_path):
    (tmp_path / "m.py").write_text(
        "from numba import njit\n"
        "@njit\ndef f(a, flag, cv):\n    return a\n"
        "@njit\ndef g(a, b):\n    return f(a, False, True) + f(a, b, False) + f(a, 2, b) + f(a, 2, cv=True)\n"
    )
    assert respecialised(tmp_path) == ["f(flag): 2 at m.py:7, m.py:7; False at m.py:7; a variable at m.py:7"]
    (tmp_path / "m.py").write_text(
        "from numba import njit\n@njit\ndef f(a, n):\n    return a\n@njit\ndef g(a):\n    return f(a, 10) + f(a, 10)\n"
    )
    assert respecialised(tmp_path) == []  # one value everywhere: one compile


if __name__ == "__main__":  # pragma: no cover - a listing for an edit
    print("\n".join(respecialised() + widened_constants()) or "none", file=sys.stdout)
