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
from . import slots
from .ekf import _ekf_initialize, _ekf_reset, _ekf_update, ekf_settings
from .growing_fit import _recursive, _solve, _store
from .velocity_windows import _cv_prequential, _cv_reset, _cv_schedule, _cv_static_schedule


@njit(cache=True)
def _window_published(st: NDArray[np.float64]) -> bool:
    """InformationEstimator._window_published: solved, a window published, and the chosen window fitted."""
    return (st[slots.SOLVED] != 0.0 and st[slots.CVPUB] != 0.0
            and st[slots.CV + int(st[slots.CVBEST]) * slots.CVW + slots.CVHAS] != 0.0)


@njit(cache=True)
def _info_reset(se: NDArray[np.float64], st: NDArray[np.float64], m: int, q0: NDArray[np.float64]) -> None:
    _ekf_reset(se[slots.I_EKF:], st[slots.I_FB:], m, q0)
    for i in range(slots.I_FB):
        st[i] = 0.0
    for j in range(m):
        st[slots.PP + j] = -q0[j]
    st[slots.K] = m + 1
    st[slots.S] = se[slots.I_RSTD]
    st[slots.WORST] = math.inf
    st[slots.FBPREV] = math.nan
    st[slots.PYCAP] = 256.0
    st[slots.TAU] = 1.0
    _cv_reset(st)


@njit(cache=True)
def _info_initialize(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float) -> None:
    _ekf_initialize(se[slots.I_EKF:], st[slots.I_FB:], m, d)
    st[slots.FBPREV] = d
    if math.isfinite(d) and d > 0:
        _store(se, st, m, st[slots.XLAST : slots.XLAST + m], d, st[slots.TLAST])


