"""The batch engine vectorised with numpy across worlds (one Python iteration per step).

The baseline of ``benchmarks/throughput.py`` and a second implementation of exactly the
kernel in :mod:`._numba` (same operations in the same order, same counter-based noise),
so the two back ends give the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...controller import INSIDE  # the projection (3) lands a hair inside the U-ball
from .problem import Problem, allocate_outputs
from .rng import normal_pairs, world_keys

__all__ = ["run_numpy"]

def run_numpy(prob: Problem) -> dict[str, Any]:
    """Run a :class:`Problem`; returns the same raw outputs as the compiled kernel."""
    out = allocate_outputs(prob)
    q0 = prob.q0
    n, m = q0.shape
    T = prob.period
    init, amp, rate, phase, vel = prob.landmark
    P = prob.samples.shape[0]
    p = (init + amp * np.cos(phase))[:, None] + q0.T  # (m, n)
    qe = np.repeat(prob.qhat0[:, None], n, axis=1)
    acc = np.zeros((m, n))
    u = np.zeros((m, n))
    lastd = np.zeros(n)
    status = np.zeros(n)
    consec = np.zeros(n)
    paired = np.zeros(n, dtype=bool)
    live = np.ones(n, dtype=bool)
    first = np.full(n, -1.0)
    last_above = np.full(n, -1.0)
    steps = np.zeros(n)
    umx = np.zeros(n)
    rej = np.zeros(n)
    wse = np.zeros(n)
    wsd = np.zeros(n)
    wcn = np.zeros(n)
    st2 = (T * prob.umax) * (T * prob.umax)
    keys = world_keys(prob.key, np.arange(n, dtype=np.uint64) + np.uint64(prob.world_offset))
    G = prob.gain_matrix
    for k in range(prob.steps + 1):
        kf = float(k)
        lmk = init + amp * np.cos(rate * kf + phase) + (kf * T) * vel
        lmk = lmk[:, None] if prob.drift is None else lmk[:, None] + (kf * T) * prob.drift.T
        sg = prob.samples[k % P]
        mv = T * u
        p = np.where(live, p + mv, p)
        rel = p - lmk
        d = np.sqrt(np.sum(rel * rel, axis=0)) if m != 2 else np.sqrt(rel[0] * rel[0] + rel[1] * rel[1])
        ph = mv
        r = d
        if prob.noisy:
            z0, z1 = normal_pairs(keys, 2 * k + 1)
            z2, z3 = normal_pairs(keys, 2 * k + 2)
            r = d + prob.range_std * z0
            ph = mv + prob.odo_std * np.stack([z1, z2, z3][:m])
        a = acc if k == 0 else acc + ph
        phi2 = _dot(a, a)
        aq = _dot(a, qe)
        nd = (status != 2.0) & live
        ok = (r >= 0.0) & nd
        bad = ~(r >= 0.0) & nd
        pr = paired & (k > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(phi2 > st2, st2 / phi2, 1.0)
        eps = 0.5 * (r * r - lastd * lastd - phi2) - aq
        if G is None:
            corr = ((prob.gain * ratio) * eps) * a
        else:
            corr = np.stack([_dot(G[j][:, None] * ratio, a) for j in range(m)]) * eps
        qn = np.where(pr, (qe + a) + corr, qe + a)
        if prob.project:
            nn = np.sqrt(_dot(qn, qn))
            with np.errstate(divide="ignore", invalid="ignore"):
                scale = np.where((nn > r) & pr, r / nn, 1.0)
            qn = scale * qn
        qe = np.where(ok, qn, qe)
        acc = np.where(ok, 0.0, np.where(bad, a, acc))
        ns = np.where(ok & (status == 0.0), 1.0, status)
        ns = np.where(ok & (ns == 1.0) & (r < prob.d_eps), 2.0, ns)
        cn = np.where(ok, 0.0, np.where(bad, consec + 1.0, consec))
        ns = np.where(bad & (cn >= prob.max_rej), 3.0, ns)
        rej = np.where(bad, rej + 1.0, rej)
        lastd = np.where(ok, r, lastd)
        paired = paired | ok
        consec = cn
        status = ns
        run = ns == 1.0
        ld = lastd if prob.exc_limit is None else np.minimum(lastd, prob.exc_limit)
        est = qe + acc
        if prob.offset is None:
            un_ = -prob.beta * est + (prob.exc * ld) * sg[:, None]
        else:
            un_ = -prob.beta * (est - prob.offset[:, None]) + prob.exc * sg[:, None]
        un_ = np.where(run, un_, 0.0)
        un = np.sqrt(_dot(un_, un_))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(un > prob.umax, (prob.umax / un) * INSIDE, 1.0)  # as rangedock.saturate
        u = np.where(live, s * un_, u)
        below = d < prob.radius
        inw = live & (kf >= prob.window_start)
        err = est - rel
        ew = _dot(err, err)
        wse = wse + np.where(inw, ew, 0.0)
        wsd = wsd + np.where(inw, d, 0.0)
        wcn = wcn + np.where(inw, 1.0, 0.0)
        umx = np.where(live, np.maximum(umx, s * un), umx)
        last_above = np.where(live & ~below, kf, last_above)
        crit = (ns == 2.0) if prob.dock_on_status else below
        first = np.where(live & crit & (first < 0.0), kf, first)
        steps = np.where(live, kf, steps)
        if k == 0:
            out["d0"][:] = d
        if prob.record and k % prob.decimate == 0:
            kr = k // prob.decimate
            sel = steps == kf
            out["rec_d"][sel, kr] = d[sel]
            out["rec_q"][sel, kr] = rel.T[sel]
            out["rec_qhat"][sel, kr] = est.T[sel]
            out["rec_cmd"][sel, kr] = u.T[sel]
        if prob.stop_when_docked:
            live = live & ~crit
            if not live.any():
                break
    lm_end = init[:, None] + amp[:, None] * np.cos(rate[:, None] * steps + phase[:, None]) + (steps * T) * vel[:, None]
    if prob.drift is not None:
        lm_end = lm_end + (steps * T) * prob.drift.T
    out["q"][:] = (p - lm_end).T
    out["qhat"][:] = (qe + acc).T
    out["status"][:] = status.astype(np.int64)
    out["first"][:] = first.astype(np.int64)
    out["last_above"][:] = last_above.astype(np.int64)
    out["steps"][:] = steps.astype(np.int64)
    out["umax"][:] = umx
    out["rej"][:] = rej.astype(np.int64)
    out["wse"][:] = wse
    out["wsd"][:] = wsd
    out["wcn"][:] = wcn
    return out


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum over the axis rows, in order (as the compiled kernel accumulates)."""
    s = a[0] * b[0]
    for j in range(1, a.shape[0]):
        s = s + a[j] * b[j]
    return s
