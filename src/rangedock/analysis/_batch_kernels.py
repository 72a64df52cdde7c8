"""Compiled kernels of the batch engine (numba). Imported lazily by :mod:`.batch`.

Layout: worlds are cut into blocks of ``block`` worlds; ``prange`` spreads the blocks over the
cores. Inside a block the state is a structure of arrays (one row of ``block`` floats per
component), the time loop is outside and the world loop innermost, and the body of the world
loop is branch-free arithmetic (selects instead of jumps), so LLVM turns it into SIMD code.

The dimension m is a compile-time constant: it is the length of the tuple ``lm_init``, so the
loops over axes are unrolled and the world loop is the one that gets vectorised. Optional
features (matrix gain, projection, bounded f(d), docking offset, noise, records) are passed as
``None`` when off; numba compiles one specialisation per combination with the dead branches
removed, and ``cache=True`` keeps each on disk.

Counter-based random numbers: a normal pair for (seed, world, step, stream) is
Box-Muller of two uniforms, each the splitmix64 finaliser of a 64-bit counter built from
those four integers, so a world's noise does not depend on the block, thread or call that
simulates it. ``_log`` and ``_sincos_2pi`` are branch-free polynomial versions of the libm
functions (no SVML here), accurate to a few ulp, so that the noise loop vectorises too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# splitmix64 constants (Steele, Lea, Flood 2014) and the counter strides.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_STEP = np.uint64(0xD1B54A32D192ED03)
_SECOND = np.uint64(0x8CB92BA72F3D8DD7)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0  # 2^-53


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


@njit(cache=True, inline="always")
def normal_pair(key: np.uint64, counter: np.uint64) -> tuple[float, float]:
    """Two independent N(0, 1) numbers for (world key, counter) by Box-Muller."""
    c = key + counter * _STEP
    h1 = splitmix64(c)
    h2 = splitmix64(c ^ _SECOND)
    u1 = (np.float64(h1 >> _S11) + 1.0) * _TWO_M53  # (0, 1]
    u2 = np.float64(h2 >> _S11) * _TWO_M53  # [0, 1)
    rad = math.sqrt(-2.0 * math.log(u1))
    ang = 2.0 * math.pi * u2
    return rad * math.cos(ang), rad * math.sin(ang)


@njit(cache=True, parallel=True)
def run_batch(
    q0, qhat0, lm_init, lm_amp, lm_rate, lm_phase, lm_vel, samples,
    period, n_steps, d_eps, radius, max_rej,
    gain, beta, exc, umax, range_std, odo_std,
    gain_matrix, project, exc_limit, offset, noisy,
    seed_key, world_offset, stop_when_docked, stop_on_status, decimate,
    rec_q, rec_qhat, rec_cmd, rec_d,
    out_q, out_qhat, out_status, out_first, out_last_above, out_steps, out_umax, out_d0, out_rej,
    block,
):  # pragma: no cover - compiled
    """Simulate all worlds; see ``batch.simulate_batch`` for the meaning of every output.

    Shapes: q0 (B, m) initial relative positions, qhat0 (m,), lm_* tuples of m floats (the
    landmark p*_k = init + amp cos(rate k + phase) + k T vel), samples (2K, m); gain, beta, exc,
    umax, range_std, odo_std (B,) per world; rec_* (B, n_rec, m) / (B, n_rec) or None.
    Outputs: out_q, out_qhat (B, m); out_status (B,) int64 navigator codes; out_first (B,)
    first step at which the docking criterion held (-1: never); out_last_above (B,) last step
    with true distance >= radius (-1: none); out_steps (B,) steps run; out_umax (B,) largest
    command norm; out_d0 (B,) true initial distance; out_rej (B,) rejected readings.
    """
    M = len(lm_init)
    B = q0.shape[0]
    P = samples.shape[0]
    T = period
    n_blocks = (B + block - 1) // block
    for blk in prange(n_blocks):
        b0 = blk * block
        nb = min(block, B - b0)
        # -- structure of arrays for this block -------------------------------------------
        p = np.empty((M, block))  # UAV position (world frame) [m]
        qe = np.empty((M, block))  # estimator state: q_hat at the last accepted range [m]
        acc = np.zeros((M, block))  # displacement accumulated since then [m]
        u = np.zeros((M, block))  # last command u_bar [m/s]
        lastd = np.zeros(block)  # last accepted range [m]
        status = np.zeros(block)  # navigator status code (float: keeps the loop one type)
        consec = np.zeros(block)  # consecutive rejections
        paired = np.zeros(block)  # 1 when the last accepted range can be paired
        live = np.ones(block)  # 0 once stopped (stop_when_docked)
        first = np.full(block, -1.0)
        last_above = np.full(block, -1.0)
        steps = np.zeros(block)
        umx = np.zeros(block)
        rej = np.zeros(block)
        dtrue = np.zeros(block)
        g = np.empty(block)
        bt = np.empty(block)
        cc = np.empty(block)
        uu = np.empty(block)
        st2 = np.empty(block)
        rs = np.empty(block)
        os_ = np.empty(block)
        keys = np.zeros(block, dtype=np.uint64)
        for i in range(block):
            w = b0 + min(i, nb - 1)  # a short last block is padded with copies of its last world
            g[i] = gain[w]
            bt[i] = beta[w]
            cc[i] = exc[w]
            uu[i] = umax[w]
            st2[i] = (T * umax[w]) * (T * umax[w])
            rs[i] = range_std[w]
            os_[i] = odo_std[w]
            keys[i] = world_key(seed_key, np.uint64(world_offset + w))
            for j in range(M):
                p[j, i] = (lm_init[j] + lm_amp[j] * math.cos(lm_phase[j])) + q0[w, j]
                qe[j, i] = qhat0[j]
        lmk = np.empty(M)
        sg = np.empty(M)
        for k in range(n_steps + 1):
            kf = float(k)
            first_step = k == 0
            for j in range(M):
                lmk[j] = lm_init[j] + lm_amp[j] * math.cos(lm_rate[j] * kf + lm_phase[j]) + (kf * T) * lm_vel[j]
                sg[j] = samples[k % P, j]
            for i in range(block):
                lv = live[i] > 0.0
                # -- plant (2): the UAV flew T u_bar_{k-1}; the sensors read d_k and phi_{k-1} --
                z0 = 0.0
                z1 = 0.0
                z2 = 0.0
                z3 = 0.0
                if noisy is not None:
                    z0, z1 = normal_pair(keys[i], np.uint64(2 * k + 1))
                    z2, z3 = normal_pair(keys[i], np.uint64(2 * k + 2))
                d2 = 0.0
                phi2 = 0.0
                aq = 0.0
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                for j in range(M):
                    mv = T * u[j, i]
                    pn = p[j, i] + mv
                    pn = pn if lv else p[j, i]
                    p[j, i] = pn
                    rel = pn - lmk[j]
                    d2 += rel * rel
                    ph = mv
                    if noisy is not None:
                        ph = mv + os_[i] * (z1 if j == 0 else (z2 if j == 1 else z3))
                    a = acc[j, i] if first_step else acc[j, i] + ph
                    if j == 0:
                        a0 = a
                    elif j == 1:
                        a1 = a
                    else:
                        a2 = a
                    phi2 += a * a
                    aq += a * qe[j, i]
                d = math.sqrt(d2)
                dtrue[i] = d
                r = d
                if noisy is not None:
                    r = d + rs[i] * z0
                # -- navigator (Algorithm 1) -----------------------------------------------------
                stt = status[i]
                nd = stt != 2.0 and lv  # DOCKED (or stopped) worlds ignore readings
                ok = r >= 0.0 and nd  # an accepted range
                bad = (not (r >= 0.0)) and nd  # a rejected one
                pr = paired[i] > 0.5 and not first_step  # (6) needs a previous range to pair with
                s2 = st2[i]
                ratio = s2 / phi2 if phi2 > s2 else 1.0  # PaperEstimator keeps (9) for long Phi
                eps = 0.5 * (r * r - lastd[i] * lastd[i] - phi2) - aq
                ge = g[i] * ratio
                nn2 = 0.0
                b0_ = 0.0
                b1_ = 0.0
                b2_ = 0.0
                for j in range(M):
                    a = a0 if j == 0 else (a1 if j == 1 else a2)
                    if gain_matrix is None:
                        corr = (ge * eps) * a
                    else:
                        ga = 0.0
                        for l_ in range(M):
                            al = a0 if l_ == 0 else (a1 if l_ == 1 else a2)
                            ga += (gain_matrix[j, l_] * ratio) * al
                        corr = ga * eps
                    qn = (qe[j, i] + a) + corr if pr else qe[j, i] + a
                    if j == 0:
                        b0_ = qn
                    elif j == 1:
                        b1_ = qn
                    else:
                        b2_ = qn
                    nn2 += qn * qn
                scale = 1.0
                if project is not None:
                    nn = math.sqrt(nn2)
                    scale = r / nn if (nn > r and pr) else 1.0
                for j in range(M):
                    qn = b0_ if j == 0 else (b1_ if j == 1 else b2_)
                    a = a0 if j == 0 else (a1 if j == 1 else a2)
                    if project is not None:
                        qn = scale * qn
                    qe[j, i] = qn if ok else qe[j, i]
                    acc[j, i] = 0.0 if ok else (a if bad else acc[j, i])
                ns = 1.0 if (ok and stt == 0.0) else stt
                ns = 2.0 if (ok and ns == 1.0 and r < d_eps) else ns
                cn = 0.0 if ok else (consec[i] + 1.0 if bad else consec[i])
                ns = 3.0 if (bad and cn >= max_rej) else ns
                rej[i] = rej[i] + 1.0 if bad else rej[i]
                lastd[i] = r if ok else lastd[i]
                paired[i] = 1.0 if ok else paired[i]
                consec[i] = cn
                status[i] = ns
                # -- command (7), saturated by (3) -----------------------------------------------
                run = ns == 1.0
                ld = lastd[i]
                if exc_limit is not None:
                    ld = min(ld, exc_limit)
                un2 = 0.0
                for j in range(M):
                    est = qe[j, i] + acc[j, i]
                    if offset is None:
                        uj = -bt[i] * est + (cc[i] * ld) * sg[j]
                    else:
                        uj = -bt[i] * (est - offset[j]) + cc[i] * sg[j]
                    uj = uj if run else 0.0
                    if j == 0:
                        b0_ = uj
                    elif j == 1:
                        b1_ = uj
                    else:
                        b2_ = uj
                    un2 += uj * uj
                un = math.sqrt(un2)
                s = uu[i] / max(uu[i], un)
                for j in range(M):
                    uj = b0_ if j == 0 else (b1_ if j == 1 else b2_)
                    u[j, i] = s * uj if lv else u[j, i]
                # -- metrics -----------------------------------------------------------------------
                below = d < radius
                umx[i] = max(umx[i], s * un) if lv else umx[i]
                last_above[i] = kf if (lv and not below) else last_above[i]
                crit = (ns == 2.0) if stop_on_status else below
                first[i] = kf if (lv and crit and first[i] < 0.0) else first[i]
                steps[i] = kf if lv else steps[i]
                live[i] = 0.0 if (crit and stop_when_docked) else live[i]
            if first_step:
                for i in range(nb):
                    out_d0[b0 + i] = dtrue[i]
            if rec_q is not None and k % decimate == 0:
                kr = k // decimate
                for i in range(nb):
                    if steps[i] == kf:  # still running at this step
                        rec_d[b0 + i, kr] = dtrue[i]
                        for j in range(M):
                            rec_q[b0 + i, kr, j] = p[j, i] - lmk[j]
                            rec_qhat[b0 + i, kr, j] = qe[j, i] + acc[j, i]
                            rec_cmd[b0 + i, kr, j] = u[j, i]
            if stop_when_docked and (k & 7) == 7:
                alive = 0.0
                for i in range(nb):
                    alive += live[i]
                if alive == 0.0:
                    break
        for i in range(nb):
            w = b0 + i
            ks = steps[i]
            for j in range(M):
                lmj = lm_init[j] + lm_amp[j] * math.cos(lm_rate[j] * ks + lm_phase[j]) + (ks * T) * lm_vel[j]
                out_q[w, j] = p[j, i] - lmj
                out_qhat[w, j] = qe[j, i] + acc[j, i]
            out_status[w] = np.int64(status[i])
            out_first[w] = np.int64(first[i])
            out_last_above[w] = np.int64(last_above[i])
            out_steps[w] = np.int64(steps[i])
            out_umax[w] = umx[i]
            out_rej[w] = np.int64(rej[i])
