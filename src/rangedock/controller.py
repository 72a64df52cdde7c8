"""The bounded controller (7) and the projection (3)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["saturate", "excitation_scale", "control", "INSIDE"]

#: Factor of the projection (3) onto the U-ball: U / ||u|| is multiplied by it so that the
#: projected command lands a few ulp inside the ball, ||u_bar|| <= U exactly in floating point
#: (the batch kernels use the same factor, so they equal :func:`saturate` bit for bit).
INSIDE = 1.0 - 1e-15


def saturate(command: ArrayLike, max_speed: float) -> tuple[NDArray[np.float64], float]:
    """Projection (3) onto the closed Euclidean ball of radius U.

    pi_U(u) = U / max(U, ||u||) u = s u.

    Parameters
    ----------
    command : array_like, shape (m,)
        u [m/s].
    max_speed : float
        U [m/s].

    Returns
    -------
    u_bar : ndarray, shape (m,)
        pi_U(u), with ||u_bar|| <= U.
    s : float
        The factor s_k in (0, 1] of (3) and (13).
    """
    u = np.asarray(command, dtype=float)
    sq = float(u @ u)
    if sq <= max_speed * max_speed:
        return 1.0 * u, 1.0  # a new array: never alias the caller's
    if not math.isfinite(sq):  # the square overflowed: scale first (or u itself is not finite)
        top = float(np.max(np.abs(u)))
        if not math.isfinite(top):
            return np.full_like(u, math.nan), math.nan
        norm = top * math.sqrt(float((u / top) @ (u / top)))
    else:
        norm = math.sqrt(sq)
    # A hair inside the ball (1e-15 relative, a few ulp) so that no rounding in computing the
    # norm of the result, here or in a user's check, ever reports a speed above U.
    s = max_speed / norm * INSIDE
    return s * u, s


def excitation_scale(distance: float, limit: float | None = None) -> float:
    """f(d) of (7): f(d) = d (the paper), or the journal's bounded f(d) = min(d, lambda).

    Both satisfy Assumption III.1: f(0) = 0 and 0 < f(d) <= d for d > 0.
    """
    return distance if limit is None else min(distance, limit)


def control(
    estimate: NDArray[np.float64],
    distance: float,
    sigma: NDArray[np.float64],
    control_gain: float,
    excitation_gain: float,
    *,
    excitation_limit: float | None = None,
    docking_offset: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The unsaturated command u_k of controller (7).

    Docking at the landmark (paper):      u = -beta q_hat + C f(d) sigma
    Relative docking at q_star (journal): u = -beta (q_hat - q_star) + C sigma

    Parameters
    ----------
    estimate : ndarray, shape (m,)
        q_hat_k [m].
    distance : float
        d_k [m].
    sigma : ndarray, shape (m,)
        sigma_k of (8).
    control_gain, excitation_gain : float
        beta and C [1/s].
    excitation_limit : float or None
        lambda of f(d) = min(d, lambda); None for f(d) = d.
    docking_offset : ndarray, shape (m,) or None
        q_star; the excitation is then not scaled by f(d).

    Returns
    -------
    u : ndarray, shape (m,)
        [m/s]; pass it through :func:`saturate` before flying it.
    """
    if docking_offset is None:
        return -control_gain * estimate + (excitation_gain * excitation_scale(distance, excitation_limit)) * sigma
    return -control_gain * (estimate - docking_offset) + excitation_gain * sigma
