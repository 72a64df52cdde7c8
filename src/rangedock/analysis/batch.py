"""The batch engine: B independent worlds of Algorithm 1, compiled (numba) or vectorised (numpy).

``simulate_batch(scenario, initial_relative_positions, steps)`` flies B worlds of one
scenario at once. Each world may have its own start q_0, its own gains (``overrides``) and its
own sensor-noise stream. The mathematics are those of :func:`rangedock.simulate` and
:class:`rangedock.DockingNavigator`: with ideal sensors every world equals the one-world
simulator to 1e-9 over its whole trajectory, and with noise the two are statistically equal
(tests/analysis/test_batch.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from .._numeric import row_norms
from ..errors import ParameterError, ScenarioError
from ..sim.landmark import OrbitingLandmark, StaticLandmark
from ..sim.scenario import Scenario
from ..sim.sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain
from ..sim.trajectory import STATUS_CODES

__all__ = ["BatchResult", "simulate_batch", "concatenate", "OVERRIDABLE", "compile_kernels"]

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

_STATUS_NAMES = {code: status.name for status, code in STATUS_CODES.items()}
_MASK64 = (1 << 64) - 1

#: Worlds per SIMD block: the block's state (about 20 rows of ``BLOCK`` floats) stays in L1.
BLOCK = 128


@dataclass(frozen=True, eq=False)
class BatchResult:
    """B simulated worlds; every array has the batch axis first.

    Attributes
    ----------
    final_relative_position, final_estimate : (B, m) [m]
        q and q_hat at the last step run (the docking step when stopping early).
    docked : (B,) bool
        The docking criterion was met (see ``docking_time``).
    docking_time : (B,) [s]
        ``stop_when_docked=True``: the first time the criterion held (the world stopped there).
        The criterion is the navigator's DOCKED (measured range < d_eps) when d_eps > 0, and
        the true distance < ``docking_radius`` when d_eps = 0.
        ``stop_when_docked=False``: the first time after which the true distance stays below
        ``docking_radius`` to the end of the run, exactly as :meth:`Trajectory.metrics`
        (0 if it never was above, nan if it is above at the last step).
    final_distance : (B,) [m]
        True distance ||q|| at the last step run.
    final_error : (B,) [m]
        ||q_hat - q|| at the last step run.
    initial_distance : (B,) [m]
        ||q_0||.
    time_ratio : (B,)
        docking_time / ((d_0 - docking_radius) / U), as in :class:`~rangedock.sim.Metrics`
        (nan when not docked or d_0 <= docking_radius).
    steps_run : (B,) int
        Control periods simulated for each world.
    status : (B,) int
        Final navigator status (``rangedock.sim.trajectory.STATUS_CODES``: 0 WAITING,
        1 RUNNING, 2 DOCKED, 3 FAULT); names in :attr:`status_names`.
    max_command : (B,) [m/s]
        Largest ||u_bar_k|| commanded (<= U).
    rejections : (B,) int
        Readings the navigator rejected (negative noisy ranges).
    t : (n_rec,) [s] or None
        Times of the recorded rows (``record="trajectory"``): every ``decimate``-th step.
    relative_position, estimate, command : (B, n_rec, m) or None
        q_k [m], q_hat_k [m], u_bar_k [m/s] at the recorded steps; nan after a world stopped.
    distance : (B, n_rec) or None
        True distance ||q_k|| [m].
    rms_error_window, mean_distance_window : (B,) or None
        With ``window=W``: RMS ||q_hat - q|| and mean true distance over the steps with
        t >= t_end - W, t_end = steps * T, exactly the final window of
        :meth:`Trajectory.metrics` (nan for a world that stopped before the window) [m].
    docking_radius : float
        [m], the scenario's ``metrics_radius``.
    period : float
        T [s].
    meta : dict
        How the batch was run (scenario, seed, world_offset, steps, backend, ...).
    """

    final_relative_position: NDArray[np.float64]
    final_estimate: NDArray[np.float64]
    docked: NDArray[np.bool_]
    docking_time: NDArray[np.float64]
    final_distance: NDArray[np.float64]
    final_error: NDArray[np.float64]
    initial_distance: NDArray[np.float64]
    time_ratio: NDArray[np.float64]
    steps_run: NDArray[np.int64]
    status: NDArray[np.int64]
    max_command: NDArray[np.float64]
    rejections: NDArray[np.int64]
    t: NDArray[np.float64] | None = None
    relative_position: NDArray[np.float64] | None = None
    estimate: NDArray[np.float64] | None = None
    command: NDArray[np.float64] | None = None
    distance: NDArray[np.float64] | None = None
    rms_error_window: NDArray[np.float64] | None = None
    mean_distance_window: NDArray[np.float64] | None = None
    docking_radius: float = 0.5
    period: float = 0.1
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.docked.shape[0]
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and f.name != "t" and v.shape[0] != n:
                raise ValueError(f"BatchResult.{f.name} has {v.shape[0]} worlds, docked has {n}")

    @property
    def n_worlds(self) -> int:
        return int(self.docked.shape[0])

    @property
    def status_names(self) -> NDArray[np.str_]:
        """The final status of each world by name ("RUNNING", "DOCKED", ...)."""
        return np.array([_STATUS_NAMES[int(c)] for c in self.status])

    @property
    def success_rate(self) -> float:
        """Fraction of worlds docked."""
        return float(np.mean(self.docked)) if self.n_worlds else math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers (JSON-ready); trajectories included when recorded."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                if v.dtype.kind == "f":
                    obj = v.astype(object)
                    obj[np.isnan(v)] = None  # JSON has no nan
                    out[f.name] = obj.tolist()
                else:
                    out[f.name] = v.tolist()
            elif v is not None:
                out[f.name] = v
        return out


def concatenate(results: Sequence[BatchResult]) -> BatchResult:
    """Join chunks of worlds (in order) into one result, e.g. calls with increasing ``world_offset``."""
    if not results:
        raise ValueError("concatenate needs at least one BatchResult")
    first = results[0]
    kw: dict[str, Any] = {}
    for f in fields(BatchResult):
        v = getattr(first, f.name)
        if f.name == "t" or not isinstance(v, np.ndarray):
            kw[f.name] = v
            continue
        parts = [getattr(r, f.name) for r in results]
        if any(p is None for p in parts):
            raise ValueError(f"cannot concatenate: {f.name} is recorded in some chunks only")
        kw[f.name] = np.concatenate(parts, axis=0)
    for name in ("relative_position", "estimate", "command", "distance"):
        if (getattr(first, name) is None) != all(getattr(r, name) is None for r in results):
            raise ValueError(f"cannot concatenate: {name} is recorded in some chunks only")
    meta = dict(first.meta)
    meta["chunks"] = len(results)
    kw["meta"] = meta
    return BatchResult(**kw)


# -- inputs ---------------------------------------------------------------------------------


def _unsupported(what: str) -> ScenarioError:
    return ScenarioError(
        f"simulate_batch does not support {what}; it runs ideal sensors, additive Gaussian range "
        "and odometry noise, static and orbiting landmarks, in the navigator's own dimension. "
        "Use rangedock.simulate for this scenario (one world at a time)."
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


def _splitmix64(x: int) -> int:
    z = (x + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def seed_key(seed: int) -> int:
    """The 64-bit key all counter-based noise of a batch derives from."""
    return _splitmix64(int(seed) & _MASK64)


@dataclass(frozen=True)
class _Problem:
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
    stop_on_status: bool
    decimate: int
    record: bool
    window_start: int


def _problem(
    scenario: Scenario,
    initial_relative_positions: ArrayLike | None,
    steps: int | None,
    record: str,
    decimate: int,
    stop_when_docked: bool,
    seed: int | None,
    world_offset: int,
    overrides: Mapping[str, ArrayLike] | None,
    window: float | None = None,
) -> _Problem:
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"simulate_batch needs a rangedock.Scenario, got {type(scenario).__name__}")
    if scenario.planar:
        raise _unsupported("the planar reduction of Section VI (planar = true)")
    p = scenario.params
    m = p.dimension
    lm = _landmark_arrays(scenario)
    range_std = _gaussian_std(scenario.range_sensor, GaussianRangeNoise, "range")
    odo_std = _gaussian_std(scenario.odometry_sensor, GaussianOdometryNoise, "odometry")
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
    q0 = np.ascontiguousarray(q0)
    n = q0.shape[0]
    if steps is None:
        steps = scenario.n_steps
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ParameterError(f"steps must be an integer >= 1, got {steps!r}")
    if record not in ("summary", "trajectory"):
        raise ParameterError(f"record must be 'summary' or 'trajectory', got {record!r}")
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise ParameterError(f"decimate must be an integer >= 1, got {decimate!r}")
    if isinstance(world_offset, bool) or not isinstance(world_offset, (int, np.integer)) or world_offset < 0:
        raise ParameterError(f"world_offset must be an integer >= 0, got {world_offset!r}")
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
    return _Problem(
        q0=q0,
        qhat0=qhat0,
        landmark=lm,
        samples=np.ascontiguousarray(p.excitation.samples, dtype=float),
        period=float(p.period),
        steps=int(steps),
        d_eps=d_eps,
        radius=float(scenario.metrics_radius),
        max_rej=float(scenario.max_rejections),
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
        stop_on_status=bool(stop_when_docked and d_eps > 0),
        decimate=int(decimate),
        record=record == "trajectory",
        window_start=window_start,
    )


# -- the engine -----------------------------------------------------------------------------


def simulate_batch(
    scenario: Scenario,
    initial_relative_positions: ArrayLike | None = None,
    steps: int | None = None,
    *,
    record: Literal["summary", "trajectory"] = "summary",
    decimate: int = 1,
    stop_when_docked: bool = True,
    seed: int | None = None,
    world_offset: int = 0,
    overrides: Mapping[str, ArrayLike] | None = None,
    backend: Literal["numba", "numpy"] = "numba",
    threads: int | None = None,
    window: float | None = None,
) -> BatchResult:
    """Fly B independent worlds of ``scenario`` with Algorithm 1 in the loop.

    Parameters
    ----------
    scenario : Scenario
        Gains, excitation, landmark motion, sensors, duration. Supported: ideal sensors or one
        additive Gaussian model per sensor, static or orbiting landmarks, scalar or matrix
        Gamma, projection, bounded f(d), relative docking. Anything else (planar reduction,
        other sensor models, callable landmarks) raises :class:`ScenarioError`.
    initial_relative_positions : array_like, shape (B, m), optional
        q_0 of each world [m]: the UAV starts at the landmark's position at k = 0 plus q_0.
        None: one world from ``scenario.uav_start``.
    steps : int, optional
        Control periods to simulate; default ``scenario.n_steps``.
    record : {"summary", "trajectory"}
        "summary" keeps O(B) memory whatever the number of steps; "trajectory" also returns
        q, q_hat, u_bar and the distance every ``decimate`` steps (B x (steps/decimate + 1) rows).
    decimate : int
        Keep every ``decimate``-th step in trajectories (steps 0, decimate, 2 decimate, ...).
    stop_when_docked : bool
        Stop each world when it meets the docking criterion (see :class:`BatchResult`); False
        flies every world for ``steps`` periods (hovering once DOCKED, like ``rangedock.simulate``).
    seed : int, optional
        Key of the counter-based noise; default ``scenario.seed``. World b uses the streams
        of global index ``world_offset + b``, so a world's noise does not depend on how the
        worlds are split into calls, blocks or threads.
    world_offset : int
        Global index of the first world (for chunked or distributed runs).
    overrides : mapping of str to array_like, shape (B,) or scalar, optional
        Per-world parameters, see :data:`OVERRIDABLE`. They are not checked against (9)-(10),
        so that sweeps can explore outside the proven region.
    backend : {"numba", "numpy"}
        "numba" (compiled, SIMD, multi-core; needs ``pip install 'rangedock[fast]'``) or
        "numpy" (vectorised across worlds, the baseline). Both give the same numbers.
    threads : int, optional
        Threads for the numba backend (default: numba's, i.e. all cores).
    window : float, optional
        Also accumulate, in O(B) memory, the RMS estimation error and the mean distance over
        the final ``window`` seconds (``rms_error_window``, ``mean_distance_window``) [s].

    Returns
    -------
    BatchResult

    Notes
    -----
    Noise: range reading r_k = d_k + s_r z and odometry phi_k = T u_bar_k + s_o z' (per axis),
    z from the counter-based generator keyed by (seed, world, step, stream). A negative noisy
    range is rejected as the navigator does (the displacement is accumulated and paired with
    the next accepted range; after ``scenario.max_rejections`` in a row the world enters FAULT).
    The noise streams are not those of ``np.random.default_rng(seed)``: a noisy world is
    statistically, not bitwise, equal to ``rangedock.simulate``.
    """
    prob = _problem(
        scenario, initial_relative_positions, steps, record, decimate, stop_when_docked, seed, world_offset, overrides,
        window,
    )
    if backend == "numba":
        raw = _run_numba(prob, threads)
    elif backend == "numpy":
        from ._batch_numpy import run_numpy

        with np.errstate(over="ignore", invalid="ignore"):  # diverged worlds overflow; guards handle it
            raw = run_numpy(prob)
    else:
        raise ParameterError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    meta = {
        "scenario": scenario.name,
        "steps": prob.steps,
        "seed": int(scenario.seed if seed is None else seed),
        "world_offset": prob.world_offset,
        "stop_when_docked": prob.stop_when_docked,
        "docking_rule": "navigator DOCKED" if prob.stop_on_status else "true distance < docking_radius",
        "decimate": prob.decimate,
        "backend": backend,
        "noisy": prob.noisy,
    }
    return _assemble(prob, raw, meta)


def _outputs(prob: _Problem) -> dict[str, Any]:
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


def _kernels() -> Any:
    try:
        from . import _batch_kernels
    except ImportError as exc:  # pragma: no cover - depends on the environment
        if "numba" in str(exc):
            raise ImportError(
                "simulate_batch(backend='numba') needs numba: pip install 'rangedock[fast]' "
                "(or pass backend='numpy')"
            ) from None
        raise
    return _batch_kernels


def _run_numba(prob: _Problem, threads: int | None) -> dict[str, Any]:
    kern = _kernels()
    import numba

    lm = tuple(tuple(float(x) for x in a) for a in prob.landmark)
    old = numba.get_num_threads()
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise ParameterError(f"threads must be an integer >= 1, got {threads!r}")
        numba.set_num_threads(min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    n_rec = prob.steps // prob.decimate + 1 if prob.record else 0
    try:
        res = kern.run_batch(
            prob.q0, tuple(float(x) for x in prob.qhat0), *lm, prob.drift, prob.samples,
            prob.period, prob.steps, prob.d_eps, prob.radius, prob.max_rej,
            prob.gain, prob.beta, prob.exc, prob.umax, prob.range_std, prob.odo_std,
            None if prob.gain_matrix is None else tuple(float(x) for x in prob.gain_matrix.ravel()),
            True if prob.project else None, prob.exc_limit,
            None if prob.offset is None else tuple(float(x) for x in prob.offset),
            True if prob.noisy else None,
            np.uint64(prob.key), prob.world_offset, True if prob.stop_when_docked else None, prob.stop_on_status,
            prob.decimate, n_rec, prob.window_start, BLOCK,
        )
    finally:
        numba.set_num_threads(old)
    names = ("q", "qhat", "status", "first", "last_above", "steps", "umax", "d0", "rej",
             "rec_q", "rec_qhat", "rec_cmd", "rec_d", "wse", "wsd", "wcn")
    out = dict(zip(names, res, strict=True))
    for name in ("status", "first", "last_above", "steps", "rej"):
        out[name] = out[name].astype(np.int64)
    return out


def compile_kernels(dimension: int = 2, noisy: bool = False) -> float:
    """Compile (or load from numba's cache) the kernel for one configuration; returns seconds.

    The first call in a process pays this once per configuration; later calls do not.
    """
    from .. import excitation as _exc
    from ..params import DockingParams

    ex = _exc.planar() if dimension == 2 else _exc.spatial()
    params = DockingParams(0.1, 0.75, 10.0, 5.0, 4.0, excitation=ex)
    sensors: dict[str, Any] = {}
    if noisy:
        sensors = {"range_sensor": SensorChain([GaussianRangeNoise(0.1)]),
                   "odometry_sensor": SensorChain([GaussianOdometryNoise(0.01)])}
    sc = Scenario(params, np.full(dimension, -5.0), landmark=StaticLandmark(np.zeros(dimension)), **sensors)
    t0 = time.perf_counter()
    simulate_batch(sc, np.full((1, dimension), -5.0), 2)
    return time.perf_counter() - t0


def _assemble(prob: _Problem, raw: dict[str, Any], meta: dict[str, Any]) -> BatchResult:
    T = prob.period
    steps = raw["steps"]
    q = raw["q"]
    qhat = raw["qhat"]
    if prob.stop_when_docked:
        docked = raw["first"] >= 0
        t_dock = np.where(docked, raw["first"] * T, np.nan)
    else:
        la = raw["last_above"]
        t_dock = np.where(la < 0, 0.0, np.where(la + 1 <= steps, (la + 1) * T, np.nan))
        docked = np.isfinite(t_dock)
    d0 = raw["d0"]
    bound = np.maximum(d0 - prob.radius, 0.0) / prob.umax
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where((bound > 0) & np.isfinite(t_dock), t_dock / np.where(bound > 0, bound, 1.0), np.nan)
    kw: dict[str, Any] = {}
    if prob.window_start <= prob.steps:
        with np.errstate(divide="ignore", invalid="ignore"):
            cnt = np.where(raw["wcn"] > 0, raw["wcn"], np.nan)
            kw["rms_error_window"] = np.sqrt(raw["wse"] / cnt)
            kw["mean_distance_window"] = raw["wsd"] / cnt
    if prob.record:
        n_rec = prob.steps // prob.decimate + 1
        kw |= {
            "t": np.arange(n_rec) * (prob.decimate * T),
            "relative_position": raw["rec_q"],
            "estimate": raw["rec_qhat"],
            "command": raw["rec_cmd"],
            "distance": raw["rec_d"],
        }
    return BatchResult(
        final_relative_position=q,
        final_estimate=qhat,
        docked=docked,
        docking_time=t_dock,
        final_distance=row_norms(q),
        final_error=row_norms(qhat - q),
        initial_distance=d0,
        time_ratio=ratio,
        steps_run=steps,
        status=raw["status"],
        max_command=raw["umax"],
        rejections=raw["rej"],
        docking_radius=prob.radius,
        period=T,
        meta=meta,
        **kw,
    )
