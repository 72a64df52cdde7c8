"""The per-world kernel's inputs: sensor chains as rows of (kind code, parameters), the estimator's
compiled core, and the call of :func:`._worlds.run_worlds` (numba, imported when it runs).

:func:`simulate_batch` takes this path when the estimator is not the paper's (6) or a sensor is
more than one additive Gaussian model (:func:`needs_worlds`); the SIMD kernels of
:mod:`._numba` keep the rest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import ParameterError, ScenarioError
from ...estimators import Estimator, PaperEstimator
from ...navigator import DEFAULT_MAX_DISTANCE, DEFAULT_MAX_STEP_FACTOR, timeout_periods
from .. import sensors as S
from ..scenario import Scenario
from .shares import in_shares, joined

__all__ = ["needs_worlds", "sensor_layout", "estimator_layout", "run", "WORLD_OVERRIDES"]

#: Per-world overrides the per-world kernel takes (the others change the estimator's or the
#: sensors' settings, which the kernel shares between worlds).
WORLD_OVERRIDES = ("control_gain", "excitation_gain", "landmark_velocity")

# the codes of _worlds.py (kept here too so that laying out needs no numba)
_RANGE = {
    S.GaussianRangeNoise: 1, S.RangeBias: 2, S.RangeScale: 3, S.RangeQuantisation: 4, S.NLOSOutliers: 5,
    S.GrossOutliers: 6, S.RangeDropout: 7, S.BurstDropout: 8, S.RangeRate: 9,
}
_ODOMETRY = {S.GaussianOdometryNoise: 11, S.OdometryScale: 12, S.OdometryBiasDrift: 13, S.OdometryDropout: 14}
#: Random draws a stage may take per step (range stages; odometry: per axis where "m").
_DRAWS = {1: 1, 2: 0, 3: 0, 4: 0, 5: 2, 6: 3, 7: 1, 8: 1, 9: 0, 12: 0, 14: 1}


def _gaussian_only(chain: S.SensorChain, cls: type) -> bool:
    return chain.ideal or (len(chain.models) == 1 and type(chain.models[0]) is cls)


def _scenario_settings(estimator: PaperEstimator, scenario: Scenario) -> bool:
    """Whether a PaperEstimator instance has the settings the SIMD kernels take from the scenario
    (its gain, step length and projection: those its compiled core reads)."""
    own, p = estimator.params, scenario.params
    return (
        np.array_equal(np.asarray(own.estimator_gain, dtype=float), np.asarray(p.estimator_gain, dtype=float))
        and own.step_length == p.step_length
        and own.project_estimate == p.project_estimate
    )


def needs_worlds(scenario: Scenario, estimator: Estimator) -> bool:
    """Whether ``scenario`` with ``estimator`` needs the per-world kernel: an estimator other than
    the paper's (6) (or an instance of it with settings of its own: the SIMD kernels read the
    scenario's), or a sensor chain beyond one additive Gaussian model."""
    return (
        type(estimator) is not PaperEstimator
        or not _scenario_settings(estimator, scenario)
        or not _gaussian_only(scenario.range_sensor, S.GaussianRangeNoise)
        or not _gaussian_only(scenario.odometry_sensor, S.GaussianOdometryNoise)
    )


def sensor_layout(chain: S.SensorChain, odometry: bool, m: int) -> tuple[NDArray[np.int64], NDArray[np.float64],
                                                                         NDArray[np.float64], int]:
    """(codes, parameters (stages, 4), initial odometry bias (stages, 3), random draws per step) of
    a chain; a model the kernel does not have raises :class:`ScenarioError` naming it."""
    table = _ODOMETRY if odometry else _RANGE
    what = "odometry" if odometry else "range"
    n = len(chain.models)
    codes = np.zeros(n, dtype=np.int64)
    par = np.zeros((n, 4))
    init = np.zeros((n, 3))
    draws = 0
    for s, model in enumerate(chain.models):
        code = table.get(type(model))  # type: ignore[call-overload]
        if code is None:
            kind = getattr(model, "kind", type(model).__name__)
            raise ScenarioError(
                f"simulate_batch has no compiled {what} sensor model {kind!r} ({type(model).__name__}); "
                f"it has {sorted(k.kind for k in table)}. Use rangedock.simulate for this scenario "
                "(one world at a time)"
            )
        codes[s] = code
        if code in (1, 11):
            par[s, 0] = model.std  # type: ignore[union-attr]
        elif code == 2:
            par[s, 0] = model.bias  # type: ignore[union-attr]
        elif code == 3:
            par[s, 0] = model.error  # type: ignore[union-attr]
        elif code == 4:
            par[s, 0] = model.step  # type: ignore[union-attr]
        elif code == 5:
            par[s, :3] = (model.probability, model.scale,  # type: ignore[union-attr]
                          0.0 if model.distribution == "exponential" else 1.0)  # type: ignore[union-attr]
        elif code == 6:
            par[s] = (model.probability, model.negative_fraction,  # type: ignore[union-attr]
                      model.min_error, model.max_error)  # type: ignore[union-attr]
        elif code in (7, 14):
            par[s, 0] = model.probability  # type: ignore[union-attr]
        elif code == 8:
            par[s, :2] = (model.rate, model.duration)  # type: ignore[union-attr]
        elif code == 9:
            par[s, :2] = (model.rate_hz, float(model.every))  # type: ignore[union-attr]
        elif code == 12:
            par[s, 1 : 1 + m] = S._axis_array(model.error, m, "odometry scale error")  # type: ignore[union-attr]
        elif code == 13:
            par[s, 0] = model.step_std  # type: ignore[union-attr]
            init[s, :m] = S._axis_array(model.initial, m, "odometry initial bias")  # type: ignore[union-attr]
        draws += m if code in (11, 13) else _DRAWS[code]
    return codes, par, init, draws


