"""``rangedock ros2 uwb``: the parameters' checks (no ROS), and the real node publishing an emulated
LinkTrack's ranges as sensor_msgs/Range, then exiting with one line when the module is unplugged
(rclpy from the wheel environment, in a private network namespace)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from rangedock.errors import ParameterError
from rangedock.io.uwb import UwbRange
from rangedock.ros.uwb_node import UwbNodeConfig, range_value

DRIVER = Path(__file__).with_name("uwb_driver.py")


def test_parameters_are_checked_without_ros() -> None:
    c = UwbNodeConfig.from_parameters({"port": "/dev/ttyUSB0", "anchor": 3})
    assert (c.protocol, c.baud, c.tag, c.frame_id, c.min_range, c.max_range) == ("nlink", None, None,
                                                                                  "uwb_anchor_3", 0.1, 300.0)
    for bad, match in (({"anchor": 3}, "parameter port"), ({"port": "p"}, "parameter anchor"),
                       ({"port": "p", "anchor": 1, "protocol": "zigbee"}, "parameter protocol"),
                       ({"port": "p", "anchor": 1, "min_range": 5.0, "max_range": 1.0}, "min_range < max_range"),
                       ({"port": "p", "anchor": 1, "speed": 1}, "unknown parameter speed")):
        with pytest.raises(ParameterError, match=match):
            UwbNodeConfig.from_parameters(bad)


def test_range_values_follow_rep_117() -> None:
    r = lambda d: UwbRange(0, d, 0, 1)  # noqa: E731
    assert range_value(r(3.25), 0.1, 300.0) == 3.25
    assert math.isnan(range_value(r(0.0), 0.1, 300.0))
    assert range_value(r(0.05), 0.1, 300.0) == -math.inf and range_value(r(400.0), 0.1, 300.0) == math.inf


@pytest.mark.slow
def test_the_node_publishes_every_range_and_exits_when_unplugged(ros2_run: Any) -> None:
    proc = ros2_run([DRIVER], timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(proc.stdout)
    got = data["got"]
    assert [g["range"] for g in got[:-1]] == pytest.approx(data["sent"], abs=1e-5)  # every range of anchor 3
    assert got[-1]["range"] == "nan"  # the module's "no distance"
    assert {(g["frame"], round(g["min"], 5), round(g["max"], 3), g["type"]) for g in got} == {
        ("uwb_anchor_3", 0.1, 300.0, 1)}  # INFRARED: sensor_msgs/Range has no UWB type
    assert all(abs(g["stamp"] - g["t"]) < 0.5 for g in got)  # stamped when decoded
    assert data["returncode"] == 1 and data["exit_after_unplug_s"] < 3.0
    lines = [ln for ln in data["stderr"].splitlines() if ln.strip() and "[INFO]" not in ln]
    assert len(lines) == 1 and "lost" in lines[0] and data["port"] in lines[0], data["stderr"]


@pytest.mark.slow
@pytest.mark.parametrize(("parameters", "expected"), [
    (["port:=/dev/no-such-tty", "anchor:=1"], "cannot open UWB port '/dev/no-such-tty'"),
    (["port:=/dev/ttyS0"], "parameter anchor must name the landmark's anchor id"),
])
def test_bad_parameters_are_one_line_and_exit_2(ros2_run: Any, parameters: list[str], expected: str) -> None:
    args = ["-m", "rangedock", "ros2", "uwb", "--ros-args"]
    for p in parameters:
        args += ["-p", p]
    proc = ros2_run(args, timeout=60)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("rangedock ros2: error: ") and expected in lines[0], lines[0]
