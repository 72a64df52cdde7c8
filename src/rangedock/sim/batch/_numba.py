"""Compiled kernels of the batch engine (numba). Imported lazily by :mod:`.engine`.

Layout: worlds are cut into blocks of ``block`` worlds. The kernels are serial and release the
GIL (``nogil``); the engine runs them on threads over shares of whole blocks
(:func:`.shares.in_shares`). (They were ``parallel=True`` with a ``prange`` over the blocks;
numba's parallel lowering, which outlines each parallel loop into a gufunc compiled apart, was more than
half of their cold compile, for the same speed: docs/performance.md.) The state is a structure
of arrays (one 1-D array of B floats per component, so a block's slice of each stays in L1 for
the whole run), the time loop is outside and the world loop innermost, and the body of the world
loop is branch-free arithmetic (selects instead of jumps; each state element loaded once and
stored once per step), so LLVM turns it into SIMD code (AVX-512 instructions on ymm registers
here; see docs/performance.md).

What keeps the world loop vectorised (each was measured to matter, when the kernels were
parallel; the serial kernels were measured at the same speed):
* every array the world loop touches is allocated inside the kernel (inputs are copied);
  arrays passed in from Python would need runtime overlap checks, too many for LLVM. A serial
  kernel's own allocations are no better known to LLVM than arguments: ``run_batch_plain``'s
  block loop is therefore a function of its own, ``_plain_blocks``, compiled with ``noalias``
  arguments (as numba compiles a prange's body): without, it ran slower on one thread;
* no ``x if c else y`` between two booleans (numba's alias analysis then gives up noalias);
* unsigned world indices (no negative-index wraparound in the addresses);
* ``error_model="numpy"`` (no ZeroDivisionError branch), no min()/max() builtins;
* a bool variable is assigned once (``lv = (stop is None) | ...``): two assignments make
  numba's alias analysis give up ``noalias`` for the whole loop;
* ``fastmath={"contract"}``: multiply-adds fuse into FMA (no reassociation; results move by
  rounding only, far inside the 1e-9 of the equality tests);
* one 1-D array per axis rather than rows of a 2-D array;
* a compile-time flag (``noisy is None`` ...) is computed inside the block loop: computed
  before a ``prange`` it reached numba's outlined body as a runtime argument, and the selects
  and stores it guards stayed in the loop;
* per-world parameters shared by all worlds are passed as floats (``_own``/``_w``), not arrays;
* the random-number helpers (``normal_pair`` and what it calls) are inlined by numba
  (``inline="always"``): left to LLVM, they stayed calls and the noisy loop ran scalar, a third
  as fast, when tried.

``run_batch_plain`` is ``run_batch``'s steady path alone (2D, ideal sensors, static landmark,
shared gains, d_eps = 0, whole run, summary): the same operations in the same order, fewer live
values, and a small fraction of ``run_batch``'s compile time (both measured in
docs/performance.md). It flies a range of worlds ``w0:w1`` and writes into one output array.
``engine._plain`` decides which kernel a problem takes.

The dimension m is a compile-time constant: it is the length of the tuple ``lm_init``, so the
axis code for m = 2 or 3 is resolved at compile time. Optional features (matrix gain,
projection, bounded f(d), docking offset, noise) are passed as ``None`` when off; numba
compiles one specialisation per combination with the dead branches removed, and
``cache=True`` keeps each on disk. ``_own`` and ``_w`` are not ``inline="always"``: numba's
inlining of the two overloads was about a quarter of a signature's cold compile (its pass
timings), and LLVM inlines them by itself: the same speed (``benchmarks/throughput.py`` before
and after, on one host) and the same worlds to the bit (five problems compared when changed).

Counter-based random numbers: the normals of (seed, world, step, stream) come from Box-Muller
of a splitmix64 hash of a counter built from those integers, so a world's noise does not
depend on the block, thread or call that simulates it. ``_log`` and ``_sincos_turn`` are
branch-free polynomial versions of the libm functions (there is no SVML here), accurate to
about 1e-15, so that the noisy loop vectorises too.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, types
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import NopythonTypeInference
from numba.cpython.unsafe.numbers import viewer
from numba.extending import overload

from ...controller import INSIDE  # the projection (3) lands a hair inside the U-ball
from .rng import GOLDEN as _GOLDEN  # splitmix64 constants and the counter stride: one definition
from .rng import MIX1 as _M1
from .rng import MIX2 as _M2
from .rng import STEP as _STEP

_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)


@njit(cache=True, inline="always")
def splitmix64(x: np.uint64) -> np.uint64:
    """The splitmix64 finaliser: a bijective, well-mixing hash of a 64-bit integer."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def world_key(seed_key: np.uint64, world: np.uint64) -> np.uint64:
    """Key of one world's noise streams, from the run's seed key and the global world index."""
    return splitmix64(seed_key ^ splitmix64(world * _STEP))


