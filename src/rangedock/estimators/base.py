"""The interface between the navigator and an estimator of q = p - p*.

:class:`Estimator` is what :class:`~rangedock.navigator.DockingNavigator` drives;
:class:`EstimatorUpdate` is what it gets back for each range. The paper's estimator (6) is
:class:`~rangedock.estimators.paper.PaperEstimator`; the robust ones build on
:class:`~rangedock.estimators.robust.RobustEstimator`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..params import DockingParams

__all__ = ["Estimator", "EstimatorUpdate"]


class EstimatorUpdate(NamedTuple):
    """What an estimator did with one range.

    Attributes
    ----------
    accepted : bool
        False when the estimator refused the reading (an innovation gate, say); the navigator
        then counts a rejection and keeps accumulating the displacement.
    innovation : float
        eps of the update (units depend on the estimator; m^2 for (6)).
    reason : str
        Why a reading was refused ("" when accepted).
    """

    accepted: bool
    innovation: float = 0.0
    reason: str = ""


class Estimator(ABC):
    """Interface between the navigator and an estimator of q = p - p*.

    The navigator calls :meth:`reset` once, then :meth:`update` for every range it accepts,
    with the displacement accumulated since the previous accepted range and the number of
    control steps that displacement spans. Between accepted ranges it reports
    ``estimate + accumulated displacement`` itself, so an estimator only ever sees consistent
    (range, displacement) pairs: zeta = Phi' q_i holds for each of them.

    Besides the abstract members, every estimator has a :attr:`name`, a :attr:`bias` and
    :meth:`options` (with defaults here), which reports and composite estimators read.
    """

    #: Name used by ``rangedock.estimators.by_name``, the CLI and reports.
    name: str = "estimator"

    @property
    @abstractmethod
    def estimate(self) -> NDArray[np.float64]:
        """q_hat at the time of the last accepted range, shape (m,) [m]."""

    @property
    def bias(self) -> float:
        """The estimated range bias [m]; 0 for estimators that do not estimate one."""
        return 0.0

    @property
    def initial_estimate(self) -> NDArray[np.float64] | None:
        """q_hat_0 given to the constructor, shape (m,) [m] (a copy); None when the estimator does not
        keep one. A compiled twin (``rangedock.estimators.compiled.CompiledEstimator``) starts from it
        (from 0 when None). The estimators of this package keep it as ``_initial``."""
        initial = getattr(self, "_initial", None)
        return None if initial is None else np.array(initial, dtype=float)

    @abstractmethod
    def reset(self, initial_estimate: NDArray[np.float64]) -> None:
        """Forget everything; start from q_hat_0 = initial_estimate."""

    def initialize(self, distance: float) -> None:  # noqa: B027 - optional hook
        """Called with the first accepted range (no displacement to pair it with yet)."""

    def restart(self, displacement: NDArray[np.float64], steps: int) -> None:
        """A new pair starts: the vehicle has moved by ``displacement`` over ``steps`` periods since
        the last range this estimator used, but part of that move was dead-reckoned (a displacement
        was lost), so the range no longer pairs with the next one. The gated navigator calls it;
        the next call is :meth:`initialize` with the new pair's first range.

        The default forgets everything but the estimate, ``reset(estimate + displacement)``: right
        for an estimator whose state is the estimate alone (the paper's (6)). One that keeps more
        (readings, a covariance, a bias) overrides it to keep them.
        """
        self.reset(self.estimate + np.asarray(displacement, dtype=float))

    @abstractmethod
    def update(
        self, distance: float, previous_distance: float, displacement: NDArray[np.float64], steps: int
    ) -> EstimatorUpdate:
        """Use range ``distance`` (d_j) paired with ``previous_distance`` (d_i) and Phi = p_j - p_i.

        ``steps`` is j - i, the number of control periods between the two ranges.
        """

    def options(self) -> dict[str, Any]:
        """The options this estimator was built with, for reports; {} when it has none."""
        return {}


class FallbackEstimator(Estimator):
    """Base of the estimators that publish a fit of their own while it is good enough and a
    ``fallback`` estimator's estimate otherwise (:class:`~rangedock.estimators.info.InformationEstimator`,
    :class:`~rangedock.estimators.window.WindowedEstimator`).

    It checks and keeps ``params`` (and its dimension ``m``) and ``fallback``, and reports the
    options named by :attr:`OPTIONS` with the fallback's.
    """

    #: The constructor's options :meth:`options` reports (attributes of the same names).
    OPTIONS: tuple[str, ...] = ()

    def __init__(self, params: DockingParams, fallback: Estimator) -> None:
        if not isinstance(params, DockingParams):
            raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
        if not isinstance(fallback, Estimator):
            raise ParameterError(f"fallback must be an Estimator, got {type(fallback).__name__}")
        self.params = params
        self.m = params.dimension
        self.fallback = fallback

    def options(self) -> dict[str, Any]:
        """The options this estimator was built with (for reports), the fallback's under "fallback"."""
        opts: dict[str, Any] = {k: getattr(self, k) for k in self.OPTIONS}
        opts["fallback"] = {"name": self.fallback.name, **self.fallback.options()}
        return opts

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.options()})"
