"""Ranges without odometry (a UWB module's capture) joined with another log's odometry (issue 24)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import rangedock as rd
from rangedock.cli import main
from rangedock.errors import LogError
from rangedock.io.logs import RangeLog, join_odometry, log_from_trajectory, read_ranges, write_log
from rangedock.io.uwb.export import CSV_COLUMNS
from rangedock.replay import replay

OFFSET = 12.5  # the vehicle's log starts 12.5 s before the module's first frame


def _flight(tmp_path: Path) -> tuple[Path, Path, RangeLog]:
    """A simulated 3D run written twice: the full log (odometry, truth) on the vehicle's clock,
    and the module's ranges alone on its own clock (t = 0 at its first frame), as uwb decode --csv."""
    sc = rd.load_scenario("journal_3d_noisy")
    tr = rd.simulate(sc.replace(duration=60.0))
    log = log_from_trajectory(tr)
    log = RangeLog(t=log.t + OFFSET, range=log.range, odometry=log.odometry, odometry_kind=log.odometry_kind,
                   true_position=log.true_position, landmark_position=log.landmark_position)
    full = tmp_path / "vehicle.csv"
    write_log(log, full)
    ranges = tmp_path / "ranges.csv"
    rows = [",".join(CSV_COLUMNS)]
    for t, r in zip(log.t, log.range, strict=True):
        if np.isfinite(r):
            rows.append(f"{t - OFFSET:.6f},{r:.6f},3,7,-80.5,-78.0,100,node_frame2")
    ranges.write_text("# rangedock uwb ranges (docs/uwb.md)\n" + "\n".join(rows) + "\n")
    return full, ranges, log


def test_the_joined_log_replays_as_the_log_it_came_from(tmp_path: Path) -> None:
    full, ranges, log = _flight(tmp_path)
    t, r, anchor, tag = read_ranges(ranges)
    assert set(anchor) == {3} and set(tag) == {7}
    joined = join_odometry((t, r, anchor, tag), log, time_offset=OFFSET)
    assert joined.meta["dropped_outside"] == 0 and joined.dimension == 3 and joined.has_ground_truth
    direct = replay(log, estimator="recommended").summary()
    again = replay(joined, estimator="recommended", anchor=3).summary()
    assert again.final_error_m == pytest.approx(direct.final_error_m, abs=1e-6)
    np.testing.assert_allclose(again.final_landmark_estimate, direct.final_landmark_estimate, atol=1e-6)
    # a wrong offset drops what falls outside the odometry's span, or says how to fix it
    part = join_odometry((t, r, anchor, tag), log, time_offset=OFFSET + 30.0)
    assert 0 < part.meta["dropped_outside"] < t.shape[0]
    with pytest.raises(LogError, match="--time-offset"):
        join_odometry((t, r, anchor, tag), log, time_offset=-1e4)


def test_replay_joins_a_capture_with_a_flight_log_on_the_command_line(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    full, ranges, log = _flight(tmp_path)
    out = tmp_path / "joined.json"
    code = main(["replay", str(ranges), "--odometry-from", str(full), "--time-offset", str(OFFSET), "--anchor", "3",
                 "--estimator", "recommended", "--json", str(out)])
    assert code == 0, capsys.readouterr().err
    got = json.loads(out.read_text())
    direct = replay(log, estimator="recommended").summary()
    assert got["final_error_m"] == pytest.approx(direct.final_error_m, abs=1e-6)
    assert got["joined"]["time_offset_s"] == OFFSET and got["joined"]["dropped_outside"] == 0
    capsys.readouterr()
    # --time-offset alone, and a ranges file without range_m, are one clear line each
    assert main(["replay", str(full), "--time-offset", "3"]) == 2
    assert "--time-offset goes with --odometry-from" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,distance\n0,1\n")
    assert main(["replay", str(bad), "--odometry-from", str(full)]) == 2
    assert "needs the columns t_s and range_m" in capsys.readouterr().err
    assert main(["replay", str(ranges), "--odometry-from", str(full), "--time-offset", "nan"]) == 2
    assert "--time-offset must be a finite number" in capsys.readouterr().err