_LN2_HI = 0.6931471805599453
_SQRT2 = 1.4142135623730951
_SQRT_HALF = 0.7071067811865476
_MANT = np.int64(0x000FFFFFFFFFFFFF)
_ONE_BITS = np.int64(0x3FF0000000000000)
_S52 = np.int64(52)
_S32 = np.uint64(32)
_LOW30 = np.uint64((1 << 30) - 1)
_TWO_M30 = 1.0 / 1073741824.0  # 2^-30
_TWO_M32 = 1.0 / 4294967296.0  # 2^-32
_QUARTER_PI = 0.7853981633974483


@njit(cache=True, inline="always")
def _log(x: float) -> float:
    """ln(x) for a finite x > 0 (not subnormal), branch-free: x = 2^e m, m in [sqrt(1/2), sqrt(2)),
    ln m = 2 atanh(s), s = (m - 1) / (m + 1), |s| < 0.1716, by its series to s^21 (error < 1e-16)."""
    bits: int = viewer(x, np.int64)  # type: ignore[call-arg]
    e = float((bits >> _S52) - 1023)
    m = viewer((bits & _MANT) | _ONE_BITS, np.float64)  # type: ignore[call-arg]
    big = m > _SQRT2
    m = 0.5 * m if big else m
    e = e + 1.0 if big else e
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    p = 1.0 / 21.0
    p = p * s2 + 1.0 / 19.0
    p = p * s2 + 1.0 / 17.0
    p = p * s2 + 1.0 / 15.0
    p = p * s2 + 1.0 / 13.0
    p = p * s2 + 1.0 / 11.0
    p = p * s2 + 1.0 / 9.0
    p = p * s2 + 1.0 / 7.0
    p = p * s2 + 1.0 / 5.0
    p = p * s2 + 1.0 / 3.0
    p = p * s2 + 1.0
    return 2.0 * s * p + e * _LN2_HI


@njit(cache=True, inline="always")
def _sincos_turn(h: np.uint64) -> tuple[float, float]:
    """(cos, sin) of 2 pi u for u = (h mod 2^32) 2^-32 in [0, 1), branch-free: bits 31-30 of h
    give the quadrant, bits 29-0 the angle pi/2 f - pi/4 in [-pi/4, pi/4), whose sine and cosine
    come from their Taylor series (error < 1e-15), rotated by pi/4 and by the quadrant."""
    q = (h >> _S30) & np.uint64(3)
    f = np.float64(h & _LOW30) * _TWO_M30
    t = (f - 0.5) * (2.0 * _QUARTER_PI)
    t2 = t * t
    sn = 1.0 / 1307674368000.0  # 1/15!
    sn = -sn * t2 + 1.0 / 6227020800.0
    sn = -sn * t2 + 1.0 / 39916800.0
    sn = sn * t2 - 1.0 / 362880.0
    sn = sn * t2 + 1.0 / 5040.0
    sn = sn * t2 - 1.0 / 120.0
    sn = sn * t2 + 1.0 / 6.0
    sn = t - t * t2 * sn
    cs = 1.0 / 20922789888000.0  # 1/16!
    cs = -cs * t2 + 1.0 / 87178291200.0
    cs = -cs * t2 + 1.0 / 479001600.0
    cs = cs * t2 - 1.0 / 3628800.0
    cs = cs * t2 + 1.0 / 40320.0
    cs = cs * t2 - 1.0 / 720.0
    cs = cs * t2 + 1.0 / 24.0
    cs = cs * t2 - 0.5
    cs = 1.0 + t2 * cs
    # angle pi/4 + t
    c = _SQRT_HALF * (cs - sn)
    s = _SQRT_HALF * (cs + sn)
    # plus q pi/2: odd q turns by pi/2, q >= 2 by pi (two selects each, no switch)
    odd = (q & np.uint64(1)) == np.uint64(1)
    c1 = -s if odd else c
    s1 = c if odd else s
    half = q >= np.uint64(2)
    return (-c1 if half else c1), (-s1 if half else s1)


@njit(cache=True, inline="always")
def normal_pair(key: np.uint64, counter: np.uint64) -> tuple[float, float]:
    """Two independent N(0, 1) numbers for (world key, counter) by Box-Muller.

    One splitmix64 hash h of the counter gives u1 = ((h >> 32) + 1) 2^-32 in (0, 1] and
    u2 = (h mod 2^32) 2^-32 in [0, 1); z = sqrt(-2 ln u1) (cos 2 pi u2, sin 2 pi u2). 32-bit
    uniforms truncate the normal at 6.66 sigma (probability 3e-11), as GPU Box-Muller generators
    do. ``_log`` and ``_sincos_turn`` are branch-free, so this vectorises across worlds.
    """
    h = splitmix64(key + counter * _STEP)
    u1 = (np.float64(h >> _S32) + 1.0) * _TWO_M32
    rad = math.sqrt(-2.0 * _log(u1))
    cs, sn = _sincos_turn(h)
    return rad * cs, rad * sn


def _own(a):  # pragma: no cover - replaced by the overload in compiled code
    """A per-world parameter as the kernel keeps it: an array is copied (an allocation of the kernel's
    own, like its state rows), a float (the same value for every world) stays a float."""
    raise NotImplementedError


