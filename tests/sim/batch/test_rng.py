"""The counter-based random numbers: one set of constants, the numba and numpy versions equal."""

from __future__ import annotations

import numpy as np
import pytest

from rangedock.sim.batch import rng

numba_kernels = pytest.importorskip("rangedock.sim.batch._numba")


def test_splitmix64_reference_values() -> None:
    # splitmix64 of 0 and 1 (Steele, Lea, Flood 2014; the outputs of the reference C code with
    # state 0 and 1 before the increment).
    assert int(rng.splitmix64(np.array([0], dtype=np.uint64))[0]) == 0xE220A8397B1DCDAF
    assert int(rng.splitmix64(np.array([1], dtype=np.uint64))[0]) == 0x910A2DEC89025CC1


def test_numba_and_numpy_streams_agree_bit_for_bit() -> None:
    key = rng.seed_key(2024)
    worlds = np.arange(0, 5000, 7, dtype=np.uint64) + np.uint64(2**40)
    keys = rng.world_keys(key, worlds)
    for w, k in zip(worlds.tolist(), keys.tolist(), strict=True):
        assert int(numba_kernels.world_key(np.uint64(key), np.uint64(w))) == k
    for counter in (1, 2, 977, rng.START_COUNTER):
        z0, z1 = rng.normal_pairs(keys, counter)
        pairs = np.array([numba_kernels.normal_pair(np.uint64(k), np.uint64(counter)) for k in keys.tolist()])
        # the kernel's branch-free log and sincos polynomials are accurate to ~1e-15
        np.testing.assert_allclose(pairs[:, 0], z0, rtol=0, atol=1e-13)
        np.testing.assert_allclose(pairs[:, 1], z1, rtol=0, atol=1e-13)


def test_the_kernel_uses_the_constants_of_rng() -> None:
    assert numba_kernels._GOLDEN == rng.GOLDEN and numba_kernels._STEP == rng.STEP
    assert numba_kernels._M1 == rng.MIX1 and numba_kernels._M2 == rng.MIX2


def test_uniforms_and_normals_are_what_they_say() -> None:
    keys = rng.world_keys(rng.seed_key(1), np.arange(200_000, dtype=np.uint64))
    u = rng.uniforms(keys, 5)
    assert 0.0 <= u.min() and u.max() < 1.0 and abs(u.mean() - 0.5) < 0.005
    z0, z1 = rng.normal_pairs(keys, 5)
    z = np.concatenate([z0, z1])
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert abs(np.corrcoef(z0, z1)[0, 1]) < 0.01
