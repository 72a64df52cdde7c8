"""A small progress bar on stderr, with no dependency (tqdm is not required).

Shown only when stderr is a terminal or ``force=True``; in CI logs and pipes it stays quiet
unless asked, so that captured output is not flooded.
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

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._draw(force=True)
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def update(self, n: int = 1) -> None:
        self.done = min(self.done + int(n), self.total) if self.total else self.done + int(n)
        self._draw()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._start

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last_draw < 0.1:
            return
        self._last_draw = now
        frac = self.done / self.total if self.total else 1.0
        width = 30
        filled = int(round(frac * width))
        elapsed = now - self._start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(
            f"\r[{bar}] {self.done}/{self.total} {self.label} {elapsed:6.1f}s elapsed, eta {eta:5.1f}s"
        )
        self.stream.flush()
