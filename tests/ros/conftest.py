"""The ROS 2 node tests' environment: the wheel venv (built once, cached) and a runner that
starts a program of that venv inside a private network namespace.

DDS (Fast DDS here) binds every interface and finds its peers by multicast; inside
``unshare -n`` with only ``lo`` up, and discovery limited to localhost, a test's nodes see only
each other, never the host's network nor a parallel test.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from namespaces import namespaced, unshare_problem

SRC = Path(__file__).resolve().parents[2] / "src"

Runner = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture(scope="session")
def ros2_python() -> Path:
    """The Python of the wheel environment (rangedock.ros.wheels), built on first use."""
    from rangedock.ros.wheels import WheelsUnavailable, ensure_venv

    why = unshare_problem()
    if why:
        pytest.skip(f"the ROS 2 node tests run DDS in a private network namespace: {why}")
    try:
        return ensure_venv()
    except WheelsUnavailable as exc:
        pytest.skip(f"the ros-* wheels (rclpy for Python 3.11) cannot be installed here: {exc}")


@pytest.fixture(scope="session")
def ros2_run(ros2_python: Path) -> Runner:
    """``run(args, timeout=...)``: ``<wheel venv python> args...`` inside ``unshare -n`` (lo up, nice
    -10 where permitted: tests/namespaces.py), with rangedock's source on PYTHONPATH, Fast DDS,
    discovery on localhost only."""
    domain = str(os.getpid() % 200)

    def run(args: Sequence[str | os.PathLike[str]], *, timeout: float = 120.0,
            cwd: str | os.PathLike[str] | None = None) -> subprocess.CompletedProcess[str]:
        from rangedock.ros.wheels import environment

        env = environment(SRC, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                "ROS_DOMAIN_ID": domain, "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})
        return subprocess.run(namespaced([ros2_python, *args]), capture_output=True, text=True, timeout=timeout,
                              env=env, cwd=cwd)

    return run

