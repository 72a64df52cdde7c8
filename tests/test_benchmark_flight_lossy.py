"""benchmarks/flight_lossy.py: docs/flight.md's block is the one its saved results give, the saved
results are complete, each row's verdict follows from its flights, and the acceptance holds."""

import json
from pathlib import Path

from flight_lossy import END, LOSS_POINTS, ROWS, START, acceptance, doc_block

ROOT = Path(__file__).resolve().parents[1]


def _results() -> dict:
    return json.loads((ROOT / "benchmarks" / "results" / "flight_lossy.json").read_text())


def test_the_docs_block_is_the_saved_results():
    text = (ROOT / "docs" / "flight.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == doc_block(_results()).strip()


def test_every_row_has_ten_flights_and_its_verdict_follows_from_them():
    data = _results()
    assert list(data["rows"]) == [f"{loss:.0%}" for loss, _ in ROWS]
    for loss, bound in ROWS:
        row = data["rows"][f"{loss:.0%}"]
        assert len(row["flights"]) == 10 and all(f["loss"] == loss for f in row["flights"])
        assert row["acceptance"] == acceptance(row["flights"], bound)
        for f in row["flights"]:
            # the relay made the loss asked for, and the flight measured it within the points allowed
            assert abs(f["relay"]["down"]["loss"] - loss) < 0.03 and abs(f["relay"]["up"]["loss"] - loss) < 0.06
            assert abs(f["measured_loss"] - f["relay"]["down"]["loss"]) <= LOSS_POINTS
        assert row["acceptance"]["ok"], row["acceptance"]
