"""Moved and renamed names (CHANGELOG.md): each old spelling warns and gives what the new one gives."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

import rangedock as rd
from rangedock.analysis.montecarlo import monte_carlo
from rangedock.sim import batch


def _fresh_import(name: str) -> object:
    sys.modules.pop(name, None)
    return importlib.import_module(name)


@pytest.mark.parametrize(
    ("old", "new", "names"),
    [
        ("rangedock.analysis.batch", "rangedock.sim.batch", ["simulate_batch", "BatchResult", "concatenate"]),
        ("rangedock.analysis.backends", "rangedock.analysis.executor", ["run_chunks", "local_cluster"]),
        ("rangedock.analysis.reproduce", "rangedock.paper.reproduce", ["reproduce", "evaluate_claims"]),
    ],
)
def test_old_module_paths_warn_and_forward(old: str, new: str, names: list[str]) -> None:
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        module = _fresh_import(old)
    target = importlib.import_module(new)
    for name in names:
        assert getattr(module, name) is getattr(target, name)


@pytest.mark.parametrize("name", ["simulate_batch", "BatchResult", "concatenate", "compile_kernels", "OVERRIDABLE"])
def test_batch_names_of_analysis_warn_and_forward(name: str) -> None:
    import rangedock.analysis

    with pytest.warns(DeprecationWarning, match=f"rangedock.analysis.{name} moved to rangedock.sim.batch.{name}"):
        value = getattr(rangedock.analysis, name)
    assert value is getattr(batch, name)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        rangedock.analysis.nothing  # noqa: B018


def test_simulate_batch_backend_keyword_is_kernel() -> None:
    sc = rd.load_scenario("fig2d")
    q0 = np.array([[-12.0, 9.0], [20.0, 3.0]])
    new = batch.simulate_batch(sc, q0, 300, kernel="numpy")
    with pytest.warns(DeprecationWarning, match=r"simulate_batch\(backend=\.\.\.\) is now kernel="):
        old = batch.simulate_batch(sc, q0, 300, backend="numpy")
    np.testing.assert_array_equal(old.final_relative_position, new.final_relative_position)
    assert old.meta["kernel"] == "numpy"


def test_monte_carlo_jobs_is_a_process_pool() -> None:
    sc = rd.load_scenario("fig2d_realistic").replace(duration=8.0)
    new = monte_carlo(sc, 4, 3, start_radius=10.0, window=4.0, executor="processes", workers=2)
    with pytest.warns(DeprecationWarning, match="jobs=N\\) is now executor='processes'"):
        old = monte_carlo(sc, 4, 3, start_radius=10.0, window=4.0, jobs=2)
    assert old.meta["executor"] == "processes" and old.meta["engine"] == "batch"  # realistic sensors fly batch
    assert all(a.same_as(b) for a, b in zip(old.rows, new.rows, strict=True))


def test_cli_old_engine_names_and_jobs_print_a_note(capsys: pytest.CaptureFixture[str]) -> None:
    from rangedock.cli import main

    assert main(["montecarlo", "fig2d", "--runs", "5", "--start-radius", "20", "--engine", "compiled"]) == 0
    captured = capsys.readouterr()
    assert "engine batch" in captured.out and "--engine compiled is now --engine batch" in captured.err
    assert main(["montecarlo", "fig2d", "--runs", "3", "--engine", "python", "--jobs", "2"]) == 0
    captured = capsys.readouterr()
    assert "engine loop" in captured.out and "--jobs J is now --executor processes" in captured.err
