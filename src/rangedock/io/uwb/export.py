"""Decoded frames to files: JSON lines (one per frame, then the counts) and the range log's CSV columns."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .base import DecoderCounts, UwbFrame

__all__ = ["CSV_COLUMNS", "frames_to_rows", "write_ranges_csv", "write_frames_json"]

#: Columns of :func:`write_ranges_csv`: the range log's ``t_s, range_m, anchor_id, tag_id``
#: (docs/log-format.md) and what the module adds.
CSV_COLUMNS = ("t_s", "range_m", "anchor_id", "tag_id", "fp_rssi_dbm", "rx_rssi_dbm", "quality", "frame")


def frames_to_rows(frames: Iterable[UwbFrame], *, rate_hz: float = 10.0) -> list[tuple[Any, ...]]:
    """One row per range (:data:`CSV_COLUMNS`). ``t_s`` is the module's clock (NLink: the system
    time, else the local time) from the first frame; a frame without a clock (DWM1001) is
    placed at its index / ``rate_hz`` (the module's update rate)."""
    rows: list[tuple[Any, ...]] = []
    t0: float | None = None
    for k, f in enumerate(frames):
        t = f.time_s()
        if t is None:
            t = k / rate_hz
        if t0 is None:
            t0 = t
        for r in f.ranges:
            rows.append((t - t0, r.range_m, r.anchor_id, r.tag_id, r.fp_rssi_dbm, r.rx_rssi_dbm, r.quality, f.frame))
    return rows


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}" if abs(v) < 1e5 else repr(v)
    return str(v)


def write_ranges_csv(frames: Sequence[UwbFrame], path: str | Path, *, rate_hz: float = 10.0,
                     source: str = "") -> Path:
    """Write the ranges of ``frames`` as CSV (a ``#`` comment line, the header, one row per range)."""
    path = Path(path)
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"# rangedock uwb ranges{' from ' + source if source else ''} (docs/uwb.md)\n")
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for row in frames_to_rows(frames, rate_hz=rate_hz):
            fh.write(",".join(_cell(v) for v in row) + "\n")
    return path


def write_frames_json(frames: Sequence[UwbFrame], counts: DecoderCounts, path: str | Path) -> Path:
    """JSON lines: one object per frame (:meth:`UwbFrame.to_dict`), then ``{"counts": ...}``."""
    path = Path(path)
    with path.open("w", encoding="utf-8") as fh:
        for f in frames:
            fh.write(json.dumps(f.to_dict(), allow_nan=False) + "\n")
        fh.write(json.dumps(counts.to_dict()) + "\n")
    return path