def _w(a, i):  # pragma: no cover - replaced by the overload in compiled code
    """World i's value of a per-world parameter (an array, or one float for all worlds)."""
    raise NotImplementedError


# Not ``inline="always"``: LLVM inlines them (see the module's docstring).
@overload(_own)
def _own_impl(a):
    if isinstance(a, types.Array):
        return lambda a: a.copy()
    return lambda a: a


@overload(_w)
def _w_impl(a, i):
    if isinstance(a, types.Array):
        return lambda a, i: a[i]
    return lambda a, i: a


@njit(cache=True, inline="always")
def _pick(j, a, b, c):
    """Component j of a vector held in three scalars (j is a constant once the axis loop is unrolled)."""
    return a if j == 0 else (b if j == 1 else c)


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
def run_batch(
    q0_in, qhat0, lm_init, lm_amp, lm_rate, lm_phase, lm_vel, drift_in, samples_in,
    period, n_steps, d_eps, radius, max_rej,
    gain_in, beta_in, exc_in, umax_in, range_std_in, odo_std_in,
    gain_matrix, project, exc_limit, offset, noisy,
    seed_key, world_offset, stop_when_docked, dock_on_status, track_first, decimate, n_rec,
    window_start, block,
):  # pragma: no cover - compiled
    """Simulate all worlds; see ``simulate_batch`` for the meaning of every output.

    Inputs: q0_in (B, m) initial relative positions; qhat0 and lm_* tuples of m floats (the
    landmark p*_k = init + amp cos(rate k + phase) + k T vel); drift_in None or (B, m): a
    per-world landmark velocity added as + k T drift_b (lm_vel is then zero); samples_in (2K, m); gain_in,
    beta_in, exc_in, umax_in, range_std_in, odo_std_in (B,) per world; gain_matrix None or a
    tuple of m*m floats (row-major); offset None or a tuple of m floats; n_rec recorded rows
    (0: summary only).

    Returns (q, q_hat, status, first, last_above, steps, max_command, d0, rejections,
    rec_q, rec_qhat, rec_cmd, rec_d): q, q_hat (B, m) at the last step run; status (B,)
    navigator codes; first (B,) first step at which the docking criterion held (-1: never;
    the criterion is DOCKED when ``dock_on_status`` (d_eps > 0), else d < radius; tracked
    whether or not the worlds stop there);
    last_above (B,) last step with true distance >= radius (-1: none); steps (B,) steps run;
    max_command, d0, rejections (B,); rec_* (B, n_rec, m) / (B, n_rec), nan where not run;
    wse, wsd, wcn (B,): sums of ||q_tilde||^2 and of d, and the count, over the steps
    k >= window_start (the final window of the metrics).
    (Integer results are returned as floats; the caller converts.)

    Every array the world loop touches is allocated here (inputs are copied). Serial: the
    engine's threads run it on shares of the worlds (``world_offset`` then names the share's first
    world, for the noise streams). Its rows are not ``noalias`` as ``_plain_blocks``' are; on one
    thread it measured as fast as the parallel kernel it was, alternated in one process, so it
    stays one function.
    """
    M = len(lm_init)
    B = q0_in.shape[0]
    q0 = q0_in.copy()
    samples = samples_in.copy()
    gain = _own(gain_in)
    beta = _own(beta_in)
    exc = _own(exc_in)
    umax = _own(umax_in)
    range_std = _own(range_std_in)
    odo_std = _own(odo_std_in)
    rec_q = np.full((B, n_rec, M), np.nan)
    rec_qhat = np.full((B, n_rec, M), np.nan)
    rec_cmd = np.full((B, n_rec, M), np.nan)
    rec_d = np.full((B, n_rec), np.nan)
    out_d0 = np.empty(B)
    P = samples.shape[0]
    T = period
    # one 1-D array per axis (x, y, z; z unused in 2D): rows of one 2-D array would make LLVM
    # add runtime overlap checks between them
    p0 = np.zeros(B)  # UAV position (world frame) [m]
    p1 = np.zeros(B)
    p2 = np.zeros(B)
    qe0 = np.zeros(B)  # estimator state: q_hat at the last accepted range [m]
    qe1 = np.zeros(B)
    qe2 = np.zeros(B)
    acc0 = np.zeros(B)  # displacement accumulated since then [m]
    acc1 = np.zeros(B)
    acc2 = np.zeros(B)
    u0 = np.zeros(B)  # last command u_bar [m/s]
    u1 = np.zeros(B)
    u2 = np.zeros(B)
    lastd = np.zeros(B)  # last accepted range [m]
    status = np.zeros(B)  # navigator status code (float: keeps the loop one type)
    consec = np.zeros(B)  # consecutive rejections
    paired = np.zeros(B)  # 1 when the last accepted range can be paired
    live = np.ones(B)  # 0 once stopped (stop_when_docked)
    first = np.full(B, -1.0)
    last_above = np.full(B, -1.0)
    steps = np.zeros(B)
    umx = np.zeros(B)
    rej = np.zeros(B)
    wse = np.zeros(B)  # sum of ||q_hat - q||^2 over the final window [m^2]
    wsd = np.zeros(B)  # sum of d over the final window [m]
    wcn = np.zeros(B)  # steps in the final window
    wstart = float(n_steps + 1) if window_start is None else float(window_start)
    # (T U)^2 [m^2] and its inverse, per world (arrays) or for all (floats) as umax is
    st2 = (T * umax) * (T * umax)
    ist2 = 1.0 / st2
    keys = np.empty(B, dtype=np.uint64)
    # per-world landmark drift [m/s], one array per axis (length 1 and unused without drift)
    nd_ = B if drift_in is not None else 1
    dv0 = np.zeros(nd_)
    dv1 = np.zeros(nd_)
    dv2 = np.zeros(nd_)
    if drift_in is not None:
        for i in range(B):
            dv0[i] = drift_in[i, 0]
            if M > 1:
                dv1[i] = drift_in[i, 1]
            if M > 2:
                dv2[i] = drift_in[i, 2]
    moving = drift_in is not None
    for j in range(M):
        if lm_amp[j] != 0.0 or lm_vel[j] != 0.0:
            moving = True
    n_blocks = (B + block - 1) // block
    for blk in range(n_blocks):
        # unsigned world indices: numba then emits no negative-index wraparound, and the
        # addresses stay affine in i, which the vectoriser needs
        b0 = np.uint64(blk * block)
        b1 = np.uint64(min(blk * block + block, B))
        for i in range(b0, b1):
            keys[i] = world_key(seed_key, np.uint64(world_offset) + i)
            p0[i] = (lm_init[0] + lm_amp[0] * math.cos(lm_phase[0])) + q0[i, 0]
            qe0[i] = qhat0[0]
            if M > 1:
                p1[i] = (lm_init[1] + lm_amp[1] * math.cos(lm_phase[1])) + q0[i, 1]
                qe1[i] = qhat0[1]
            if M > 2:
                p2[i] = (lm_init[2] + lm_amp[2] * math.cos(lm_phase[2])) + q0[i, 2]
                qe2[i] = qhat0[2]
            # d_0 exactly as step k = 0 of the time loop computes it
            rx = p0[i] - (lm_init[0] + lm_amp[0] * math.cos(lm_rate[0] * 0.0 + lm_phase[0]) + (0.0 * T) * lm_vel[0])
            d2 = rx * rx
            if M > 1:
                ry = p1[i] - (lm_init[1] + lm_amp[1] * math.cos(lm_rate[1] * 0.0 + lm_phase[1]) + (0.0 * T) * lm_vel[1])
                d2 = d2 + ry * ry
            if M > 2:
                rz = p2[i] - (lm_init[2] + lm_amp[2] * math.cos(lm_rate[2] * 0.0 + lm_phase[2]) + (0.0 * T) * lm_vel[2])
                d2 = d2 + rz * rz
            out_d0[i] = math.sqrt(d2)
        for k in range(n_steps + 1):
            kf = float(k)
            first_step = k == 0
            kp = k % P
            L0 = lm_init[0]
            L1 = 0.0
            L2 = 0.0
            S0 = samples[kp, 0]
            S1 = 0.0
            S2 = 0.0
            if M > 1:
                L1 = lm_init[1]
                S1 = samples[kp, 1]
            if M > 2:
                L2 = lm_init[2]
                S2 = samples[kp, 2]
            if moving:  # a static landmark costs no cos() per step
                L0 = lm_init[0] + lm_amp[0] * math.cos(lm_rate[0] * kf + lm_phase[0]) + (kf * T) * lm_vel[0]
                if M > 1:
                    L1 = lm_init[1] + lm_amp[1] * math.cos(lm_rate[1] * kf + lm_phase[1]) + (kf * T) * lm_vel[1]
                if M > 2:
                    L2 = lm_init[2] + lm_amp[2] * math.cos(lm_rate[2] * kf + lm_phase[2]) + (kf * T) * lm_vel[2]
            for i in range(b0, b1):
                # Load this world's state, compute, store each element once at the end: a
                # store followed by a reload of the same element would defeat store forwarding.
                # compile-time True when not stopping: the selects on it fold away. (One
                # assignment: a bool assigned twice is an "alias" to numba and costs noalias.)
                lv = (stop_when_docked is None) | (live[i] > 0.0)
                # compile-time flags are computed here, inside the block loop (a value computed
                # before a prange reached numba's outlined body as a runtime argument, and the
                # selects and stores it guards stayed in the loop)
                dos = dock_on_status is not None  # d_eps > 0: the navigator's DOCKED is the criterion
                steady = (noisy is None) & (dock_on_status is None)
                # Ideal sensors and no DOCKED rule (d_eps = 0): every range is accepted and the
                # status is RUNNING from step 0 on, for every world; the row is then not loaded or
                # stored per step (it is set once after the loop).
                stt = 1.0 if steady else status[i]
                ld_old = lastd[i]
                # Ideal sensors never reject a range: the accumulated displacement is zero after
                # every step, the consecutive-rejection count stays zero, and every world has a
                # range to pair with from step 1 on (step 0 always accepts). Those rows are then
                # neither loaded nor stored (each was a load and a store per world-step).
                pa = (noisy is None) | (paired[i] > 0.5)
                cons = 0.0
                ax = 0.0
                ay = 0.0
                az = 0.0
                if noisy is not None:
                    cons = consec[i]
                    ax = acc0[i]
                    if M > 1:
                        ay = acc1[i]
                    if M > 2:
                        az = acc2[i]
                px = p0[i]
                ux = u0[i]
                ex = qe0[i]
                py = 0.0
                uy = 0.0
                ey = 0.0
                pz = 0.0
                uz = 0.0
                ez = 0.0
                if M > 1:
                    py = p1[i]
                    uy = u1[i]
                    ey = qe1[i]
                if M > 2:
                    pz = p2[i]
                    uz = u2[i]
                    ez = qe2[i]
                # -- plant (2): the UAV flew T u_bar_{k-1}; the sensors read d_k and phi_{k-1} --
                z0 = 0.0
                z1 = 0.0
                z2 = 0.0
                z3 = 0.0
                if noisy is not None:
                    z0, z1 = normal_pair(keys[i], np.uint64(2 * k + 1))
                    z2, z3 = normal_pair(keys[i], np.uint64(2 * k + 2))
                mx = T * ux
                my = T * uy
                mz = T * uz
                px = px + mx if lv else px
                py = py + my if lv else py
                pz = pz + mz if lv else pz
                if drift_in is None:
                    rx = px - L0
                    ry = py - L1
                    rz = pz - L2
                else:
                    kT = kf * T
                    rx = px - (L0 + kT * dv0[i])
                    ry = py - (L1 + kT * dv1[i])
                    rz = pz - (L2 + kT * dv2[i])
                d2 = rx * rx
                if M > 1:
                    d2 = d2 + ry * ry
                if M > 2:
                    d2 = d2 + rz * rz
                d = math.sqrt(d2)
                r = d
                if noisy is not None:
                    r = d + _w(range_std, i) * z0
                    mx = mx + _w(odo_std, i) * z1
                    my = my + _w(odo_std, i) * z2
                    mz = mz + _w(odo_std, i) * z3
                # accumulated displacement Phi (k = 0 is start(d_0): no displacement yet)
                # (ideal: nothing accumulated, and at k = 0 the command is still zero, so Phi = T u_bar
                # exactly, without adding a zero or selecting on the step)
                anx = mx if noisy is None else (ax if first_step else ax + mx)
                any_ = my if noisy is None else (ay if first_step else ay + my)
                anz = mz if noisy is None else (az if first_step else az + mz)
                phi2 = anx * anx
                aq = anx * ex
                if M > 1:
                    phi2 = phi2 + any_ * any_
                    aq = aq + any_ * ey
                if M > 2:
                    phi2 = phi2 + anz * anz
                    aq = aq + anz * ez
                # -- navigator (Algorithm 1) -----------------------------------------------------
                nd = (stt != 2.0) & lv  # DOCKED (or stopped) worlds ignore readings
                valid = (noisy is None) | (r >= 0.0)  # an ideal range is a distance: never negative
                ok = valid & nd  # an accepted range
                bad = (not valid) & nd  # a rejected one
                pr = pa & (not first_step)  # (6) pairs the range with the previous one
                # PaperEstimator keeps (9) for long Phi: Gamma (T U)^2 / ||Phi||^2 when ||Phi|| > T U
                s2 = _w(st2, i)
                if noisy is None:
                    # Ideal sensors: Phi = T u_bar with ||u_bar|| <= U, so ||Phi||^2 / (T U)^2 = y
                    # exceeds 1 by a rounding error at most, and 1 / y = 2 - y to (y - 1)^2 < 1e-30:
                    # one division fewer per step.
                    ratio = 2.0 - phi2 * _w(ist2, i) if phi2 > s2 else 1.0
                else:
                    ratio = s2 / phi2 if phi2 > s2 else 1.0
                eps = 0.5 * (r * r - ld_old * ld_old - phi2) - aq
                if gain_matrix is None:
                    ge = (_w(gain, i) * ratio) * eps
                    cx = ge * anx
                    cy = ge * any_
                    cz = ge * anz
                else:
                    cx = (gain_matrix[0] * ratio) * anx
                    cy = 0.0
                    cz = 0.0
                    if M > 1:
                        cx = cx + (gain_matrix[1] * ratio) * any_
                        cy = (gain_matrix[M] * ratio) * anx + (gain_matrix[M + 1] * ratio) * any_
                    if M > 2:
                        cx = cx + (gain_matrix[2] * ratio) * anz
                        cy = cy + (gain_matrix[5] * ratio) * anz
                        cz = (gain_matrix[6] * ratio) * anx + (gain_matrix[7] * ratio) * any_
                        cz = cz + (gain_matrix[8] * ratio) * anz
                    cx = cx * eps
                    cy = cy * eps
                    cz = cz * eps
                qx = ex + anx
                qy = ey + any_
                qz = ez + anz
                qx = qx + cx if pr else qx
                qy = qy + cy if pr else qy
                qz = qz + cz if pr else qz
                if project is not None:
                    nn2 = qx * qx
                    if M > 1:
                        nn2 = nn2 + qy * qy
                    if M > 2:
                        nn2 = nn2 + qz * qz
                    nn = math.sqrt(nn2)
                    scale = r / nn if ((nn > r) & pr) else 1.0
                    qx = scale * qx
                    qy = scale * qy
                    qz = scale * qz
                ex = qx if ok else ex
                ey = qy if ok else ey
                ez = qz if ok else ez
                ax = 0.0 if ok else (anx if bad else ax)
                ay = 0.0 if ok else (any_ if bad else ay)
                az = 0.0 if ok else (anz if bad else az)
                ns = 1.0 if (ok & (stt == 0.0)) else stt
                ns = 2.0 if (dos & ok & (ns == 1.0) & (r < d_eps)) else ns
                cn = 0.0 if ok else (cons + 1.0 if bad else cons)
                ns = 3.0 if (bad & (cn >= max_rej)) else ns
                ld = r if ok else ld_old
                # -- command (7), saturated by (3) -----------------------------------------------
                run = ns == 1.0
                fd = ld
                if exc_limit is not None:
                    fd = exc_limit if ld > exc_limit else ld
                tx = ex if noisy is None else ex + ax
                ty = ey if noisy is None else ey + ay
                tz = ez if noisy is None else ez + az
                if offset is None:
                    cf = _w(exc, i) * fd
                    vx = -_w(beta, i) * tx + cf * S0
                    vy = -_w(beta, i) * ty + cf * S1
                    vz = -_w(beta, i) * tz + cf * S2
                else:
                    vx = -_w(beta, i) * (tx - offset[0]) + _w(exc, i) * S0
                    vy = 0.0
                    vz = 0.0
                    if M > 1:
                        vy = -_w(beta, i) * (ty - offset[1]) + _w(exc, i) * S1
                    if M > 2:
                        vz = -_w(beta, i) * (tz - offset[2]) + _w(exc, i) * S2
                vx = vx if run else 0.0
                vy = vy if run else 0.0
                vz = vz if run else 0.0
                un2 = vx * vx
                if M > 1:
                    un2 = un2 + vy * vy
                if M > 2:
                    un2 = un2 + vz * vz
                un = math.sqrt(un2)
                um = _w(umax, i)
                # U / max(U, ||u||) of (3), a few ulp inside the ball as rangedock.saturate does
                s = (um / un) * INSIDE if un > um else 1.0
                sun = s * un
                # -- metrics -----------------------------------------------------------------------
                below = d < radius
                inw = lv & (kf >= wstart)
                ew = (tx - rx) * (tx - rx)
                if M > 1:
                    ew = ew + (ty - ry) * (ty - ry)
                if M > 2:
                    ew = ew + (tz - rz) * (tz - rz)
                # (no `x if c else y` between two bools: numba would see an alias and drop noalias)
                crit = (dos & (ns == 2.0)) | ((not dos) & below)
                fi = first[i]
                # -- store ---------------------------------------------------------------------------
                p0[i] = px
                u0[i] = s * vx if lv else ux
                qe0[i] = ex
                if M > 1:
                    p1[i] = py
                    u1[i] = s * vy if lv else uy
                    qe1[i] = ey
                if M > 2:
                    p2[i] = pz
                    u2[i] = s * vz if lv else uz
                    qe2[i] = ez
                if noisy is not None:
                    acc0[i] = ax
                    if M > 1:
                        acc1[i] = ay
                    if M > 2:
                        acc2[i] = az
                    paired[i] = 1.0 if (ok | pa) else 0.0
                    consec[i] = cn
                    rej[i] = rej[i] + (1.0 if bad else 0.0)
                if not steady:
                    status[i] = ns
                lastd[i] = ld
                if window_start is not None:  # the final window's sums (the count follows from steps)
                    wse[i] = wse[i] + (ew if inw else 0.0)
                    wsd[i] = wsd[i] + (d if inw else 0.0)
                umx[i] = sun if (lv & (sun > umx[i])) else umx[i]
                last_above[i] = kf if (lv & (not below)) else last_above[i]
                if track_first is not None:  # only the docking rules that use the first passage
                    first[i] = kf if (lv & crit & (fi < 0.0)) else fi
                if stop_when_docked is not None:
                    steps[i] = kf if lv else steps[i]
                    live[i] = 0.0 if crit else live[i]
            if n_rec > 0 and k % decimate == 0:
                kr = k // decimate
                for i in range(b0, b1):
                    if stop_when_docked is None or steps[i] == kf:  # still running at this step
                        kT = kf * T
                        lx = L0 if drift_in is None else L0 + kT * dv0[i]
                        ly = L1 if drift_in is None else L1 + kT * dv1[i]
                        lz = L2 if drift_in is None else L2 + kT * dv2[i]
                        rx = p0[i] - lx
                        d2 = rx * rx
                        if M > 1:
                            ry = p1[i] - ly
                            d2 = d2 + ry * ry
                        if M > 2:
                            rz = p2[i] - lz
                            d2 = d2 + rz * rz
                        rec_d[i, kr] = math.sqrt(d2)
                        for j in range(M):
                            rec_q[i, kr, j] = _pick(j, p0[i], p1[i], p2[i]) - _pick(j, lx, ly, lz)
                            rec_qhat[i, kr, j] = _pick(j, qe0[i] + acc0[i], qe1[i] + acc1[i], qe2[i] + acc2[i])
                            rec_cmd[i, kr, j] = _pick(j, u0[i], u1[i], u2[i])
            if stop_when_docked is not None and (k & 7) == 7:
                alive = 0.0
                for i in range(b0, b1):
                    alive += live[i]
                if alive == 0.0:
                    break
    out_q = np.empty((B, M))
    out_qhat = np.empty((B, M))
    for i in range(B):
        if stop_when_docked is None:
            steps[i] = n_steps
        if (noisy is None) & (dock_on_status is None):
            status[i] = 1.0  # RUNNING (see the time loop)
        ks = steps[i]
        # steps k = window_start ... steps[i] were flown inside the final window
        wcn[i] = ks - wstart + 1.0 if ks >= wstart else 0.0
        for j in range(M):
            lmj = lm_init[j] + lm_amp[j] * math.cos(lm_rate[j] * ks + lm_phase[j]) + (ks * T) * lm_vel[j]
            if drift_in is not None:
                lmj = lmj + (ks * T) * _pick(j, dv0[i], dv1[i], dv2[i])
            out_q[i, j] = _pick(j, p0[i], p1[i], p2[i]) - lmj
            out_qhat[i, j] = _pick(j, qe0[i] + acc0[i], qe1[i] + acc1[i], qe2[i] + acc2[i])
    return (
        out_q, out_qhat, status, first, last_above, steps, umx, out_d0, rej, rec_q, rec_qhat, rec_cmd, rec_d,
        wse, wsd, wcn,
    )


