"""Parameters of Algorithm 1, validated against conditions (9) and (10) of the paper."""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _validate as check
from . import excitation as _excitation
from .errors import ParameterError, ParameterWarning

__all__ = ["DockingParams", "ConditionReport", "check_conditions", "suggest_gains", "LIMITS", "unproven_notes"]

#: Physically meaningful ranges of the scalar parameters (inclusive), [unit]. Beyond them a value
#: is a typo or a unit error, and the products the conditions form ((T U)^2, lambda (T U)^2,
#: 2 / (T U)^2) would overflow or divide by zero: 1 us to ~3 h for T, 1 um/s to 10 km/s for U,
#: gains up to 1e9 1/s (beta < 1/T <= 1e6 in the proven region) and 1e12 1/m^2 for Gamma, lengths
#: up to 1000 km.
LIMITS: dict[str, tuple[float, float]] = {
    "period": (1e-6, 1e4),
    "max_speed": (1e-6, 1e4),
    "estimator_gain": (0.0, 1e12),
    "control_gain": (0.0, 1e9),
    "excitation_gain": (0.0, 1e9),
    "terminal_distance": (0.0, check.MAX_LENGTH),
    "excitation_limit": (0.0, check.MAX_LENGTH),
}


@dataclass(frozen=True)
class ConditionReport:
    """How a set of gains stands against conditions (9) and (10).

    Attributes
    ----------
    condition_9 : float
        lambda_max(Gamma) (T U)^2; (9) needs it < 2.
    estimator_gain_limit : float
        2 / (T U)^2: the largest lambda_max(Gamma) that (9) allows (exclusive).
    control_gain_limit : float
        1 / T: (10) needs C < beta < 1/T.
    holds_9, holds_10 : bool
    margin_9 : float
        2 - lambda_max(Gamma) (T U)^2 (positive when (9) holds).
    margin_10 : float
        min(beta - C, 1/T - beta) (positive when (10) holds).
    messages : tuple of str
        One sentence per broken condition, with the value that would satisfy it.
    """

    condition_9: float
    estimator_gain_limit: float
    control_gain_limit: float
    holds_9: bool
    holds_10: bool
    margin_9: float
    margin_10: float
    messages: tuple[str, ...]

    @property
    def holds(self) -> bool:
        """True when both (9) and (10) hold: the region where Theorem IV.1 applies."""
        return self.holds_9 and self.holds_10


def check_conditions(
    period: float, max_speed: float, estimator_gain: float | NDArray[np.float64], control_gain: float,
    excitation_gain: float,
) -> ConditionReport:
    """Evaluate conditions (9) lambda_max(Gamma) (T U)^2 < 2 and (10) C < beta < 1/T.

    Parameters
    ----------
    period : float
        T [s].
    max_speed : float
        U [m/s].
    estimator_gain : float or ndarray, shape (m, m)
        Gamma (the paper's alpha when Gamma = alpha I) [1/m^2].
    control_gain : float
        beta [1/s].
    excitation_gain : float
        C [1/s].

    Raises
    ------
    ParameterError
        If a value is not a finite real number within :data:`LIMITS` (T, U > 0; Gamma, beta
        and C may have any sign, which the report evaluates as it stands), or Gamma is not a
        real number or a square real matrix.
    """
    T = _bounded(period, "period")
    U = _bounded(max_speed, "max_speed")
    hi = LIMITS["control_gain"][1]
    beta = check.real(control_gain, "control_gain", minimum=-hi, maximum=hi)
    C = check.real(excitation_gain, "excitation_gain", minimum=-hi, maximum=hi)
    g_hi = LIMITS["estimator_gain"][1]
    g = check.real_array(estimator_gain, "estimator_gain")
    if g is None or g.ndim not in (0, 2) or (g.ndim == 2 and g.shape[0] != g.shape[1]):
        raise ParameterError(
            f"estimator_gain must be a real number or a square matrix of real numbers, got {estimator_gain!r}"
        )
    if g.ndim == 0:
        # any sign: the sweep maps evaluate the conditions on grids that reach past 0
        lam = check.real(float(g), "estimator_gain", minimum=-g_hi, maximum=g_hi)
    else:
        if not np.all(np.isfinite(g)) or float(np.max(np.abs(g))) > g_hi:
            raise ParameterError(f"estimator_gain matrix entries must be finite and <= {g_hi:g} in magnitude")
        lam = _lambda_max(g)
    tu2 = (T * U) ** 2
    c9 = lam * tu2
    gain_limit = 2.0 / tu2
    beta_limit = 1.0 / T
    msgs: list[str] = []
    holds_9 = c9 < 2.0
    if not holds_9:
        msgs.append(
            f"condition (9) lambda_max(Gamma) (T U)^2 < 2 fails: {lam:.6g} * ({T:.6g} * {U:.6g})^2 = "
            f"{c9:.6g}; estimator_gain must be {gain_bound(gain_limit)}"
        )
    holds_10 = C < beta < beta_limit
    if not C < beta:
        msgs.append(
            f"condition (10) C < beta < 1/T fails: excitation_gain C = {C:.6g} is not below "
            f"control_gain beta = {beta:.6g}; excitation_gain must be < {beta:.6g} "
            f"(or control_gain > {C:.6g})"
        )
    if not beta < beta_limit:
        msgs.append(
            f"condition (10) C < beta < 1/T fails: control_gain beta = {beta:.6g} is not below "
            f"1/T = {beta_limit:.6g}; control_gain must be < {beta_limit:.6g}"
        )
    if C <= 0.0:
        holds_10 = False
        msgs.append(
            f"excitation_gain C = {C:.6g}: without excitation (8) the estimator is not persistently "
            "excited and Theorem IV.1 does not apply; excitation_gain must be > 0"
        )
    return ConditionReport(
        condition_9=c9,
        estimator_gain_limit=gain_limit,
        control_gain_limit=beta_limit,
        holds_9=holds_9,
        holds_10=holds_10,
        margin_9=2.0 - c9,
        margin_10=min(beta - C, beta_limit - beta),
        messages=tuple(msgs),
    )


