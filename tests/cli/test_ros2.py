"""``rangedock ros2`` in the core environment: its parameter list, and a clear line without rclpy."""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

from rangedock.cli import _COMMANDS, build_parser
from rangedock.ros.core import PARAMETERS

from ._run import assert_one_line_error, run_cli


def test_ros2_is_a_command() -> None:
    assert "ros2" in _COMMANDS
    assert "ros2" in build_parser().format_help()


def test_parameters_are_listed_without_ros(capsys: Any) -> None:
    code, out, _ = run_cli(["ros2", "--parameters"], capsys)
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()]
    assert names == list(PARAMETERS)
    rows = {line.split()[0]: line.split()[1] for line in out.splitlines()}
    assert rows["max_range_age"] == "0.5" and rows["period"] == "(unset)" and rows["planar"] == "false"


@pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None, reason="rclpy is installed here")
def test_without_rclpy_one_line_says_what_to_install(capsys: Any) -> None:
    code, out, err = run_cli(["ros2", "--ros-args", "-p", "scenario:=fig2d"], capsys)
    assert_one_line_error(code, err)
    assert "needs rclpy" in err and "source a ROS 2 install" in err and "rangedock[ros2]" in err
    assert "docs/ros.md" in err and out == ""
