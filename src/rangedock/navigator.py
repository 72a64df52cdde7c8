"""Algorithm 1 as a step-by-step navigator: feed a range and a displacement, get a command."""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validate as check
from .controller import control, saturate
from .errors import MeasurementError, ParameterError
from .estimators import Estimator, make_estimator
from .gate import REJECTION_KINDS, RangeGate
from .params import DockingParams

__all__ = ["DockingNavigator", "NavigatorStatus", "StepRecord", "RejectedRange", "timeout_periods", "DEFAULT_GATE"]

#: Consecutive rejected readings after which the navigator enters FAULT (default).
DEFAULT_MAX_REJECTIONS = 50
#: Ranges beyond this are physically impossible for a UWB link and rejected (default) [m].
DEFAULT_MAX_DISTANCE = 10_000.0
#: One step's displacement above this many times T U is impossible for a vehicle that flies
#: the commands (default); it is rejected like a non-finite one.
DEFAULT_MAX_STEP_FACTOR = 100.0
#: Seconds without an accepted range after which a RUNNING navigator enters FAULT (default).
#: Why 5 s: a UWB range normally arrives every period (T = 0.1 s), and dead-reckoning on odometry
#: for a second or two is harmless, but the shipped ``fig2d_realistic`` sensor has 2 s dropout
#: bursts (real RCV recordings have gaps of 2 s and more at 0.007 bursts/s) and a slow sensor
#: (``RangeRate``, about 6 Hz on RCV) leaves several empty periods between readings; 5 s clears
#: those with a margin, matches DEFAULT_MAX_REJECTIONS (50 periods at T = 0.1 s, so a sensor that
#: answers garbage and one that stops answering fault after the same time), and at U = 0.75 m/s
#: bounds the dead-reckoned flight to 3.75 m, over which the odometry errors of docs/sensors.md
#: (2 % scale, a few cm/s of drift) stay at decimetres.
DEFAULT_RANGE_TIMEOUT = 5.0
#: The physics gate a navigator gets unless told otherwise: a real UWB module and optical-flow
#: odometry (:class:`~rangedock.gate.RangeGate`'s defaults).
DEFAULT_GATE = RangeGate()


class NavigatorStatus(enum.Enum):
    """State of a :class:`DockingNavigator`. Values are readable sentences (as rotorpy does)."""

    WAITING = "Waiting: no valid range received yet; commanding zero velocity"
    RUNNING = "Running: localizing and approaching the landmark"
    DOCKED = "Docked: distance below the terminal distance; hovering (zero command)"
    FAULT = (
        "Fault: too many consecutive rejected readings, or no accepted range within the range "
        "timeout (see fault_reason); commanding zero velocity"
    )


class StepRecord(NamedTuple):
    """What the navigator did in its last call (for logs and tests)."""

    accepted: bool
    reason: str
    innovation: float


_NO_RANGE = StepRecord(True, "no new range", math.nan)


class RejectedRange(NamedTuple):
    """Pass as the distance when your own pre-processing found the reading invalid.

    The navigator treats it as a rejected distance (counted in ``rejections`` and towards
    ``max_rejections``, its displacement kept) and records ``reason`` in ``last.reason``.
    :class:`~rangedock.onboard.PlanarDockingLoop` uses it for a range shorter than the height.
    ``kind`` is the reason it is counted under in ``rejection_counts``
    (:data:`rangedock.gate.REJECTION_KINDS`; default "caller").
    """

    reason: str
    kind: str = "caller"


def _kind(rejected: RejectedRange) -> str:
    kind = getattr(rejected, "kind", "caller")
    return kind if kind in REJECTION_KINDS else "caller"


def _finite(x: NDArray[np.float64]) -> bool:
    """All entries finite; one dot product in the common case (nan and inf propagate into it)."""
    if float(x @ x) < math.inf:
        return True
    return bool(np.isfinite(x).all())  # the square overflowed, or something is not finite