def suggest_gains(
    period: float, estimator_gain: float, control_gain: float, excitation_gain: float,
    report: ConditionReport | None = None, *, max_speed: float | None = None,
) -> dict[str, float]:
    """Gains near the given ones that satisfy (9) and (10); only the broken ones change.

    A broken (9) halves the estimator gain limit 2 / (T U)^2; a broken (10) puts beta halfway
    below 1/T and C halfway below beta, keeping whichever of the two already fits.

    Parameters
    ----------
    period, estimator_gain, control_gain, excitation_gain : float
        T [s], lambda_max(Gamma) [1/m^2], beta and C [1/s].
    report : ConditionReport, optional
        :func:`check_conditions` of these values; computed when ``max_speed`` is given instead.

    Returns
    -------
    dict with keys ``estimator_gain``, ``control_gain``, ``excitation_gain``.
    """
    if report is None:
        if max_speed is None:
            raise ParameterError("suggest_gains needs the ConditionReport or max_speed")
        report = check_conditions(period, max_speed, estimator_gain, control_gain, excitation_gain)
    T = float(period)
    alpha, beta, C = float(estimator_gain), float(control_gain), float(excitation_gain)
    if not report.holds_9:
        alpha = 0.5 * report.estimator_gain_limit
    if not (C < beta < 1.0 / T) or C <= 0:
        if not beta < 1.0 / T:
            beta = 0.5 / T
        if C <= 0:
            C = 0.5 * beta
        if not C < beta:
            if C < 1.0 / T:
                beta = 0.5 * (C + 1.0 / T)
            else:
                C = 0.5 * beta
    return {"estimator_gain": alpha, "control_gain": beta, "excitation_gain": C}


def gain_bound(limit: float) -> str:
    """The bound of a strict condition ``x < limit`` in words that cannot contradict it: ``"< 200"``
    when 6 significant digits show ``limit`` exactly, else ``"at most 355.555"`` (rounded down:
    ``"< 355.56"`` would invite 355.56, which fails)."""
    if not math.isfinite(limit) or limit <= 0:
        return f"< {limit:g}"
    digits = 6 - 1 - math.floor(math.log10(limit))
    scale = 10.0 ** digits
    down = math.floor(limit * scale) / scale
    if down == limit:
        return f"< {limit:g}"
    if down >= limit:  # pragma: no cover - floating point at the last digit
        down = math.nextafter(down, -math.inf)
    return f"at most {down:.{max(digits, 0)}f}"


def _lambda_max(gain: float | NDArray[np.float64]) -> float:
    g = np.asarray(gain, dtype=float)
    if g.ndim == 0:
        return float(g)
    return float(np.max(np.linalg.eigvalsh(g)))


