"""Shared fixtures, hypothesis settings, the ``sitl`` and ``ros`` markers and the order of the suite.

The suite runs on every core (pytest-xdist, ``-n auto --dist loadgroup`` in pyproject.toml):

* ``sitl`` marks every test that starts ArduPilot or PX4 SITL, ``ros`` every test that needs
  rclpy (the ros-* wheel environment). Both are put on by fixture, never by hand: a test that
  flies SITL asks for ``ardupilot_sitl`` or ``px4_sitl`` (directly or through a fixture of its
  own), one that runs a ROS 2 program for ``ros2_python`` (tests/ros/conftest.py), and
  :func:`pytest_collection_modifyitems` marks whatever has one of them in its fixture closure.
  ``pytest -m "not sitl and not ros"`` is then the quick loop of an edit.
* The tests of one module run on one worker (their module fixtures are made once; those of
  :data:`SPREAD` one by one), and every ``sitl`` or ``ros`` test runs on one worker, one at a
  time: SITL and the DDS nodes are paced by a clock and judged on timing, so two of them never
  share the two cores, and a PX4 flight made once per session serves every module that asks
  for it (tests/px4_flights.py).
* A numba kernel is compiled by one worker; another that wants it meanwhile waits and loads it
  from the disk cache (tests/numba_once.py). The suite compiles at LLVM level 1, into a cache of
  its own (``.numba_cache`` in the checkout), never into the one a user's runs load.
* The long groups go first (the flights, then the modules that compile numba kernels), so that
  no long one is left to run alone at the end.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numba_once
import pytest
import suite_bytecode
from hypothesis import HealthCheck, settings

# A suite started in the background (`pytest &` in a script, a CI step run as a job) inherits
# SIGINT ignored, as POSIX shells start background jobs, and so does every program it starts:
# rangedock then rightly keeps ignoring it, and the Ctrl-C tests would signal a process that
# cannot hear. The suite's children meet SIGINT as a terminal gives it (a handler resets to the
# default in an exec'd child; only "ignored" is inherited).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# The suite keeps its bytecode where PYTHONDONTWRITEBYTECODE is set, in its children too (tests/suite_bytecode.py).
suite_bytecode.keep()

# The suite's kernels are compiled at -O1 into the checkout's .numba_cache/O1 (tests/numba_once.py);
# xdist workers share that disk cache, and each kernel is compiled by one of them.
numba_once.configure(Path(__file__).resolve().parents[1] / ".numba_cache")
numba_once.install()
numba_once.log_compiles(os.environ.get(numba_once.LOG_VARIABLE))  # benchmarks/suite_compile.py

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("dev", max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

TESTS = Path(__file__).resolve().parent

#: The fixtures that put a marker on every test whose fixture closure holds one of them.
MARKED_BY = {"ardupilot_sitl": "sitl", "px4_sitl": "sitl", "ros2_python": "ros"}

#: The xdist group of every ``sitl`` and ``ros`` test: one worker, one flight at a time.
REALTIME = "realtime"

#: Modules whose tests are spread over the workers one by one (each starts programs of its own,
#: for many seconds, and shares no fixture worth making once).
SPREAD = ("cli/test_interrupt.py",)

#: Modules run before the others (after the flights), longest first: measured on 2 cores from a
#: fresh clone, where the numba kernels they call are compiled (tens of seconds each).
FIRST = (
    "analysis/test_montecarlo.py",
    "cli/test_interrupt.py",
    "analysis/test_executor.py",
    "sim/batch/test_engine.py",
    "analysis/test_sweep.py",
    "estimators/test_compiled.py",
    "sim/batch/test_worlds.py",
    "cli/test_montecarlo.py",
    "test_doc_snippets.py",
    "cli/test_messages.py",
    "cli/test_output_rule.py",
)


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: a worker per core, and one more unless the flights are left out
    (``-m "not sitl and not ros"``). The flights' worker mostly waits on their clocks (a ROS 2
    flight runs in real time, SITL at 20x): the extra worker takes the CPU they leave, and the
    flights, at nice -10, are not slowed by it. Without them the suite is CPU-bound, and a third
    worker on 2 cores gained nothing (``benchmarks/suite_time.py --workers``; docs/testing.md)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    expr = " ".join((config.getoption("markexpr") or "").split())
    return cores if "not sitl" in expr and "not ros" in expr else cores + 1


@pytest.fixture(scope="session")
def ardupilot_sitl() -> Path:
    """The ArduCopter SITL folder; skips (saying why) where it or ``unshare -n`` is missing.
    A test that asks for it (directly or through another fixture) is marked ``sitl``."""
    from namespaces import ardupilot_sitl_dir

    return ardupilot_sitl_dir()


@pytest.fixture(scope="session")
def px4_sitl() -> Path:
    """The PX4 SITL folder; skips where ../shared/tools/px4-sitl is absent. Marks ``sitl``."""
    from px4_flights import require_px4

    return require_px4()


def _module(item: pytest.Item) -> str:
    return item.path.relative_to(TESTS).as_posix() if item.path.is_relative_to(TESTS) else str(item.path)


def _group(item: pytest.Item) -> str:
    if item.get_closest_marker("sitl") or item.get_closest_marker("ros"):
        return REALTIME
    return item.nodeid if _module(item) in SPREAD else _module(item)


def _rank(item: pytest.Item, group: str) -> int:
    if group == REALTIME:
        return 0
    module = _module(item)
    return 1 + FIRST.index(module) if module in FIRST else 1 + len(FIRST)


@pytest.hookimpl(tryfirst=True)  # before -m selects on the markers put on here
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    groups = {}
    for item in items:
        closure = set(getattr(item, "fixturenames", ()))
        for fixture, mark in MARKED_BY.items():
            if fixture in closure:
                item.add_marker(mark)
        groups[item.nodeid] = _group(item)
        item.add_marker(pytest.mark.xdist_group(groups[item.nodeid]))
    items.sort(key=lambda item: _rank(item, groups[item.nodeid]))  # stable: file order within a rank
