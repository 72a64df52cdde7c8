"""PX4 SITL for the tests: where it is, running a driver in a private network namespace, and
flights of ``benchmarks/px4_flight.py`` made once per test session (each flight is a fresh PX4).

PX4 binds every interface, so every driver runs as ``unshare -n sh -c 'ip link set lo up && exec
python ...'``: its traffic stays on the namespace's own 127.0.0.1, and parallel tests are apart.
The tests skip only where ``../shared/tools/px4-sitl`` is absent.
"""

from __future__ import annotations

import atexit
import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import pytest
from namespaces import namespaced
from shared_data import shared_dir

REPO = Path(__file__).resolve().parents[1]
SITL = shared_dir() / "tools" / "px4-sitl"
DRIVER = REPO / "benchmarks" / "px4_flight.py"


def require_px4() -> Path:
    """The PX4 SITL folder, or skip the test when ../shared (with tools/px4-sitl) is absent."""
    if not (SITL / "bin" / "px4").is_file():
        pytest.skip(f"PX4 SITL not found at {SITL} (../shared/tools/px4-sitl is absent)")
    return SITL


def in_namespace(args: list[str], *, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    """Run ``python ARGS`` inside a private network namespace with only lo up (at nice -10 where
    permitted: tests/namespaces.py)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO / "benchmarks"),
                                                       os.environ.get("PYTHONPATH", "")]))
    env["RANGEDOCK_PX4_SITL"] = str(SITL)
    return subprocess.run(namespaced([sys.executable, *args]), capture_output=True, text=True, timeout=timeout,
                          env=env, check=False)


def run_json(args: list[str], *, timeout: float = 240.0) -> Any:
    """Run a driver that prints one JSON document; fail the test with its stderr otherwise."""
    proc = in_namespace(args, timeout=timeout)
    if proc.returncode != 0:
        pytest.fail(f"driver {args[:2]} exited {proc.returncode}: {proc.stderr[-3000:]}")
    return json.loads(proc.stdout)


#: Refusals of the start sequence (arming, take-off) after which a flight is flown once more:
#: PX4 SITL refused the start of about one flight in thirty so on a loaded 2-core host (two of
#: some sixty in eight CI runs, one of about ninety flown by hand with the cores saturated; none
#: reproduced since), before rangedock's loop had begun.
START_REFUSALS = ("arming", "taking off", "settling after the take-off", "switching to OFFBOARD",
                  "streaming setpoints before OFFBOARD", "waiting for PX4's local position")


@functools.cache
def _flight(options: tuple[tuple[str, str], ...]) -> dict[str, Any]:
    folder = Path(tempfile.mkdtemp(prefix="rangedock-px4-test-"))
    atexit.register(shutil.rmtree, folder, True)  # the logs serve the whole session, then go
    args = [str(DRIVER), "--log", str(folder / "flight.csv"), "--ulog", str(folder / "flight.ulg")]
    for name, value in options:
        if name == "param":
            for item in value.split(";"):
                args += ["--param", item]
        else:
            args += [f"--{name.replace('_', '-')}", value]
    out = dict(run_json(args))
    refused = out.get("refused") or ""
    if "periods" not in out and refused.startswith(START_REFUSALS):
        # the stack refused the start sequence: not what the tests judge (the loop, its failsafes),
        # and said aloud, with how far it got (Px4.takeoff), so that a pattern would show
        warnings.warn(f"PX4 SITL refused the start of a flight ({dict(options)}): {refused}; flying it again",
                      stacklevel=1)
        out = dict(run_json(args), first_refusal=refused)
    return out


def flight(**options: Any) -> dict[str, Any]:
    """The summary of one PX4 docking flight (``benchmarks/px4_flight.py`` options as keywords;
    ``param="A=1;B=2"``), flown once per session for each set of options."""
    require_px4()
    return _flight(tuple(sorted((k, str(v)) for k, v in options.items())))
