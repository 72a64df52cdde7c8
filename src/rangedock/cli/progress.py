"""A small progress bar on stderr, with no dependency (tqdm is not required).

Shown only when stderr is a terminal or ``enabled=True``; in CI logs and pipes it stays quiet
unless asked, so that captured output is not flooded.

The first frame is drawn on entry (0 done, no estimate yet), intermediate frames at most every
0.1 s, and the final frame exactly once, on exit: complete when the block ends normally (the
work is done even if the last update was coarse), where it stopped when it raised.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``with Progress(total, "runs") as bar: ... bar.update(n)``.

    Parameters
    ----------
    total : int
        Number of units of work.
    label : str
        What a unit is ("runs", "cells", "chunks").
    enabled : bool or None
        True to always draw, False never; None (default) draws when stderr is a terminal.
    stream : file, optional
        Where to draw; default ``sys.stderr``.
    """

    def __init__(
        self, total: int, label: str = "", *, enabled: bool | None = None, stream: TextIO | None = None
    ) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = (hasattr(self.stream, "isatty") and self.stream.isatty()) if enabled is None else enabled
        self.done = 0
        self._start = time.perf_counter()
        self._last_draw = 0.0
        self._closed = False

    def __enter__(self) -> Progress:
        self._start = time.perf_counter()
        self._draw(force=True)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(complete=exc_type is None)

    def close(self, *, complete: bool = True) -> None:
        """Draw the final frame (once) and end the line; ``complete`` marks all the work done."""
        if self._closed:
            return
        self._closed = True
        if complete:
            self.done = max(self.done, self.total)
        self._draw(force=True, final=True)
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def update(self, n: int = 1) -> None:
        self.done = min(self.done + int(n), self.total) if self.total else self.done + int(n)
        if self.total and self.done >= self.total:
            return  # the final frame is drawn once, by close()
        self._draw()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._start

    def _draw(self, force: bool = False, final: bool = False) -> None:
        if not self.enabled or (self._closed and not final):
            return
        now = time.perf_counter()
        if not force and now - self._last_draw < 0.1:
            return
        self._last_draw = now
        frac = self.done / self.total if self.total else 1.0
        width = 30
        filled = int(round(frac * width))
        elapsed = now - self._start
        bar = "#" * filled + "-" * (width - filled)
        if final:
            tail = "done" if frac >= 1.0 else "stopped"
        elif self.done > 0:
            tail = f"eta {elapsed * (1 - frac) / frac:5.1f}s"
        else:
            tail = "eta --"
        label = f" {self.label}" if self.label else ""
        self.stream.write(f"\r[{bar}] {self.done}/{self.total}{label} {elapsed:6.1f}s elapsed, {tail}")
        self.stream.flush()