def estimator_layout(estimator: Estimator, m: int, capacity: int) -> tuple[int, NDArray[np.float64], int]:
    """(code, settings, state size) of the estimator's compiled core (ParameterError if it has none)."""
    from ...estimators.compiled import layout

    code, settings, size = layout(estimator, m, capacity)
    return int(code), np.ascontiguousarray(settings, dtype=np.float64), int(size)


def check_overrides(overrides: Any, estimator: Estimator) -> None:
    """Refuse per-world overrides the per-world kernel cannot vary (one clear line)."""
    bad = sorted(set(overrides or {}) - set(WORLD_OVERRIDES))
    if bad:
        raise ParameterError(
            f"overrides {bad} are not supported with estimator {estimator.name!r} or these sensors (the per-world "
            f"kernel shares the estimator's and the sensors' settings between worlds); it varies "
            f"{list(WORLD_OVERRIDES)} per world"
        )


#: The modules whose compiled code numba links into the cached dispatchers of ``_worlds.py`` (its
#: cache notices a change of ``_worlds.py`` only): the estimator cores (every module of a folder)
#: and the constants they compile in, the random numbers, the projection's constant.
_LINKED = ("estimators/compiled", "estimators/constants.py", "sim/batch/_numba.py", "sim/batch/rng.py",
           "controller.py")
_FRESH: list[bool] = []
_MARKER = "_worlds.linked.sha256"


def _cached_dispatchers(kernel: Any) -> list[Any]:
    """Every ``cache=True`` numba dispatcher of ``kernel`` (``run_worlds`` and the helpers it calls,
    each cached separately), not those it imports from other modules (cached on their own source)."""
    module = getattr(kernel, "__name__", None)
    out = []
    for obj in vars(kernel).values():
        cache = getattr(obj, "_cache", None)
        if module is not None and getattr(obj, "__module__", None) != module:
            continue
        if cache is not None and hasattr(cache, "flush") and getattr(cache, "_cache_path", None):
            out.append(obj)
    return out


def _refresh_cache(kernel: Any, root: Any = None) -> Any:
    """Drop numba's cached ``_worlds`` dispatchers (``run_worlds``, ``_measure_range``,
    ``_measure_odometry``, ``_command``...) when a module linked into them changed since they were
    cached (numba keys each cache on the source of ``_worlds.py`` alone, so new estimator cores or
    random numbers would otherwise keep running the old compiled ones). Once per process; a stamp
    of the linked sources is kept next to numba's cache.

    Returns a callable that writes the stamp, to be called after the first successful call of
    the kernel (a failed compile leaves no stamp, so the next process flushes again), or None
    when there is nothing to write (the stamp is current, the sources or the cache are not
    readable, or this process already checked)."""
    if _FRESH:
        return None
    _FRESH.append(True)
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] if root is None else Path(root)
    try:
        digest = hashlib.sha256()
        for rel in _LINKED:
            path = root / rel
            for file in sorted(path.glob("*.py")) if path.is_dir() else [path]:
                digest.update(file.read_bytes())  # a sourceless install: FileNotFoundError
        stamp = digest.hexdigest()
        dispatchers = _cached_dispatchers(kernel)
        main = kernel.run_worlds._cache
        marker = Path(main._cache_path) / _MARKER
        if marker.is_file() and marker.read_text().strip() == stamp:
            return None
        for d in dispatchers:
            d._cache.flush()  # its index: the next call compiles it again, and caches that
    except (AttributeError, OSError):  # another numba, a read-only cache, no sources to hash
        return None

    def write() -> None:
        try:
            marker.write_text(stamp + "\n")
        except OSError:  # pragma: no cover - a read-only cache
            pass

    return write


