"""benchmarks/flight_3d.py and benchmarks/flight_tracking.py: docs/flight.md's blocks are the ones
their saved results give, the results are complete, and each verdict follows from its flights."""

import json
from pathlib import Path

import flight_3d
import flight_tracking
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _results(name: str) -> dict:
    return json.loads((ROOT / "benchmarks" / "results" / f"{name}.json").read_text())


@pytest.mark.parametrize("module", [flight_3d, flight_tracking], ids=["flight_3d", "flight_tracking"])
def test_the_docs_block_is_the_saved_results(module) -> None:
    text = (ROOT / "docs" / "flight.md").read_text()
    block = text.split(module.START, 1)[1].split(module.END, 1)[0].strip()
    assert block == module.doc_block(_results(Path(module.__file__).stem)).strip()


def test_the_3d_rows_hold_ten_flights_and_their_verdicts_follow() -> None:
    data = _results("flight_3d")
    assert list(data["rows"]) == [r[0] for r in flight_3d.ROWS]
    geometry = flight_3d.geometry(10)
    for name, stack, gps, estimator in flight_3d.ROWS:
        row = data["rows"][name]
        assert (row["stack"], row["gps"], row["estimator"]) == (stack, gps, estimator)
        assert len(row["flights"]) == 10 and row["acceptance"] == flight_3d.acceptance(row["flights"])
        for f, (lm, h0) in zip(row["flights"], geometry, strict=True):
            assert f["landmark_ned"] == list(lm) and f["takeoff_m"] == h0
            assert f["inside_band"] == (f["altitude_band_m"][0] <= f["min_true_altitude_m"]
                                        and f["max_true_altitude_m"] <= f["altitude_band_m"][1])
    heights = [-lm[2] for lm, h0 in geometry]  # the landmarks' heights above the ground
    relative = [-lm[2] - h0 for lm, h0 in geometry]  # the landmark above (+) or below (-) the take-off height
    assert min(heights) >= 5.0 - 1e-9 and all(-15.0 <= dz <= 15.0 for dz in relative)
    assert min(relative) < -10.0 and max(relative) == 15.0


def test_the_tracking_rows_hold_ten_flights_and_their_verdicts_follow() -> None:
    data = _results("flight_tracking")
    assert list(data["rows"]) == [r[0] for r in flight_tracking.ROWS]
    for name, estimator, tracking, truth, targets in flight_tracking.ROWS:
        row = data["rows"][name]
        assert (row["estimator"], row["tracking"], row["truth_odometry"]) == (estimator, tracking, truth)
        assert len(row["flights"]) == 10 and row["acceptance"] == flight_tracking.acceptance(row["flights"], targets)
        assert all(f["max_command_mps"] <= 0.75 + 1e-9 for f in row["flights"])  # (7) never above U
