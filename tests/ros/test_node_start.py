"""The real node refuses bad parameters at start: one line naming the rule, exit 2 (rclpy, in a
private network namespace)."""

from __future__ import annotations

from typing import Any

import pytest

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("parameters", "expected"),
    [
        (["max_range_age:=-1.0", "scenario:=section6_experiment"], "parameter max_range_age [s] must be > 0"),
        (["period:=0.1"], "without a scenario the gains are given one by one"),
        (["scenario:=fig2d", "estimator:=nope"], "parameter estimator: "),
        (["scenario:=fig2d", "speed:=3.0"], "unknown parameter speed; the node's parameters are"),
        # a vehicle must not fly into the landmark (d_eps = 0), nor on unproven gains unasked
        (["scenario:=fig2d"], "terminal distance 0 m is not above the safety minimum 0.99 m"),
        (["scenario:=fig2a", "terminal_distance:=1.5"], "allow_unproven:=true"),
        (["scenario:=section6_experiment", "vehicle_radius:=1.5"], "safety minimum 1.84 m"),
    ],
)
def test_bad_parameters_are_refused_at_start(ros2_run: Any, parameters: list[str], expected: str) -> None:
    args = ["-m", "rangedock", "ros2", "--ros-args"]
    for p in parameters:
        args += ["-p", p]
    proc = ros2_run(args, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("rangedock ros2: error: ") and expected in lines[0], lines[0]
