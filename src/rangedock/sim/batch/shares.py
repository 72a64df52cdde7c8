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

__all__ = ["in_shares", "share_edges", "joined"]


def share_edges(n_worlds: int, n_threads: int, unit: int) -> list[int]:
    """Where the shares of the worlds begin and end, guided as OpenMP's guided schedule: each share
    is 1/(2 n_threads) of the worlds left, in whole ``unit``s (at least one), so the first shares
    are large (few calls) and the last small (the threads finish together, whichever was slowed)."""
    n_units = -(-n_worlds // unit)
    edges, done = [0], 0
    while done < n_units:
        done += max(1, -(-(n_units - done) // (2 * n_threads)))
        edges.append(min(n_worlds, done * unit))
    return edges


def in_shares(n_worlds: int, threads: int, run: Callable[[int, int], Any], unit: int) -> list[Any]:
    """``run(w0, w1)`` over contiguous shares of the worlds (:func:`share_edges`) on ``threads``
    threads (the calling one among them), each taking the next share when done. The kernels
    release the GIL, so the shares run in parallel; a world's results do not depend on the share
    it falls in (its noise streams are keyed by its index). Results in share order."""
    n_threads = max(1, min(int(threads), -(-n_worlds // unit)))
    if n_threads == 1:
        return [run(0, n_worlds)]
    # no worlds, on this thread first: a kernel that must compile compiles here, where Ctrl-C
    # reaches it, not in a worker the caller would then wait for
    run(0, 0)
    edges = share_edges(n_worlds, n_threads, unit)
    n = len(edges) - 1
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
    try:
        for t in pool:
            t.start()
        work()
        for t in pool:
            while t.is_alive():
                t.join(0.1)  # in steps, so that Ctrl-C is not held up by a long share
    except BaseException as exc:  # Ctrl-C: the workers take no further share
        errors.append(exc)
        raise
    if errors:
        raise errors[0]
    return results


def joined(parts: list[tuple[Any, ...]]) -> tuple[Any, ...]:
    """The shares' output tuples as one: each array joined along the worlds (the first axis)."""
    import numpy as np

    return parts[0] if len(parts) == 1 else tuple(np.concatenate(c) for c in zip(*parts, strict=True))
