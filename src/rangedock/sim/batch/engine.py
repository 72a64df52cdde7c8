"""The batch engine: B independent worlds of Algorithm 1, compiled (numba) or vectorised (numpy).

``simulate_batch(scenario, initial_relative_positions, steps)`` flies B worlds of one
scenario at once. Each world may have its own start q_0, its own gains (``overrides``) and its
own sensor-noise stream. The mathematics are those of :func:`rangedock.simulate` and
:class:`rangedock.DockingNavigator`: with ideal sensors every world equals the one-world
simulator to 1e-9 over its whole trajectory, and with noise the two are statistically equal
(tests/sim/batch/test_engine.py).

Layout of this package: :mod:`.problem` checks the inputs and lays them out, :mod:`.rng` the
counter-based random numbers every kernel uses, :mod:`.result` the :class:`BatchResult`; the
four kernels (the same operations in the same order as ``rangedock.simulate``)::

    kernel            module      flies                                              chosen by
    run_batch         _numba      SIMD blocks of worlds: the paper's estimator,      kernel="numba"
                                  ideal or Gaussian sensors, every other option
    run_batch_plain   _numba      run_batch's steady path alone (2D, ideal, static   kernel="numba", when
                                  landmark, shared scalar gains, whole run,          _plain() holds (it
                                  summary): a fraction of its compile time           compiles fastest)
    run_numpy         _numpy      run_batch's problems, vectorised across worlds     kernel="numpy"
    run_worlds        _worlds     one world at a time: any sensor chain, any         kernel="worlds", or
                                  estimator with a compiled core                     "numba" when
                                  (rangedock.estimators.compiled)                    worlds.needs_worlds

:data:`KERNELS` are the names ``simulate_batch(kernel=...)`` takes; :class:`KernelArgs` and
:class:`PlainArgs` name the compiled kernels' arguments; :mod:`.worlds` lays out the per-world
kernel's inputs and runs it.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ... import _validate as check
from ...errors import ParameterError, ScenarioError
from ...estimators import Estimator, make_estimator
from ..landmark import StaticLandmark
from ..scenario import Scenario
from ..sensors import GaussianOdometryNoise, GaussianRangeNoise, SensorChain
from ..trajectory import docking_rule
from . import worlds
from .problem import Problem, make_problem
from .result import BatchResult, assemble
from .shares import in_shares, joined

__all__ = ["simulate_batch", "compile_kernels", "on_compile", "compile_estimate", "KERNELS", "BLOCK"]

#: Implementations of the batch engine ("numba": compiled, SIMD blocks of worlds where they fly
#: the problem (``run_batch``, or ``run_batch_plain`` for its steady path), else the per-world
#: kernel; "numpy": vectorised (``run_numpy``); "worlds": the compiled per-world kernel
#: (``run_worlds``), whatever the problem). The module docstring has the table.
KERNELS = ("numba", "numpy", "worlds")

#: Worlds per SIMD block: the block's state (about 20 rows of ``BLOCK`` floats) stays in L1.
BLOCK = 128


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
    kernel: Literal["numba", "numpy", "worlds"] = "numba",
    threads: int | None = None,
    window: float | None = None,
    estimator: Estimator | str | None = None,
) -> BatchResult:
    """Fly B independent worlds of ``scenario`` with Algorithm 1 in the loop.

    Parameters
    ----------
    scenario : Scenario
        Gains, excitation, landmark motion, sensors, duration. Supported: every sensor model of
        :mod:`rangedock.sim.sensors` in any chain, static or orbiting landmarks, scalar or
        matrix Gamma, projection, bounded f(d), relative docking. Anything else (planar
        reduction, a sensor model of your own, callable landmarks) raises :class:`ScenarioError`.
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
    kernel : {"numba", "numpy", "worlds"}
        "numba" (compiled, multi-core; needs ``pip install 'rangedock[fast]'``: SIMD blocks of
        worlds for the paper's estimator with ideal or Gaussian sensors, the per-world kernel for
        the rest), "numpy" (vectorised across worlds, the baseline; the SIMD kernel's problems
        only) or "worlds" (the compiled per-world kernel for any problem). With ideal sensors all
        give the same numbers; with noise the per-world kernel draws other (counter-based) streams.
    threads : int, optional
        Threads for the numba kernel (default: numba's, i.e. all cores).
    window : float, optional
        Also accumulate, in O(B) memory, the RMS estimation error and the mean distance over
        the final ``window`` seconds (``rms_error_window``, ``mean_distance_window``) [s].
    estimator : str or Estimator, optional
        The navigator's estimator: a name for ``rangedock.estimators.by_name`` ("paper",
        "ekf", "recommended") or an instance; None: the paper's (6). An estimator other than
        the paper's, or a sensor chain beyond one additive Gaussian model, is flown by the
        per-world kernel (numba only; overrides limited to :data:`.worlds.WORLD_OVERRIDES`);
        an estimator without a compiled core raises :class:`ParameterError`.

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
    statistically, not bitwise, equal to ``rangedock.simulate``. The per-world kernel applies the
    scenario's sensor chains stage by stage as ``rangedock.simulate`` does, drawing from the same
    counter-based generator (other counters: its worlds are statistically equal to the SIMD
    kernel's, not bitwise), and rejects what the navigator rejects (dropouts, negative or
    impossible ranges, lost displacements, readings the estimator refuses).
    """
    if kernel not in KERNELS:
        raise ParameterError(f"kernel must be 'numba', 'numpy' or 'worlds', got {kernel!r}")
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"simulate_batch needs a rangedock.Scenario, got {type(scenario).__name__}")
    est = make_estimator(estimator, scenario.params)
    per_world = kernel == "worlds" or worlds.needs_worlds(scenario, est)
    if per_world:
        if kernel == "numpy":
            raise ParameterError(
                f"kernel={kernel!r} flies the paper's estimator with ideal or Gaussian sensors only; estimator "
                f"{est.name!r} with these sensors needs the compiled per-world kernel (kernel='numba')"
            )
        worlds.check_overrides(overrides, est)
    prob = make_problem(
        scenario, initial_relative_positions, steps, record=record, decimate=decimate,
        stop_when_docked=stop_when_docked, seed=seed, world_offset=world_offset, overrides=overrides, window=window,
        gaussian_only=not per_world,
    )
    if per_world:
        raw = worlds.run(prob, scenario, est, threads, lambda mod: _compile_notice((mod.run_worlds,), "worlds"))
    elif kernel == "numba":
        raw = _run_numba(prob, threads)
    else:
        from ._numpy import run_numpy

        with np.errstate(over="ignore", invalid="ignore"):  # diverged worlds overflow; guards handle it
            raw = run_numpy(prob)
    meta = {
        "scenario": scenario.name,
        "steps": prob.steps,
        "seed": int(scenario.seed if seed is None else seed),
        "world_offset": prob.world_offset,
        "stop_when_docked": prob.stop_when_docked,
        "docking_rule": docking_rule(prob.d_eps, prob.radius, prob.stop_when_docked),
        "decimate": prob.decimate,
        "kernel": "worlds" if per_world else kernel,
        "noisy": not (scenario.range_sensor.ideal and scenario.odometry_sensor.ideal) if per_world else prob.noisy,
        "estimator": est.name,
        "per_world": per_world,
    }
    return assemble(prob, raw, meta)


def _kernels() -> Any:
    try:
        from . import _numba
    except ImportError as exc:  # pragma: no cover - depends on the environment
        if isinstance(exc, ModuleNotFoundError) and exc.name == "numba":  # not a numba internal renamed
            raise ImportError(
                "the compiled batch kernel needs numba: pip install 'rangedock[fast]' "
                "(or use the numpy kernel: kernel='numpy', --kernel numpy on the command line)"
            ) from None
        raise
    return _numba


_NOTICE: list[Callable[[float | None], None]] = []
_NOTICED: set[str] = set()
#: Cold compile times of the kernels, measured by ``benchmarks/throughput.py`` (written there).
_ESTIMATES = Path(__file__).with_name("compile_seconds.json")


def on_compile(callback: Callable[[float | None], None] | None) -> None:
    """Call ``callback(estimate_s)`` when a batch call is about to compile a kernel (not when numba
    loads it from its cache): once per kernel and process, with the measured cold compile time of
    that kernel (None if unknown). ``rangedock``'s command line prints its notice this way."""
    _NOTICE[:] = [] if callback is None else [callback]


