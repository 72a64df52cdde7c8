"""benchmarks/compiled_cost.py: the recorded calls, replayed through a core by
``rangedock.estimators.compiled.est_replay``, reproduce the Python estimator, and the docs block is
the one its saved results give."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from compiled_cost import END, START, Recorder, _arrays, _python_estimates, markdown  # noqa: E402

import rangedock as rd  # noqa: E402
from rangedock.estimators import by_name  # noqa: E402
from rangedock.estimators.compiled import INITIALIZE, RESET, UPDATE, est_replay, layout  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["paper", "ekf", "recommended"])
def test_the_recorded_calls_replayed_through_the_core_equal_the_python_estimator(name):
    sc = rd.load_scenario("fig2d_realistic").replace(duration=40.0)
    rec = Recorder(by_name(name, sc.params))
    rd.simulate(sc, estimator=rec)
    kind, d, pd, vec, steps = _arrays(rec.calls, 2)
    assert int(np.count_nonzero(kind == UPDATE)) > 300 and kind[0] == RESET and INITIALIZE in kind
    code, settings, size = layout(by_name(name, sc.params), 2, len(rec.calls) + 1)
    out = np.zeros((len(rec.calls), 2))
    est_replay(code, settings, np.zeros(size), 2, kind, d, pd, vec, steps, out)
    ref = _python_estimates(rec.calls, name, sc.params)
    gap = np.max(np.abs(out - ref), axis=1) / np.maximum(1.0, np.linalg.norm(ref, axis=1))
    assert float(gap.max()) <= 1e-9


def test_the_docs_block_is_the_saved_results():
    import json

    report = json.loads((ROOT / "benchmarks" / "results" / "compiled_cost.json").read_text())
    text = (ROOT / "docs" / "estimators.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == markdown(report).strip()
    assert report["compile"]["compile_s"] > 0
    assert {r["input"] for r in report["sequences"]} >= {"fig2d_realistic (simulated)"}
