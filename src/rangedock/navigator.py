"""Algorithm 1 as a step-by-step navigator: feed a range and a displacement, get a command."""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controller import control, saturate
from .errors import MeasurementError, ParameterError
from .estimators import Estimator, PaperEstimator
from .params import DockingParams

__all__ = ["DockingNavigator", "NavigatorStatus", "StepRecord"]

#: Consecutive rejected readings after which the navigator enters FAULT (default).
DEFAULT_MAX_REJECTIONS = 50
#: Ranges beyond this are physically impossible for a UWB link and rejected (default) [m].
DEFAULT_MAX_DISTANCE = 10_000.0
#: One step's displacement above this many times T U is impossible for a vehicle that flies
#: the commands (default); it is rejected like a non-finite one.
DEFAULT_MAX_STEP_FACTOR = 100.0


class NavigatorStatus(enum.Enum):
    """State of a :class:`DockingNavigator`. Values are readable sentences (as rotorpy does)."""

    WAITING = "Waiting: no valid range received yet; commanding zero velocity"
    RUNNING = "Running: localizing and approaching the landmark"
    DOCKED = "Docked: distance below the terminal distance; hovering (zero command)"
    FAULT = "Fault: too many consecutive rejected readings; commanding zero velocity"


class StepRecord(NamedTuple):
    """What the navigator did in its last call (for logs and tests)."""

    accepted: bool
    reason: str
    innovation: float


_NO_RANGE = StepRecord(True, "no new range", math.nan)


def _finite(x: NDArray[np.float64]) -> bool:
    """All entries finite; one dot product in the common case (nan and inf propagate into it)."""
    if float(x @ x) < math.inf:
        return True
    return bool(np.isfinite(x).all())  # the square overflowed, or something is not finite


