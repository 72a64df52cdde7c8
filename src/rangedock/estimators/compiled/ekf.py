"""The compiled twin of :class:`~rangedock.estimators.ekf.KalmanEstimator`.

The same predict, regime switch (linear pseudo-measurement or range), gate and commit, on the
state slots of :mod:`.slots` (P stored ``slots.NX`` x ``slots.NX`` whatever the model's size).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...errors import ParameterError
from ..ekf import KalmanEstimator
from . import slots


@njit(cache=True)
def _ekf_dims(se: NDArray[np.float64], m: int) -> tuple[bool, bool, int, int, int]:
    bias = se[slots.E_EBIAS] != 0.0
    drift = se[slots.E_DRIFT] != 0.0
    ib = m if bias else -1
    iv = m + (1 if bias else 0)
    n = iv + (m if drift else 0)
    return bias, drift, ib, iv, n


@njit(cache=True)
def _ekf_set_prior(se: NDArray[np.float64], st: NDArray[np.float64], m: int, s: float) -> None:
    bias, drift, ib, iv, n = _ekf_dims(se, m)
    for i in range(slots.NX * slots.NX):
        st[slots.EP + i] = 0.0
    for i in range(m):
        st[slots.EP + i * slots.NX + i] = s * s
    if bias:
        st[slots.EP + ib * slots.NX + ib] = se[slots.E_IBS] * se[slots.E_IBS]
    if drift:
        vv = se[slots.E_IVS] * se[slots.E_IVS]
        for i in range(m):
            st[slots.EP + (iv + i) * slots.NX + iv + i] = vv


@njit(cache=True)
def _ekf_reset(se: NDArray[np.float64], st: NDArray[np.float64], m: int, q0: NDArray[np.float64]) -> None:
    for i in range(3):
        st[slots.EQ + i] = q0[i] if i < m else 0.0
        st[slots.EV + i] = 0.0
    st[slots.EB] = se[slots.E_IBIAS] if se[slots.E_EBIAS] != 0.0 else 0.0
    st[slots.EREANCH] = 0.0
    st[slots.EGCONS] = 0.0
    st[slots.EGREF] = 0.0
    st[slots.EGFORCED] = 0.0
    st[slots.ELIN] = 1.0
    s0 = se[slots.E_INIT_STD]
    _ekf_set_prior(se, st, m, 1.0 if math.isnan(s0) else s0)


@njit(cache=True)
def _ekf_initialize(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float) -> None:
    if math.isnan(se[slots.E_INIT_STD]):
        qq = 0.0
        for i in range(m):
            qq += st[slots.EQ + i] * st[slots.EQ + i]
        _ekf_set_prior(se, st, m, max(d + math.sqrt(qq), 1.0))
    st[slots.ELIN] = 1.0


@njit(cache=True)
def _ekf_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                phi: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    bias, drift, ib, iv, n = _ekf_dims(se, m)
    tau = max(steps, 1) * se[slots.E_PERIOD]
    # -- predict
    x = np.zeros(slots.NX)
    for i in range(m):
        x[i] = st[slots.EQ + i]
    if bias:
        x[ib] = st[slots.EB]
    if drift:
        for i in range(m):
            x[iv + i] = st[slots.EV + i]
    P = np.empty((slots.NX, slots.NX))
    for i in range(n):
        for j in range(n):
            P[i, j] = st[slots.EP + i * slots.NX + j]
    if drift:
        for i in range(m):
            x[i] += phi[i] - tau * x[iv + i]
        # F P F' with F = [I, -tau I] on the (q, v) blocks
        FP = np.empty((slots.NX, slots.NX))
        for i in range(n):
            for j in range(n):
                FP[i, j] = P[i, j] - tau * P[iv + i, j] if i < m else P[i, j]
        for i in range(n):
            for j in range(n):
                P[i, j] = FP[i, j] - tau * FP[i, iv + j] if j < m else FP[i, j]
        s = se[slots.E_DRIFT_STD] * se[slots.E_DRIFT_STD]
        qqq = s * math.pow(tau, 3.0) / 3
        qqv = -s * math.pow(tau, 2.0) / 2
        qvv = s * tau
        for i in range(m):
            P[i, i] = P[i, i] + qqq
            P[i, iv + i] = P[i, iv + i] + qqv
            P[iv + i, i] = P[iv + i, i] + qqv
            P[iv + i, iv + i] = P[iv + i, iv + i] + qvv
    else:
        for i in range(m):
            x[i] += phi[i]
    od = se[slots.E_OSTD] * se[slots.E_OSTD] * max(steps, 1)
    for i in range(m):
        P[i, i] += od
    if bias and se[slots.E_BIAS_STD] > 0:
        P[ib, ib] += se[slots.E_BIAS_STD] * se[slots.E_BIAS_STD] * tau
    # -- prepare
    b = x[ib] if bias else 0.0
    tr = 0.0
    for i in range(m):
        tr += P[i, i]
    spread = math.sqrt(tr)
    qq = 0.0
    for i in range(m):
        qq += x[i] * x[i]
    rq = math.sqrt(qq)
    linear = st[slots.ELIN] != 0.0
    sw = se[slots.E_SWITCH]
    if linear and spread < sw * max(d - b, 1e-9):
        linear = False
    elif not linear and spread > 2 * sw * max(d - b, 1e-9):
        linear = True
    if rq < 1e-9:
        linear = True
    H = np.zeros(slots.NX)
    sr2 = se[slots.E_RSTD] * se[slots.E_RSTD]
    if linear:
        D = np.empty(3)
        for i in range(m):
            D[i] = phi[i] - tau * x[iv + i] if drift else phi[i]
        y = 0.5 * (d * d - pd * pd)
        qi = np.empty(3)
        for i in range(m):
            qi[i] = x[i] - D[i]
        a = 0.0
        for i in range(m):
            a += qi[i] * qi[i]
        rqi = math.sqrt(a)
        dq = 0.0
        dd = 0.0
        for i in range(m):
            dq += D[i] * x[i]
            dd += D[i] * D[i]
        pred = dq - 0.5 * dd + (rq - rqi) * b
        for i in range(m):
            H[i] = D[i]
        learn = bias and min(rq, rqi) >= se[slots.E_BMIN]
        if learn:
            H[ib] = rq - rqi
            if rqi > 1e-9:
                for i in range(m):
                    H[i] += b * (x[i] / rq - qi[i] / rqi)
        if drift:
            for i in range(m):
                H[iv + i] = -tau * qi[i]
            if learn and rqi > 1e-9:
                f = b * tau / rqi
                for i in range(m):
                    H[iv + i] -= f * qi[i]
        Rn = sr2 * (d * d + pd * pd + 2 * sr2)
    else:
        y = d
        pred = rq + b
        for i in range(m):
            H[i] = x[i] / rq
        if bias:
            H[ib] = 1.0
        Rn = sr2
    PH = np.empty(slots.NX)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * H[j]
        PH[i] = acc
    hph = 0.0
    for i in range(n):
        hph += H[i] * PH[i]
    S = hph + Rn
    innov = y - pred
    # -- gate
    if se[slots.E_GATE] != 0.0:
        std = math.sqrt(S)
        excess = abs(innov) if math.isfinite(innov) else math.inf
        if std > 0:
            score = excess / std
        else:
            score = 0.0 if excess == 0 else math.inf
        if not math.isfinite(excess):
            score = math.inf
        if score <= se[slots.E_SIGMAS]:
            st[slots.EGCONS] = 0.0
        elif st[slots.EGCONS] >= se[slots.E_MAXC]:
            st[slots.EGCONS] = 0.0
            st[slots.EGFORCED] += 1.0
            st[slots.EREANCH] += 1.0
            # re-anchor: keep the prediction, inflate P_qq by d^2
            d2 = d * d
            for i in range(m):
                P[i, i] += d2
            for i in range(n):
                for j in range(n):
                    st[slots.EP + i * slots.NX + j] = P[i, j]
            st[slots.ELIN] = 1.0
            _ekf_set_x(st, m, bias, drift, ib, iv, x)
            return True, innov
        else:
            st[slots.EGCONS] += 1.0
            st[slots.EGREF] += 1.0
            return False, innov
    # -- commit
    for i in range(n):
        K = PH[i] / S
        x[i] = x[i] + K * innov
    for i in range(n):
        Ki = PH[i] / S
        for j in range(n):
            P[i, j] = P[i, j] - Ki * PH[j]
    for i in range(n):
        for j in range(n):
            st[slots.EP + i * slots.NX + j] = 0.5 * (P[i, j] + P[j, i])
    st[slots.ELIN] = 1.0 if linear else 0.0
    _ekf_set_x(st, m, bias, drift, ib, iv, x)
    if drift and not math.isnan(se[slots.E_MAXV]):
        vv = 0.0
        for i in range(m):
            vv += st[slots.EV + i] * st[slots.EV + i]
        speed = math.sqrt(vv)
        if speed > se[slots.E_MAXV]:
            f = se[slots.E_MAXV] / speed
            for i in range(m):
                st[slots.EV + i] = st[slots.EV + i] * f
    if se[slots.E_PROJECT] != 0.0:
        _project_biased(st, m, d, st[slots.EB])
    return True, innov


@njit(cache=True)
def _ekf_set_x(st: NDArray[np.float64], m: int, bias: bool, drift: bool, ib: int, iv: int,
               x: NDArray[np.float64]) -> None:
    for i in range(m):
        st[slots.EQ + i] = x[i]
    if bias:
        st[slots.EB] = x[ib]
    if drift:
        for i in range(m):
            st[slots.EV + i] = x[iv + i]


@njit(cache=True)
def _project_biased(st: NDArray[np.float64], m: int, d: float, b: float) -> None:
    radius = max(d - b, 0.0)
    nq = 0.0
    for i in range(m):
        nq += st[slots.EQ + i] * st[slots.EQ + i]
    norm = math.sqrt(nq)
    if norm <= radius or not norm > 0:
        return
    f = radius / norm
    for i in range(m):
        st[slots.EQ + i] = st[slots.EQ + i] * f






def ekf_settings(est: KalmanEstimator) -> NDArray[np.float64]:
    """The ekf core's settings, from the estimator's public attributes."""
    if type(est) is not KalmanEstimator:
        raise ParameterError(f"the compiled ekf core takes a KalmanEstimator, got {type(est).__name__}")
    s = np.zeros(slots.E_SETTINGS)
    s[slots.E_PERIOD] = est.params.period
    s[slots.E_DRIFT] = float(est.drift)
    s[slots.E_DRIFT_STD] = est.drift_std
    s[slots.E_IVS] = est.initial_velocity_std
    s[slots.E_BIAS_STD] = est.bias_std
    s[slots.E_IBS] = est.initial_bias_std
    s[slots.E_INIT_STD] = math.nan if est.initial_std is None else est.initial_std
    s[slots.E_SWITCH] = est.switch_ratio
    s[slots.E_BMIN] = est.bias_min_distance
    s[slots.E_MAXV] = math.nan if est.max_drift_speed is None else est.max_drift_speed
    s[slots.E_GATE] = 0.0 if est.gate is None else 1.0
    s[slots.E_SIGMAS] = math.inf if est.gate is None else est.gate.sigmas
    s[slots.E_MAXC] = 0.0 if est.gate is None else est.gate.max_consecutive
    s[slots.E_EBIAS] = float(est.estimate_bias)
    s[slots.E_PROJECT] = float(est.project)
    s[slots.E_RSTD] = est.noise.range_std
    s[slots.E_OSTD] = est.noise.odometry_std
    s[slots.E_IBIAS] = est.initial_bias
    return s

