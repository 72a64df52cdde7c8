"""Named columns out: one pandas DataFrame builder and one numeric CSV writer for every result.

Every result type with a table (Trajectory, ReplayResult, RangeLog, BatchResult, MonteCarloResult,
SweepResult) gives ``columns()`` - a dict of unit-suffixed names to arrays - and builds its
``to_dataframe()`` (and, where every column is a number, its CSV) with these helpers.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._outputs import write_file

__all__ = ["dataframe", "write_numeric_csv"]


def dataframe(columns: Mapping[str, Any], owner: str) -> Any:
    """``pandas.DataFrame(columns)``; an ImportError naming the ``data`` extra without pandas."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(f"{owner}.to_dataframe needs pandas: pip install 'rangedock[data]'") from None
    return pd.DataFrame(dict(columns))


def write_numeric_csv(path: str | Path, columns: Mapping[str, Any], *, header: str = "") -> Path:
    """Write numeric columns as CSV: a header line of the names (after ``header`` lines, if
    given), 10 significant digits, a missing value as ``nan``."""
    path = Path(path)
    names = list(columns)
    table = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    top = (header + "\n" if header else "") + ",".join(names)
    # written under the one output rule (atomic; a device, FIFO or symlink's target written through)
    return write_file(path, lambda tmp: np.savetxt(tmp, table, delimiter=",", header=top, comments="", fmt="%.10g"))
