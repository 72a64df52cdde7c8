"""The compiled twin of :class:`~rangedock.estimators.info.InformationEstimator` (``recommended``).

Its EKF fallback (:mod:`.ekf`) on blocks of the same arrays, the growing-window fit
(:mod:`.growing_fit`) and the constant-velocity windows (:mod:`.velocity_windows`) as
collaborators; this module holds what the estimator itself does: the prequential comparison of
the fit with the fallback, the fallback's feeding, and the decision which estimate to publish.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...errors import ParameterError
from ..constants import MAX_REFUSED, OUTLIER_THRESHOLD
from ..ekf import KalmanEstimator
from ..info import InformationEstimator
from .ekf import _ekf_initialize, _ekf_reset, _ekf_update, ekf_settings
from .growing_fit import _recursive, _solve, _store
from .slots import (
    _BB,
    _BOFF,
    _CMPREADY,
    _CV,
    _CVB,
    _CVBEST,
    _CVERR,
    _CVHAS,
    _CVP,
    _CVPUB,
    _CVRDY,
    _CVT,
    _CVV,
    _CVW,
    _CVWORST,
    _EB,
    _EQ,
    _ERRFB,
    _ERRFIT,
    _FBDISP,
    _FBINT,
    _FBPREV,
    _FBSINCE,
    _FBSTEPS,
    _I_BSTD,
    _I_CLIP,
    _I_CRIT,
    _I_CTIME,
    _I_DATA,
    _I_EBIAS,
    _I_EKF,
    _I_FB,
    _I_FLOOR,
    _I_MAXR,
    _I_PERIOD,
    _I_REFIT,
    _I_RESTART,
    _I_ROWS,
    _I_RSTD,
    _I_SETTINGS,
    _I_TDRIFT,
    _K,
    _MODEL,
    _N,
    _NCV,
    _NRESTART,
    _NSOLVED,
    _OFF,
    _PP,
    _PYCAP,
    _REFUSED,
    _S,
    _SOLVED,
    _TAU,
    _TLAST,
    _USEFIT,
    _WORST,
    _XLAST,
)
from .velocity_windows import _cv_prequential, _cv_reset, _cv_schedule, _cv_static_schedule


@njit(cache=True)
def _window_published(st: NDArray[np.float64]) -> bool:
    """InformationEstimator._window_published: solved, a window published, and the chosen window fitted."""
    return (st[_SOLVED] != 0.0 and st[_CVPUB] != 0.0
            and st[_CV + int(st[_CVBEST]) * _CVW + _CVHAS] != 0.0)


@njit(cache=True)
def _info_reset(se: NDArray[np.float64], st: NDArray[np.float64], m: int, q0: NDArray[np.float64]) -> None:
    _ekf_reset(se[_I_EKF:], st[_I_FB:], m, q0)
    for i in range(_I_FB):
        st[i] = 0.0
    for j in range(m):
        st[_PP + j] = -q0[j]
    st[_K] = m + 1
    st[_S] = se[_I_RSTD]
    st[_WORST] = math.inf
    st[_FBPREV] = math.nan
    st[_PYCAP] = 256.0
    st[_TAU] = 1.0
    _cv_reset(st)


@njit(cache=True)
def _info_initialize(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float) -> None:
    _ekf_initialize(se[_I_EKF:], st[_I_FB:], m, d)
    st[_FBPREV] = d
    if math.isfinite(d) and d > 0:
        _store(se, st, m, st[_XLAST : _XLAST + m], d, st[_TLAST])


@njit(cache=True)
def _info_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                 phi: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    ese = se[_I_EKF:]
    est = st[_I_FB:]
    x = np.empty(m)
    good = math.isfinite(d) and d > 0
    for j in range(m):
        x[j] = st[_XLAST + j] + phi[j]
        if not math.isfinite(x[j]):
            good = False
    steps = max(steps, 1)
    dt = steps * se[_I_PERIOD]
    t = st[_TLAST] + dt
    fb_phi = np.empty(m)
    for j in range(m):
        fb_phi[j] = st[_FBDISP + j] + phi[j]
    e_fit = math.inf
    e_win = math.inf
    solved = st[_SOLVED] != 0.0
    moving = st[_MODEL] == 2.0 and _window_published(st)
    any_cv = False
    for i in range(_NCV):
        if st[_CV + i * _CVW + _CVHAS] != 0.0:
            any_cv = True
    if good and solved:
        acc = 0.0
        for j in range(m):
            qj = est[_EQ + j] + fb_phi[j]
            acc += qj * qj
        e_fb = abs(d - math.sqrt(acc) - est[_EB])
        e_win = _cv_prequential(se, st, m, x, d, t, dt) if any_cv else math.inf
        if moving:
            e_fit = e_win
        else:
            acc = 0.0
            for j in range(m):
                dj = x[j] - (st[_PP + j] + st[_OFF + j])
                acc += dj * dj
            e_fit = abs(d - math.sqrt(acc) - st[_BB] - st[_BOFF])
        if math.isfinite(e_fb) and math.isfinite(e_fit):
            a = 1.0 - math.exp(-dt / se[_I_CTIME])
            if st[_CMPREADY] == 0.0:
                a = 1.0
                st[_CMPREADY] = 1.0
            clip = se[_I_CLIP]
            st[_ERRFB] += a * (min(e_fb, clip) - st[_ERRFB])
            st[_ERRFIT] += a * (min(e_fit, clip) - st[_ERRFIT])
    st[_FBSINCE] += dt
    use_fit = st[_USEFIT] != 0.0
    if not use_fit or st[_FBSINCE] >= st[_FBINT] or not good or st[_MODEL] == 2.0:
        st[_FBSINCE] = 0.0
        accepted, innov = _ekf_update(ese, est, m, d, st[_FBPREV], fb_phi, int(st[_FBSTEPS]) + steps)
        fed = True
    else:
        e_pub = e_win if _window_published(st) else e_fit
        outlier = use_fit and e_pub > OUTLIER_THRESHOLD * st[_S] and st[_REFUSED] < MAX_REFUSED
        accepted = not outlier
        innov = e_pub
        fed = False
    st[_REFUSED] = 0.0 if accepted else st[_REFUSED] + 1.0
    if good:
        _store(se, st, m, x, d, t)
        if solved:
            _recursive(st, m, x, d)
    if accepted:
        for j in range(m):
            st[_XLAST + j] = x[j]
        st[_TLAST] = t
        if fed:
            for j in range(m):
                st[_FBDISP + j] = 0.0
            st[_FBSTEPS] = 0.0
            st[_FBPREV] = d
        else:
            for j in range(m):
                st[_FBDISP + j] = fb_phi[j]
            st[_FBSTEPS] += steps
    if good:
        n = int(st[_N])
        if n >= m + 3:
            if st[_SOLVED] == 0.0 or n >= st[_NSOLVED] * (1.0 + se[_I_REFIT]):
                if _solve(se, st, m, st[_SOLVED] == 0.0 or n >= se[_I_RESTART] * st[_NRESTART]):
                    _cv_reset(st)  # the landmark was just declared moving: the windows start afresh
        if st[_SOLVED] != 0.0:
            if st[_MODEL] == 2.0:
                _cv_schedule(se, st, m)
            else:
                _cv_static_schedule(se, st, m)
    _decide(st, d)
    return accepted, innov


@njit(cache=True)
def _decide(st: NDArray[np.float64], d: float) -> None:
    """InformationEstimator._decide: which estimate is published (the fit's, a window's, the fallback's)."""
    limit = d if (math.isfinite(d) and d > 0) else math.inf
    if st[_SOLVED] == 0.0:
        st[_USEFIT] = 0.0
    else:
        base = _CV + int(st[_CVBEST]) * _CVW
        ready = st[base + _CVHAS] != 0.0 and st[base + _CVRDY] != 0.0
        e = st[base + _CVERR]
        wst = st[base + _CVWORST]
        if st[_MODEL] == 2.0:
            st[_CVPUB] = 1.0
            ok = ready and wst < limit and e <= st[_ERRFB]
            st[_USEFIT] = 1.0 if ok else 0.0
        else:
            ef = st[_ERRFIT]
            wf = st[_WORST]
            pub = ready and e * e + wst * wst < ef * ef + wf * wf
            st[_CVPUB] = 1.0 if pub else 0.0
            if pub:
                st[_USEFIT] = 1.0 if (wst < limit and e <= st[_ERRFB]) else 0.0
            else:
                st[_USEFIT] = 1.0 if (wf < limit and ef <= st[_ERRFB]) else 0.0


def info_layout(estimator: InformationEstimator, m: int, capacity: int) -> tuple[NDArray[np.float64], int]:
    """(settings, state size) of the recommended core, from the estimator's public attributes and its
    fallback's; ``capacity`` bounds the stored readings (with ``max_readings``)."""
    fb = estimator.fallback
    if type(fb) is not KalmanEstimator:
        raise ParameterError(
            f"the compiled recommended core needs a KalmanEstimator fallback, got {type(fb).__name__}"
        )
    rows = int(min(int(capacity), max(256, estimator.max_readings)))
    s = np.zeros(_I_SETTINGS)
    s[_I_PERIOD] = estimator.params.period
    s[_I_RSTD] = estimator.range_std
    s[_I_REFIT] = estimator.refit_growth
    s[_I_RESTART] = estimator.restart_growth
    s[_I_CTIME] = estimator.compare_time
    s[_I_CLIP] = estimator.compare_clip
    s[_I_EBIAS] = float(estimator.estimate_bias)
    s[_I_TDRIFT] = float(estimator.test_drift)
    s[_I_MAXR] = estimator.max_readings
    s[_I_FLOOR] = estimator.scale_floor
    s[_I_CRIT] = 0.0 if estimator.criterion == "aic" else 1.0
    s[_I_BSTD] = estimator.bias_std
    s[_I_ROWS] = rows
    s[_I_EKF:] = ekf_settings(fb)
    return s, _I_DATA + rows * (m + 2)


@njit(cache=True)
def _info_estimate(st: NDArray[np.float64], m: int, out: NDArray[np.float64]) -> None:
    """InformationEstimator.estimate: x_last minus the published landmark, or the fallback's."""
    if st[_USEFIT] != 0.0 and _window_published(st):
        base = _CV + int(st[_CVBEST]) * _CVW
        dt = st[_TLAST] - st[base + _CVT]
        for j in range(m):
            out[j] = st[_XLAST + j] - (st[base + _CVP + j] + st[base + _CVV + j] * dt)
    elif st[_USEFIT] != 0.0:
        for j in range(m):
            out[j] = st[_XLAST + j] - (st[_PP + j] + st[_OFF + j])
    else:
        for j in range(m):
            out[j] = st[_I_FB + _EQ + j] + st[_FBDISP + j]


@njit(cache=True)
def _info_bias(st: NDArray[np.float64]) -> float:
    """InformationEstimator.bias."""
    if st[_USEFIT] != 0.0 and _window_published(st):
        return st[_CV + int(st[_CVBEST]) * _CVW + _CVB]
    if st[_USEFIT] != 0.0:
        return st[_BB] + st[_BOFF]
    return st[_I_FB + _EB]
