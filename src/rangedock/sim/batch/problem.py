"""What one call of the batch engine computes: the inputs checked and laid out for the kernels.

:func:`make_problem` turns a scenario, the worlds' starts and the per-world overrides into a
:class:`Problem` (flat arrays and numbers, nothing the kernels have to interpret);
:func:`unsupported_reason` says, without running anything, why a scenario cannot run in the
batch engine (or None); :func:`allocate_outputs` allocates what the numpy kernel fills.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ... import _validate as check
from ...errors import ParameterError, ScenarioError
from ...estimators import make_estimator
from ...navigator import DEFAULT_MAX_DISTANCE, timeout_periods
from ..landmark import OrbitingLandmark, StaticLandmark
from ..scenario import Scenario
from ..sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain
from .rng import seed_key

__all__ = ["OVERRIDABLE", "BatchUnsupported", "Problem", "make_problem", "unsupported_reason", "allocate_outputs"]

#: Per-world parameters ``overrides`` accepts: name -> (rule, description).
OVERRIDABLE: dict[str, str] = {
    "estimator_gain": "Gamma = g I of (6) [1/m^2], > 0 (replaces a matrix gain by g I)",
    "control_gain": "beta of (7) [1/s], > 0",
    "excitation_gain": "C of (7) [1/s], >= 0",
    "max_speed": "U of (2)-(3) [m/s], > 0",
    "range_std": "std of additive Gaussian range noise [m], >= 0",
    "odometry_std": "std of additive Gaussian odometry noise per axis [m], >= 0",
    "landmark_velocity": "shape (B, m) or (m,): each world's landmark drift v [m/s], replacing the "
    "landmark's own velocity: p*_k = p*_0 + a cos(w k + phase) + k T v",
}


class BatchUnsupported(ScenarioError):
    """A scenario the batch engine cannot fly; ``reason`` is the why without the advice, for
    callers that give their own advice (Monte Carlo: the loop engine; the CLI: ``--engine loop``)."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"{reason}. Use rangedock.simulate for this scenario (one world at a time).")
        self.reason = reason


def _unsupported(what: str) -> ScenarioError:
    return BatchUnsupported(
        f"simulate_batch does not support {what}; it runs static and orbiting landmarks in the navigator's "
        "own dimension, with the sensor models of rangedock.sim.sensors and the estimators that have a compiled core"
    )


def _gaussian_std(chain: SensorChain, cls: type, what: str) -> float:
    if chain.ideal:
        return 0.0
    if len(chain.models) != 1 or type(chain.models[0]) is not cls:
        kinds = [getattr(m, "kind", type(m).__name__) for m in chain.models]
        raise _unsupported(f"the {what} sensor chain {kinds} (only one 'gaussian' model or none)")
    return float(chain.models[0].std)  # type: ignore[union-attr]


def _landmark_arrays(scenario: Scenario) -> tuple[NDArray[np.float64], ...]:
    lm = scenario.landmark
    m = scenario.params.dimension
    if isinstance(lm, StaticLandmark):
        z = np.zeros(m)
        return np.array(lm.location, dtype=float), z, z.copy(), z.copy(), z.copy()
    if isinstance(lm, OrbitingLandmark):
        names = ("initial", "amplitude", "angular_rate", "phase", "velocity")
        return tuple(np.array(getattr(lm, n), dtype=float) for n in names)
    raise _unsupported(f"a landmark of type {type(lm).__name__}")


def _read_only(table: ArrayLike) -> NDArray[np.float64]:
    """A read-only C copy of ``table``. numba compiles a kernel apart for a read-only and a
    writable array, and the excitation's samples are read-only where the scenario was made but
    writable where it was unpickled (a process or Dask worker): each worker compiled the kernels
    again (the per-world kernel: some 45 s cold) instead of loading the parent's from the cache.
    Read-only everywhere, one compiled kernel serves every executor."""
    out = np.array(table, dtype=float, order="C")
    out.flags.writeable = False
    return out