class _Supervisor:
    """The navigator's status and why: what each period's reading did to it, and nothing else.

    WAITING -> RUNNING at the first accepted range; RUNNING -> DOCKED at an accepted range below
    the terminal distance that may dock; -> FAULT after ``max_rejections`` rejected readings in
    a row, or ``timeout_periods`` periods without an accepted range while RUNNING, or a command
    that is not finite. FAULT is latched: :meth:`recover` (the operator) or ``recover_after``
    accepted readings in a row (hysteresis) leave it. DOCKED is left only by :meth:`reset`.
    It never sees an estimate or a command; the navigator counts the rejections by reason.
    """

    __slots__ = ("max_rejections", "recover_after", "terminal_distance", "period", "range_timeout",
                 "timeout_periods", "status", "reason", "consecutive", "good_in_fault", "without_range")

    def __init__(self, max_rejections: int, recover_after: int | None, terminal_distance: float,
                 period: float) -> None:
        self.max_rejections = max_rejections
        self.recover_after = recover_after
        self.terminal_distance = terminal_distance
        self.period = period
        self.range_timeout = math.inf
        self.timeout_periods = math.inf
        self.reset()

    def reset(self) -> None:
        self.status = NavigatorStatus.WAITING
        self.reason = ""  # why FAULT was entered (kept, but only reported, while in FAULT)
        self.consecutive = 0  # rejected readings in a row
        self.good_in_fault = 0  # accepted readings in a row while in FAULT (for recover_after)
        self.without_range = 0  # periods since the last accepted range (for the range timeout)

    def accepted(self, d: float, may_dock: bool) -> None:
        """A range d [m] was accepted (``may_dock``: it agrees with the one before it)."""
        self.consecutive = 0
        self.without_range = 0
        status = self.status
        if status is NavigatorStatus.FAULT and self.recover_after is not None:
            # Hysteresis: FAULT is entered after max_rejections bad readings in a row and left
            # only after recover_after good ones in a row, so a marginal sensor cannot flap.
            self.good_in_fault += 1
            if self.good_in_fault >= self.recover_after:
                self.good_in_fault = 0
                status = NavigatorStatus.RUNNING
        if status is NavigatorStatus.WAITING:
            status = NavigatorStatus.RUNNING
        if status is not NavigatorStatus.FAULT:
            self.reason = ""
        if status is NavigatorStatus.RUNNING and d < self.terminal_distance and may_dock:
            status = NavigatorStatus.DOCKED
        self.status = status

    def rejected(self, reason: str) -> None:
        """A reading (or its displacement) was rejected, for ``reason``."""
        self.consecutive += 1
        self.good_in_fault = 0
        if self.status is NavigatorStatus.DOCKED or self.status is NavigatorStatus.FAULT:
            return
        if self.consecutive >= self.max_rejections:
            self.fault(f"{self.consecutive} consecutive rejected readings (last: {reason})")
        else:
            self.check_timeout()

    def check_timeout(self) -> None:
        """FAULT if RUNNING and ``timeout_periods`` periods have passed without an accepted range."""
        if self.without_range >= self.timeout_periods and self.status is NavigatorStatus.RUNNING:
            self.fault(
                f"range timeout: no accepted range for {self.without_range * self.period:g} s "
                f"({self.without_range} periods; range_timeout = {self.range_timeout:g} s)"
            )

    def fault(self, reason: str) -> None:
        self.status = NavigatorStatus.FAULT
        self.good_in_fault = 0
        self.reason = reason

    def recover(self, has_range: bool) -> None:
        """Leave FAULT (to RUNNING, or WAITING without a range yet), the counters from zero."""
        if self.status is NavigatorStatus.FAULT:
            self.consecutive = 0
            self.good_in_fault = 0
            self.without_range = 0
            self.reason = ""
            self.status = NavigatorStatus.RUNNING if has_range else NavigatorStatus.WAITING


