"""benchmarks/montecarlo_estimators.py: its measurements run through the library's Monte Carlo path,
and the docs blocks are the ones its saved results give."""

import json
from pathlib import Path

import pytest

pytest.importorskip("numba")

from montecarlo_estimators import DOC_END, DOC_START, _doc_block, library, loop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_the_docs_blocks_are_the_saved_results():
    report = json.loads((ROOT / "benchmarks" / "results" / "montecarlo_estimators.json").read_text())
    for page in ("montecarlo.md", "batch-engine.md"):
        text = (ROOT / "docs" / page).read_text()
        assert text.split(DOC_START, 1)[1].split(DOC_END, 1)[0].strip() == _doc_block(report).strip(), page
    assert set(report["estimators"]) == {"paper", "ekf", "recommended"}
    assert report["cold_compile_s"] > 0 and len(report["loadavg_before"]) == 3
    for row in report["estimators"].values():
        assert row["library"]["runs"] == 1000 and row["library"]["wall_s"] > 0
        assert row["library"]["wall_s"] < row["loop"]["per_run_ms"] / 1e3 * 1000  # faster than the loop


def test_the_measurements_take_the_batch_engine_and_the_loop():
    lib = library("recommended", 8, 1)
    assert lib["runs"] == 8 and lib["wall_s"] > 0 and sum(lib["statuses"].values()) == 8
    lp = loop("ekf", 1)
    assert lp["runs"] == 1 and lp["wall_s"] > 0