@register_pass(mutates_CFG=False, analysis_only=True)
class _ArgumentsDoNotAlias(FunctionPass):  # type: ignore[misc]
    """Tells numba that no two array arguments of the function overlap (``flags.noalias``, what
    numba sets for the body of a ``prange``): LLVM then vectorises the world loop without runtime
    overlap checks of every pair of rows at every entry into it."""

    _name = "rangedock_arguments_do_not_alias"

    def __init__(self) -> None:
        FunctionPass.__init__(self)

    def run_pass(self, state: Any) -> bool:
        state.flags.noalias = True
        return False


class _NoAliasCompiler(CompilerBase):  # type: ignore[misc]
    """numba's nopython pipeline with :class:`_ArgumentsDoNotAlias`."""

    def define_pipelines(self) -> list[Any]:
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(_ArgumentsDoNotAlias, NopythonTypeInference)
        pm.finalize()
        return [pm]


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"}, pipeline_class=_NoAliasCompiler,
      no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _plain_blocks(
    q0, samples, p0, p1, qe0, qe1, u0, u1, lastd, umx, wse, wsd, last_above, out_d0, qhat0, B, block,
    n_steps, P, T, L0, L1, c0, c1, z0, z1, st2, ist2, gain, beta, exc, umax, radius, window_start, wstart,
):  # pragma: no cover - compiled
    """The block loop of ``run_batch_plain``, over state rows it allocated: every array argument is
    a distinct allocation, so the function is compiled with ``noalias`` arguments."""
    n_blocks = (B + block - 1) // block
    for blk in range(n_blocks):
        b0 = np.uint64(blk * block)
        b1 = np.uint64(min(blk * block + block, B))
        for i in range(b0, b1):
            p0[i] = c0 + q0[i, 0]
            p1[i] = c1 + q0[i, 1]
            qe0[i] = qhat0[0]
            qe1[i] = qhat0[1]
            rx = p0[i] - z0
            ry = p1[i] - z1
            d2 = rx * rx
            d2 = d2 + ry * ry
            out_d0[i] = math.sqrt(d2)
        for k in range(n_steps + 1):
            kf = float(k)
            pr = k > 0  # (6) pairs the range with the previous one from step 1 on
            kp = k % P
            S0 = samples[kp, 0]
            S1 = samples[kp, 1]
            for i in range(b0, b1):
                mx = T * u0[i]
                my = T * u1[i]
                px = p0[i] + mx
                py = p1[i] + my
                ex = qe0[i]
                ey = qe1[i]
                ld_old = lastd[i]
                rx = px - L0
                ry = py - L1
                d2 = rx * rx
                d2 = d2 + ry * ry
                d = math.sqrt(d2)
                phi2 = mx * mx
                phi2 = phi2 + my * my
                aq = mx * ex
                aq = aq + my * ey
                ratio = 2.0 - phi2 * ist2 if phi2 > st2 else 1.0  # see run_batch
                eps = 0.5 * (d * d - ld_old * ld_old - phi2) - aq
                ge = (gain * ratio) * eps
                qx = ex + mx
                qy = ey + my
                qx = qx + ge * mx if pr else qx
                qy = qy + ge * my if pr else qy
                cf = exc * d
                vx = -beta * qx + cf * S0
                vy = -beta * qy + cf * S1
                un2 = vx * vx
                un2 = un2 + vy * vy
                un = math.sqrt(un2)
                s = (umax / un) * INSIDE if un > umax else 1.0
                sun = s * un
                p0[i] = px
                p1[i] = py
                qe0[i] = qx
                qe1[i] = qy
                lastd[i] = d
                u0[i] = s * vx
                u1[i] = s * vy
                if window_start is not None:
                    inw = kf >= wstart
                    ew = (qx - rx) * (qx - rx)
                    ew = ew + (qy - ry) * (qy - ry)
                    wse[i] = wse[i] + (ew if inw else 0.0)
                    wsd[i] = wsd[i] + (d if inw else 0.0)
                umx[i] = sun if sun > umx[i] else umx[i]
                last_above[i] = kf if not (d < radius) else last_above[i]


