"""The batch engine's counter-based random numbers: one definition of the streams (numpy only).

Every random number of a batch is a function of integers only: the seed, the global index
of the world, and a counter (the step and the stream). ``seed_key(seed)`` hashes the seed;
``world_keys(key, worlds)`` gives each world its key; a draw is the splitmix64 hash of
``world key + counter * STEP``. A world's numbers therefore do not depend on how worlds are
split into calls, blocks, threads, processes or machines.

This module is the numpy implementation and holds the constants. The compiled kernel
(``_numba.py``) has its own ``@njit`` copy of :func:`splitmix64` (numba cannot call numpy
ufuncs on scalars inside the SIMD loop), built from the constants defined here; the test
``tests/sim/batch/test_rng.py`` checks that the two agree bit for bit.

Counters: the sensor noise of step k uses counters 2k + 1 and 2k + 2 (four normals: range,
and up to three odometry axes); the Monte Carlo starts use counters from
:data:`START_COUNTER` on, so they never share a stream with the noise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GOLDEN",
    "MIX1",
    "MIX2",
    "STEP",
    "START_COUNTER",
    "splitmix64",
    "seed_key",
    "world_keys",
    "normal_pairs",
    "uniforms",
]

#: splitmix64 (Steele, Lea and Flood 2014): the increment ("golden gamma") and the two
#: multipliers of its finaliser.
GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)
#: Stride between counters (an odd 64-bit constant): counter c hashes key + c * STEP.
STEP = np.uint64(0xD1B54A32D192ED03)
#: First counter reserved for random starts; the noise uses counters 1 ... 2 n_steps + 2.
START_COUNTER = 1 << 63

_MASK64 = (1 << 64) - 1


def splitmix64(x: ArrayLike) -> NDArray[np.uint64]:
    """The splitmix64 finaliser of an array of uint64 (arithmetic wraps mod 2^64)."""
    z = np.asarray(x, dtype=np.uint64) + GOLDEN
    z = (z ^ (z >> np.uint64(30))) * MIX1
    z = (z ^ (z >> np.uint64(27))) * MIX2
    return z ^ (z >> np.uint64(31))


def seed_key(seed: int) -> int:
    """The 64-bit key all counter-based noise of a batch derives from."""
    return int(splitmix64(np.array([int(seed) & _MASK64], dtype=np.uint64))[0])


def world_keys(key: int, worlds: ArrayLike) -> NDArray[np.uint64]:
    """Noise key of each global world index (the kernel's ``world_key``)."""
    w = np.asarray(worlds, dtype=np.uint64)
    return splitmix64(np.uint64(key) ^ splitmix64(w * STEP))


def _hash(keys: NDArray[np.uint64], counter: int) -> NDArray[np.uint64]:
    return splitmix64(keys + np.full(1, counter, dtype=np.uint64) * STEP)  # array ops wrap mod 2^64


def normal_pairs(keys: NDArray[np.uint64], counter: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Box-Muller pair of N(0, 1) arrays for (world keys, counter) (the kernel's ``normal_pair``).

    One hash h gives u1 = ((h >> 32) + 1) 2^-32 in (0, 1] and u2 = (h mod 2^32) 2^-32 in [0, 1).
    """
    h = _hash(keys, counter)
    u1 = ((h >> np.uint64(32)).astype(np.float64) + 1.0) * 2.0**-32
    u2 = (h & np.uint64(0xFFFFFFFF)).astype(np.float64) * 2.0**-32
    rad = np.sqrt(-2.0 * np.log(u1))
    ang = 2.0 * np.pi * u2
    return rad * np.cos(ang), rad * np.sin(ang)


def uniforms(keys: NDArray[np.uint64], counter: int) -> NDArray[np.float64]:
    """One uniform in [0, 1) with 53 random bits per key, for (world keys, counter)."""
    return (_hash(keys, counter) >> np.uint64(11)).astype(np.float64) * 2.0**-53
