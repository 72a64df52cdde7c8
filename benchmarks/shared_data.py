"""Where the shared real-data recordings live (never copied into the repository).

The RCV and MILUV recordings may not be redistributed, so the benchmarks and tests read them
in place from ``../shared/data/uwb`` next to the repository root. Set ``RANGEDOCK_SHARED`` to
the ``shared`` folder to read them from elsewhere.

This is a helper of the repository, not of the library (an installed rangedock has no
repository around it): benchmarks import it from their own folder, tests as ``shared_data``
(``benchmarks`` is on pytest's ``pythonpath``).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["shared_dir", "uwb_data_dir", "rcv_log_path", "ENV_VAR"]

#: Environment variable naming the shared folder (the one holding data/uwb).
ENV_VAR = "RANGEDOCK_SHARED"

#: The repository root: this file is benchmarks/shared_data.py.
_REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    """``$RANGEDOCK_SHARED`` if set, else ``<repository root>/../shared`` (may not exist)."""
    env = os.environ.get(ENV_VAR)
    return Path(env) if env else _REPO_ROOT.parent / "shared"


def uwb_data_dir() -> Path | None:
    """The ``data/uwb`` folder of the shared data, or None when it is absent."""
    path = shared_dir() / "data" / "uwb"
    return path if path.is_dir() else None


def rcv_log_path(sequence: int) -> Path | None:
    """``rcv/rcv_<sequence>_ranges.csv`` of the shared data, or None when it is absent."""
    base = uwb_data_dir()
    if base is None:
        return None
    path = base / "rcv" / f"rcv_{int(sequence)}_ranges.csv"
    return path if path.is_file() else None
