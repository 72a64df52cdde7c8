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
    for name, stack, gps, estimator, tracking in flight_3d.ROWS:
        row = data["rows"][name]
        assert (row["stack"], row["gps"], row["estimator"], row["tracking"]) == (stack, gps, estimator, tracking)
        assert len(row["flights"]) == 10 and row["acceptance"] == flight_3d.acceptance(row["flights"])
        for f, (lm, h0) in zip(row["flights"], geometry, strict=True):
            assert f["landmark_ned"] == list(lm) and f["takeoff_m"] == h0
            assert f["inside_band"] == (f["altitude_band_m"][0] <= f["min_true_altitude_m"]
                                        and f["max_true_altitude_m"] <= f["altitude_band_m"][1])
    heights = [-lm[2] for lm, h0 in geometry]  # the landmarks' heights above the ground
    relative = [-lm[2] - h0 for lm, h0 in geometry]  # the landmark above (+) or below (-) the take-off height
    assert min(heights) >= 5.0 - 1e-9 and all(-15.0 <= dz <= 15.0 for dz in relative)
    assert min(relative) == -15.0 and max(relative) == 15.0  # 0-15 m above or below, both ends flown
    assert sum(dz < 0 for dz in relative) == sum(dz > 0 for dz in relative)


def test_the_tracking_rows_hold_ten_flights_and_their_verdicts_follow() -> None:
    data = _results("flight_tracking")
    assert list(data["rows"]) == [r[0] for r in flight_tracking.ROWS]
    for name, stack, condition, estimator, tracking, truth in flight_tracking.ROWS:
        row = data["rows"][name]
        assert (row["stack"], row["condition"], row["estimator"], row["tracking"], row["truth_odometry"]) == (
            stack, condition, estimator, tracking, truth)
        targets = flight_tracking.TARGETS[condition] if tracking else None
        assert len(row["flights"]) == 10 and row["acceptance"] == flight_tracking.acceptance(row["flights"], targets)
        assert all(f["max_command_mps"] <= 0.75 + 1e-9 for f in row["flights"])  # (7) never above U
        if tracking:  # the setpoint within tracking's bound, the mean measured speed not above U
            assert all(f["max_setpoint_mps"] <= 2 * 0.75 + 1e-9 for f in row["flights"])
            assert all(f["mean_measured_speed_mps"] <= 0.75 for f in row["flights"])
        else:
            assert all(f["max_setpoint_mps"] <= 0.75 + 1e-9 for f in row["flights"])  # the command as it is
