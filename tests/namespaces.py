"""Private network namespaces for the tests that start SITL or DDS, and where ArduCopter SITL is.

SITL (ArduPilot, PX4) and Fast DDS bind every interface, so each runs inside ``unshare -n sh -c
'ip link set lo up && exec ...'``: its traffic stays on the namespace's own 127.0.0.1, and tests
running at once (pytest-xdist) are kept apart. The fixtures of tests/conftest.py and
tests/ros/conftest.py skip, saying why, only where a firmware is absent or ``unshare -n`` is not
permitted.

What runs in there plays an on-board computer (the autopilot, rangedock, the ROS 2 nodes), which
runs its flight software ahead of anything else, and is judged on timing: so it runs at nice -10
where that is permitted (root, as ``unshare -n`` mostly is), and the other tests of a busy
machine (the other pytest-xdist worker) take the CPU it leaves. Where it is not permitted it
runs at the normal priority, silently (tests/vehicle/sitl_driver.py does the same for itself).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]

#: The niceness of what runs in a namespace (see above).
PRIORITY = -10


def namespaced(argv: Sequence[str | os.PathLike[str]]) -> list[str]:
    """The command that runs ``argv`` in a private network namespace with only lo up, at nice
    :data:`PRIORITY` where permitted; its exit status and output are ``argv``'s own."""
    inner = f'ip link set lo up && {{ renice -n {PRIORITY} -p $$ >/dev/null 2>&1 || true; }} && exec "$0" "$@"'
    return ["unshare", "-n", "sh", "-c", inner, *(str(a) for a in argv)]


@cache
def unshare_problem() -> str:
    """"" when ``unshare -n`` with ``ip link set lo up`` works here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs the unshare and ip commands (util-linux, iproute2)"
    try:
        proc = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True,
                              timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unshare -n failed: {exc}"
    if proc.returncode != 0:
        return f"unshare -n is not permitted here (root or user namespaces needed): {proc.stderr.strip()}"
    return ""


def ardupilot_sitl_dir() -> Path:
    """``$RANGEDOCK_ARDUPILOT_SITL`` or ``../shared/tools/ardupilot-sitl`` next to the repository
    (never copied into it); skips the test where it has no ``arducopter`` or namespaces fail."""
    from rangedock.vehicle.sitl import ENV_VAR, sitl_dir

    folder = sitl_dir() if os.environ.get(ENV_VAR) else REPO.parent / "shared" / "tools" / "ardupilot-sitl"
    if not (folder / "arducopter").is_file():
        pytest.skip(f"ArduCopter SITL not found at {folder} (../shared/tools/ardupilot-sitl next to the repository)")
    why = unshare_problem()
    if why:
        pytest.skip(f"SITL runs in a private network namespace: {why}")
    return folder


def run_sitl_driver(driver: Path, case: str, tmp: str, *, timeout: float) -> dict[str, Any]:
    """``driver CASE OUT SITL`` (tests/vehicle/sitl_driver.py: one scripted SITL flight) inside a
    private network namespace, in ``tmp``; the JSON it wrote to ``OUT``."""
    import json
    import sys

    import rangedock

    out = Path(tmp) / f"{case}.result.json"
    env = dict(os.environ)
    src = str(Path(rangedock.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, str(driver.parent), env.get("PYTHONPATH", "")])
    inner = f"ip link set lo up && exec {sys.executable} {driver} {case} {out} {ardupilot_sitl_dir()}"
    proc = subprocess.run(["unshare", "-n", "sh", "-c", inner], capture_output=True, text=True, timeout=timeout,
                          cwd=tmp, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())  # type: ignore[no-any-return]