@dataclass(frozen=True)
class DockingParams:
    """Parameters of the integrated localization-navigation scheme (Algorithm 1).

    Validated on construction; conditions (9) and (10) raise :class:`ParameterError` unless
    ``enforce_conditions=False``, which turns the same finding into a
    :class:`ParameterWarning` so that the region outside the proof can be explored.

    Parameters
    ----------
    period : float
        T, the sampling period of (2) [s]. > 0.
    max_speed : float
        U, the speed limit of (2) and the radius of the projection (3) [m/s]. > 0.
    estimator_gain : float or array_like, shape (m, m)
        Gamma of the estimator (6): a positive scalar g (Gamma = g I, the paper's alpha) or a
        symmetric positive definite matrix [1/m^2]. Condition (9):
        lambda_max(Gamma) (T U)^2 < 2.
    control_gain : float
        beta of the controller (7) [1/s]. Condition (10): C < beta < 1/T.
    excitation_gain : float
        C of the controller (7), the weight of the excitation sigma_k [1/s]. >= 0.
    excitation : Excitation
        The signal sigma_k of (8); its dimension m sets the dimension of the problem.
        Default ``excitation.planar(36)`` (Remark III.2, Section V).
    terminal_distance : float
        d_eps of Algorithm 1: the navigator hovers once the distance drops below it [m].
        Default 0 (dock asymptotically, as in Section V). Section VI uses 1.5.
    project_estimate : bool
        The journal's projection of the estimate onto the ball ||q_hat_k|| <= d_k. Default
        False (the conference paper).
    excitation_limit : float or None
        lambda of the journal's bounded f(d) = min(d, lambda) [m]. None (default) gives the
        paper's f(d) = d.
    docking_offset : array_like, shape (m,) or None
        q_star of the journal's relative docking, u = -beta (q_hat - q_star) + C sigma [m]:
        the UAV converges to an orbit around landmark + q_star instead of the landmark.
        None (default) docks at the landmark. Requires ``terminal_distance = 0``.
    enforce_conditions : bool
        True (default): breaking (9) or (10) raises. False: it warns.
    """

    period: float
    max_speed: float
    estimator_gain: float | NDArray[np.float64]
    control_gain: float
    excitation_gain: float
    excitation: _excitation.Excitation = field(default_factory=_excitation.planar)
    terminal_distance: float = 0.0
    project_estimate: bool = False
    excitation_limit: float | None = None
    docking_offset: NDArray[np.float64] | None = None
    enforce_conditions: bool = True

    def __post_init__(self) -> None:
        for name in ("period", "max_speed", "control_gain"):
            _set(self, name, _bounded(getattr(self, name), name))
        _set(self, "excitation_gain", _bounded(self.excitation_gain, "excitation_gain", strict=False))
        _set(self, "terminal_distance", _bounded(self.terminal_distance, "terminal_distance", strict=False))
        if not isinstance(self.excitation, _excitation.Excitation):
            raise ParameterError(
                f"excitation must be an Excitation (rangedock.excitation.planar(), spatial() or "
                f"general()), got {type(self.excitation).__name__}"
            )
        m = self.excitation.dimension
        _set(self, "estimator_gain", _gain(self.estimator_gain, m))
        for name in ("project_estimate", "enforce_conditions"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
            _set(self, name, bool(getattr(self, name)))
        if self.excitation_limit is not None:
            _set(self, "excitation_limit", _bounded(self.excitation_limit, "excitation_limit"))
        if self.docking_offset is not None:
            off = _vector(self.docking_offset, m, "docking_offset")
            _set(self, "docking_offset", off)
            if self.terminal_distance > 0.0:
                raise ParameterError(
                    "terminal_distance must be 0 with a docking_offset: relative docking never "
                    "stops, the UAV keeps orbiting q_star so that the estimator stays excited"
                )
        report = self.conditions()
        if not report.holds:
            text = "; ".join(report.messages)
            if self.enforce_conditions:
                raise ParameterError(text + " (pass enforce_conditions=False to explore outside the proven region)")
            warnings.warn(
                "outside the region where Theorem IV.1 is proven: " + text, ParameterWarning, stacklevel=3
            )

    # -- derived values -------------------------------------------------------------------
    @property
    def dimension(self) -> int:
        """m, the dimension of positions, estimates and commands (from the excitation)."""
        return self.excitation.dimension

    @property
    def gain_matrix(self) -> NDArray[np.float64]:
        """Gamma as an (m, m) matrix."""
        g = np.asarray(self.estimator_gain, dtype=float)
        return g * np.eye(self.dimension) if g.ndim == 0 else g

    @property
    def step_length(self) -> float:
        """T U, the longest displacement one step can command [m]."""
        return self.period * self.max_speed

    def conditions(self) -> ConditionReport:
        """Conditions (9) and (10) evaluated for these parameters."""
        return check_conditions(
            self.period, self.max_speed, self.estimator_gain, self.control_gain, self.excitation_gain
        )

    @property
    def in_proven_region(self) -> bool:
        """True when (9) and (10) hold, so Theorem IV.1 guarantees docking with ideal sensors."""
        return self.conditions().holds

    def to_dict(self) -> dict[str, Any]:
        """The table a scenario file holds for these parameters (TOML-ready: no None)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "excitation":
                value = value.to_dict()
            elif isinstance(value, np.ndarray):
                value = value.tolist()
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> DockingParams:
        """Inverse of :meth:`to_dict`: the keys are exactly the field names."""
        table = dict(table)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ParameterError(f"unknown parameter(s) {unknown}; expected some of {sorted(known)}")
        if "excitation" in table:
            table["excitation"] = _excitation.from_dict(table["excitation"])
        try:
            return cls(**table)
        except TypeError as exc:
            raise ParameterError(str(exc)) from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DockingParams):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(self.to_dict()))


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _bounded(value: Any, name: str, *, strict: bool = True) -> float:
    """A finite real number in LIMITS[name]: > (>= unless ``strict``) the lower end, <= the upper.

    A lower end of 0 keeps the messages "must be > 0" / "must be >= 0"; a positive one is
    inclusive ("must be >= 1e-06").
    """
    lo, hi = LIMITS[name]
    if lo > 0.0:
        check.real(value, name, minimum=0.0, strict=True)
        return check.real(value, name, minimum=lo, maximum=hi)
    return check.real(value, name, minimum=lo, strict=strict, maximum=hi)


def _vector(value: Any, m: int, name: str) -> NDArray[np.float64]:
    v = check.real_array(value, name)
    if v is None:
        raise ParameterError(f"{name} must be a vector of {m} real numbers, got {value!r}")
    if v.shape != (m,):
        raise ParameterError(f"{name} must have shape ({m},) to match the excitation, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be finite, got {v}")
    if float(np.max(np.abs(v))) > check.MAX_LENGTH:
        raise ParameterError(f"{name} must lie within {check.MAX_LENGTH:g} m on every axis, got {v}")
    v.setflags(write=False)
    return v


def _gain(value: Any, m: int) -> float | NDArray[np.float64]:
    try:
        ndim = np.ndim(value)
    except (TypeError, ValueError):
        ndim = -1
    if ndim == 0 and not isinstance(value, np.ndarray):
        return _bounded(value, "estimator_gain")
    g = check.real_array(value, "estimator_gain") if ndim >= 0 else None
    if g is None:
        raise ParameterError(
            f"estimator_gain must be a real number or an (m, m) matrix of real numbers (not bool, complex or "
            f"text), got {value!r}"
        )
    if g.ndim == 0:
        return _bounded(float(g), "estimator_gain")
    if g.shape != (m, m):
        raise ParameterError(f"estimator_gain matrix must have shape ({m}, {m}) to match the excitation, got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("estimator_gain must be finite")
    if not np.allclose(g, g.T, rtol=1e-12, atol=1e-12):
        raise ParameterError("estimator_gain matrix Gamma must be symmetric (Gamma = Gamma' > 0 in (6))")
    if float(np.max(np.abs(g))) > LIMITS["estimator_gain"][1]:
        raise ParameterError(f"estimator_gain matrix entries must be <= {LIMITS['estimator_gain'][1]:g} in magnitude")
    lam_min = float(np.min(np.linalg.eigvalsh(g)))
    if lam_min <= 0.0:
        raise ParameterError(
            f"estimator_gain matrix Gamma must be positive definite (0 < Gamma in (6)); its smallest "
            f"eigenvalue is {lam_min:.6g}"
        )
    g.setflags(write=False)
    return g


@contextlib.contextmanager
def unproven_notes() -> Iterator[list[str]]:
    """``with unproven_notes() as notes:`` collects the messages of the :class:`ParameterWarning`
    raised in the block (gains outside the proven region (9)-(10)) into ``notes`` instead of
    warning; any other warning is passed on as it was. For callers that refuse or report them."""
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        yield notes
    for w in caught:
        if issubclass(w.category, ParameterWarning):
            notes.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
