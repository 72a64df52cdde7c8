"""Run a benchmark script inside a private network namespace (loopback only), re-executing it there.

The SITL peers (ArduPilot, PX4) bind every interface; the benchmarks that fly them run
themselves again under ``unshare -n`` with the loopback up, marked by an environment variable
so that the inner run knows it is inside.
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import NoReturn


def inside(flag: str) -> bool:
    """True in the re-executed run (``flag`` set to 1 in the environment)."""
    return os.environ.get(flag) == "1"


def rerun_inside(flag: str) -> NoReturn:
    """Run this script again, with the same arguments, in a private network namespace; exit with its code."""
    env = dict(os.environ, **{flag: "1"})
    inner = "ip link set lo up && exec " + " ".join(f"'{a}'" for a in [sys.executable, *sys.argv])
    sys.exit(subprocess.run(["unshare", "-n", "sh", "-c", inner], env=env).returncode)