def _per_world(value: Any, n: int, name: str, *, positive: bool) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(f"overrides[{name!r}] must be a number or an array of shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"overrides[{name!r}] must be finite")
    if positive and not np.all(arr > 0):
        raise ParameterError(f"overrides[{name!r}] must be > 0, got min {arr.min():.6g}")
    if not positive and not np.all(arr >= 0):
        raise ParameterError(f"overrides[{name!r}] must be >= 0, got min {arr.min():.6g}")
    return np.ascontiguousarray(arr)




@dataclass(frozen=True)
class Problem:
    q0: NDArray[np.float64]
    qhat0: NDArray[np.float64]
    landmark: tuple[NDArray[np.float64], ...]
    samples: NDArray[np.float64]
    period: float
    steps: int
    d_eps: float
    radius: float
    max_rej: float
    gain: NDArray[np.float64]
    beta: NDArray[np.float64]
    exc: NDArray[np.float64]
    umax: NDArray[np.float64]
    range_std: NDArray[np.float64]
    odo_std: NDArray[np.float64]
    gain_matrix: NDArray[np.float64] | None
    drift: NDArray[np.float64] | None
    project: bool
    exc_limit: float | None
    offset: NDArray[np.float64] | None
    noisy: bool
    key: int
    world_offset: int
    stop_when_docked: bool
    dock_on_status: bool  # the criterion is the navigator's DOCKED (d_eps > 0)
    decimate: int
    record: bool
    window_start: int


def make_problem(
    scenario: Scenario,
    initial_relative_positions: ArrayLike | None = None,
    steps: int | None = None,
    *,
    record: str = "summary",
    decimate: int = 1,
    stop_when_docked: bool = True,
    seed: int | None = None,
    world_offset: int = 0,
    overrides: Mapping[str, ArrayLike] | None = None,
    window: float | None = None,
    gaussian_only: bool = True,
) -> Problem:
    """Check the arguments of :func:`simulate_batch` (same meaning) and lay them out.

    ``gaussian_only=False`` (the per-world kernel, :mod:`.worlds`) leaves the sensor chains to
    the caller: the Gaussian stds are then zero here.

    Raises
    ------
    ScenarioError
        For a scenario the batch engine does not support (see :func:`unsupported_reason`).
    ParameterError
        For an argument out of its range.
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"simulate_batch needs a rangedock.Scenario, got {type(scenario).__name__}")
    if scenario.planar:
        raise _unsupported("the planar reduction of Section VI (planar = true)")
    p = scenario.params
    m = p.dimension
    lm = _landmark_arrays(scenario)
    if gaussian_only:
        range_std = _gaussian_std(scenario.range_sensor, GaussianRangeNoise, "range")
        odo_std = _gaussian_std(scenario.odometry_sensor, GaussianOdometryNoise, "odometry")
    else:
        range_std = odo_std = 0.0
    if initial_relative_positions is None:
        q0 = (scenario.uav_start - scenario.landmark.position(0, 0.0)).reshape(1, m)
    else:
        q0 = np.array(initial_relative_positions, dtype=float)
        if q0.ndim == 1 and q0.shape == (m,):
            q0 = q0.reshape(1, m)
        if q0.ndim != 2 or q0.shape[1] != m:
            raise ParameterError(f"initial_relative_positions must have shape (B, {m}), got {q0.shape}")
        if not np.all(np.isfinite(q0)):
            raise ParameterError("initial_relative_positions must be finite")
        far = np.flatnonzero(np.sqrt(np.einsum("ij,ij->i", q0, q0)) > DEFAULT_MAX_DISTANCE)
        if far.size:
            raise ParameterError(
                f"initial_relative_positions row {int(far[0])} starts {float(np.linalg.norm(q0[far[0]])):.6g} m from "
                f"the landmark, beyond the navigator's max_distance = {DEFAULT_MAX_DISTANCE:g} m (it would reject "
                "every range)"
            )
    q0 = np.ascontiguousarray(q0)
    n = q0.shape[0]
    if steps is None:
        steps = scenario.n_steps
    steps = check.count(steps, "steps")
    if record not in ("summary", "trajectory"):
        raise ParameterError(f"record must be 'summary' or 'trajectory', got {record!r}")
    decimate = check.count(decimate, "decimate")
    world_offset = check.count(world_offset, "world_offset", minimum=0)
    seed = check.seed(scenario.seed if seed is None else seed)
    ov = dict(overrides or {})
    unknown = sorted(set(ov) - set(OVERRIDABLE))
    if unknown:
        raise ParameterError(f"unknown override(s) {unknown}; simulate_batch accepts {sorted(OVERRIDABLE)}")
    gain_matrix: NDArray[np.float64] | None = None
    if "estimator_gain" in ov:
        gain = _per_world(ov["estimator_gain"], n, "estimator_gain", positive=True)
    elif np.ndim(p.estimator_gain) == 0:
        gain = np.full(n, float(p.estimator_gain))
    else:
        gain = np.ones(n)
        gain_matrix = np.ascontiguousarray(np.asarray(p.estimator_gain, dtype=float))

    def pick(name: str, default: float, positive: bool) -> NDArray[np.float64]:
        if name in ov:
            return _per_world(ov[name], n, name, positive=positive)
        return np.full(n, float(default))

    beta = pick("control_gain", p.control_gain, True)
    exc = pick("excitation_gain", p.excitation_gain, False)
    umax = pick("max_speed", p.max_speed, True)
    rstd = pick("range_std", range_std, False)
    ostd = pick("odometry_std", odo_std, False)
    drift: NDArray[np.float64] | None = None
    if "landmark_velocity" in ov:
        drift = np.array(ov["landmark_velocity"], dtype=float)
        if drift.shape == (m,):
            drift = np.tile(drift, (n, 1))
        if drift.shape != (n, m) or not np.all(np.isfinite(drift)):
            raise ParameterError(
                f"overrides['landmark_velocity'] must be finite with shape ({n}, {m}) or ({m},), got {drift.shape}"
            )
        drift = np.ascontiguousarray(drift)
        lm = (lm[0], lm[1], lm[2], lm[3], np.zeros(m))
    if window is None:
        window_start = int(steps) + 1  # no step is in the window
    else:
        if isinstance(window, bool) or not isinstance(window, (int, float)) or not window > 0:
            raise ParameterError(f"window must be a number > 0 [s], got {window!r}")
        t = np.arange(int(steps) + 1, dtype=np.float64) * float(p.period)  # as Trajectory.t
        window_start = int(np.argmax(t >= t[-1] - float(window)))  # as Trajectory.metrics' tail
    qhat0 = np.zeros(m) if scenario.initial_estimate is None else np.array(scenario.initial_estimate, dtype=float)
    d_eps = float(p.terminal_distance)
    return Problem(
        q0=q0,
        qhat0=qhat0,
        landmark=lm,
        samples=_read_only(p.excitation.samples),
        period=float(p.period),
        steps=int(steps),
        d_eps=d_eps,
        radius=float(scenario.metrics_radius),
        # Every period of a batch world has a reading, so the periods without an accepted range
        # are the rejections in a row: the range timeout is a second bound on the same count.
        max_rej=float(min(scenario.max_rejections, timeout_periods(scenario.range_timeout, p.period))),
        gain=gain,
        beta=beta,
        exc=exc,
        umax=umax,
        range_std=rstd,
        odo_std=ostd,
        gain_matrix=gain_matrix,
        drift=drift,
        project=bool(p.project_estimate),
        exc_limit=None if p.excitation_limit is None else float(p.excitation_limit),
        offset=None if p.docking_offset is None else np.array(p.docking_offset, dtype=float),
        noisy=bool(np.any(rstd > 0) or np.any(ostd > 0)),
        key=seed_key(int(seed)),
        world_offset=int(world_offset),
        stop_when_docked=bool(stop_when_docked),
        dock_on_status=bool(d_eps > 0),
        decimate=int(decimate),
        record=record == "trajectory",
        window_start=window_start,
    )



def unsupported_reason(scenario: Scenario, estimator: Any = None) -> str | None:
    """Why the batch engine cannot fly ``scenario`` with ``estimator`` (a name for
    ``rangedock.estimators.by_name``, an Estimator, or None for the paper's (6)), or None when
    it can: the planar reduction, a callable landmark, a sensor model or an estimator the
    compiled kernels do not have."""
    from . import worlds

    est = None
    try:
        est = make_estimator(estimator, scenario.params)
        if not worlds.needs_worlds(scenario, est):
            make_problem(scenario)
            return None
        make_problem(scenario, gaussian_only=False)
        m = scenario.params.dimension
        worlds.sensor_layout(scenario.range_sensor, False, m)
        worlds.sensor_layout(scenario.odometry_sensor, True, m)
        worlds.estimator_layout(est, m, 2)
    except ImportError:  # the compiled cores import numba at load
        return (f"numba is not installed (pip install 'rangedock[fast]'): estimator {getattr(est, 'name', 'paper')!r} "
                "with these sensors flies in the compiled per-world kernel only")
    except BatchUnsupported as exc:
        return exc.reason
    except (ScenarioError, ParameterError) as exc:
        return str(exc)
    return None


def allocate_outputs(prob: Problem) -> dict[str, Any]:
    """The raw output arrays of the numpy kernel for ``prob`` (those the compiled kernel returns)."""
    n, m = prob.q0.shape
    out: dict[str, Any] = {
        "q": np.empty((n, m)),
        "qhat": np.empty((n, m)),
        "status": np.empty(n, dtype=np.int64),
        "first": np.empty(n, dtype=np.int64),
        "last_above": np.empty(n, dtype=np.int64),
        "steps": np.empty(n, dtype=np.int64),
        "umax": np.empty(n),
        "d0": np.empty(n),
        "rej": np.empty(n, dtype=np.int64),
        "wse": np.empty(n),
        "wsd": np.empty(n),
        "wcn": np.empty(n),
    }
    if prob.record:
        n_rec = prob.steps // prob.decimate + 1
        out["rec_q"] = np.full((n, n_rec, m), np.nan)
        out["rec_qhat"] = np.full((n, n_rec, m), np.nan)
        out["rec_cmd"] = np.full((n, n_rec, m), np.nan)
        out["rec_d"] = np.full((n, n_rec), np.nan)
    else:
        out["rec_q"] = out["rec_qhat"] = out["rec_cmd"] = out["rec_d"] = None
    return out


