"""PX4 ULog flight logs read as range logs (rangedock.io.ulog) and replayed by 'rangedock replay'.

On the committed ULog of a real PX4 SITL docking flight (tests/data/px4) and on one flown at
test time against PX4 SITL (inside a private network namespace), whose ULog replay must score
like the replay of rangedock's own CSV log of the same flight.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyulog")

from px4_flights import flight  # noqa: E402

from rangedock.cli import main  # noqa: E402
from rangedock.errors import LogError  # noqa: E402
from rangedock.io.logs import read_log  # noqa: E402
from rangedock.io.ulog import DOWNWARD, distance_sensors, read_ulog  # noqa: E402
from rangedock.replay import replay  # noqa: E402
from rangedock.sim.scenario import load_scenario  # noqa: E402

ULOG = Path(__file__).resolve().parents[1] / "data" / "px4" / "docking_sih.ulg"
LANDMARK = (8.0, -6.0, -3.0)  # where the committed flight's landmark was (tests/data/px4/README.md)


def test_lists_the_distance_sensors_of_the_log():
    sensors = distance_sensors(ULOG)
    assert [s.instance for s in sensors] == [0, 1]
    assert sensors[0].orientation == DOWNWARD and sensors[1].orientation == 0
    assert sensors[1].samples > 250
    assert "downward rangefinder" in sensors[0].describe()


def test_reads_ranges_odometry_and_truth_in_one_frame():
    log = read_ulog(ULOG, landmark=LANDMARK)
    assert log.layout == "ulog" and log.dimension == 3 and log.odometry_kind == "position"
    assert log.meta["range_instance"] == 1 and log.meta["truth"] == "vehicle_global_position_groundtruth"
    assert log.n_rows == distance_sensors(ULOG)[1].samples
    assert np.all(np.diff(log.t) >= 0)
    assert 20.0 < log.t[-1] - log.t[0] < 60.0
    # the range was the true distance to the landmark, in cm: truth and landmark share the EKF frame
    true_range = np.linalg.norm(log.true_position - log.landmark_position, axis=1)
    err = np.abs(log.range - true_range)
    assert np.median(err) < 0.03 and err.max() < 0.1
    # the EKF (with GPS) follows the truth to decimetres
    assert np.abs(log.odometry - log.true_position).max() < 1.0
    # the vehicle flew towards the landmark: the range fell by several metres
    assert log.range[0] - log.range[-1] > 5.0


def test_planar_form_uses_the_relative_height():
    log3 = read_ulog(ULOG, landmark=LANDMARK)
    log2 = read_ulog(ULOG, landmark=LANDMARK, planar=True)
    assert log2.dimension == 2 and log2.meta["planar"] is True
    qz = log3.odometry[:, 2] - LANDMARK[2]
    assert np.allclose(log2.range**2, np.maximum(log3.range**2 - qz**2, 0.0))
    assert np.all(log2.range <= log3.range + 1e-12)
    assert np.allclose(log2.odometry, log3.odometry[:, :2])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"range_orientation": 3}, "no distance_sensor has orientation 3; the log holds instance 0"),
        ({"range_device_id": 1}, "no distance_sensor has device_id 1"),
        ({"range_instance": 5}, "instance 5"),
        ({"planar": True}, "planar needs the landmark"),
        ({"landmark": (1.0, 2.0)}, "three finite numbers"),
        ({"start_s": 1e6}, "no range of distance_sensor instance 1"),
    ],
)
def test_bad_choices_are_refused_with_what_the_log_holds(options, match):
    with pytest.raises(LogError, match=match):
        read_ulog(ULOG, **options)


def test_the_downward_rangefinder_can_be_chosen_explicitly():
    log = read_ulog(ULOG, range_orientation=DOWNWARD)
    assert log.meta["range_instance"] == 0
    assert np.median(log.range) == pytest.approx(-np.median(log.odometry[:, 2]), abs=0.5)  # it measures height


def test_not_a_ulog_and_missing_file(tmp_path):
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a ulog at all" * 10)
    with pytest.raises(LogError, match="not a readable PX4 ULog"):
        read_ulog(bad)
    with pytest.raises(FileNotFoundError):
        read_ulog(tmp_path / "missing.ulg")


def test_replay_cli_reads_a_ulog(tmp_path, capsys):
    out = tmp_path / "s.json"
    code = main(["replay", str(ULOG), "--landmark-ned", "8,-6,-3", "--planar", "--scenario", "section6_experiment",
                 "--json", str(out)])
    assert code == 0
    summary = json.loads(out.read_text())
    assert summary["n_ranges"] == distance_sensors(ULOG)[1].samples
    assert summary["final_error_m"] < 1.0  # the estimate converged during the docking
    assert "replay of" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--landmark-ned", "1,2"], "--landmark-ned takes three numbers"),
        (["--range-orientation", "9"], "no distance_sensor has orientation 9"),
    ],
)
def test_replay_cli_refuses_bad_ulog_options_in_one_line(argv, message, capsys):
    assert main(["replay", str(ULOG), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_replay_cli_refuses_ulog_options_for_a_csv(capsys):
    csv = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
    assert main(["replay", str(csv), "--anchor", "1", "--planar"]) == 2
    assert "--planar: options for a PX4 ULog (.ulg), but" in capsys.readouterr().err


@pytest.mark.slow
def test_ulog_of_a_sitl_flight_replays_like_its_csv_log(px4_sitl):
    """A docking flight against PX4 SITL: the ULog PX4 wrote and rangedock's CSV log of the same
    flight give the same final landmark error in replay (within 0.1 m), both ending at the same
    range: the docking tick's. (It once failed on a loaded machine, 0.216 m against 0.051 m: the
    hold at DOCKED announced the sensor again with an invalid sample right after the last range,
    PX4's logger kept only the later of the two, and the ULog's replay ended one period early,
    where this estimator, still in its transient, moves its estimate by up to 0.16 m a period.)
    PX4 stamps a range when it arrives, 0-16 ms of vehicle time after the tick, and the reader
    pairs it with the EKF position published at or before the stamp (the loop's own sample for
    most ranges, one 8 ms later for the rest; interpolated at the stamp, the odometry was later
    for nearly all, and the final errors differed by up to 0.15 m on a loaded machine). What
    remains (0.01-0.06 m measured under load) is those later samples, the truth's timing and
    the centimetres of DISTANCE_SENSOR. Flown at speed factor 2: the wall milliseconds of the
    delay count N times in vehicle time at speed factor N."""
    f = flight(landmark_ned="8,-6,-3", speed_factor=2)
    assert f["docked"] is True, f.get("refused") or f.get("message")
    params = load_scenario("section6_experiment").params
    csv_log = read_log(f["log"])
    ulog_log = read_ulog(f["ulog"], landmark=(8.0, -6.0, -3.0), planar=True)
    # the same ranges, in cm (the loop announced its sensor to PX4 before the docking, flagged
    # invalid, so that PX4's logger was subscribed when the first range came)
    # (a heavily loaded machine may lose one or two of the UDP messages or log samples)
    assert csv_log.n_rows - 3 <= ulog_log.n_rows <= csv_log.n_rows
    cols = np.genfromtxt(f["log"], delimiter=",", names=True, skip_header=2)  # after the two comment lines
    ulog_3d = read_ulog(f["ulog"])
    # each ULog range is the one the loop sent at the tick before PX4 stamped it (0-30 ms later),
    # paired with the loop's own odometry sample or one a few ms later
    rows_odo = np.searchsorted(cols["vehicle_time_s"], ulog_3d.t + 1e-9, side="right") - 1
    ekf = np.column_stack([cols["ekf_north_m"], cols["ekf_east_m"], cols["ekf_down_m"]])[rows_odo]
    same = np.all(np.abs(ulog_3d.odometry - ekf) < 1e-4, axis=1)
    assert same.mean() > 0.5, f"only {same.mean():.0%} of the ranges paired with the loop's own sample"
    row = np.searchsorted(cols["vehicle_time_s"], ulog_3d.t + 1e-9, side="right") - 1
    assert np.all(row >= 0) and np.all(ulog_3d.t - cols["vehicle_time_s"][row] < 0.1)
    assert np.abs(ulog_3d.range - cols["range_3d_m"][row]).max() <= 0.0051
    # the planar distance also carries the EKF height, taken a few ms later in the ULog
    assert np.abs(ulog_log.range - cols["range_m"][row]).max() <= 0.03
    # the last range of the flight (the docking tick's) is in the ULog: the final errors compare
    # the same tick
    assert row[-1] == csv_log.n_rows - 1
    a = replay(csv_log, params=params).summary()
    b = replay(ulog_log, params=params).summary()
    # within what the estimate, still in its transient, moves in one period (0.16 m): the same
    # ranges on odometry some milliseconds apart can leave the two replays a period out of step
    # (measured 0.003-0.06 m over eight flights here, five with both cores busy; two CI runs gave
    # 0.113 m with no range missing), and 0.16 m more for each range the ULog lost (allowed
    # above: one update fewer). The early end that once failed this is asserted above.
    missing = csv_log.n_rows - ulog_log.n_rows
    assert abs(a.final_error_m - b.final_error_m) < 0.16 * (1 + missing), (
        f"final errors {a.final_error_m:.3f} m (CSV) and {b.final_error_m:.3f} m (ULog); {missing} ranges "
        "missing from the ULog")
    # the odometry differs by millimetres (PX4 stamps a range when it arrives, 4-30 ms after the
    # tick the loop used), which the estimator turns into decimetres mid-flight
    assert abs(a.median_error_second_half_m - b.median_error_second_half_m) < 0.3
    assert b.final_error_m < 1.0


@pytest.mark.slow
def test_truth_from_the_local_groundtruth_agrees_with_the_global_one(px4_sitl, tmp_path):
    """Without vehicle_global_position_groundtruth the reader falls back on the local ground truth,
    moved from the simulator's origin to the EKF's: the same true positions to centimetres."""
    from pyulog import ULog

    f = flight(landmark_ned="8,-6,-3", speed_factor=2)
    only_local = tmp_path / "local_truth.ulg"
    ULog(f["ulog"], ["distance_sensor", "vehicle_local_position", "vehicle_local_position_groundtruth"]).write_ulog(
        str(only_local))
    a = read_ulog(f["ulog"])
    b = read_ulog(only_local)
    assert a.meta["truth"] == "vehicle_global_position_groundtruth"
    assert b.meta["truth"] == "vehicle_local_position_groundtruth"
    assert np.abs(a.true_position - b.true_position).max() < 0.05


def test_samples_flagged_invalid_are_left_out(tmp_path):
    """rangedock fly announces its range to PX4 with samples flagged invalid (signal_quality 0 in
    the log): they are no ranges, and an instance with nothing else is no candidate."""
    from pyulog import ULog

    src = ULog(str(ULOG))
    uwb = next(d for d in src.data_list if d.name == "distance_sensor" and d.multi_id == 1)
    quality = uwb.data["signal_quality"]
    quality[:10] = 0  # the first ten flagged invalid
    partly = tmp_path / "partly.ulg"
    src.write_ulog(str(partly))
    full = read_ulog(ULOG)
    log = read_ulog(partly)
    assert log.n_rows == full.n_rows - 10
    assert np.array_equal(log.range, full.range[10:])
    quality[:] = 0
    none_valid = tmp_path / "invalid.ulg"
    src.write_ulog(str(none_valid))
    assert distance_sensors(none_valid)[1].samples == 0
    with pytest.raises(LogError, match="none that is not a downward rangefinder"):
        read_ulog(none_valid)


def test_replay_cli_refuses_bag_and_anchor_options_for_a_ulog(capsys):
    """One reader per path: the ROS bag options and --anchor mean nothing for a ULog, and say so."""
    assert main(["replay", str(ULOG), "--range-topic", "/uwb/range"]) == 2
    assert "--range-topic: options for a ROS bag, but" in capsys.readouterr().err
    assert main(["replay", str(ULOG), "--anchor", "1"]) == 2
    assert "a PX4 ULog holds one range sensor" in capsys.readouterr().err


def test_replay_cli_refuses_ulog_options_for_a_bag(tmp_path, capsys):
    from rangedock.io.bags import write_bag
    from rangedock.io.logs import read_log

    csv = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
    bag = write_bag(read_log(csv).select(anchor=1), tmp_path / "flight.mcap")
    assert main(["replay", str(bag), "--range-instance", "1"]) == 2
    assert "--range-instance: options for a PX4 ULog (.ulg), but" in capsys.readouterr().err