@njit(cache=True)
def _info_update(se: NDArray[np.float64], st: NDArray[np.float64], m: int, d: float, pd: float,
                 phi: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    ese = se[slots.I_EKF:]
    est = st[slots.I_FB:]
    x = np.empty(m)
    good = math.isfinite(d) and d > 0
    for j in range(m):
        x[j] = st[slots.XLAST + j] + phi[j]
        if not math.isfinite(x[j]):
            good = False
    steps = max(steps, 1)
    dt = steps * se[slots.I_PERIOD]
    t = st[slots.TLAST] + dt
    fb_phi = np.empty(m)
    for j in range(m):
        fb_phi[j] = st[slots.FBDISP + j] + phi[j]
    e_fit = math.inf
    e_win = math.inf
    solved = st[slots.SOLVED] != 0.0
    moving = st[slots.MODEL] == 2.0 and _window_published(st)
    any_cv = False
    for i in range(slots.NCV):
        if st[slots.CV + i * slots.CVW + slots.CVHAS] != 0.0:
            any_cv = True
    if good and solved:
        acc = 0.0
        for j in range(m):
            qj = est[slots.EQ + j] + fb_phi[j]
            acc += qj * qj
        e_fb = abs(d - math.sqrt(acc) - est[slots.EB])
        e_win = _cv_prequential(se, st, m, x, d, t, dt) if any_cv else math.inf
        if moving:
            e_fit = e_win
        else:
            acc = 0.0
            for j in range(m):
                dj = x[j] - (st[slots.PP + j] + st[slots.OFF + j])
                acc += dj * dj
            e_fit = abs(d - math.sqrt(acc) - st[slots.BB] - st[slots.BOFF])
        if math.isfinite(e_fb) and math.isfinite(e_fit):
            a = 1.0 - math.exp(-dt / se[slots.I_CTIME])
            if st[slots.CMPREADY] == 0.0:
                a = 1.0
                st[slots.CMPREADY] = 1.0
            clip = se[slots.I_CLIP]
            st[slots.ERRFB] += a * (min(e_fb, clip) - st[slots.ERRFB])
            st[slots.ERRFIT] += a * (min(e_fit, clip) - st[slots.ERRFIT])
    st[slots.FBSINCE] += dt
    use_fit = st[slots.USEFIT] != 0.0
    if not use_fit or st[slots.FBSINCE] >= st[slots.FBINT] or not good or st[slots.MODEL] == 2.0:
        st[slots.FBSINCE] = 0.0
        accepted, innov = _ekf_update(ese, est, m, d, st[slots.FBPREV], fb_phi, int(st[slots.FBSTEPS]) + steps)
        fed = True
    else:
        e_pub = e_win if _window_published(st) else e_fit
        outlier = use_fit and e_pub > OUTLIER_THRESHOLD * st[slots.S] and st[slots.REFUSED] < MAX_REFUSED
        accepted = not outlier
        innov = e_pub
        fed = False
    st[slots.REFUSED] = 0.0 if accepted else st[slots.REFUSED] + 1.0
    if good:
        _store(se, st, m, x, d, t)
        if solved:
            _recursive(st, m, x, d)
    if accepted:
        for j in range(m):
            st[slots.XLAST + j] = x[j]
        st[slots.TLAST] = t
        if fed:
            for j in range(m):
                st[slots.FBDISP + j] = 0.0
            st[slots.FBSTEPS] = 0.0
            st[slots.FBPREV] = d
        else:
            for j in range(m):
                st[slots.FBDISP + j] = fb_phi[j]
            st[slots.FBSTEPS] += steps
    if good:
        n = int(st[slots.N])
        if n >= m + 3:
            if st[slots.SOLVED] == 0.0 or n >= st[slots.NSOLVED] * (1.0 + se[slots.I_REFIT]):
                if _solve(se, st, m, st[slots.SOLVED] == 0.0 or n >= se[slots.I_RESTART] * st[slots.NRESTART]):
                    _cv_reset(st)  # the landmark was just declared moving: the windows start afresh
        if st[slots.SOLVED] != 0.0:
            if st[slots.MODEL] == 2.0:
                _cv_schedule(se, st, m)
            else:
                _cv_static_schedule(se, st, m)
    _decide(st, d)
    return accepted, innov


@njit(cache=True)
def _decide(st: NDArray[np.float64], d: float) -> None:
    """InformationEstimator._decide: which estimate is published (the fit's, a window's, the fallback's)."""
    limit = d if (math.isfinite(d) and d > 0) else math.inf
    if st[slots.SOLVED] == 0.0:
        st[slots.USEFIT] = 0.0
    else:
        base = slots.CV + int(st[slots.CVBEST]) * slots.CVW
        ready = st[base + slots.CVHAS] != 0.0 and st[base + slots.CVRDY] != 0.0
        e = st[base + slots.CVERR]
        wst = st[base + slots.CVWORST]
        if st[slots.MODEL] == 2.0:
            st[slots.CVPUB] = 1.0
            ok = ready and wst < limit and e <= st[slots.ERRFB]
            st[slots.USEFIT] = 1.0 if ok else 0.0
        else:
            ef = st[slots.ERRFIT]
            wf = st[slots.WORST]
            pub = ready and e * e + wst * wst < ef * ef + wf * wf
            st[slots.CVPUB] = 1.0 if pub else 0.0
            if pub:
                st[slots.USEFIT] = 1.0 if (wst < limit and e <= st[slots.ERRFB]) else 0.0
            else:
                st[slots.USEFIT] = 1.0 if (wf < limit and ef <= st[slots.ERRFB]) else 0.0


def info_layout(estimator: InformationEstimator, m: int, capacity: int) -> tuple[NDArray[np.float64], int]:
    """(settings, state size) of the recommended core, from the estimator's public attributes and its
    fallback's; ``capacity`` bounds the stored readings (with ``max_readings``)."""
    fb = estimator.fallback
    if type(fb) is not KalmanEstimator:
        raise ParameterError(
            f"the compiled recommended core needs a KalmanEstimator fallback, got {type(fb).__name__}"
        )
    rows = int(min(int(capacity), max(256, estimator.max_readings)))
    s = np.zeros(slots.I_SETTINGS)
    s[slots.I_PERIOD] = estimator.params.period
    s[slots.I_RSTD] = estimator.range_std
    s[slots.I_REFIT] = estimator.refit_growth
    s[slots.I_RESTART] = estimator.restart_growth
    s[slots.I_CTIME] = estimator.compare_time
    s[slots.I_CLIP] = estimator.compare_clip
    s[slots.I_EBIAS] = float(estimator.estimate_bias)
    s[slots.I_TDRIFT] = float(estimator.test_drift)
    s[slots.I_MAXR] = estimator.max_readings
    s[slots.I_FLOOR] = estimator.scale_floor
    s[slots.I_CRIT] = 0.0 if estimator.criterion == "aic" else 1.0
    s[slots.I_BSTD] = estimator.bias_std
    s[slots.I_ROWS] = rows
    s[slots.I_EKF:] = ekf_settings(fb)
    return s, slots.I_DATA + rows * (m + 2)
