"""One entry point for every log (rangedock.io.read_range_log): the same RangeLog whatever the
format, the reader chosen by the path, the options of another format refused by name, and bad
input one LogError (the type the command line reports as bad input)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rangedock.errors import LogError
from rangedock.io import log_kind, read_range_log
from rangedock.io.logs import RangeLog, read_log

pytest.importorskip("rosbags")
from rangedock.io.bags import BagReport, read_bag, write_bag  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"
LIAS = DATA / "lias" / "lias_fast_tag0_slice_ranges.csv"
ULOG = DATA / "px4" / "docking_sih.ulg"


def test_every_format_gives_the_same_rangelog_and_only_a_bag_a_report(tmp_path: Path) -> None:
    csv = read_range_log(LIAS, anchor=1)
    assert isinstance(csv, RangeLog) and csv.anchors == (1,) and csv.report is None
    np.testing.assert_array_equal(csv.range, read_log(LIAS, anchor=1).range)
    bag = write_bag(read_log(LIAS), tmp_path / "lias.mcap")
    assert log_kind(bag) == "bag" and log_kind(LIAS) == "csv" and log_kind(ULOG) == "ulog"
    back = read_range_log(bag, anchor=1)  # the topics default to /uwb/range and /odom
    assert isinstance(back, RangeLog) and isinstance(back.report, BagReport)
    assert back.report.name == "bag" and back.report.anchor == "anchor_1"
    assert back.report.describe()[0] == f"bag {bag} (ros2-mcap, header stamps, anchor anchor_1):"
    assert back.report.describe()[1].startswith("  /uwb/range: ")
    np.testing.assert_allclose(back.range, csv.range)
    np.testing.assert_allclose(back.positions(), csv.positions(), atol=1e-9)
    # the bag's own reader returns the same shape, the report carried through a selection
    direct = read_bag(bag, range_topic="/uwb/range", odom_topic="/odom", anchor=1)
    assert isinstance(direct, RangeLog) and direct.report is not None
    both = dataclasses.replace(read_log(LIAS), report=direct.report)  # anchors 1 and 5
    assert both.select(anchor=5).anchors == (5,) and both.select(anchor=5).report is direct.report
    if ULOG.exists():
        pytest.importorskip("pyulog")
        ulog = read_range_log(ULOG, landmark=(8.0, -6.0, -3.0), planar=True)
        assert isinstance(ulog, RangeLog) and ulog.layout == "ulog" and ulog.dimension == 2 and ulog.report is None


def test_the_options_of_another_format_are_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"is a CSV log: range_topic, stamp are not options of its reader \(it takes "
                                       r"anchor, tag\)"):
        read_range_log(LIAS, range_topic="/r", stamp="bag")
    with pytest.raises(LogError, match=r"is a PX4 ULog: anchor is not an option of its reader"):
        read_range_log(ULOG, anchor=1)
    with pytest.raises(LogError, match="a CSV log's anchors are integer ids"):
        read_range_log(LIAS, anchor="anchor_1")
    with pytest.raises(TypeError, match="unexpected keyword argument 'rnge_topic'"):
        read_range_log(LIAS, rnge_topic="/r")
    assert read_range_log(LIAS, range_topic=None, anchor=5).anchors == (5,)  # None: not given
    folder = tmp_path / "not-a-bag"
    folder.mkdir()
    with pytest.raises(LogError, match="a folder, and not a ROS 2 bag"):
        read_range_log(folder)
    with pytest.raises(LogError, match="time_offset goes with odometry_from"):
        read_range_log(LIAS, time_offset=1.0)


def test_bad_input_is_a_log_error_and_a_missing_file_an_os_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,range_m,dx_m,dy_m\n0,1,0,0\n1,abc,0.1,0\n")
    with pytest.raises(LogError, match=r"row 2 \(line 3\), column range_m: .abc. is not a number"):
        read_range_log(bad)
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"\x89MCAP0\r\n not really")
    with pytest.raises(LogError, match="cannot read the bag"):
        read_range_log(broken)
    with pytest.raises(FileNotFoundError):
        read_range_log(tmp_path / "absent.csv")


def test_ranges_without_odometry_are_joined_with_any_log(tmp_path: Path) -> None:
    log = read_log(LIAS, anchor=1)
    bag = write_bag(read_log(LIAS), tmp_path / "odometry.bag")
    ranges = tmp_path / "ranges.csv"
    rows = ["t_s,range_m,anchor_id"] + [f"{t:.9f},{r:.6f},1" for t, r in zip(log.t, log.range, strict=True)]
    ranges.write_text("\n".join(rows) + "\n")
    joined = read_range_log(ranges, odometry_from=bag, anchor=1)
    assert joined.meta["dropped_outside"] == 0 and joined.anchors == (1,)
    assert joined.report is not None and joined.report.format == "ros1"  # the odometry's reading
    np.testing.assert_allclose(joined.positions(), log.positions(), atol=1e-6)
    with pytest.raises(LogError, match="a ranges CSV's anchors are integer ids"):
        read_range_log(ranges, odometry_from=bag, anchor="anchor_1")
