"""benchmarks/flight_robust.py: docs/flight.md's block is the one its saved results give, the
saved results are complete, and each row's verdict follows from its flights."""

import json
from pathlib import Path

from flight_robust import END, FINAL_M, PASSES, ROWS, START, acceptance, doc_block

ROOT = Path(__file__).resolve().parents[1]


def _results() -> dict:
    return json.loads((ROOT / "benchmarks" / "results" / "flight_robust.json").read_text())


def test_the_docs_block_is_the_saved_results():
    text = (ROOT / "docs" / "flight.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == doc_block(_results()).strip()


def test_every_row_has_ten_flights_a_pass_and_its_verdict_follows_from_them():
    data = _results()
    assert list(data["rows"]) == [r[0] for r in ROWS]
    assert list(data["single_integrator"]) == [r[0] for r in ROWS]
    for (name, estimator, chain, gated, bound) in ROWS:
        row = data["rows"][name]
        assert (row["estimator"], row["chain"], row["gate"]) == (estimator, chain, gated)
        passes = PASSES.get(name, 1)
        assert len(row["flights"]) == 10 * passes
        assert [f["pass"] for f in row["flights"]] == [p for p in range(passes) for _ in range(10)]
        assert row["acceptance"] == acceptance(row["flights"], bound)
        if bound is not None:
            ok = all(f["docked"] and f["time_ratio"] <= bound and f["final_planar_distance_m"] <= FINAL_M
                     for f in row["flights"])
            assert row["acceptance"]["ok"] == ok
        assert data["single_integrator"][name]["runs"] == 1000


def test_a_flight_that_did_not_dock_fails_its_row() -> None:
    flights = [{"docked": True, "time_ratio": 1.1, "final_planar_distance_m": 1.2, "bad_bytes": 0}] * 9
    assert acceptance(flights + [flights[0]], 1.5)["ok"]
    bad = {"docked": False, "time_ratio": None, "final_planar_distance_m": 30.0, "bad_bytes": 0}
    a = acceptance(flights + [bad], 1.5)
    assert not a["ok"] and a["docked"] == 9
    assert not acceptance(flights + [dict(flights[0], time_ratio=1.6)], 1.5)["ok"]
