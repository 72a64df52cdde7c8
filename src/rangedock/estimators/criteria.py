"""The information criteria of :class:`~rangedock.estimators.info.InformationEstimator`'s model
selection: the readings' worth in independent ones (n_eff), and BIC / AIC on the truncated Huber
loss."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .constants import HUBER, OUTLIER_THRESHOLD
from .lsq import Fit, truncated_huber

__all__ = ["effective_count", "bic"]


def effective_count(residuals: NDArray[np.float64], weights: NDArray[np.float64] | None = None, *,
                    resolution: float = 0.0) -> float:
    """n / tau: the readings' worth in independent ones (tau the integrated autocorrelation time).

    tau = 1 + 2 sum_k rho_k over the lags k >= 1 of the (inlier) residuals in time order,
    summed up to Sokal's automatic window (the first lag M with M >= 5 tau_M), the standard
    estimate for a correlated series; at least 1, at most n.

    Residuals whose RMS about their mean is below ``resolution`` [m] are n: they are the
    arithmetic's rounding (a fit of noise-free ranges), whose autocorrelation is no property of
    the sensor, and would make the estimator's decisions depend on the order of floating-point
    sums (:class:`InformationEstimator` passes 1e-4 scale_floor, a micrometre).
    """
    e = np.asarray(residuals, dtype=float)
    if weights is not None:
        e = e[np.asarray(weights) > 0]
    n = e.shape[0]
    if n < 3:
        return float(max(n, 1))
    e = e - e.mean()
    if resolution > 0 and math.sqrt(float(e @ e) / n) < resolution:
        return float(n)
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(e, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n]
    if acf[0] <= 0.0:
        return float(n)
    rho = acf / acf[0]
    tau = 1.0 + 2.0 * np.cumsum(rho[1:])
    lags = np.arange(1, n)
    ok = lags >= 5.0 * tau
    t = float(tau[int(np.argmax(ok))]) if ok.any() else float(tau[-1])
    return float(min(max(n / max(t, 1.0), 1.0), n))



def bic(fit: Fit, scale: float, parameters: int, n_eff: float, penalty: str = "bic") -> float:
    """2 x truncated-Huber loss on ``scale`` (scaled to n_eff readings) + k log n_eff (or 2 k: "aic")."""
    n = max(int(fit.residuals.shape[0]), 1)
    loss = truncated_huber(fit.residuals / scale, HUBER, OUTLIER_THRESHOLD)
    per = 2.0 if penalty == "aic" else math.log(max(n_eff, 1.0))
    return 2.0 * loss * (n_eff / n) + parameters * per