def compile_estimate(kernel: str) -> float | None:
    """The cold compile time [s] of a kernel ("plain", "ideal" or "noisy", as last measured by
    ``benchmarks/throughput.py``; "worlds", the per-world kernel with its estimator cores, by
    ``benchmarks/montecarlo_estimators.py``), or None."""
    try:
        value = json.loads(_ESTIMATES.read_text()).get(kernel)
    except (OSError, ValueError):
        return None
    return float(value) if isinstance(value, int | float) else None


@contextlib.contextmanager
def _compile_notice(ours: tuple[Any, ...], kernel: str) -> Iterator[None]:
    if not _NOTICE or kernel in _NOTICED:
        yield
        return
    from numba.core import event

    class _Listener(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            if ev.data.get("dispatcher") in ours and kernel not in _NOTICED:
                _NOTICED.add(kernel)
                for cb in _NOTICE:
                    cb(compile_estimate(kernel))

        def on_end(self, ev: Any) -> None:
            pass

    with event.install_listener("numba:compile", _Listener()):
        yield


class KernelArgs(NamedTuple):
    """The arguments of ``_numba.run_batch``, by name (its parameters, in order; a test holds the two
    equal). numba compiles one specialisation per combination of types, so an optional feature is
    None when off (its branches are then removed at compile time, which a field of one tuple
    argument would not allow: the kernel keeps its flat parameters)."""

    q0_in: np.ndarray  # (B, m) initial relative positions [m]
    qhat0: tuple[float, ...]  # the initial estimate, m floats [m]
    lm_init: tuple[float, ...]  # the landmark p*_k = init + amp cos(rate k + phase) + k T vel
    lm_amp: tuple[float, ...]
    lm_rate: tuple[float, ...]
    lm_phase: tuple[float, ...]
    lm_vel: tuple[float, ...]
    drift_in: np.ndarray | None  # (B, m) per-world landmark velocity [m/s]
    samples_in: np.ndarray  # (2K, m) the excitation's samples
    period: float  # T [s]
    n_steps: int
    d_eps: float  # terminal distance [m]
    radius: float  # docking radius [m]
    max_rej: int  # rejections in a row before FAULT
    gain_in: Any  # gain, beta, C, U, the range and odometry noise stds: floats, or (B,) arrays
    beta_in: Any
    exc_in: Any
    umax_in: Any
    range_std_in: Any
    odo_std_in: Any
    gain_matrix: tuple[float, ...] | None  # Gamma, m*m floats row-major (None: scalar gain)
    project: bool | None  # True: the journal's projection
    exc_limit: float | None  # bounded f(d)
    offset: tuple[float, ...] | None  # docking offset q_star, m floats [m]
    noisy: bool | None  # True: Gaussian sensor noise
    seed_key: np.uint64  # key of the counter-based noise
    world_offset: int  # global index of the first world
    stop_when_docked: bool | None
    dock_on_status: bool | None  # True: the criterion is DOCKED (d_eps > 0)
    track_first: bool | None  # True: the first passage is used
    decimate: int
    n_rec: int  # recorded rows (0: summary only)
    window_start: int | None  # first step of the final window (None: none)
    block: int  # worlds per SIMD block

    def share(self, w0: int, w1: int) -> KernelArgs:
        """The same run for worlds w0:w1 (their rows of the per-world arrays, their noise streams)."""
        cut = slice(w0, w1)

        def rows(a: Any) -> Any:
            return a if a is None or isinstance(a, float) else a[cut]

        return self._replace(
            q0_in=self.q0_in[cut], drift_in=rows(self.drift_in), gain_in=rows(self.gain_in),
            beta_in=rows(self.beta_in), exc_in=rows(self.exc_in), umax_in=rows(self.umax_in),
            range_std_in=rows(self.range_std_in), odo_std_in=rows(self.odo_std_in),
            world_offset=self.world_offset + w0,
        )


class PlainArgs(NamedTuple):
    """The arguments of ``_numba.run_batch_plain`` but the share and output (``w0, w1, out``), by name:
    those of :class:`KernelArgs` its problems have (2D, ideal, static, shared scalar gains)."""

    q0_in: np.ndarray
    qhat0: tuple[float, ...]
    lm_init: tuple[float, ...]
    lm_amp: tuple[float, ...]
    lm_rate: tuple[float, ...]
    lm_phase: tuple[float, ...]
    lm_vel: tuple[float, ...]
    samples_in: np.ndarray
    period: float
    n_steps: int
    radius: float
    gain: float
    beta: float
    exc: float
    umax: float
    window_start: int | None
    block: int


#: ``run_batch``'s results, in order.
_RESULTS = ("q", "qhat", "status", "first", "last_above", "steps", "umax", "d0", "rej",
            "rec_q", "rec_qhat", "rec_cmd", "rec_d", "wse", "wsd", "wcn")


def _kernel_args(prob: Problem, params: tuple[Any, ...], n_rec: int) -> KernelArgs:
    """The whole problem as ``run_batch`` takes it (all worlds; :meth:`KernelArgs.share` cuts it)."""
    lm = tuple(tuple(float(x) for x in a) for a in prob.landmark)
    gain, beta, exc, umax, range_std, odo_std = params
    return KernelArgs(
        q0_in=prob.q0, qhat0=tuple(float(x) for x in prob.qhat0),
        lm_init=lm[0], lm_amp=lm[1], lm_rate=lm[2], lm_phase=lm[3], lm_vel=lm[4],
        drift_in=prob.drift, samples_in=prob.samples, period=prob.period, n_steps=prob.steps,
        d_eps=prob.d_eps, radius=prob.radius, max_rej=prob.max_rej,
        gain_in=gain, beta_in=beta, exc_in=exc, umax_in=umax, range_std_in=range_std, odo_std_in=odo_std,
        gain_matrix=None if prob.gain_matrix is None else tuple(float(x) for x in prob.gain_matrix.ravel()),
        project=True if prob.project else None, exc_limit=prob.exc_limit,
        offset=None if prob.offset is None else tuple(float(x) for x in prob.offset),
        noisy=True if prob.noisy else None, seed_key=np.uint64(prob.key), world_offset=prob.world_offset,
        stop_when_docked=True if prob.stop_when_docked else None,
        dock_on_status=True if prob.dock_on_status else None,
        track_first=True if (prob.dock_on_status or prob.stop_when_docked) else None,
        decimate=prob.decimate, n_rec=n_rec,
        window_start=prob.window_start if prob.window_start <= prob.steps else None, block=BLOCK,
    )


def _run_numba(prob: Problem, threads: int | None) -> dict[str, Any]:
    kern = _kernels()
    import numba

    old = numba.get_num_threads()
    if threads is not None:
        threads = check.count(threads, "threads")
        numba.set_num_threads(min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    n_rec = prob.steps // prob.decimate + 1 if prob.record else 0
    params = _per_world_parameters(prob)
    plain = _plain(prob, params, n_rec)
    name = "plain" if plain else ("noisy" if prob.noisy else "ideal")
    notice = _compile_notice((kern.run_batch, kern.run_batch_plain), name)
    args = _kernel_args(prob, params, n_rec)
    try:
        with notice:
            if plain:
                res = _run_plain(kern, PlainArgs(*(getattr(args, f) for f in _PLAIN_FROM)), numba.get_num_threads())
            else:
                parts = in_shares(prob.q0.shape[0], numba.get_num_threads(),
                                  lambda w0, w1: kern.run_batch(*args.share(w0, w1)), BLOCK)
                res = joined(parts)
    finally:
        numba.set_num_threads(old)
    out = dict(zip(_RESULTS, res, strict=True))
    for name in ("status", "first", "last_above", "steps", "rej"):
        out[name] = out[name].astype(np.int64)
    return out


#: The :class:`KernelArgs` fields each :class:`PlainArgs` field is (the scalar gains of ``_plain``'s problems).
_PLAIN_FROM = ("q0_in", "qhat0", "lm_init", "lm_amp", "lm_rate", "lm_phase", "lm_vel", "samples_in", "period",
               "n_steps", "radius", "gain_in", "beta_in", "exc_in", "umax_in", "window_start", "block")


def _run_plain(kern: Any, args: PlainArgs, threads: int) -> tuple[np.ndarray, ...]:
    """``run_batch_plain`` over all worlds, threads taking shares in turn, all writing their columns of one
    output array; the results in ``run_batch``'s order."""
    B = args.q0_in.shape[0]
    out = np.empty((len(kern.PLAIN_ROWS), B))
    in_shares(B, threads, lambda w0, w1: kern.run_batch_plain(*args, w0, w1, out), BLOCK)
    row = dict(zip(kern.PLAIN_ROWS, out, strict=True))
    empty = np.empty((B, 0, 2))
    return (
        np.stack([row["q0"], row["q1"]], axis=1), np.stack([row["qhat0"], row["qhat1"]], axis=1), row["status"],
        row["first"], row["last_above"], row["steps"], row["umax"], row["d0"], row["rej"], empty, empty.copy(),
        empty.copy(), np.empty((B, 0)), row["wse"], row["wsd"], row["wcn"],
    )


def _plain(prob: Problem, params: tuple[Any, ...], n_rec: int) -> bool:
    """Whether the small kernel ``run_batch_plain`` covers this problem (it compiles in a fraction of
    ``run_batch``'s time: the Monte Carlo of fig2d and the ideal-sensor benchmarks take it)."""
    return (
        prob.q0.shape[1] == 2 and not prob.noisy and prob.drift is None and isinstance(params[0], float)
        and prob.gain_matrix is None and not prob.project and prob.exc_limit is None and prob.offset is None
        and not prob.dock_on_status and not prob.stop_when_docked and n_rec == 0
        and not any(np.any(np.asarray(a) != 0.0) for a in (prob.landmark[1], prob.landmark[4]))
    )


def _per_world_parameters(prob: Problem) -> tuple[Any, ...]:
    """gain, beta, C, U and the two noise stds for the kernel: six floats when every world has the
    same values (then the kernel loads none of them per world-step), else six arrays."""
    rows = (prob.gain, prob.beta, prob.exc, prob.umax, prob.range_std, prob.odo_std)
    if all(a.size > 0 and bool(np.all(a == a[0])) for a in rows):
        return tuple(float(a[0]) for a in rows)
    return rows


def compile_kernels(dimension: int = 2, noisy: bool = False) -> float:
    """Compile (or load from numba's cache) the kernel for one configuration; returns seconds.

    The first call in a process pays this once per configuration; later calls do not.
    """
    from ... import excitation as _exc
    from ...params import DockingParams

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
