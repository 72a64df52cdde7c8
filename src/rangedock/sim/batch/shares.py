"""Threads over shares of the worlds, for the batch kernels (serial, ``nogil`` numba functions).

The kernels were ``parallel=True`` with a ``prange``; numba's parallel lowering, which outlines
each parallel loop into a gufunc compiled apart, was more than half of their cold compile
(docs/performance.md). They are serial now and release the GIL, and :func:`in_shares` runs them
on threads, each taking the next share of the worlds when done.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["in_shares", "SHARES_PER_THREAD"]

#: Shares of the worlds per thread (:func:`in_shares`): the threads take the next share as they finish
#: one, so a thread slowed by the machine's other work does not hold the call up.
SHARES_PER_THREAD = 8


def in_shares(n_worlds: int, threads: int, run: Callable[[int, int], Any], unit: int) -> list[Any]:
    """``run(w0, w1)`` over contiguous shares of the worlds, each a whole number of ``unit``
    worlds (the SIMD kernels' blocks, or 1) but the last, up to ``SHARES_PER_THREAD`` per thread,
    on ``threads`` threads (the calling one among them), each taking the next share when done.
    The kernels release the GIL, so the shares run in parallel; a world's results do not depend
    on the share it falls in (its noise streams are keyed by its index). Results in share order."""
    n_units = -(-n_worlds // unit)
    n_threads = max(1, min(int(threads), n_units))
    if n_threads == 1:
        return [run(0, n_worlds)]
    n = min(n_units, n_threads * SHARES_PER_THREAD)
    edges = [min(n_worlds, (n_units * j // n) * unit) for j in range(n + 1)]
    results: list[Any] = [None] * n
    errors: list[BaseException] = []
    order = itertools.count()  # next() on it is atomic under the GIL

    def work() -> None:
        while not errors:
            j = next(order)
            if j >= n:
                return
            try:
                results[j] = run(edges[j], edges[j + 1])
            except BaseException as exc:  # re-raised in the calling thread
                errors.append(exc)

    pool = [threading.Thread(target=work, daemon=True) for _ in range(n_threads - 1)]
    for t in pool:
        t.start()
    work()
    for t in pool:
        t.join()
    if errors:
        raise errors[0]
    return results
