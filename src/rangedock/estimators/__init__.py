"""Estimators of q = p - p* for the navigator: the paper's (6), robust options, baselines.

``DockingNavigator(params, estimator="recommended")`` plugs one in: a registered name, an
:class:`Estimator` or None (the paper's) goes through :func:`make_estimator`, the one factory
the navigator, ``simulate``, replay, the batch engine and Monte Carlo share. The shipped names
(what the CLI takes; :func:`register_estimator` adds your own):

============== ===========================================================================
paper          the faithful adaptive estimator (6) (IROS 2018), the default
gradient       (6) with the robust options available (gate, bias, projection); all off = paper
rls            recursive least squares with forgetting (ICRA 2019)
mig            multi-innovation forgetting gradient, sliding window (Drones 2023)
ekf            extended Kalman filter on q (options: bias, landmark drift, gate)
recommended    what docs/estimators.md recommends for real sensors: a causal growing-window
               robust fit in information form (bias and drift chosen by BIC, planar-ambiguity
               test, covariance published; constant-velocity fits over windows of time for
               a moving landmark, and for a static one whose odometry drifts), else the EKF
               with range bias, landmark-drift state and innovation gating
============== ===========================================================================

``by_name(k, params).name == k`` for each of them. The modules, from the bottom up:

* :mod:`.base` - the :class:`Estimator` interface and :class:`EstimatorUpdate`;
* :mod:`.paper` - the paper's maths (5), (6), (12) and :class:`PaperEstimator`;
* :mod:`.robust` - :class:`RobustEstimator` (gate, bias, projection) and its building blocks;
* :mod:`.lsq` - the robust least squares: the offline batch fit :func:`fit_landmark` (the
  real-data yardstick) and the per-reading Gauss-Newton of the windowed estimator;
* :mod:`.gradient`, :mod:`.rls`, :mod:`.mig`, :mod:`.ekf`, :mod:`.window`, :mod:`.info` - the
  estimators.

This package imports only ``errors``, ``_validate``, ``_registry``, ``params`` (and
``excitation``, ``controller``) from the rest of rangedock: never the navigator, the simulator,
replay or analysis.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, overload

from .._registry import Registry
from ..errors import ParameterError
from ..params import DockingParams
from .base import Estimator, EstimatorUpdate
from .ekf import KalmanEstimator
from .gradient import GradientEstimator
from .info import InformationEstimator
from .lsq import BatchFit, fit_landmark
from .mig import MultiInnovationEstimator
from .paper import (
    PaperEstimator,
    estimator_update,
    lyapunov,
    lyapunov_series,
    project_onto_ball,
    regression_target,
)
from .rls import RLSEstimator
from .robust import (
    InnovationGate,
    NoiseModel,
    Prepared,
    RobustEstimator,
    biased_regression,
    project_biased,
    range_step_consistent,
)
from .window import WindowedEstimator

__all__ = [
    "Estimator",
    "EstimatorUpdate",
    "PaperEstimator",
    "regression_target",
    "estimator_update",
    "project_onto_ball",
    "lyapunov",
    "lyapunov_series",
    "fit_landmark",
    "BatchFit",
    "GradientEstimator",
    "RLSEstimator",
    "MultiInnovationEstimator",
    "KalmanEstimator",
    "WindowedEstimator",
    "InformationEstimator",
    "RobustEstimator",
    "Prepared",
    "InnovationGate",
    "NoiseModel",
    "biased_regression",
    "project_biased",
    "range_step_consistent",
    "recommended",
    "windowed",
    "make_estimator",
    "by_name",
    "available",
    "register_estimator",
    "RECOMMENDED_OPTIONS",
    "RECOMMENDED_WINDOW_OPTIONS",
    "RECOMMENDED_INFO_OPTIONS",
]

#: The configuration of ``recommended`` (see docs/estimators.md for why each choice).
RECOMMENDED_OPTIONS: dict[str, Any] = {
    "estimate_bias": True,
    "drift": True,
    "drift_std": 0.01,
    "initial_velocity_std": 0.2,
    "initial_bias_std": 0.3,
    "gate_sigmas": 4.0,
    "gate_max_consecutive": 10,
    "range_std": 0.1,
    "odometry_std": 0.01,
    "switch_ratio": 0.0,
    "bias_min_distance": 3.0,
    "max_drift_speed": 0.3,
}


#: The window-fit options of ``recommended`` (see :class:`WindowedEstimator`).
RECOMMENDED_WINDOW_OPTIONS: dict[str, Any] = {
    "window": 1500,
    "min_readings": 30,
    "min_sigma": 0.01,
    "max_std": 0.25,
    "max_bias": 1.0,
    "iterations": 1,
    "restart_every": 100,
    "test_every": 20,
    "test_window": 1000,
    "drift_ratio": 1.5,
    "static_ratio": 1.2,
    "drift_speed": 0.03,
    "static_speed": 0.015,
    "compare": True,
    "compare_readings": 100,
    "compare_clip": 1.0,
    "estimate_bias": True,
}


#: The options of ``recommended``'s own fit (:class:`InformationEstimator`); ``range_std`` also
#: goes to the EKF fallback (it is the sensor's).
RECOMMENDED_INFO_OPTIONS: dict[str, Any] = {
    "range_std": 0.1,
    "refit_growth": 0.5,
    "restart_growth": 2.0,
    "compare_time": 10.0,
    "compare_clip": 1.0,
    "estimate_bias": True,
    "test_drift": True,
    "criterion": "aic",
    "bias_std": 0.3,
}


def recommended(params: DockingParams, **options: Any) -> InformationEstimator:
    """The estimator docs/estimators.md recommends for real sensors.

    A causal robust least-squares fit of the landmark over *all* the readings since the start
    (growing window, recursive information form between exact solves), with the range bias
    and a moving landmark chosen or not by an information criterion, a planar-ambiguity test
    and a covariance published with every estimate (:class:`InformationEstimator`); while the
    landmark moves, a constant-velocity fit over the window of time (1, 2 or 4 x 10 s) whose
    predictions and conditioning are best (while it is static too, when that window's expected
    error beats the static fit's: drifting odometry makes a static landmark walk in its frame);
    while the fit is uninformative or predicts the next
    range worse, the EKF
    (:class:`KalmanEstimator`) with range bias, a constant-velocity landmark-drift state and
    innovation gating at 4 sigma, which also decides the readings the navigator counts as
    accepted. Keywords of :data:`RECOMMENDED_INFO_OPTIONS` go to the fit (``range_std`` to both),
    any other (those of :data:`RECOMMENDED_OPTIONS` or a KalmanEstimator keyword) to the EKF.

    Its :attr:`~Estimator.name` is "recommended" (the name :func:`by_name` and reports use),
    given at construction, not the class's "information". The previous ``recommended`` (a
    sliding window of 1500 readings) is :func:`windowed`.
    """
    info = {k: options.pop(k) for k in list(options) if k in RECOMMENDED_INFO_OPTIONS}
    initial = options.pop("initial_estimate", None)
    ekf = {**RECOMMENDED_OPTIONS, **options}
    if "range_std" in info:
        ekf["range_std"] = info["range_std"]
    fallback = _kalman(params, ekf)
    return InformationEstimator(params, initial, fallback=fallback, name="recommended",
                                **{**RECOMMENDED_INFO_OPTIONS, **info})


def windowed(params: DockingParams, **options: Any) -> WindowedEstimator:
    """The previous ``recommended``: the sliding-window robust fit with the EKF fallback.

    Kept (name "window") as the baseline of ``benchmarks/realdata.py``: a window of 1500
    readings and fixed ratios tuned on RCV sequences 1, 3 and 6. Same keywords as
    :func:`recommended` had: those of :data:`RECOMMENDED_WINDOW_OPTIONS` go to the window fit,
    any other to the EKF.
    """
    window = {k: options.pop(k) for k in list(options) if k in RECOMMENDED_WINDOW_OPTIONS}
    initial = options.pop("initial_estimate", None)
    fallback = _kalman(params, {**RECOMMENDED_OPTIONS, **options})
    return WindowedEstimator(params, initial, fallback=fallback, **{**RECOMMENDED_WINDOW_OPTIONS, **window})


def _split_common(opts: dict[str, Any]) -> dict[str, Any]:
    """Turn the flat CLI-style options (gate_sigmas, range_std, ...) into constructor keywords."""
    opts = dict(opts)
    gate = opts.pop("gate", None)
    sigmas = opts.pop("gate_sigmas", None)
    max_consecutive = opts.pop("gate_max_consecutive", None)
    if gate is None and sigmas is not None:
        gate = InnovationGate(sigmas, 10 if max_consecutive is None else int(max_consecutive))
    elif gate is True:
        gate = InnovationGate()
    elif gate is False:
        gate = None
    noise = opts.pop("noise", None)
    range_std = opts.pop("range_std", None)
    odometry_std = opts.pop("odometry_std", None)
    if noise is None and (range_std is not None or odometry_std is not None):
        base = NoiseModel()
        noise = NoiseModel(
            base.range_std if range_std is None else float(range_std),
            base.odometry_std if odometry_std is None else float(odometry_std),
        )
    if "bias" in opts:
        opts["estimate_bias"] = opts.pop("bias")
    opts["gate"] = gate
    opts["noise"] = noise
    return opts


def _kalman(params: DockingParams, opts: dict[str, Any]) -> KalmanEstimator:
    return KalmanEstimator(params, **_split_common(opts))


def _paper(params: DockingParams, **options: Any) -> Estimator:
    if not options:
        return PaperEstimator(params)
    if set(options) == {"initial_estimate"}:
        return PaperEstimator(params, options["initial_estimate"])
    raise ParameterError(
        f"'paper' is the faithful estimator (6) and takes no options, got {sorted(options)}; "
        "use 'gradient' for (6) with gate/bias/projection options"
    )


#: The registered estimators: name -> builder, called as ``builder(params, **options)``.
_ESTIMATORS: Registry[Callable[..., Estimator]] = Registry(
    "estimator", hint=" (rangedock.estimators.register_estimator adds your own)"
)


_B = TypeVar("_B", bound=Callable[..., Estimator])


@overload
def register_estimator(name: str) -> Callable[[_B], _B]: ...
@overload
def register_estimator(name: str, builder: _B) -> _B: ...


def register_estimator(name: str, builder: _B | None = None) -> _B | Callable[[_B], _B]:
    """Make an estimator known by ``name`` wherever an estimator is chosen by name.

    :func:`make_estimator` and :func:`by_name` then build it, so the navigator
    (``DockingNavigator(params, estimator=name)``), :func:`rangedock.simulate`,
    :func:`rangedock.replay.replay`, the batch engine, :func:`rangedock.analysis.monte_carlo`
    and the CLI's ``--estimator`` take the name.

    Parameters
    ----------
    name : str
        The name; one registered already (the shipped ones included) raises
        :class:`ParameterError`.
    builder : callable, optional
        ``builder(params, **options) -> Estimator``: usually the :class:`Estimator` subclass
        itself, whose ``name`` should be ``name`` (reports show ``estimate.name``, and
        ``by_name(k, params).name == k`` holds for every shipped name). Without it,
        ``register_estimator(name)`` is a decorator for the class or function.

    Returns
    -------
    The builder (or the decorator), unchanged.

    Notes
    -----
    Register at the top level of the script or of a module it imports (not under
    ``if __name__ == "__main__":``): the worker processes of ``executor="processes"`` are
    spawned afresh and re-run the script's top level, so they know the name too (a Dask worker
    knows it only if it imports the registering module). The batch engine flies only the
    estimators with a compiled core (paper, ekf, recommended): ``monte_carlo(engine="auto")``
    flies a user's estimator in the loop engine.
    """
    if builder is None:
        return _ESTIMATORS.register(name)  # type: ignore[return-value]
    _ESTIMATORS.register(name, builder)
    return builder


register_estimator("paper", _paper)
register_estimator("gradient", lambda params, **o: GradientEstimator(params, **_split_common(o)))
register_estimator("rls", lambda params, **o: RLSEstimator(params, **_split_common(o)))
register_estimator("mig", lambda params, **o: MultiInnovationEstimator(params, **_split_common(o)))
register_estimator("ekf", lambda params, **o: _kalman(params, o))
register_estimator("recommended", recommended)


def available() -> list[str]:
    """The names :func:`by_name` (and the CLI's ``--estimator``) accept, in registration order."""
    return _ESTIMATORS.names()


def by_name(name: str, params: DockingParams, **options: Any) -> Estimator:
    """Build an estimator from its registered name.

    Parameters
    ----------
    name : str
        One of :func:`available`: "paper" (default of the CLI), "recommended", "gradient",
        "rls", "mig", "ekf", or one added with :func:`register_estimator`.
    params : DockingParams
    **options
        Keywords of the estimator's class, plus the flat forms ``gate_sigmas``,
        ``gate_max_consecutive``, ``range_std``, ``odometry_std``, ``bias`` (= estimate_bias),
        ``gate=True`` (a 4-sigma gate).

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the known ones), an option the estimator
        does not take, or a builder that does not return an :class:`Estimator`.
    """
    builder = _ESTIMATORS.lookup(name)
    try:
        est = builder(params, **options)
    except TypeError as exc:
        raise ParameterError(f"estimator {name!r}: {exc}") from None
    if not isinstance(est, Estimator):
        raise ParameterError(f"estimator {name!r}: its builder returned a {type(est).__name__}, not an Estimator")
    return est


def make_estimator(spec: Estimator | str | None, params: DockingParams) -> Estimator:
    """The estimator to fly: from a registered name, an instance (used as it is) or None.

    The one factory behind every ``estimator=`` of rangedock: the navigator, ``simulate``,
    replay, the batch engine and Monte Carlo.

    Parameters
    ----------
    spec : str, Estimator or None
        A name of :func:`available` (built by :func:`by_name` with ``params``), an
        :class:`Estimator` (returned as it is: its state is the caller's), or None for the
        paper's estimator (6), ``by_name("paper", params)``.
    params : DockingParams
        What a name is built with.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the registered ones) or anything else than a
        name, an Estimator or None.
    """
    if isinstance(spec, Estimator):
        return spec
    if spec is None:
        return by_name("paper", params)
    if isinstance(spec, str):
        return by_name(spec, params)
    raise ParameterError(
        f"estimator must be a registered name ({', '.join(available())}), an Estimator or None, "
        f"got {type(spec).__name__} {spec!r}"
    )
