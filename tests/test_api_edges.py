"""Issue 8: subpackages reachable from ``import rangedock`` without making the import heavy."""

from __future__ import annotations

import subprocess
import sys

import pytest

import rangedock as rd


@pytest.mark.parametrize("name", ["estimators", "analysis", "plotting", "io", "sim"])
def test_subpackages_are_reachable_lazily(name):
    mod = getattr(rd, name)
    assert mod.__name__ == f"rangedock.{name}"
    assert name in dir(rd)


def test_unknown_attribute_is_still_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        rd.nope  # noqa: B018


def test_importing_rangedock_stays_light():
    # rangedock.estimators is core (the navigator's estimator lives there); the many-run and
    # plotting layers and the heavy optional dependencies are not loaded by ``import rangedock``
    code = (
        "import sys, rangedock; "
        "print(sorted(m for m in ('matplotlib', 'numba', 'dask', 'distributed', 'pandas', 'rangedock.analysis', "
        "'rangedock.plotting', 'rangedock.paper', 'rangedock.cli', 'rangedock.replay') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_dir_lists_the_public_names_not_what_the_package_imported():
    names = dir(rd)
    assert "Any" not in names
    assert set(rd.__all__) <= set(names)
    public = [n for n in names if not n.startswith("_")]
    assert all(getattr(rd, n) is not None for n in public)  # every listed name resolves


@pytest.mark.parametrize("module", ["rangedock.estimator", "rangedock.analysis.batch", "rangedock.analysis.batch_fit",
                                    "rangedock.analysis.backends", "rangedock.analysis.replay",
                                    "rangedock.analysis.reproduce", "rangedock._deprecated"])
def test_the_unreleased_old_paths_are_gone(module: str) -> None:
    import importlib

    with pytest.raises(ImportError):
        importlib.import_module(module)
    import rangedock.analysis

    with pytest.raises(AttributeError):
        rangedock.analysis.simulate_batch  # noqa: B018


@pytest.mark.parametrize("argv", [["montecarlo", "fig2d", "--runs", "2", "--jobs", "2"],
                                  ["montecarlo", "fig2d", "--runs", "2", "--engine", "python"],
                                  ["sweep", "fig2d", "--grid", "excitation_gain=2:4:2", "--scheduler", "processes"]])
def test_the_removed_options_are_usage_errors(argv: list[str], capsys) -> None:
    from rangedock.cli import main

    with pytest.raises(SystemExit) as ended:
        main(argv)
    err = capsys.readouterr().err
    assert ended.value.code == 2 and ("unrecognized arguments" in err or "invalid choice: 'python'" in err), err
