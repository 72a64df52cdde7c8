"""The suite keeps the bytecode of what it imports (tests/suite_bytecode.py): the README installs with
``pip install --no-compile``, and some machines set PYTHONDONTWRITEBYTECODE."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

import suite_bytecode


def test_the_suite_and_its_children_write_bytecode(tmp_path):
    assert sys.dont_write_bytecode is False
    assert "PYTHONDONTWRITEBYTECODE" not in os.environ
    (tmp_path / "child_mod.py").write_text("X = 1\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPYCACHEPREFIX"} | {"PYTHONPATH": str(tmp_path)}
    subprocess.run([sys.executable, "-c", "import child_mod"], check=True, env=env, cwd=tmp_path)
    assert list((tmp_path / "__pycache__").glob("child_mod.*.pyc"))  # the child inherited no ban


def test_modules_imported_before_conftest_get_their_bytecode(tmp_path, monkeypatch):
    (tmp_path / "early_mod.py").write_text("Y = 2\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # as before conftest: imported, nothing written
    try:
        module = importlib.import_module("early_mod")
        assert not os.path.exists(module.__spec__.cached)
        suite_bytecode.write_missing()
        assert os.path.exists(module.__spec__.cached)
        suite_bytecode.write_missing()  # a second pass finds it and raises nothing
    finally:
        sys.modules.pop("early_mod", None)
