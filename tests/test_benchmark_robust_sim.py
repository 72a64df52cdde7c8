"""benchmarks/robust_sim.py: docs/flight.md's block is the one its saved results give, every row has
its runs, and each verdict follows from the row's numbers."""

import json
import math
from pathlib import Path

from robust_sim import END, ROWS, START, doc_block, row_summary

ROOT = Path(__file__).resolve().parents[1]


def _results() -> dict:
    return json.loads((ROOT / "benchmarks" / "results" / "robust_sim.json").read_text())


def test_the_docs_block_is_the_saved_results():
    text = (ROOT / "docs" / "flight.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == doc_block(_results()).strip()


def test_every_row_has_its_runs_and_its_verdict_follows_from_them():
    data = _results()
    assert list(data["rows"]) == [r[0] for r in ROWS]
    for name, estimator, chain, bound in ROWS:
        row = data["rows"][name]
        assert (row["estimator"], row["chain"], row["ratio_bound"]) == (estimator, chain, bound)
        assert row["runs"] >= 500 and len(row["worst_runs"]) == 5
        if bound is not None:
            assert row["ok"] == (row["over_bound"] == 0 and row["docked"] == row["runs"])
            assert row["ok"] == (row["max_ratio"] is not None and row["max_ratio"] <= bound)


def test_a_run_that_did_not_dock_fails_its_row():
    runs = [{"run": i, "docked": True, "time_ratio": 1.0 + i / 100, "final_planar_distance_m": 1.0} for i in range(9)]
    assert row_summary(runs, 1.5)["ok"]
    bad = row_summary(runs + [{"run": 9, "docked": False, "time_ratio": None, "final_planar_distance_m": 30.0}], 1.5)
    assert not bad["ok"] and bad["over_bound"] == 1 and bad["max_ratio"] is None
    assert bad["worst_runs"][0] == {"run": 9, "time_ratio": None}
    assert math.isclose(row_summary(runs, 2.0)["max_ratio"], 1.08)
