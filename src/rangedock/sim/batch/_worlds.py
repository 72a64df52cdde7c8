"""The per-world compiled kernel of the batch engine (numba). Imported lazily by :mod:`.engine`.

Where :mod:`._numba` runs blocks of worlds in lock-step SIMD code (the paper's estimator, ideal or
Gaussian sensors), this kernel flies a share of the worlds (serial, ``nogil``: :mod:`.worlds` runs
it on threads over shares, :func:`.shares.in_shares`; as ``parallel=True`` with a ``prange`` it
compiled longer, by numba's parallel lowering), each one as a scalar loop over its steps, doing
what :func:`rangedock.simulate` and :class:`rangedock.DockingNavigator` do, in the same order: the
plant (2), the landmark, the sensor chains stage by stage (:mod:`rangedock.sim.sensors`, laid out
by :mod:`.worlds` as rows of (kind code, parameters)), the navigator's handling of each reading
(first range, displacement accumulated between accepted ranges, rejections, max displacement and
dead reckoning, the rejection count and the range timeout to FAULT, DOCKED below d_eps), one
estimator call per accepted range through the dispatch of ``rangedock.estimators.compiled``
(``est_update`` ...), and the bounded controller (7) with the projection (3).

Random numbers: the counter-based generator of :mod:`.rng` (splitmix64 of (seed, world,
counter)); draw j of step k of a world uses counter 1 + k * per_step + j, a normal is the first
of :func:`._numba.normal_pair`, a uniform has 53 bits of the same hash. A world's numbers
therefore do not depend on the thread or the call that flies it.

The estimator cores (paper, ekf, recommended) are compiled into ``run_worlds``. numba keys the
cache of this module on its own source only, so :func:`.worlds.run` keeps a stamp of the linked
modules (``estimators/compiled/``, ``_numba.py``, ``rng.py``, ``controller.py``) next to the
cache and drops the cached kernel when one of them changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...controller import INSIDE
from ...estimators.compiled import est_estimate, est_initialize, est_reset, est_update
from ._numba import normal_pair, splitmix64, world_key
from .rng import STEP as _STEP

# sensor stage codes (:mod:`.worlds` lays the chains out with them)
R_GAUSSIAN, R_BIAS, R_SCALE, R_QUANTISE, R_NLOS, R_GROSS, R_DROPOUT, R_BURST, R_RATE = 1, 2, 3, 4, 5, 6, 7, 8, 9
O_GAUSSIAN, O_SCALE, O_DRIFT, O_DROPOUT = 11, 12, 13, 14
#: Width of a stage's parameter row and of its per-world state.
PARAMS = 4
STATE = 4

WAITING, RUNNING, DOCKED, FAULT = 0, 1, 2, 3
#: FAULT causes (``fault_kind``): rejections in a row, the range timeout, a non-finite command.
F_REJECTIONS, F_TIMEOUT, F_COMMAND = 1, 2, 3

_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0


@njit(cache=True, inline="always")
def _uniform(key, counter):
    """A uniform in [0, 1) with 53 bits, from the hash of (world key, counter) (as rng.uniforms)."""
    return np.float64(splitmix64(key + np.uint64(counter) * _STEP) >> _S11) * _TWO_M53


@njit(cache=True, inline="always")
def _normal(key, counter):
    z, _ = normal_pair(key, np.uint64(counter))
    return z


@njit(cache=True)
def _measure_range(value, k, t, codes, par, sst, key, c0):  # pragma: no cover - compiled
    """The range chain on the true distance: (reading, no_reading, draws used). A nan reading is
    a dropout; ``no_reading`` is the chain's None (a slower sensor: no reading this period). A
    missing reading ends the chain, as SensorChain.measure_range does."""
    c = c0
    for s in range(codes.shape[0]):
        kind = codes[s]
        if kind == R_GAUSSIAN:
            value = value + par[s, 0] * _normal(key, c)
            c += 1
        elif kind == R_BIAS:
            value = value + par[s, 0]
        elif kind == R_SCALE:
            value = (1.0 + par[s, 0]) * value
        elif kind == R_QUANTISE:
            value = par[s, 0] * np.rint(value / par[s, 0])
        elif kind == R_NLOS:
            u = _uniform(key, c)
            c += 1
            if u < par[s, 0]:
                if par[s, 2] == 0.0:
                    value = value + par[s, 1] * (-math.log(1.0 - _uniform(key, c)))
                else:
                    value = value + par[s, 1] * _uniform(key, c)
                c += 1
        elif kind == R_GROSS:
            u = _uniform(key, c)
            c += 1
            if u < par[s, 0]:
                size = par[s, 2] + (par[s, 3] - par[s, 2]) * _uniform(key, c)
                neg = _uniform(key, c + 1) < par[s, 1]
                c += 2
                value = value - size if neg else value + size
        elif kind == R_DROPOUT:
            u = _uniform(key, c)
            c += 1
            if u < par[s, 0]:
                value = math.nan
        elif kind == R_BURST:
            # sst[s, 0]: end of the burst; sst[s, 1]: time of the previous reading (nan: none)
            dt = 0.0 if math.isnan(sst[s, 1]) else t - sst[s, 1]
            sst[s, 1] = t
            if t < sst[s, 0] - 1e-9:
                value = math.nan
            elif dt > 0.0 and par[s, 0] > 0.0:
                u = _uniform(key, c)
                c += 1
                if u < -math.expm1(-par[s, 0] * dt):
                    sst[s, 0] = t + par[s, 1]
                    if par[s, 1] > 0.0:
                        value = math.nan
        elif kind == R_RATE:
            every = par[s, 1]
            if every > 0.0:
                if k % int(every) != 0:
                    return value, True, c - c0
            else:
                if t < sst[s, 0] - 1e-9:
                    return value, True, c - c0
                sst[s, 0] = (math.floor(t * par[s, 0] + 1e-9) + 1.0) / par[s, 0]
        if not math.isfinite(value):
            return value, False, c - c0
    return value, False, c - c0


@njit(cache=True)
def _measure_odometry(phi, m, codes, par, sst, key, c0):  # pragma: no cover - compiled
    """The odometry chain on the true displacement ``phi`` (in place); returns the draws used."""
    c = c0
    for s in range(codes.shape[0]):
        kind = codes[s]
        if kind == O_GAUSSIAN:
            for j in range(m):
                phi[j] = phi[j] + par[s, 0] * _normal(key, c)
                c += 1
        elif kind == O_SCALE:
            for j in range(m):
                phi[j] = (1.0 + par[s, 1 + j]) * phi[j]
        elif kind == O_DRIFT:
            # sst[s, :m] the bias b_k, initialised to b_0 by the caller
            for j in range(m):
                sst[s, j] = sst[s, j] + par[s, 0] * _normal(key, c)
                c += 1
            for j in range(m):
                phi[j] = phi[j] + sst[s, j]
        elif kind == O_DROPOUT:
            u = _uniform(key, c)
            c += 1
            if u < par[s, 0]:
                for j in range(m):
                    phi[j] = math.nan
    return c - c0


@njit(cache=True)
def _command(status, has_last, est, acc, lastd, sigma, m, beta, cgain, exc_limit, offset, has_offset, umax, u):
    """u_bar of (7) saturated by (3) into ``u``; False when it is not finite (the navigator's last
    line of defence: FAULT and zero)."""  # pragma: no cover - compiled
    if status != RUNNING or not has_last:
        for j in range(m):
            u[j] = 0.0
        return True
    fd = lastd if math.isnan(exc_limit) else min(lastd, exc_limit)
    sq = 0.0
    for j in range(m):
        e = est[j] + acc[j]
        if has_offset:
            v = -beta * (e - offset[j]) + cgain * sigma[j]
        else:
            v = -beta * e + (cgain * fd) * sigma[j]
        u[j] = v
        sq += v * v
    if not sq <= umax * umax:
        if not math.isfinite(sq):
            top = 0.0
            for j in range(m):
                top = max(top, abs(u[j]))
            if not math.isfinite(top):
                for j in range(m):
                    u[j] = 0.0
                return False
            s2 = 0.0
            for j in range(m):
                s2 += (u[j] / top) * (u[j] / top)
            norm = top * math.sqrt(s2)
        else:
            norm = math.sqrt(sq)
        s = umax / norm * INSIDE
        for j in range(m):
            u[j] = s * u[j]
    for j in range(m):
        if not math.isfinite(u[j]):
            for i in range(m):
                u[i] = 0.0
            return False
    return True


@njit(cache=True, nogil=True)
def run_worlds(
    q0, lm_table, drift, samples, period, n_steps, qhat0,
    beta_w, cgain_w, umax, exc_limit, offset, has_offset,
    d_eps, radius, max_rej, timeout, max_distance, max_step2,
    rcodes, rpar, ocodes, opar, odo_init, per_step, seed_key, world_offset,
    est_code, est_settings, state_size,
    stop_when_docked, dock_on_status, track_first, decimate, n_rec, window_start,
):  # pragma: no cover - compiled
    """Fly every world; outputs as :func:`._numba.run_batch` plus (fault_kind, fault_count).

    q0 (B, m) starts relative to the landmark at k = 0; lm_table (n + 1, m) the landmark p*_k;
    drift (B, m) a per-world landmark velocity added as + k T drift_b (zeros: none); beta_w,
    cgain_w (B,) per-world gains; exc_limit nan for f(d) = d; max_rej, timeout [periods] the
    navigator's FAULT bounds (inf: none); rcodes/rpar, ocodes/opar the sensor stages;
    odo_init (stages, 3) the initial bias of each drift stage; per_step the counters reserved per
    step; est_* the estimator core's code, settings and state size.
    """
    B = q0.shape[0]
    m = q0.shape[1]
    P = samples.shape[0]
    T = period
    out_q = np.empty((B, m))
    out_qhat = np.empty((B, m))
    status_o = np.empty(B)
    first_o = np.full(B, -1.0)
    last_above_o = np.full(B, -1.0)
    steps_o = np.empty(B)
    umx_o = np.zeros(B)
    d0_o = np.empty(B)
    rej_o = np.zeros(B)
    rec_q = np.full((B, n_rec, m), np.nan)
    rec_qhat = np.full((B, n_rec, m), np.nan)
    rec_cmd = np.full((B, n_rec, m), np.nan)
    rec_d = np.full((B, n_rec), np.nan)
    wse_o = np.zeros(B)
    wsd_o = np.zeros(B)
    wcn_o = np.zeros(B)
    fkind_o = np.zeros(B)
    fcount_o = np.zeros(B)
    nr = rcodes.shape[0]
    no = ocodes.shape[0]
    for i in range(B):
        key = world_key(seed_key, np.uint64(world_offset + i))
        state = np.zeros(state_size)
        rsst = np.empty((max(nr, 1), STATE))
        osst = np.zeros((max(no, 1), STATE))
        for s in range(nr):
            rsst[s, 0] = -math.inf
            rsst[s, 1] = math.nan
        for s in range(no):
            for j in range(m):
                osst[s, j] = odo_init[s, j]
        p = np.empty(m)  # UAV position
        rel = np.empty(m)
        est = np.empty(m)  # the estimator's q_hat (at the last accepted range)
        acc = np.zeros(m)  # displacement accumulated since then
        u = np.zeros(m)  # the command u_bar
        move = np.empty(m)
        phi = np.empty(m)
        before = np.empty(m)
        tmp = np.empty(m)
        beta = beta_w[i]
        cgain = cgain_w[i]
        # -- navigator state --
        status = WAITING
        has_last = False
        lastd = 0.0
        paired = False
        steps_since = 0
        consec = 0.0
        without = 0.0
        rejections = 0.0
        fkind = 0
        fcount = 0.0
        est_reset(est_code, est_settings, state, m, qhat0)
        est_estimate(est_code, est_settings, state, m, est)
        umx = 0.0
        first = -1.0
        last_above = -1.0
        wse = 0.0
        wsd = 0.0
        ks = n_steps
        for j in range(m):
            p[j] = lm_table[0, j] + q0[i, j]
        for k in range(n_steps + 1):
            kf = float(k)
            t = kf * T
            cbase = 1 + k * per_step
            if k > 0:
                for j in range(m):
                    move[j] = T * u[j]
                    p[j] = p[j] + move[j]
            d2 = 0.0
            for j in range(m):
                rel[j] = p[j] - (lm_table[k, j] + t * drift[i, j])
                d2 += rel[j] * rel[j]
            d = math.sqrt(d2)
            if k == 0:
                d0_o[i] = d
            r, none, used = _measure_range(d, k, t, rcodes, rpar, rsst, key, cbase)
            # -- the navigator: start(d_0) at k = 0, step(d_k, phi_{k-1}) after --
            reject = False
            accept = False
            first_range = False
            if k > 0:
                for j in range(m):
                    phi[j] = move[j]
                _measure_odometry(phi, m, ocodes, opar, osst, key, cbase + used)
            if k > 0 and status == DOCKED:
                pass  # Algorithm 1 has left its loop: hover, whatever arrives
            else:
                dead = False
                if k > 0:
                    if has_last:
                        without += 1.0
                    phi2 = 0.0
                    for j in range(m):
                        phi2 += phi[j] * phi[j]
                    if not phi2 <= max_step2 or phi2 == math.inf:
                        # the move is unknown: dead-reckon with the command, break the pair
                        for j in range(m):
                            acc[j] = acc[j] + T * u[j]
                        paired = False
                        reject = True
                        dead = True
                    else:
                        for j in range(m):
                            acc[j] = acc[j] + phi[j]
                        steps_since += 1
                if not dead:
                    if none:
                        if status == RUNNING and without >= timeout:
                            status = FAULT
                            fkind = F_TIMEOUT
                            fcount = without
                    elif not (0.0 <= r <= max_distance):
                        reject = True
                    elif not paired:
                        first_range = True
                    else:
                        for j in range(m):
                            before[j] = est[j]
                        ok, innovation = est_update(est_code, est_settings, state, m, r, lastd, acc, steps_since)
                        est_estimate(est_code, est_settings, state, m, tmp)
                        fin = True
                        for j in range(m):
                            if not math.isfinite(tmp[j]):
                                fin = False
                        if not ok:  # refused by the estimator (whatever its estimate is now)
                            for j in range(m):
                                est[j] = tmp[j]
                            reject = True
                        elif fin:
                            for j in range(m):
                                est[j] = tmp[j]
                            accept = True
                        else:  # overflow from an absurd pair: undo it, as a rejection
                            est_reset(est_code, est_settings, state, m, before)
                            reject = True
                if first_range:
                    # fold the dead-reckoned displacement into the estimator: a new pair starts
                    for j in range(m):
                        tmp[j] = est[j] + acc[j]
                    est_reset(est_code, est_settings, state, m, tmp)
                    est_initialize(est_code, est_settings, state, m, r)
                    est_estimate(est_code, est_settings, state, m, est)
                    accept = True
                if accept:
                    lastd = r
                    has_last = True
                    paired = True
                    for j in range(m):
                        acc[j] = 0.0
                    steps_since = 0
                    consec = 0.0
                    without = 0.0
                    if status == WAITING:
                        status = RUNNING
                    if status == RUNNING and r < d_eps:
                        status = DOCKED
                if reject:
                    rejections += 1.0
                    consec += 1.0
                    if status != DOCKED and status != FAULT:
                        if consec >= max_rej:
                            status = FAULT
                            fkind = F_REJECTIONS
                            fcount = consec
                        elif status == RUNNING and without >= timeout:
                            status = FAULT
                            fkind = F_TIMEOUT
                            fcount = without
            ok_cmd = _command(status, has_last, est, acc, lastd, samples[k % P], m, beta, cgain, exc_limit,
                              offset, has_offset, umax, u)
            if not ok_cmd:
                status = FAULT
                fkind = F_COMMAND
            # -- metrics --
            un2 = 0.0
            ew = 0.0
            for j in range(m):
                un2 += u[j] * u[j]
                e = (est[j] + acc[j]) - rel[j]
                ew += e * e
            un = math.sqrt(un2)
            if un > umx:
                umx = un
            below = d < radius
            if not below:
                last_above = kf
            crit = (status == DOCKED) if dock_on_status else below
            if track_first and crit and first < 0.0:
                first = kf
            if kf >= window_start:
                wse += ew
                wsd += d
            if n_rec > 0 and k % decimate == 0:
                kr = k // decimate
                rec_d[i, kr] = d
                for j in range(m):
                    rec_q[i, kr, j] = rel[j]
                    rec_qhat[i, kr, j] = est[j] + acc[j]
                    rec_cmd[i, kr, j] = u[j]
            if stop_when_docked and crit:
                ks = k
                break
        for j in range(m):
            out_q[i, j] = rel[j]
            out_qhat[i, j] = est[j] + acc[j]
        status_o[i] = status
        first_o[i] = first
        last_above_o[i] = last_above
        steps_o[i] = ks
        umx_o[i] = umx
        rej_o[i] = rejections
        wse_o[i] = wse
        wsd_o[i] = wsd
        wcn_o[i] = ks - window_start + 1.0 if ks >= window_start else 0.0
        fkind_o[i] = fkind
        fcount_o[i] = fcount
    return (
        out_q, out_qhat, status_o, first_o, last_above_o, steps_o, umx_o, d0_o, rej_o,
        rec_q, rec_qhat, rec_cmd, rec_d, wse_o, wsd_o, wcn_o, fkind_o, fcount_o,
    )
