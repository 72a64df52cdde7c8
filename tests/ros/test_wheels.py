"""Where the wheel environment lives and what goes into it (rangedock.ros.wheels), without building it."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from rangedock.ros import wheels

ROOT = Path(__file__).resolve().parents[2]


def test_the_ros2_extra_is_the_wheel_list() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]["optional-dependencies"]
    assert tuple(extras["ros2"]) == wheels.REQUIREMENTS
    # never pulled in with everything else: the wheels re-execute every interpreter of the environment
    (everything,) = extras["all"]
    assert "ros2" not in everything.split("[", 1)[1].rstrip("]").split(",")
    wheel_names = {r.split("=")[0] for r in wheels.REQUIREMENTS}
    assert not wheel_names & {r.split(">")[0].split("=")[0] for r in extras["test"]}  # (mcap-ros2-support is no wheel)


def test_the_venv_is_in_the_cache_named_by_the_requirements(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folder = wheels.venv_dir()
    assert folder.parent == tmp_path / "rangedock" and folder.name.startswith("ros2-venv-")
    assert wheels.venv_dir(tmp_path / "other").parent == tmp_path / "other" / "rangedock"
    monkeypatch.setattr(wheels, "REQUIREMENTS", (*wheels.REQUIREMENTS, "ros-tf2-msgs"))
    assert wheels.venv_dir() != folder  # a new requirement list: a new environment


def test_the_environment_runs_the_source_with_fast_dds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "1")
    monkeypatch.setenv("VIRTUAL_ENV", "/somewhere/.venv")
    env = wheels.environment("/repo/src", {"ROS_DOMAIN_ID": "7"})
    assert env["PYTHONPATH"] == "/repo/src" and env["ROS_DOMAIN_ID"] == "7"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    # the bootstrapper must run again in the new interpreter, and no other venv leaks in
    assert "_ROS_WHEELS_BOOTSTRAP_COMPLETE" not in env and "VIRTUAL_ENV" not in env


def test_a_failed_step_is_one_line_naming_it(tmp_path: Path) -> None:
    with pytest.raises(wheels.WheelsUnavailable, match=r"^probing failed: .+"):
        wheels._run([sys.executable, "-c", "raise SystemExit('no luck')"], "probing", 30)