class _Anchor:
    """The last accepted range, the anchor of the next pair, and what was measured since it; with
    the physics gate's memory (:mod:`rangedock.gate`) of the readings it refused since then.

    (5) pairs a range with an earlier one over the displacement Phi measured between them. Kept
    here: that earlier range (``distance``), Phi (``accumulated``) and the periods it spans
    (``steps``); whether the next range can pair with it (``paired``: no unknown move since) and
    whether it has reached the estimator (not ``pending``: with the gate, a range does only once
    the next one agrees with it); and the chain of refused readings that may outvote it.
    """

    __slots__ = ("period", "dimension", "zeros", "gain", "distance", "paired", "pending", "accumulated", "steps",
                 "candidate")

    def __init__(self, period: float, dimension: int, zeros: NDArray[np.float64]) -> None:
        self.period = period
        self.dimension = dimension
        self.zeros = zeros
        # the noise gain dd/dr of the anchor (1 but for reduced distances: PlanarDockingLoop)
        self.gain = 1.0
        self.reset()

    def reset(self) -> None:
        self.distance: float | None = None
        self.paired = False
        self.pending = False
        self.accumulated = self.zeros
        self.steps = 0
        #: [d, displacement since, steps since, readings it agreed with, noise gain] of the last
        #: refused reading, or None
        self.candidate: list | None = None

    def accepted(self, d: float, gain: float) -> None:
        """d [m], of noise gain ``gain``, is the new anchor."""
        self.distance = d
        self.gain = gain
        self.paired = True
        self.accumulated = self.zeros
        self.steps = 0

    def moved(self, displacement: NDArray[np.float64]) -> None:
        self.accumulated = self.accumulated + displacement
        self.steps += 1
        candidate = self.candidate
        if candidate is not None:
            candidate[1] = candidate[1] + displacement
            candidate[2] += 1

    def lost(self, dead_reckoned: NDArray[np.float64]) -> None:
        """The move is unknown: dead-reckon it and break the pair."""
        self.accumulated = self.accumulated + dead_reckoned
        self.paired = False
        self.candidate = None

    def judge(self, gate: RangeGate, d: float, gain: float) -> None | str | NDArray[np.float64]:
        """The gate on a paired reading d [m] of noise gain ``gain``.

        None: d agrees with the anchor. A str: d is refused (why), and joins the chain of refused
        readings. An array: d is the ``confirm``-th reading in a row to agree with the refused one
        before it (the second, for a ``pending`` anchor): that refused reading is the anchor now,
        paired with d, and the array is the displacement from the old anchor to it, by which the
        estimate moves (the estimate dead-reckoned to the new anchor).
        """
        T, m, acc = self.period, self.dimension, self.accumulated
        last: float = self.distance  # type: ignore[assignment]
        band = gate.band(math.sqrt(float(acc @ acc)), self.steps, T, m, max(gain, self.gain))
        if abs(d - last) <= band:
            self.candidate = None
            return None
        candidate = self.candidate
        agreeing = 0
        if candidate is not None:
            c_d, c_acc, c_steps, c_agree, c_gain = candidate
            if abs(d - c_d) <= gate.band(math.sqrt(float(c_acc @ c_acc)), c_steps, T, m, max(gain, c_gain)):
                agreeing = c_agree + 1
                if agreeing + 1 >= (2 if self.pending else gate.confirm):
                    shift: NDArray[np.float64] = acc - c_acc
                    self.distance, self.accumulated, self.steps, self.gain = c_d, c_acc, c_steps, c_gain
                    self.pending = True
                    self.candidate = None
                    return shift
        self.candidate = [d, self.zeros, 0, agreeing, gain]
        return (f"ruled out by the physics gate: |{d:.6g} - {last:.6g}| m > {band:.3g} m possible over "
                f"the {math.sqrt(float(acc @ acc)):.3g} m measured since")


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
    estimator : Estimator, str or None
        An :class:`~rangedock.estimators.Estimator`, or a registered name ("paper",
        "recommended", "rls", ...; see ``rangedock.estimators.available()``), built with
        ``params`` by :func:`rangedock.estimators.make_estimator`. Default None:
        :class:`~rangedock.estimators.PaperEstimator`, the faithful (6).
    max_rejections : int
        Consecutive rejected readings after which the status becomes FAULT (latched until
        :meth:`recover`, or until ``recover_after`` good readings). Default 50 (5 s at T = 0.1 s).
    gate : RangeGate or None
        The physics gate (:mod:`rangedock.gate`): a reading at or below the sensor's floor, or
        one that the triangle inequality rules out over the displacement measured since the
        last accepted range, is rejected (counted in :attr:`rejection_counts` by reason), never
        given to the estimator, and never docks; the first reading of a pair reaches the
        estimator only once the next one agrees with it, and DOCKED needs a reading that agrees
        with the one before. Default :data:`DEFAULT_GATE` (a real UWB module and optical flow;
        :meth:`RangeGate.from_sensors` makes one from a scenario's sensor models). None:
        Algorithm 1 exactly as the paper states it (every finite, non-negative reading is
        used; :func:`rangedock.simulate` and the batch engine fly it so).
    range_timeout : float
        Seconds without an accepted range after which a RUNNING navigator enters FAULT and
        commands zero (latched like ``max_rejections``; :attr:`fault_reason` says
        "range timeout: no accepted range for X s"). Counted in control periods,
        ceil(range_timeout / T), over every period since the last accepted range: periods with
        no reading (``distance=None``) and periods with a rejected one alike. Default 5 s.
        ``math.inf`` turns it off. Not counted while WAITING (no range yet: already commanding
        zero) or DOCKED (hovering). Why 5 s: see :data:`DEFAULT_RANGE_TIMEOUT`.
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
    *Bad readings.* A distance that is NaN, infinite, negative (with the gate: at or below its
    floor), above ``max_distance`` or ruled out by the physics gate (or a
    :class:`RejectedRange`), or a displacement that is not finite (whatever
    ``max_displacement``) or longer than ``max_displacement``, is rejected and counted in
    :attr:`rejections` and, by reason, in :attr:`rejection_counts`; the command stays finite
    and within U. The UAV moved all the same, so a
    rejected distance keeps its displacement: the estimate is propagated by it, and the next
    accepted distance is paired with the displacement accumulated since the last accepted one
    (zeta = Phi' q_j holds for any such pair). A non-finite displacement cannot be accumulated:
    the estimate is then propagated by the commanded displacement T u_bar instead and the next
    accepted distance starts a new pair (no update with an unknown regressor).

    *No new range.* ``distance=None`` means the range sensor has not produced a reading this
    period (it is slower than the control loop): the displacement is accumulated as for a
    rejected distance, but nothing is counted as a rejection and the ``max_rejections`` counter
    is left alone; the period does count towards ``range_timeout``.

    *Stopping.* FAULT (after ``max_rejections`` rejections in a row, or ``range_timeout``
    without an accepted range) commands zero velocity; readings are still processed, so the
    estimate stays current. It clears with :meth:`recover`, with ``recover_after`` accepted
    readings in a row, or with :meth:`reset` (back to the start). DOCKED hovers (zero command)
    until :meth:`reset`.

    *Wrong shapes and types* are programming errors and raise :class:`MeasurementError`.
    """

    def __init__(
        self,
        params: DockingParams,
        initial_estimate: ArrayLike | None = None,
        *,
        estimator: Estimator | str | None = None,
        max_rejections: int = DEFAULT_MAX_REJECTIONS,
        max_distance: float = DEFAULT_MAX_DISTANCE,
        recover_after: int | None = None,
        max_displacement: float | None = None,
        range_timeout: float = DEFAULT_RANGE_TIMEOUT,
        gate: RangeGate | None = DEFAULT_GATE,
    ) -> None:
        if not isinstance(params, DockingParams):
            raise ParameterError(f"params must be a DockingParams, got {type(params).__name__}")
        self.params = params
        if recover_after is not None:
            recover_after = check.count(recover_after, "recover_after (or None)")
        self._supervisor = _Supervisor(check.count(max_rejections, "max_rejections"), recover_after,
                                       params.terminal_distance, params.period)
        self.max_distance = _limit(max_distance, "max_distance", "[m]")
        if max_displacement is None:
            max_displacement = DEFAULT_MAX_STEP_FACTOR * params.step_length
        self._max_step2 = _limit(max_displacement, "max_displacement", "[m]") ** 2
        self.range_timeout = range_timeout  # type: ignore[assignment]
        if gate is not None and not isinstance(gate, RangeGate):
            raise ParameterError(f"gate must be a rangedock.gate.RangeGate or None, got {type(gate).__name__}")
        self.gate = gate
        #: True when the distances are reduced from raw ranges by a caller that applies the
        #: sensor's floor to the raw range itself (:class:`~rangedock.onboard.PlanarDockingLoop`:
        #: a planar 0 is a vehicle right above the landmark, not a sensor without a distance).
        self.reduced = False
        # the noise gain of the reading being stepped (start/step's noise_gain)
        self._gain_next = 1.0
        self._shape = (params.dimension,)
        self._zeros = np.zeros(params.dimension)
        self._zeros.setflags(write=False)
        self._anchor = _Anchor(params.period, params.dimension, self._zeros)
        self._samples = params.excitation.samples
        self._n_samples = params.excitation.period
        self._terminal_distance = params.terminal_distance
        m = params.dimension
        if initial_estimate is None:
            q0 = np.zeros(m)
        else:
            q0 = _vector(initial_estimate, self._shape, "initial_estimate")
            q0 = check.vector(q0, m, "initial_estimate [m]", max_norm=check.MAX_LENGTH).copy()
        self._initial_estimate = q0
        self.estimator: Estimator = make_estimator(estimator, params)
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the state before :meth:`start` (initial estimate, no readings)."""
        self.estimator.reset(self._initial_estimate.copy())
        self._k = 0
        self._command = self._zeros
        self._supervisor.reset()
        self._anchor.reset()
        self.rejections = 0
        #: Rejected readings by reason (:data:`rangedock.gate.REJECTION_KINDS`).
        self.rejection_counts: dict[str, int] = dict.fromkeys(REJECTION_KINDS, 0)
        #: Times the gate replaced its anchor by readings that agreed with each other.
        self.anchor_replacements = 0
        self.last = StepRecord(True, "", 0.0)
        self._started = False
        self._fed = False  # the estimator has used a range since the reset

    @property
    def estimate(self) -> NDArray[np.float64]:
        """q_hat_k: UAV position minus landmark position, as currently estimated [m] (a copy)."""
        return self.estimator.estimate + self._anchor.accumulated

    @property
    def status(self) -> NavigatorStatus:
        return self._supervisor.status

    @property
    def docked(self) -> bool:
        """True once the distance fell below the terminal distance (Algorithm 1, line 3)."""
        return self._supervisor.status is NavigatorStatus.DOCKED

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
        return self._supervisor.consecutive

    @property
    def max_rejections(self) -> int:
        """Rejected readings in a row that enter FAULT (read-only)."""
        return self._supervisor.max_rejections

    @property
    def recover_after(self) -> int | None:
        """Accepted readings in a row that leave FAULT by themselves (None: never; read-only)."""
        return self._supervisor.recover_after

    @property
    def range_timeout(self) -> float:
        """Seconds without an accepted range before FAULT (``math.inf``: never); settable."""
        return self._supervisor.range_timeout

    @range_timeout.setter
    def range_timeout(self, seconds: float) -> None:
        sup = self._supervisor
        sup.range_timeout = _limit(seconds, "range_timeout", "[s]")
        sup.timeout_periods = timeout_periods(sup.range_timeout, self.params.period)

    @property
    def fault_reason(self) -> str:
        """Why the navigator is in FAULT ("" when it is not): "N consecutive rejected readings
        (last: ...)" or "range timeout: no accepted range for X s"."""
        return self._supervisor.reason if self._supervisor.status is NavigatorStatus.FAULT else ""

    def recover(self) -> None:
        """Leave FAULT and resume navigating with the current estimate (an operator's decision).

        The rejection counter and the range-timeout clock start again from zero.
        """
        self._supervisor.recover(self._anchor.distance is not None)

    # -- the loop of Algorithm 1 ------------------------------------------------------------
    def start(self, distance: float | RejectedRange | None, *, noise_gain: float = 1.0) -> NDArray[np.float64]:
        """Initialization of Algorithm 1 with the first distance d_0; returns u_bar_0 [m/s].

        ``None`` (no reading yet) leaves the navigator WAITING without counting a rejection; a
        :class:`RejectedRange` is counted as one. ``noise_gain`` as in :meth:`step`.
        """
        self._gain_next = _noise_gain(noise_gain)
        if self._started:
            raise MeasurementError("start() was already called; call reset() first to start again")
        self._started = True
        if distance is None:
            self.last = StepRecord(True, "no new range", math.nan)
            return self._next_command()
        if isinstance(distance, RejectedRange):
            self._reject(str(distance.reason), _kind(distance))
            return self._next_command()
        d = _distance(distance)
        if self._usable(d):
            self._accept_first(d)
        return self._next_command()

    def step(self, distance: float | RejectedRange | None, displacement: ArrayLike, *,
             noise_gain: float = 1.0) -> NDArray[np.float64]:
        """One pass of the while-loop of Algorithm 1.

        Parameters
        ----------
        distance : float, RejectedRange or None
            d_k, measured after the move [m]; None when no new range arrived this period;
            a :class:`RejectedRange` when the caller already found the reading invalid.
        displacement : array_like, shape (m,)
            phi_{k-1}, the odometry of the move just made [m].
        noise_gain : float
            How much the range sensor's noise is amplified in ``distance`` (>= 1): dd/dr = r / d
            for a planar distance d reduced from a 3D range r. The physics gate widens its noise
            term by the larger of this reading's gain and its anchor's (1: a distance as measured).

        Returns
        -------
        u_bar : ndarray, shape (m,)
            The next velocity command [m/s], ||u_bar|| <= U, never NaN.
        """
        # Absurd but finite readings can overflow on the way to a rejection; the guards below
        # handle the result, so numpy's overflow warnings would only be noise (or, with
        # warnings as errors, an exception in flight).
        self._gain_next = _noise_gain(noise_gain)
        with np.errstate(over="ignore", invalid="ignore"):
            return self._step(distance, displacement)

    def _step(self, distance: float | RejectedRange | None, displacement: ArrayLike) -> NDArray[np.float64]:
        if not self._started:
            raise MeasurementError("call start(distance) before step()")
        invalid = distance if isinstance(distance, RejectedRange) else None
        d = None if distance is None or invalid is not None else _distance(distance)
        phi = _vector(displacement, self._shape, "displacement")
        self._k += 1
        supervisor, anchor = self._supervisor, self._anchor
        if supervisor.status is NavigatorStatus.DOCKED:
            # Algorithm 1 has left its loop: hover, whatever arrives.
            return self._next_command()
        if anchor.distance is not None:
            supervisor.without_range += 1  # reset by the next accepted range
        phi2 = float(phi @ phi)
        # phi2 is nan or inf for a non-finite displacement (and for one whose square overflows,
        # over 1e154 m): never a length, whatever max_displacement (inf for log replay) says.
        if not phi2 <= self._max_step2 or phi2 == math.inf:
            # The move is unknown: dead-reckon with what was commanded and break the pair.
            anchor.lost(self.params.period * self._command)
            self._reject("non-finite displacement" if not _finite(phi) else "impossible displacement", "displacement")
            return self._next_command()
        anchor.moved(phi)
        if invalid is not None:
            self._reject(str(invalid.reason), _kind(invalid))
            return self._next_command()
        if d is None:
            self.last = _NO_RANGE
            supervisor.check_timeout()
            return self._next_command()
        if not self._usable(d):
            return self._next_command()
        if not anchor.paired:
            self._accept_first(d)
            return self._next_command()
        if self.gate is not None and not self._gate(d):
            return self._next_command()
        estimator = self.estimator
        if anchor.pending:
            # the anchor has been confirmed by this reading: only now does it reach the estimator
            estimator.initialize(anchor.distance)  # type: ignore[arg-type]
            anchor.pending = False
            self._fed = True
        before = estimator.estimate.copy()
        result = estimator.update(d, anchor.distance, anchor.accumulated, anchor.steps)  # type: ignore[arg-type]
        if not result.accepted:
            self._reject(result.reason or "rejected by the estimator", "estimator")
            return self._next_command()
        if not _finite(estimator.estimate):
            # Overflow from an absurd but finite pair of readings: undo it, as a rejection.
            estimator.reset(before)
            self._reject("update overflowed", "estimator")
            return self._next_command()
        self._accept(d, result.innovation)
        return self._next_command()

    # -- helpers --------------------------------------------------------------------------
    def _usable(self, d: float) -> bool:
        """Whether d can be a distance at all; if not, it is rejected and counted."""
        gate = self.gate
        floor = 0.0 if gate is None or self.reduced else gate.floor
        if d != d or d == math.inf or d == -math.inf:
            self._reject(f"invalid distance {d!r}", "not finite")
        elif d < floor or (gate is not None and not self.reduced and d <= floor):
            self._reject(f"invalid distance {d!r}: at or below the sensor's floor ({floor:g} m)", "floor")
        elif d > self.max_distance:
            self._reject(f"invalid distance {d!r}: above max_distance ({self.max_distance:g} m)", "too far")
        else:
            return True
        return False

    def _gate(self, d: float) -> bool:
        """The physics gate on a paired reading; True to go on with it (see :mod:`rangedock.gate`)."""
        verdict = self._anchor.judge(self.gate, d, self._gain_next)  # type: ignore[arg-type]
        if isinstance(verdict, str):
            self._reject(verdict, "gate")
            return False
        if verdict is not None:
            # Readings that agree with each other outvote the anchor: a new pair starts at the
            # candidate (the estimate dead-reckoned to it), paired with this reading. The ranges
            # before and after cannot be of one fixed landmark over the measured move (the
            # landmark moved, or a reflection persists): the estimator starts afresh.
            self.estimator.reset(self.estimator.estimate + verdict)
            self.anchor_replacements += 1
        return True

    def _new_pair(self, displacement: NDArray[np.float64], steps: int) -> None:
        """A new pair after a move partly dead-reckoned, ``displacement`` over ``steps`` periods since the
        estimator's last range: with the gate it goes on (``restart``), else it starts afresh (Algorithm 1)."""
        if self.gate is not None and self._fed:
            self.estimator.restart(displacement, steps)
        else:
            self.estimator.reset(self.estimator.estimate + displacement)

    def _accept_first(self, d: float) -> None:
        # Fold the dead-reckoned displacement into the estimator's state: a new pair starts here.
        self._new_pair(self._anchor.accumulated, self._anchor.steps)
        self._anchor.candidate = None
        if self.gate is None:
            self.estimator.initialize(d)
        else:
            self._anchor.pending = True  # the estimator gets d once the next reading agrees with it
        self._accept(d, 0.0, may_dock=self.gate is None)

    def _accept(self, d: float, innovation: float, *, may_dock: bool = True) -> None:
        self._anchor.accepted(d, self._gain_next)
        self.last = StepRecord(True, "", innovation)
        self._supervisor.accepted(d, may_dock)

    def _reject(self, reason: str, kind: str) -> None:
        self.rejections += 1
        self.rejection_counts[kind] += 1
        self.last = StepRecord(False, reason, math.nan)
        self._supervisor.rejected(reason)

    def _next_command(self) -> NDArray[np.float64]:
        p, anchor = self.params, self._anchor
        last = anchor.distance
        if (self._supervisor.status is not NavigatorStatus.RUNNING or last is None
                or (anchor.pending and last < self._terminal_distance)):
            # (a lone first reading inside d_eps is no evidence of docking: hover until the
            # next reading agrees with it, or not)
            self._command = self._zeros
            return self._zeros.copy()
        estimate = self.estimator.estimate
        if anchor.accumulated is not self._zeros:
            estimate = estimate + anchor.accumulated
        u = control(
            estimate,
            last,
            self._samples[self._k % self._n_samples],
            p.control_gain,
            p.excitation_gain,
            excitation_limit=p.excitation_limit,
            docking_offset=p.docking_offset,
        )
        u_bar, _ = saturate(u, p.max_speed)
        if not _finite(u_bar):
            # Cannot happen with finite state; kept as the last line of defence on a vehicle.
            self._supervisor.fault("non-finite command")
            u_bar = self._zeros
        self._command = u_bar
        return u_bar.copy()


def _noise_gain(value: object) -> float:
    """A reading's noise gain (a real number >= 1, finite)."""
    if value == 1.0 and type(value) in (float, int):
        return 1.0  # the fast path: a distance as measured
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise MeasurementError(f"noise_gain must be a real number >= 1, got {value!r}")
    gain = float(value)
    if not 1.0 <= gain < math.inf:
        raise MeasurementError(f"noise_gain must be a finite real number >= 1, got {gain!r}")
    return gain


def _distance(value: object) -> float:
    """A distance reading as a float [m] (any value: a bad one is judged in flight); a value that is
    not a real scalar is a programming error."""
    if type(value) is float:
        return value  # type: ignore[return-value]
    if isinstance(value, (bool, np.bool_)):
        raise MeasurementError(f"distance must be a real number, got {value!r}")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        return float(value)
    raise MeasurementError(f"distance must be a real scalar [m], got {type(value).__name__} {value!r}")


def _vector(value: ArrayLike, shape: tuple[int], name: str) -> NDArray[np.float64]:
    """A vector of ``shape`` [m] as float64 (``value`` itself when it is one: only ever read)."""
    if type(value) is np.ndarray and value.dtype.char == "d" and value.shape == shape:
        return value  # the fast path
    m = shape[0]
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise MeasurementError(f"{name} must be an array of shape ({m},), got {value!r}") from None
    if arr.dtype.kind not in "iuf":
        raise MeasurementError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != (m,):
        raise MeasurementError(f"{name} must have shape ({m},) [m], got shape {arr.shape}")
    return arr.astype(float)


def _limit(value: object, name: str, unit: str) -> float:
    """A limit: a real number > 0, or ``math.inf`` (no limit)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        if float(value) == math.inf:
            return math.inf
    try:
        return check.real(value, f"{name} {unit}", minimum=0.0, strict=True)
    except ParameterError as exc:
        raise ParameterError(f"{name} must be a number > 0 {unit} (or math.inf for no limit): {exc}") from None


def timeout_periods(range_timeout: float, period: float) -> float:
    """Periods without an accepted range after which a navigator faults: ceil(range_timeout / T),
    at least 1 (a hair under a whole number of periods counts as that number: 5 s / 0.1 s is 50,
    not 51); inf for no timeout. The batch engine uses the same count."""
    if math.isinf(range_timeout):
        return math.inf
    return max(1, math.ceil(range_timeout / period - 1e-9))