def _fault_reasons(status: NDArray[np.int64], kind: NDArray[np.int64], count: NDArray[np.float64], period: float,
                   range_timeout: float) -> NDArray[np.str_]:
    """Each world's ``DockingNavigator.fault_reason`` ("" unless it ended in FAULT), from the kernel's
    cause and count (the last rejected reading's reason is not kept)."""
    out = np.full(status.shape[0], "", dtype=object)
    for i in np.flatnonzero(status == 3):
        n = int(count[i])
        if kind[i] == 1:
            out[i] = f"{n} consecutive rejected readings"
        elif kind[i] == 2:
            out[i] = (f"range timeout: no accepted range for {n * period:g} s "
                      f"({n} periods; range_timeout = {range_timeout:g} s)")
        else:
            out[i] = "non-finite command"
    return out.astype(str)


def run(prob: Any, scenario: Scenario, estimator: Estimator, threads: int | None,
        notice: Any) -> dict[str, Any]:
    """Fly ``prob`` (a :class:`.problem.Problem`, made with ``gaussian_only=False``) in the per-world
    kernel; the raw outputs of the SIMD kernel plus ``fault_kind``, ``fault_count`` and
    ``fault_reason`` (the navigator's words)."""
    from ... import _validate as check

    try:
        from . import _worlds
    except ImportError as exc:  # pragma: no cover - depends on the environment
        if "numba" in str(exc):
            raise ImportError(
                "the compiled per-world kernel needs numba: pip install 'rangedock[fast]'"
            ) from None
        raise
    import numba

    stamp = _refresh_cache(_worlds)
    p = scenario.params
    m = p.dimension
    T = float(p.period)
    n = prob.steps
    init, amp, rate, phase, vel = prob.landmark
    k = np.arange(n + 1, dtype=np.float64)[:, None]
    lm_table = np.ascontiguousarray(init + amp * np.cos(rate * k + phase) + (k * T) * vel)
    B = prob.q0.shape[0]
    drift = np.zeros((B, m)) if prob.drift is None else prob.drift
    rc, rp, _, rdraws = sensor_layout(scenario.range_sensor, False, m)
    oc, op, oinit, odraws = sensor_layout(scenario.odometry_sensor, True, m)
    code, settings, size = estimator_layout(estimator, m, n + 1)
    umax = float(p.max_speed)
    n_rec = prob.steps // prob.decimate + 1 if prob.record else 0
    offset = np.zeros(m) if prob.offset is None else np.asarray(prob.offset, dtype=float)
    old = numba.get_num_threads()
    if threads is not None:
        threads = check.count(threads, "threads")
        numba.set_num_threads(min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    try:
        drift = np.ascontiguousarray(drift, dtype=float)
        beta, exc = np.ascontiguousarray(prob.beta), np.ascontiguousarray(prob.exc)
        qhat0 = np.ascontiguousarray(prob.qhat0, dtype=float)

        def share(w0: int, w1: int) -> tuple[np.ndarray, ...]:
            cut = slice(w0, w1)
            return _worlds.run_worlds(  # type: ignore[no-any-return]
                prob.q0[cut], lm_table, drift[cut], prob.samples, T, n,
                qhat0, beta[cut], exc[cut], umax,
                math.nan if prob.exc_limit is None else float(prob.exc_limit), offset, prob.offset is not None,
                prob.d_eps, prob.radius, float(scenario.max_rejections),
                float(timeout_periods(scenario.range_timeout, T)), DEFAULT_MAX_DISTANCE,
                (DEFAULT_MAX_STEP_FACTOR * p.step_length) ** 2,
                rc, rp, oc, op, oinit, max(1, rdraws + odraws), np.uint64(prob.key), prob.world_offset + w0,
                code, settings, size,
                prob.stop_when_docked, prob.dock_on_status, prob.dock_on_status or prob.stop_when_docked,
                prob.decimate, n_rec, float(prob.window_start),
            )

        with notice(_worlds):
            # one world per unit: worlds differ in length (docking, faults), shares balance them
            parts = in_shares(B, numba.get_num_threads(), share, 1)
            res = joined(parts)
    finally:
        numba.set_num_threads(old)
    if stamp is not None:
        stamp()  # compiled (or loaded) and ran: the cache now matches the linked sources
    names = ("q", "qhat", "status", "first", "last_above", "steps", "umax", "d0", "rej",
             "rec_q", "rec_qhat", "rec_cmd", "rec_d", "wse", "wsd", "wcn", "fault_kind", "fault_count")
    out = dict(zip(names, res, strict=True))
    for name in ("status", "first", "last_above", "steps", "rej", "fault_kind"):
        out[name] = out[name].astype(np.int64)
    out["fault_reason"] = _fault_reasons(out["status"], out["fault_kind"], out["fault_count"], T,
                                         float(scenario.range_timeout))
    if not prob.record:
        out["rec_q"] = out["rec_qhat"] = out["rec_cmd"] = out["rec_d"] = None
    return out
