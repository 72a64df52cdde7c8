"""Persistently exciting signals sigma_k of (8), checked against Assumption III.2.

The signal is produced by an autonomous system

    rho_{k+1} = Pi(rho_k),   sigma_k = Sigma(rho_k),   k = 0, 1, 2, ...        (8)

and must satisfy Assumption III.2:

1. {rho_k} is bounded and ||sigma_k|| <= 1 for every k;
2. there is a K with sigma_{k+K} = -sigma_k for every k, and
   span{sigma_0, ..., sigma_{K-1}} = R^m.

Part 2 makes the signal periodic with period 2K, so an :class:`Excitation` stores one period
of samples and ``signal(k)`` reads sample ``k mod 2K``. This is exact for the closed forms
below and avoids the round-off a long product of rotation matrices accumulates.

Three constructors:

* :func:`planar` - Remark III.2 (m = 2): rho_0 = [cos phase, sin phase], Pi a rotation by
  2 pi / N, Sigma = I.
* :func:`spatial` - the journal version (m = 3): sigma_k = [r1 cos 3t, r1 sin 3t, r2 cos t],
  t = phase + 2 pi k / N.
* :func:`general` - any user-supplied Pi, Sigma and rho_0, iterated and checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validate as check
from .errors import ParameterError

__all__ = ["Excitation", "planar", "spatial", "general", "check_assumption"]

#: Tolerance used when checking sigma_{k+K} = -sigma_k and the norm bound.
_TOL = 1e-9
#: Largest table an excitation may hold, in samples per period (n_steps, 2K): at T = 0.1 s one
#: revolution every 10^4 s, far slower than any docking, and a table of a few MB. A scenario
#: asking for 10^9 would otherwise be killed for memory.
MAX_STEPS = 100_000


@dataclass(frozen=True, eq=False)
class Excitation:
    """One period of an excitation signal that satisfies Assumption III.2.

    Build one with :func:`planar`, :func:`spatial` or :func:`general` rather than directly:
    the constructor checks the samples, the helpers also record how they were made (``kind``
    and ``options``) so that a scenario file can name them.

    Parameters
    ----------
    samples : array_like, shape (2K, m)
        sigma_0 ... sigma_{2K-1}. The signal repeats with period 2K.
    half_period : int
        K of Assumption III.2: sigma_{k+K} = -sigma_k.
    kind : str
        ``"planar"``, ``"spatial"`` or ``"general"``.
    options : dict
        The keyword arguments of the constructor that made it (for scenario files).
    """

    samples: NDArray[np.float64]
    half_period: int
    kind: str = "general"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        samples = np.array(self.samples, dtype=float)
        if samples.ndim != 2 or samples.shape[0] < 2 or samples.shape[1] < 1:
            raise ParameterError(
                f"excitation samples must have shape (2K, m) with 2K >= 2, m >= 1; got {samples.shape}"
            )
        if samples.shape[0] != 2 * self.half_period:
            raise ParameterError(
                f"excitation holds {samples.shape[0]} samples but half_period K = {self.half_period}: "
                "one period is 2K samples"
            )
        samples.setflags(write=False)
        object.__setattr__(self, "samples", samples)
        check_assumption(samples, self.half_period)

    @property
    def dimension(self) -> int:
        """m, the dimension of sigma_k (2 for planar, 3 for spatial)."""
        return int(self.samples.shape[1])

    @property
    def period(self) -> int:
        """2K, the number of steps after which the signal repeats."""
        return int(self.samples.shape[0])

    def signal(self, k: int) -> NDArray[np.float64]:
        """sigma_k of (8), shape (m,). A read-only view; copy it before changing it."""
        return self.samples[k % self.samples.shape[0]]

    def excitation_matrix(self) -> NDArray[np.float64]:
        """(1/2K) sum_k sigma_k sigma_k' over one period, shape (m, m).

        Its smallest eigenvalue measures how evenly the signal excites every direction
        (the journal's spatial signal gives eigenvalues 1/8, 1/8, 3/8).
        """
        s = self.samples
        return s.T @ s / s.shape[0]

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"Excitation.{self.kind}({opts}) [m={self.dimension}, K={self.half_period}]"

    def to_dict(self) -> dict[str, Any]:
        """The table a scenario file holds for this signal (``kind`` plus options)."""
        if self.kind == "general":
            return {"kind": "samples", "samples": self.samples.tolist(), "half_period": self.half_period}
        return {"kind": self.kind, **self.options}


def check_assumption(samples: ArrayLike, half_period: int) -> None:
    """Check one period of samples against Assumption III.2, raising on the first failure.

    Parameters
    ----------
    samples : array_like, shape (2K, m)
    half_period : int
        The K that should satisfy sigma_{k+K} = -sigma_k.

    Raises
    ------
    ParameterError
        Naming the part of Assumption III.2 that fails, with the offending numbers.
    """
    s = np.asarray(samples, dtype=float)
    m = s.shape[1]
    if not np.all(np.isfinite(s)):
        raise ParameterError("Assumption III.2 (1) fails: the excitation signal has non-finite values")
    norms = np.linalg.norm(s, axis=1)
    worst = int(np.argmax(norms))
    if norms[worst] > 1.0 + _TOL:
        raise ParameterError(
            f"Assumption III.2 (1) fails: ||sigma_k|| must be <= 1, but ||sigma_{worst}|| = "
            f"{norms[worst]:.6g}; scale the signal down by {norms[worst]:.6g}"
        )
    K = half_period
    if not np.allclose(s[K:], -s[:K], rtol=0.0, atol=1e-8):
        k = int(np.argmax(np.linalg.norm(s[K:] + s[:K], axis=1)))
        raise ParameterError(
            f"Assumption III.2 (2) fails: sigma_(k+K) = -sigma_k must hold with K = {K}, but "
            f"sigma_{k + K} = {s[k + K]} while -sigma_{k} = {-s[k]}"
        )
    rank = int(np.linalg.matrix_rank(s[:K], tol=1e-9))
    if rank < m:
        raise ParameterError(
            f"Assumption III.2 (2) fails: span{{sigma_0, ..., sigma_{K - 1}}} must be R^{m}, but the "
            f"samples span only {rank} dimension(s); use more steps per period or another signal"
        )


def planar(n_steps: int = 36, phase: float = 0.0) -> Excitation:
    """The 2D signal of Remark III.2: a unit vector rotating by 2 pi / N each step.

    rho_0 = [cos phase, sin phase], Pi = rotation by omega = 2 pi / N, Sigma = I, so
    sigma_k = [cos(phase + omega k), sin(phase + omega k)].

    Parameters
    ----------
    n_steps : int
        N, steps per revolution. Must be even and >= 4 (Remark III.2). Default 36, as in
        Section V of the paper.
    phase : float
        Angle of rho_0 [rad]. Default 0, i.e. rho_0 = [1, 0] as in Section V.

    Raises
    ------
    ParameterError
        If N is odd (then no K gives sigma_{k+K} = -sigma_k) or N < 4 (then the samples
        sigma_0 ... sigma_{K-1} do not span R^2).
    """
    n = _check_steps(n_steps, minimum=4)
    phase = _angle(phase)
    theta = phase + 2.0 * np.pi * np.arange(n) / n
    samples = np.column_stack([np.cos(theta), np.sin(theta)])
    return Excitation(samples, n // 2, "planar", {"n_steps": n, "phase": phase})


def spatial(
    n_steps: int = 96, r1: float = 0.5, r2: float = math.sqrt(3.0) / 2.0, phase: float = 0.0
) -> Excitation:
    """The journal's 3D signal: sigma_k = [r1 cos 3t, r1 sin 3t, r2 cos t], t = phase + 2 pi k / N.

    rho_k rotates as in Remark III.2 and sigma_k = Sigma(rho_k) is a cubic map of it
    (cos 3t = 4 cos^3 t - 3 cos t, sin 3t = 3 sin t - 4 sin^3 t). With the defaults
    (1/N) sum sigma sigma' has eigenvalues 1/8, 1/8, 3/8.

    Parameters
    ----------
    n_steps : int
        N, steps per period of t. Must be even (K = N / 2). Default 96 (journal).
    r1, r2 : float
        Radii of the horizontal and vertical parts. Defaults 1/2 and sqrt(3)/2, which give
        max ||sigma_k|| = 1.
    phase : float
        t at k = 0 [rad].

    Raises
    ------
    ParameterError
        If N is odd, if r1, r2 make ||sigma_k|| > 1, or if N is too small for the samples to
        span R^3 (N = 6 puts every sin 3t at 0, for example).
    """
    n = _check_steps(n_steps, minimum=4)
    phase = _angle(phase)
    r1 = check.real(r1, "r1", minimum=-1e6, maximum=1e6)
    r2 = check.real(r2, "r2", minimum=-1e6, maximum=1e6)
    theta = phase + 2.0 * np.pi * np.arange(n) / n
    samples = np.column_stack([r1 * np.cos(3.0 * theta), r1 * np.sin(3.0 * theta), r2 * np.cos(theta)])
    return Excitation(samples, n // 2, "spatial", {"n_steps": n, "r1": r1, "r2": r2, "phase": phase})


def general(
    transition: Callable[[NDArray[np.float64]], ArrayLike] | ArrayLike,
    output: Callable[[NDArray[np.float64]], ArrayLike] | ArrayLike | None,
    initial_state: ArrayLike,
    *,
    max_half_period: int = 4096,
) -> Excitation:
    """A signal from a user-supplied autonomous system (8), checked against Assumption III.2.

    Parameters
    ----------
    transition : callable or array_like
        Pi: a function rho -> rho_next, or a matrix applied as ``Pi @ rho``.
    output : callable, array_like or None
        Sigma: a function rho -> sigma, a matrix applied as ``Sigma @ rho``, or None for
        Sigma = I.
    initial_state : array_like
        rho_0.
    max_half_period : int
        Largest K searched for sigma_{k+K} = -sigma_k.

    Raises
    ------
    ParameterError
        Naming the part of Assumption III.2 that fails: rho_k unbounded or ||sigma_k|| > 1
        (part 1), no K up to ``max_half_period`` with sigma_{k+K} = -sigma_k, or samples that
        do not span R^m (part 2).
    """
    max_half_period = check.count(max_half_period, "max_half_period")
    if 2 * max_half_period > MAX_STEPS:
        raise ParameterError(
            f"max_half_period must be an integer <= {MAX_STEPS // 2} (a table of at most {MAX_STEPS} samples), "
            f"got {max_half_period}"
        )
    pi = _as_map(transition, "transition (Pi)")
    sig = _as_map(output, "output (Sigma)") if output is not None else (lambda r: r)
    rho = np.array(initial_state, dtype=float).reshape(-1)
    n_total = 2 * int(max_half_period)
    rhos = np.empty((n_total, rho.size))
    sigmas: list[NDArray[np.float64]] = []
    for k in range(n_total):
        if not np.all(np.isfinite(rho)) or np.linalg.norm(rho) > 1e12:
            raise ParameterError(f"Assumption III.2 (1) fails: rho_k is unbounded (at k = {k})")
        rhos[k] = rho
        sigmas.append(np.asarray(sig(rho), dtype=float).reshape(-1))
        rho = np.asarray(pi(rho), dtype=float).reshape(-1)
    s = np.vstack(sigmas)
    scale = max(1.0, float(np.max(np.abs(s))))
    for K in range(1, int(max_half_period) + 1):
        if np.allclose(s[K:], -s[:-K], rtol=0.0, atol=1e-8 * scale):
            return Excitation(s[: 2 * K].copy(), K, "general", {})
    norms = np.linalg.norm(s, axis=1)
    if norms.max() > 1.0 + _TOL:
        check_assumption(s[:2], 1)  # reports part (1) with the numbers
    raise ParameterError(
        f"Assumption III.2 (2) fails: no K <= {max_half_period} gives sigma_(k+K) = -sigma_k; "
        "for a rotation use an even number of steps per revolution"
    )


def from_dict(table: dict[str, Any]) -> Excitation:
    """Build an excitation from a scenario table: ``{"kind": "planar", "n_steps": 36, ...}``."""
    if not isinstance(table, dict):
        raise ParameterError(
            f"excitation must be a table such as {{ kind = \"planar\", n_steps = 36 }}, got {table!r}"
        )
    table = dict(table)
    kind = table.pop("kind", None)
    makers: dict[str, Callable[..., Excitation]] = {"planar": planar, "spatial": spatial}
    if not isinstance(kind, str):
        kind = repr(kind)
    if kind in makers:
        try:
            return makers[kind](**table)
        except TypeError as exc:
            raise ParameterError(f"excitation kind {kind!r}: {exc}") from None
    if kind == "samples":
        missing = sorted({"samples", "half_period"} - set(table))
        if missing:
            raise ParameterError(f"excitation kind 'samples' needs the key(s) {missing}")
        samples = check.real_array(table["samples"], "excitation samples")
        if samples is None or samples.ndim != 2 or samples.size > MAX_STEPS * 3:
            raise ParameterError(
                f"excitation samples must be a list of at most {MAX_STEPS} rows of real numbers (m <= 3)"
            )
        return Excitation(samples, _check_steps(table["half_period"], minimum=1, parity=False))
    raise ParameterError(
        f"unknown excitation kind {kind!r}; expected 'planar', 'spatial' or 'samples'"
    )


def _check_steps(n_steps: int, minimum: int, parity: bool = True) -> int:
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)):
        raise ParameterError(f"n_steps must be an integer, got {n_steps!r}")
    n = int(n_steps)
    if n > MAX_STEPS:
        raise ParameterError(
            f"n_steps must be <= {MAX_STEPS} (the samples of one period are tabled), got {n}"
        )
    if not parity:
        if n < minimum:
            raise ParameterError(f"half_period must be an integer >= {minimum}, got {n}")
        return n
    if n < minimum:
        raise ParameterError(
            f"Assumption III.2 (2) fails for n_steps = {n}: sigma_0 ... sigma_(K-1) cannot span "
            f"the space; n_steps must be an even integer >= {minimum} (Remark III.2)"
        )
    if n % 2:
        raise ParameterError(
            f"Assumption III.2 (2) fails for n_steps = {n}: with an odd number of steps per "
            f"revolution no K gives sigma_(k+K) = -sigma_k; use an even n_steps such as {n + 1}"
        )
    return n


def _angle(value: Any) -> float:
    return check.real(value, "phase", minimum=-1e6, maximum=1e6)


def _as_map(obj: Any, name: str) -> Callable[[NDArray[np.float64]], ArrayLike]:
    if callable(obj):
        return obj  # type: ignore[no-any-return]
    mat = np.asarray(obj, dtype=float)
    if mat.ndim != 2:
        raise ParameterError(f"{name} must be a callable or a 2-D matrix, got shape {mat.shape}")
    return lambda r: mat @ r