#: Rows of ``run_batch_plain``'s output array ``out`` (one column per world).
PLAIN_ROWS = ("q0", "q1", "qhat0", "qhat1", "status", "first", "last_above", "steps", "umax", "d0", "rej",
              "wse", "wsd", "wcn")


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
def run_batch_plain(
    q0_in, qhat0, lm_init, lm_amp, lm_rate, lm_phase, lm_vel, samples_in,
    period, n_steps, radius, gain, beta, exc, umax, window_start, block, w0, w1, out,
):  # pragma: no cover - compiled
    """``run_batch`` for the common case alone, small enough to compile quickly: 2D, ideal
    sensors, a static landmark, one scalar gain set for all worlds, no projection, bounded f(d) or
    docking offset, d_eps = 0, every world flown ``n_steps`` periods, summary only (window_start None:
    no final window). The same operations in the same order as ``run_batch``'s steady path (ideal
    sensors, no DOCKED rule), and the same outputs.

    It flies worlds ``w0 <= w < w1`` of ``q0_in`` and writes their results into the columns
    ``w0:w1`` of ``out`` (rows ``PLAIN_ROWS``), so that the engine's threads, taking shares of the
    worlds in turn, fill one array."""
    B = w1 - w0
    P = samples_in.shape[0]
    q0 = np.empty((B, 2))
    for i in range(B):
        q0[i, 0] = q0_in[w0 + i, 0]
        q0[i, 1] = q0_in[w0 + i, 1]
    samples = np.empty((P, 2))
    for i in range(P):
        samples[i, 0] = samples_in[i, 0]
        samples[i, 1] = samples_in[i, 1]
    T = period
    p0 = np.empty(B)
    p1 = np.empty(B)
    qe0 = np.empty(B)
    qe1 = np.empty(B)
    u0 = np.zeros(B)
    u1 = np.zeros(B)
    lastd = np.zeros(B)
    umx = np.zeros(B)
    wse = np.zeros(B)
    wsd = np.zeros(B)
    last_above = np.full(B, -1.0)
    out_d0 = np.empty(B)
    wstart = float(n_steps + 1) if window_start is None else float(window_start)
    st2 = (T * umax) * (T * umax)
    ist2 = 1.0 / st2
    L0 = lm_init[0]
    L1 = lm_init[1]
    # the landmark at k = 0, by the expressions of run_batch, once for all worlds
    c0 = lm_init[0] + lm_amp[0] * math.cos(lm_phase[0])
    c1 = lm_init[1] + lm_amp[1] * math.cos(lm_phase[1])
    z0 = lm_init[0] + lm_amp[0] * math.cos(lm_rate[0] * 0.0 + lm_phase[0]) + (0.0 * T) * lm_vel[0]
    z1 = lm_init[1] + lm_amp[1] * math.cos(lm_rate[1] * 0.0 + lm_phase[1]) + (0.0 * T) * lm_vel[1]
    _plain_blocks(
        q0, samples, p0, p1, qe0, qe1, u0, u1, lastd, umx, wse, wsd, last_above, out_d0, qhat0, B, block,
        n_steps, P, T, L0, L1, c0, c1, z0, z1, st2, ist2, gain, beta, exc, umax, radius, window_start, wstart,
    )
    ks = float(n_steps)
    # the landmark at the last step, the same for every world here
    lmx = lm_init[0] + lm_amp[0] * math.cos(lm_rate[0] * ks + lm_phase[0]) + (ks * T) * lm_vel[0]
    lmy = lm_init[1] + lm_amp[1] * math.cos(lm_rate[1] * ks + lm_phase[1]) + (ks * T) * lm_vel[1]
    nw = ks - wstart + 1.0 if ks >= wstart else 0.0
    for i in range(B):
        w = w0 + i
        out[0, w] = p0[i] - lmx
        out[1, w] = p1[i] - lmy
        out[2, w] = qe0[i] + 0.0
        out[3, w] = qe1[i] + 0.0
        out[4, w] = 1.0  # RUNNING (see run_batch's time loop)
        out[5, w] = -1.0
        out[6, w] = last_above[i]
        out[7, w] = ks
        out[8, w] = umx[i]
        out[9, w] = out_d0[i]
        out[10, w] = 0.0
        out[11, w] = wse[i]
        out[12, w] = wsd[i]
        out[13, w] = nw