class DockingNavigator:
    """Algorithm 1 of Nguyen et al., one control period per call.

    ``start(distance)`` returns the first command; after flying it for one period,
    ``step(distance, displacement)`` updates the estimate with (d_k, phi_{k-1}) by (6) and
    returns the next command (7), saturated by (3).

    Parameters
    ----------
    params : DockingParams
    initial_estimate : array_like, shape (m,), optional
        q_hat_0 [m]; zero by default (as in the paper's simulations).
    estimator : Estimator, optional
        Defaults to :class:`~rangedock.estimator.PaperEstimator`, the faithful (6).
    max_rejections : int
        Consecutive rejected readings after which the status becomes FAULT (latched until
        :meth:`recover`, or until ``recover_after`` good readings). Default 50 (5 s at T = 0.1 s).
    recover_after : int or None
        Accepted readings in a row after which FAULT clears by itself (hysteresis: a single good
        reading between bad ones never clears it). None (default): FAULT stays until
        :meth:`recover`.
    max_distance : float
        Ranges above this are physically impossible and rejected [m]. Default 10 km.
    max_displacement : float or None
        A displacement longer than this is impossible and rejected like a non-finite one
        (dead reckoning with the command instead) [m]. Default 100 T U; ``math.inf`` turns the
        check off (log replay, where one step may span a long gap).

    Notes
    -----
    *Bad readings.* A distance that is NaN, infinite, negative or above ``max_distance``, or a
    displacement that is not finite, is rejected and counted in :attr:`rejections`; the command stays finite and within
    U. The UAV moved all the same, so a rejected distance keeps its displacement: the estimate
    is propagated by it, and the next accepted distance is paired with the displacement
    accumulated since the last accepted one (zeta = Phi' q_j holds for any such pair). A
    non-finite displacement cannot be accumulated: the estimate is then propagated by the
    commanded displacement T u_bar instead and the next accepted distance starts a new pair
    (no update with an unknown regressor).

    *No new range.* ``distance=None`` means the range sensor has not produced a reading this
    period (it is slower than the control loop): the displacement is accumulated as for a
    rejected distance, but nothing is counted as a rejection and the FAULT counter is left alone.

    *Wrong shapes and types* are programming errors and raise :class:`MeasurementError`.
    """

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        estimator: Estimator | None = None,
        max_rejections: int = DEFAULT_MAX_REJECTIONS,
        max_distance: float = DEFAULT_MAX_DISTANCE,
        recover_after: int | None = None,
        max_displacement: float | None = None,
    ) -> None:
        if not isinstance(params, DockingParams):
            raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
        if isinstance(max_rejections, bool) or not isinstance(max_rejections, (int, np.integer)) or max_rejections < 1:
            raise ParameterError(f"max_rejections must be an integer >= 1, got {max_rejections!r}")
        self.params = params
        self.max_rejections = int(max_rejections)
        if recover_after is not None and (
            isinstance(recover_after, bool) or not isinstance(recover_after, (int, np.integer)) or recover_after < 1
        ):
            raise ParameterError(f"recover_after must be an integer >= 1 or None, got {recover_after!r}")
        self.recover_after = None if recover_after is None else int(recover_after)
        if not (isinstance(max_distance, (int, float, np.integer, np.floating)) and max_distance > 0):
            raise ParameterError(f"max_distance must be a number > 0 [m], got {max_distance!r}")
        self.max_distance = float(max_distance)
        if max_displacement is None:
            max_displacement = DEFAULT_MAX_STEP_FACTOR * params.step_length
        if not (isinstance(max_displacement, (int, float, np.integer, np.floating)) and max_displacement > 0):
            raise ParameterError(f"max_displacement must be a number > 0 [m], got {max_displacement!r}")
        self._max_step2 = float(max_displacement) ** 2
        self._shape = (params.dimension,)
        self._zeros = np.zeros(params.dimension)
        self._zeros.setflags(write=False)
        self._samples = params.excitation.samples
        self._n_samples = params.excitation.period
        self._terminal_distance = params.terminal_distance
        m = params.dimension
        if initial_estimate is None:
            q0 = np.zeros(m)
        else:
            q0 = self._vector(initial_estimate, "initial_estimate")
            if not np.all(np.isfinite(q0)):
                raise ParameterError(f"initial_estimate must be finite, got {q0}")
        self._initial_estimate = q0
        self.estimator: Estimator = estimator if estimator is not None else PaperEstimator(params)
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the state before :meth:`start` (initial estimate, no readings)."""
        self.estimator.reset(self._initial_estimate.copy())
        self._k = 0
        self._last_distance: float | None = None
        self._paired = False  # True while the last accepted range can be paired with the next
        self._accumulated = self._zeros
        self._steps_since = 0
        self._command = self._zeros
        self._status = NavigatorStatus.WAITING
        self._consecutive = 0
        self._good_in_fault = 0
        self.rejections = 0
        self.last = StepRecord(True, "", 0.0)
        self._started = False

    @property
    def estimate(self) -> NDArray[np.float64]:
        """q_hat_k: UAV position minus landmark position, as currently estimated [m] (a copy)."""
        return self.estimator.estimate + self._accumulated

    @property
    def status(self) -> NavigatorStatus:
        return self._status

    @property
    def docked(self) -> bool:
        """True once the distance fell below the terminal distance (Algorithm 1, line 3)."""
        return self._status is NavigatorStatus.DOCKED

    @property
    def command(self) -> NDArray[np.float64]:
        """The last command returned, u_bar [m/s]."""
        return self._command.copy()

    @property
    def step_index(self) -> int:
        """k, the number of steps since :meth:`start` (the index of sigma_k in use)."""
        return self._k

    @property
    def consecutive_rejections(self) -> int:
        return self._consecutive

    def recover(self) -> None:
        """Leave FAULT and resume navigating with the current estimate (an operator's decision)."""
        if self._status is NavigatorStatus.FAULT:
            self._consecutive = 0
            self._good_in_fault = 0
            self._status = NavigatorStatus.RUNNING if self._last_distance is not None else NavigatorStatus.WAITING

    # -- the loop of Algorithm 1 ------------------------------------------------------------
    def start(self, distance: float | None) -> NDArray[np.float64]:
        """Initialization of Algorithm 1 with the first distance d_0; returns u_bar_0 [m/s].

        ``None`` (no reading yet) leaves the navigator WAITING without counting a rejection.
        """
        if self._started:
            raise MeasurementError("start() was already called; call reset() first to start again")
        self._started = True
        if distance is None:
            self.last = StepRecord(True, "no new range", math.nan)
            return self._next_command()
        d = self._scalar(distance)
        if 0.0 <= d <= self.max_distance:
            self._accept_first(d)
        else:
            self._reject(f"invalid distance {d!r}")
        return self._next_command()

    def step(self, distance: float | None, displacement: ArrayLike) -> NDArray[np.float64]:
        """One pass of the while-loop of Algorithm 1.

        Parameters
        ----------
        distance : float or None
            d_k, measured after the move [m]; None when no new range arrived this period.
        displacement : array_like, shape (m,)
            phi_{k-1}, the odometry of the move just made [m].

        Returns
        -------
        u_bar : ndarray, shape (m,)
            The next velocity command [m/s], ||u_bar|| <= U, never NaN.
        """
        # Absurd but finite readings can overflow on the way to a rejection; the guards below
        # handle the result, so numpy's overflow warnings would only be noise (or, with
        # warnings as errors, an exception in flight).
        with np.errstate(over="ignore", invalid="ignore"):
            return self._step(distance, displacement)

    def _step(self, distance: float | None, displacement: ArrayLike) -> NDArray[np.float64]:
        if not self._started:
            raise MeasurementError("call start(distance) before step()")
        d = None if distance is None else self._scalar(distance)
        phi = self._vector(displacement, "displacement")
        self._k += 1
        if self._status is NavigatorStatus.DOCKED:
            # Algorithm 1 has left its loop: hover, whatever arrives.
            return self._next_command()
        phi2 = float(phi @ phi)
        if not phi2 <= self._max_step2:  # also catches nan and inf
            # The move is unknown: dead-reckon with what was commanded and break the pair.
            self._accumulated = self._accumulated + self.params.period * self._command
            self._paired = False
            self._reject("non-finite displacement" if not _finite(phi) else "impossible displacement")
            return self._next_command()
        self._accumulated = self._accumulated + phi
        self._steps_since += 1
        if d is None:
            self.last = _NO_RANGE
            return self._next_command()
        if not 0.0 <= d <= self.max_distance:  # False for nan and inf too
            self._reject(f"invalid distance {d!r}")
            return self._next_command()
        if not self._paired:
            self._accept_first(d)
            return self._next_command()
        estimator = self.estimator
        before = estimator.estimate.copy()
        result = estimator.update(d, self._last_distance, self._accumulated, self._steps_since)  # type: ignore[arg-type]
        if not result.accepted:
            self._reject(result.reason or "rejected by the estimator")
            return self._next_command()
        if not _finite(estimator.estimate):
            # Overflow from an absurd but finite pair of readings: undo it, as a rejection.
            estimator.reset(before)
            self._reject("update overflowed")
            return self._next_command()
        self._accept(d, result.innovation)
        return self._next_command()

    # -- helpers --------------------------------------------------------------------------
    def _accept_first(self, d: float) -> None:
        # Fold the dead-reckoned displacement into the estimator's state: a new pair starts here.
        self.estimator.reset(self.estimator.estimate + self._accumulated)
        self.estimator.initialize(d)
        self._accept(d, 0.0)

    def _accept(self, d: float, innovation: float) -> None:
        self._last_distance = d
        self._paired = True
        self._accumulated = self._zeros
        self._steps_since = 0
        self._consecutive = 0
        self.last = StepRecord(True, "", innovation)
        if self._status is NavigatorStatus.FAULT and self.recover_after is not None:
            # Hysteresis: FAULT is entered after max_rejections bad readings in a row and left
            # only after recover_after good ones in a row, so a marginal sensor cannot flap.
            self._good_in_fault += 1
            if self._good_in_fault >= self.recover_after:
                self._good_in_fault = 0
                self._status = NavigatorStatus.RUNNING
        if self._status is NavigatorStatus.WAITING:
            self._status = NavigatorStatus.RUNNING
        if self._status is NavigatorStatus.RUNNING and d < self._terminal_distance:
            self._status = NavigatorStatus.DOCKED

    def _reject(self, reason: str) -> None:
        self.rejections += 1
        self._consecutive += 1
        self._good_in_fault = 0
        self.last = StepRecord(False, reason, math.nan)
        if self._consecutive >= self.max_rejections and self._status is not NavigatorStatus.DOCKED:
            self._status = NavigatorStatus.FAULT

    def _next_command(self) -> NDArray[np.float64]:
        p = self.params
        if self._status is not NavigatorStatus.RUNNING or self._last_distance is None:
            self._command = self._zeros
            return self._zeros.copy()
        estimate = self.estimator.estimate
        if self._accumulated is not self._zeros:
            estimate = estimate + self._accumulated
        u = control(
            estimate,
            self._last_distance,
            self._samples[self._k % self._n_samples],
            p.control_gain,
            p.excitation_gain,
            excitation_limit=p.excitation_limit,
            docking_offset=p.docking_offset,
        )
        u_bar, _ = saturate(u, p.max_speed)
        if not _finite(u_bar):
            # Cannot happen with finite state; kept as the last line of defence on a vehicle.
            self._status = NavigatorStatus.FAULT
            u_bar = self._zeros
        self._command = u_bar
        return u_bar.copy()

    @staticmethod
    def _scalar(value: object) -> float:
        if type(value) is float:
            return value  # type: ignore[return-value]
        if isinstance(value, (bool, np.bool_)):
            raise MeasurementError(f"distance must be a real number, got {value!r}")
        if isinstance(value, (int, float, np.integer, np.floating)):
            return float(value)
        if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
            return float(value)
        raise MeasurementError(f"distance must be a real scalar [m], got {type(value).__name__} {value!r}")

    def _vector(self, value: ArrayLike, name: str) -> NDArray[np.float64]:
        m = self.params.dimension
        if type(value) is np.ndarray and value.dtype.char == "d" and value.shape == self._shape:
            return value  # the fast path: never modified in place, only read
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            raise MeasurementError(f"{name} must be an array of shape ({m},), got {value!r}") from None
        if arr.dtype.kind not in "iuf":
            raise MeasurementError(f"{name} must hold real numbers, got dtype {arr.dtype}")
        if arr.shape != (m,):
            raise MeasurementError(f"{name} must have shape ({m},) [m], got shape {arr.shape}")
        return arr.astype(float)
