"""One entry point per :class:`~rangedock.estimators.base.Estimator` method over the three cores, and
:func:`layout`, the Python side that writes a core's settings from a built estimator."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...errors import ParameterError
from ..base import Estimator
from ..ekf import KalmanEstimator
from ..info import InformationEstimator
from ..paper import PaperEstimator
from . import slots
from .ekf import _ekf_initialize, _ekf_reset, _ekf_update, ekf_settings
from .info import _info_initialize, _info_reset, _info_update, _window_published, info_layout
from .paper import _paper_update, paper_layout

#: The estimator codes of :func:`layout` (the dispatch of the ``est_*`` functions).
CODES = {"paper": 0, "ekf": 1, "recommended": 2}


@njit(cache=True)
def est_reset(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
              initial_estimate: NDArray[np.float64]) -> None:
    """Estimator.reset(initial_estimate)."""
    if code == 0:  # (the short bodies written here: a call of them, even one not taken, costs more)
        for j in range(m):
            state[j] = initial_estimate[j]
    elif code == 1:
        _ekf_reset(settings, state, m, initial_estimate)
    else:
        _info_reset(settings, state, m, initial_estimate)


@njit(cache=True)
def est_initialize(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
                   distance: float) -> None:
    """Estimator.initialize(distance): the first accepted range."""
    if code == 1:
        _ekf_initialize(settings, state, m, distance)
    elif code == 2:
        _info_initialize(settings, state, m, distance)


@njit(cache=True)
def est_update(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int, distance: float,
               previous_distance: float, displacement: NDArray[np.float64], steps: int) -> tuple[bool, float]:
    """Estimator.update: (accepted, innovation)."""
    if code == 0:
        return _paper_update(settings, state, m, distance, previous_distance, displacement)
    if code == 1:
        return _ekf_update(settings, state, m, distance, previous_distance, displacement, steps)
    return _info_update(settings, state, m, distance, previous_distance, displacement, steps)


@njit(cache=True)
def est_estimate(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
                 out: NDArray[np.float64]) -> None:
    """out[:m] = Estimator.estimate (q_hat at the last accepted range)."""
    if code == 0:
        for j in range(m):
            out[j] = state[j]
    elif code == 1:
        for j in range(m):
            out[j] = state[slots.EQ + j]
    elif state[slots.USEFIT] != 0.0 and _window_published(state):  # recommended: the chosen window's
        base = slots.CV + int(state[slots.CVBEST]) * slots.CVW
        dt = state[slots.TLAST] - state[base + slots.CVT]
        for j in range(m):
            out[j] = state[slots.XLAST + j] - (state[base + slots.CVP + j] + state[base + slots.CVV + j] * dt)
    elif state[slots.USEFIT] != 0.0:  # the static fit's
        for j in range(m):
            out[j] = state[slots.XLAST + j] - (state[slots.PP + j] + state[slots.OFF + j])
    else:  # the fallback's, moved by the displacement since it was last fed
        for j in range(m):
            out[j] = state[slots.I_FB + slots.EQ + j] + state[slots.FBDISP + j]


@njit(cache=True)
def est_bias(code: int, settings: NDArray[np.float64], state: NDArray[np.float64]) -> float:
    """Estimator.bias."""
    if code == 0:
        return 0.0
    if code == 1:
        return state[slots.EB]
    if state[slots.USEFIT] != 0.0 and _window_published(state):
        return state[slots.CV + int(state[slots.CVBEST]) * slots.CVW + slots.CVB]
    if state[slots.USEFIT] != 0.0:
        return state[slots.BB] + state[slots.BOFF]
    return state[slots.I_FB + slots.EB]


#: The call kinds of :func:`est_replay`'s ``kind`` array.
RESET, INITIALIZE, UPDATE = 0, 1, 2


@njit(cache=True)
def est_replay(code: int, settings: NDArray[np.float64], state: NDArray[np.float64], m: int,
               kind: NDArray[np.int64], distance: NDArray[np.float64], previous_distance: NDArray[np.float64],
               vector: NDArray[np.float64], steps: NDArray[np.int64], out: NDArray[np.float64]) -> None:
    """Replay a recorded sequence of estimator calls in one compiled loop, no Python between two.

    Call ``i`` is ``kind[i]``: :data:`RESET` (``est_reset`` to ``vector[i]``), :data:`INITIALIZE`
    (``est_initialize`` with ``distance[i]``) or :data:`UPDATE` (``est_update`` with
    ``distance[i]``, ``previous_distance[i]``, the displacement ``vector[i]`` and ``steps[i]``);
    ``out[i, :m]`` is the estimate after it. Cached with the cores (its cache is dropped with
    theirs when a source of the package changes), so a replay in a new process loads it instead
    of compiling it.

    Raises ValueError, before any call, for arrays shorter than ``kind`` or narrower than ``m``
    (compiled code does not check its indices) and for a kind that is none of the three.
    """
    n = kind.shape[0]
    if (distance.shape[0] < n or previous_distance.shape[0] < n or vector.shape[0] < n or steps.shape[0] < n
            or out.shape[0] < n or vector.shape[1] < m or out.shape[1] < m):
        raise ValueError("est_replay: distance, previous_distance, vector, steps and out need a row per call, "
                         "vector and out m columns")
    for i in range(n):
        if kind[i] != RESET and kind[i] != INITIALIZE and kind[i] != UPDATE:
            raise ValueError("est_replay: a call kind is none of RESET, INITIALIZE, UPDATE")
    for i in range(n):
        k = kind[i]
        if k == RESET:
            est_reset(code, settings, state, m, vector[i])
        elif k == INITIALIZE:
            est_initialize(code, settings, state, m, distance[i])
        else:
            est_update(code, settings, state, m, distance[i], previous_distance[i], vector[i], steps[i])
        est_estimate(code, settings, state, m, out[i])


def layout(estimator: Estimator, m: int, capacity: int) -> tuple[int, NDArray[np.float64], int]:
    """(code, settings, state_size) of a built estimator for the compiled core.

    Parameters
    ----------
    estimator : Estimator
        From ``rangedock.estimators.by_name`` ("paper", "ekf" or "recommended"): a
        :class:`PaperEstimator`, a :class:`KalmanEstimator`, or an :class:`InformationEstimator`
        whose fallback is a KalmanEstimator.
    m : int
        2 or 3, the estimator's dimension.
    capacity : int
        The most ranges one world can get (a kernel of ``steps`` periods passes ``steps + 1``);
        sizes ``recommended``'s stored readings.

    Raises
    ------
    ParameterError
        For an estimator or a configuration the compiled cores do not have (the message names
        it), a wrong m or capacity.
    """
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or int(m) not in (2, 3):
        raise ParameterError(f"m must be 2 or 3, got {m!r}")
    m = int(m)
    if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) or capacity < 1:
        raise ParameterError(f"capacity must be an integer >= 1 (the most ranges of one world), got {capacity!r}")
    dim = getattr(estimator, "params", None)
    if dim is not None and dim.dimension != m:
        raise ParameterError(f"the estimator is {dim.dimension}-dimensional, m = {m} was given")
    if type(estimator) is PaperEstimator:
        s, size = paper_layout(estimator, m)
        return CODES["paper"], s, size
    if type(estimator) is KalmanEstimator:
        return CODES["ekf"], ekf_settings(estimator), slots.E_STATE
    if type(estimator) is InformationEstimator:
        s, size = info_layout(estimator, m, int(capacity))
        return CODES["recommended"], s, size
    name = getattr(estimator, "name", type(estimator).__name__)
    raise ParameterError(
        f"estimator {name!r} ({type(estimator).__name__}) has no compiled core; compiled: {', '.join(CODES)}"
    )

