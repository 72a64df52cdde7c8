"""Reproduce Section V (and the journal's simulations): run every shipped scenario, check each claim.

:func:`reproduce` runs the scenarios, :func:`evaluate_claims` turns their numbers into a
verdict per claim of the paper (computed, never typed), and :func:`write_reproduction` writes
``summary.json``, ``metrics.md``, ``reproduction.md`` and ``figures/*.png``. Nothing here
prints; the ``rangedock reproduce`` command does.

How "a more oscillating path" is measured
-----------------------------------------
The paper's Fig. 2 shows q per axis; in Fig. 2c the relative position swings past zero (the
UAV overshoots the landmark along an axis) before it settles. We measure this as the
**overshoot** of :func:`path_shape`: the largest excursion of any component q_i past zero on
the side opposite to where it started, max_k max(0, -sign(q_i,0) q_i,k) [m]. Two other
measures are reported beside it and not used for the verdict: the number of zero crossings
of the q components while the UAV is farther than the docking radius, and the total turning
angle of the path over that approach (it counts the small loops the excitation draws on
purpose, so it is largest for beta = 1, whose loops the paper does not call oscillation).
"""

from __future__ import annotations

import contextlib
import json
import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._jsonutil import jsonable
from .._outputs import Outputs
from ..errors import ParameterWarning
from ..sim.scenario import Scenario, list_scenarios, load_scenario
from ..sim.simulate import simulate
from ..sim.trajectory import Metrics, Trajectory, settle_time

__all__ = [
    "PathShape",
    "ScenarioRun",
    "Claim",
    "Reproduction",
    "ReproductionFiles",
    "path_shape",
    "relative_docking_bound",
    "run_scenario",
    "evaluate_claims",
    "reproduce",
    "write_reproduction",
    "REPRODUCE_COMMAND",
    "ProgressFactory",
]

#: A progress bar factory: ``progress(total, label)`` returns a context manager with
#: ``update(n=1)`` (``rangedock.cli.progress.Progress`` is one; tqdm's signature differs).
ProgressFactory = Callable[[int, str], Any]


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass


def _bar(progress: ProgressFactory | None, total: int, label: str) -> Any:
    return contextlib.nullcontext(_NoBar()) if progress is None else progress(total, label)


#: The command that regenerates docs/reproduction.md (written at the top of the report).
REPRODUCE_COMMAND = "rangedock reproduce --out docs/"

#: Static cases of Fig. 2, top to bottom.
FIG2 = ("fig2a", "fig2b", "fig2c", "fig2d")

#: Window at the end of a run over which tracking and bounds are judged [s].
TAIL = 100.0
#: Relative docking: the run must end with at least this long inside alpha_bar [s].
BOUND_HOLD = 50.0


@dataclass(frozen=True)
class PathShape:
    """How much a run's path oscillates (see the module docstring).

    Attributes
    ----------
    overshoot : float
        max_i max_k max(0, -sign(q_i,0) q_i,k): how far the UAV went past the landmark
        along an axis [m]. The measure the oscillation claims use.
    zero_crossings : int
        Sign changes of the q components while d > docking radius.
    turning_angle : float
        Sum of |heading change| of the path while d > docking radius [rad].
    """

    overshoot: float
    zero_crossings: int
    turning_angle: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def path_shape(traj: Trajectory, docking_radius: float | None = None) -> PathShape:
    """Oscillation measures of a trajectory.

    Parameters
    ----------
    traj : Trajectory
    docking_radius : float, optional
        The approach phase is where d > this [m]; default ``traj.docking_radius``.
    """
    r = traj.docking_radius if docking_radius is None else float(docking_radius)
    q = traj.relative_position
    start_sign = np.sign(q[0])
    overshoot = float(np.max(np.maximum(-start_sign * q, 0.0)))
    far = traj.distance > r
    idx = np.flatnonzero(far)
    crossings = 0
    for i in range(q.shape[1]):
        s = np.sign(q[idx, i])
        s = s[s != 0]
        crossings += int(np.count_nonzero(np.diff(s) != 0))
    step = np.diff(traj.uav_position[:, :2], axis=0)
    length = np.linalg.norm(step, axis=1)
    moving = (length > 1e-12) & far[:-1]
    heading = np.arctan2(step[:, 1], step[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    both = moving[1:] & moving[:-1]
    return PathShape(overshoot=overshoot, zero_crossings=crossings, turning_angle=float(np.sum(turn[both])))


def relative_docking_bound(period: float, control_gain: float, excitation_gain: float) -> float:
    """alpha_bar = (C / beta)(1 + |1 - T beta|)/(2 - T beta): the journal's ultimate bound on
    ||q_k - q_star|| for relative docking [m] (journal-version-notes.md, section 4)."""
    T, b, C = float(period), float(control_gain), float(excitation_gain)
    return (C / b) * (1.0 + abs(1.0 - T * b)) / (2.0 - T * b)


@dataclass(frozen=True)
class ScenarioRun:
    """One shipped scenario, run: where it comes from, whether it is proven, its numbers.

    Attributes
    ----------
    name, reference, description : str
    gains : dict
        T, U, alpha (lambda_max Gamma), beta, C, d_eps of the run.
    in_proven_region : bool
        Conditions (9) and (10) hold, so Theorem IV.1 applies (with ideal sensors).
    condition_messages : tuple of str
        What is broken when it is not (from :func:`rangedock.check_conditions`).
    metrics : Metrics
        ``Trajectory.metrics(window=100)``.
    shape : PathShape
    extra : dict of str to float
        Scenario-specific numbers the claims need (landmark motion, alpha_bar, ...).
    """

    name: str
    reference: str
    description: str
    gains: dict[str, float]
    in_proven_region: bool
    condition_messages: tuple[str, ...]
    metrics: Metrics
    shape: PathShape
    extra: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "reference": self.reference,
            "description": self.description,
            "gains": dict(self.gains),
            "in_proven_region": self.in_proven_region,
            "condition_messages": list(self.condition_messages),
            "metrics": self.metrics.to_dict(),
            "shape": self.shape.to_dict(),
            "extra": dict(self.extra),
        }


@dataclass(frozen=True)
class Claim:
    """A claim of the paper (or the journal) and what our run says about it.

    Attributes
    ----------
    key : str
        Stable identifier (``"alpha_localizes_faster"``).
    source : str
        Where the claim is made (``"IROS 2018 Sec. V-1, Fig. 2a vs 2b"``).
    statement : str
        The claim in the paper's words.
    criterion : str
        How we decide it from our numbers.
    evidence : dict
        The numbers the verdict is computed from.
    holds : bool
        Whether our run shows it.
    note : str
        Caveats (parameters outside the proven region, a part of the claim that fails, ...).
    """

    key: str
    source: str
    statement: str
    criterion: str
    evidence: dict[str, Any]
    holds: bool
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Reproduction:
    """Every shipped scenario run and every claim evaluated.

    Attributes
    ----------
    runs : dict of str to ScenarioRun
    claims : tuple of Claim
    trajectories : dict of str to Trajectory
        Kept for plotting; not part of :meth:`to_dict`.
    scenarios : dict of str to Scenario
    """

    runs: dict[str, ScenarioRun]
    claims: tuple[Claim, ...]
    trajectories: dict[str, Trajectory]
    scenarios: dict[str, Scenario]

    @property
    def all_claims_hold(self) -> bool:
        return all(c.holds for c in self.claims)

    def claim(self, key: str) -> Claim:
        for c in self.claims:
            if c.key == key:
                return c
        raise KeyError(f"no claim {key!r}; claims are {[c.key for c in self.claims]}")

    def to_dict(self) -> dict[str, Any]:
        from .._version import __version__

        return jsonable(
            {
                "rangedock_version": __version__,
                "command": REPRODUCE_COMMAND,
                "all_claims_hold": self.all_claims_hold,
                "scenarios": {k: r.to_dict() for k, r in self.runs.items()},
                "claims": [c.to_dict() for c in self.claims],
            }
        )

    def metrics_table(self) -> str:
        """The metrics of every run as a markdown table."""
        head = (
            "| scenario | reference | alpha | beta | C | proven (9)-(10) | docked | docking time [s] "
            "| localization time [s] | path length [m] | final distance [m] | final error [m] "
            "| time / bound | overshoot [m] |"
        )
        rows = [head, "|" + "---|" * 14]
        for r in self.runs.values():
            m = r.metrics
            rows.append(
                f"| {r.name} | {r.reference} | {r.gains['alpha']:g} | {r.gains['beta']:g} | {r.gains['C']:g} "
                f"| {'yes' if r.in_proven_region else '**no**'} | {'yes' if m.docked else 'no'} "
                f"| {_fmt(m.docking_time, 1)} "
                + (f"(DOCKED, d_eps = {m.terminal_distance:g} m) " if m.terminal_distance > 0
                   else f"(d < {m.docking_radius:g} m) ")
                + f"| {_fmt(m.localization_time, 1)} | {_fmt(m.path_length, 1)} | {_fmt(m.final_distance, 3)} "
                f"| {_fmt(m.final_error, 3)} | {_fmt(m.time_ratio, 2)} | {_fmt(r.shape.overshoot, 2)} |"
            )
        return "\n".join(rows) + "\n"

    def claims_table(self) -> str:
        """Every claim with our numbers and verdict, as a markdown table."""
        rows = ["| claim | source | our numbers | shown by our run |", "|---|---|---|---|"]
        for c in self.claims:
            ev = "; ".join(f"{k} = {_fmt_any(v)}" for k, v in c.evidence.items())
            rows.append(
                f"| {_cell(c.statement)} | {_cell(c.source)} | {_cell(ev)} | {'**yes**' if c.holds else '**NO**'} |"
            )
        return "\n".join(rows) + "\n"


def _cell(text: str) -> str:
    """Escape the pipes of ||x|| so that they do not split a markdown table cell."""
    return text.replace("|", "\\|")


def _fmt(x: float, digits: int) -> str:
    return "never" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _fmt_any(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return f"{v:.4g}"
    return str(v)


# -- running ----------------------------------------------------------------------------------
def _load_quietly(name: str) -> tuple[Scenario, tuple[str, ...]]:
    """Load a scenario, recording (not emitting) its ParameterWarning: the report states it."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        scenario = load_scenario(name)
    msgs = tuple(str(w.message) for w in caught if issubclass(w.category, ParameterWarning))
    return scenario, msgs


def run_scenario(name: str) -> tuple[ScenarioRun, Trajectory, Scenario]:
    """Load and simulate one shipped scenario (or a TOML path) and collect its numbers."""
    scenario, _ = _load_quietly(name)
    p = scenario.params
    traj = simulate(scenario)
    report = p.conditions()
    metrics = traj.metrics(window=TAIL)
    extra: dict[str, float] = {"duration_s": float(traj.t[-1])}
    lm = traj.landmark_position
    excursion = float(np.max(np.linalg.norm(lm - lm[0], axis=1)))
    extra["landmark_excursion_m"] = excursion
    extra["landmark_path_length_m"] = float(np.sum(np.linalg.norm(np.diff(lm, axis=0), axis=1)))
    tail = traj.t >= traj.t[-1] - TAIL
    extra["max_distance_tail_m"] = float(np.max(traj.distance[tail]))
    extra["time_below_3m_s"] = settle_time(traj.t, traj.distance, 3.0)
    extra["negative_distance_readings"] = int(np.count_nonzero(traj.measured_distance < 0.0))
    if p.docking_offset is not None:
        bound = relative_docking_bound(p.period, p.control_gain, p.excitation_gain)
        off_err = np.linalg.norm(traj.relative_position - p.docking_offset, axis=1)
        hold = traj.t >= traj.t[-1] - BOUND_HOLD
        extra["alpha_bar_m"] = bound
        extra["time_within_alpha_bar_s"] = settle_time(traj.t, off_err, bound * (1 + 1e-12))
        extra["max_offset_error_last_50s_m"] = float(np.max(off_err[hold]))
        extra["final_offset_error_m"] = float(off_err[-1])
    gains = {
        "T": p.period,
        "U": p.max_speed,
        "alpha": float(np.max(np.linalg.eigvalsh(p.gain_matrix))),
        "beta": p.control_gain,
        "C": p.excitation_gain,
        "d_eps": p.terminal_distance,
    }
    run = ScenarioRun(
        name=scenario.name,
        reference=scenario.reference,
        description=scenario.description,
        gains=gains,
        in_proven_region=report.holds,
        condition_messages=report.messages,
        metrics=metrics,
        shape=path_shape(traj),
        extra=extra,
    )
    return run, traj, scenario


def reproduce(names: Iterable[str] | None = None, *, progress: ProgressFactory | None = None) -> Reproduction:
    """Run the shipped scenarios and evaluate the claims of Section V and the journal.

    Parameters
    ----------
    names : iterable of str, optional
        Scenarios to run; default all of :func:`rangedock.list_scenarios`. Claims whose
        scenarios were not run are left out.
    progress : callable, optional
        A progress bar factory ``progress(total, label)`` (see :data:`ProgressFactory`), e.g.
        ``rangedock.cli.progress.Progress``; None draws nothing.

    Returns
    -------
    Reproduction
    """
    names = list_scenarios() if names is None else list(names)
    runs: dict[str, ScenarioRun] = {}
    trajs: dict[str, Trajectory] = {}
    scenarios: dict[str, Scenario] = {}
    with _bar(progress, len(names), "scenarios") as bar:
        for name in names:
            run, traj, sc = run_scenario(name)
            runs[run.name], trajs[run.name], scenarios[run.name] = run, traj, sc
            bar.update()
    return Reproduction(runs=runs, claims=evaluate_claims(runs), trajectories=trajs, scenarios=scenarios)


# -- the claims -------------------------------------------------------------------------------
def _outside(runs: Mapping[str, ScenarioRun], names: Sequence[str]) -> str:
    out = [n for n in names if n in runs and not runs[n].in_proven_region]
    if not out:
        return ""
    fig2 = [n for n in out if n in FIG2]
    other = [n for n in out if n not in FIG2]
    parts = []
    if fig2:
        parts.append(
            f"{', '.join(fig2)} {'has' if len(fig2) == 1 else 'have'} C = beta, on the boundary of (10): "
            "outside the proven region (the paper says (18) holds; strictly it does not)"
        )
    for n in other:
        parts.append(f"{n} is outside the proven region: " + "; ".join(runs[n].condition_messages))
    return "; ".join(parts) + ". So this is observed, not guaranteed by Theorem IV.1."


def evaluate_claims(runs: Mapping[str, ScenarioRun]) -> tuple[Claim, ...]:
    """Each claim of Section V (and of the journal's simulations) against our numbers.

    Claims whose scenarios are missing from ``runs`` are skipped.
    """
    claims: list[Claim] = []

    def have(*names: str) -> bool:
        return all(n in runs for n in names)

    def m(name: str) -> Metrics:
        return runs[name].metrics

    def add(
        needs: Sequence[str], key: str, source: str, statement: str, criterion: str,
        make: Callable[[], tuple[dict[str, Any], bool, str]],
    ) -> None:
        if not have(*needs):
            return
        evidence, holds, note = make()
        extra = _outside(runs, needs)
        note = " ".join(x for x in (note, extra) if x)
        claims.append(Claim(key, source, statement, criterion, evidence, bool(holds), note))

    def static_dock() -> tuple[dict[str, Any], bool, str]:
        ev: dict[str, Any] = {}
        for n in FIG2:
            ev[f"{n} docking time [s]"] = m(n).docking_time
        for n in FIG2:
            ev[f"{n} final distance [m]"] = m(n).final_distance
        return ev, all(m(n).docked for n in FIG2), ""

    add(FIG2, "static_cases_dock", "IROS 2018 Sec. V-1, Fig. 2a-d",
        "The docking problem is solved in all 4 static cases",
        "each run's distance falls below 1 m and stays there to the end of the run", static_dock)

    def below(pair: tuple[str, str], quantity: str, value: Callable[[str], Any],
              smaller: str) -> Callable[[], tuple[dict[str, Any], bool, str]]:
        """The claim "``value`` of ``smaller`` is below the other case's", with both as evidence."""
        def evaluate() -> tuple[dict[str, Any], bool, str]:
            other = pair[1] if smaller == pair[0] else pair[0]
            return {f"{n.removeprefix('fig')} {quantity}": value(n) for n in pair}, value(smaller) < value(other), ""
        return evaluate

    def localization(n: str) -> Any:
        return m(n).localization_time

    def docking(n: str) -> Any:
        return m(n).docking_time

    def overshoot(n: str) -> Any:
        return runs[n].shape.overshoot

    pair = ("fig2a", "fig2b")
    add(pair, "alpha_localizes_faster", "IROS 2018 Sec. V-1, Fig. 2a vs 2b",
        "A larger estimator gain alpha leads to faster localization",
        "localization time (||q_tilde|| stays below 0.5 m) of 2b (alpha = 10) < 2a (alpha = 5)",
        below(pair, "localization time [s]", localization, "fig2b"))

    pair = ("fig2b", "fig2c")
    add(pair, "beta_docks_faster", "IROS 2018 Sec. V-1, Fig. 2b vs 2c",
        "A larger control gain beta gives faster convergence to the landmark",
        "docking time of 2c (beta = 5) < 2b (beta = 1)", below(pair, "docking time [s]", docking, "fig2c"))

    add(pair, "beta_localizes_slower", "IROS 2018 Sec. V-1, Fig. 2b vs 2c",
        "... but with a slower estimator convergence",
        "localization time of 2c > 2b", below(pair, "localization time [s]", localization, "fig2b"))

    def beta_osc() -> tuple[dict[str, Any], bool, str]:
        b, c = runs["fig2b"].shape, runs["fig2c"].shape
        ev = {"2b overshoot [m]": b.overshoot, "2c overshoot [m]": c.overshoot,
              "2b zero crossings": b.zero_crossings, "2c zero crossings": c.zero_crossings,
              "2b turning angle [rad]": b.turning_angle, "2c turning angle [rad]": c.turning_angle}
        note = ""
        if c.turning_angle <= b.turning_angle:
            note = ("By total turning angle 2b turns more: that counts the small loops the excitation "
                    "draws with beta = 1 (visible in its path), not a swing about the landmark.")
        return ev, c.overshoot > b.overshoot, note

    add(("fig2b", "fig2c"), "beta_oscillates_more", "IROS 2018 Sec. V-1, Fig. 2b vs 2c",
        "... and a more oscillating trajectory",
        "overshoot (largest excursion of a q component past the landmark) of 2c > 2b",
        beta_osc)

    pair = ("fig2c", "fig2d")
    add(pair, "c4_restores_localization", "IROS 2018 Sec. V-1, Fig. 2c vs 2d",
        "Increasing the excitation C from 1 to 4 recovers the fast localization",
        "localization time of 2d < 2c", below(pair, "localization time [s]", localization, "fig2d"))

    add(pair, "c4_smooth_path", "IROS 2018 Sec. V-1, Fig. 2c vs 2d",
        "... with a smooth trajectory", "overshoot of 2d < 2c", below(pair, "overshoot [m]", overshoot, "fig2d"))

    def c4_fast_dock() -> tuple[dict[str, Any], bool, str]:
        ev = {f"{n} docking time [s]": m(n).docking_time for n in FIG2}
        holds = m("fig2d").docking_time < min(m("fig2a").docking_time, m("fig2b").docking_time)
        note = ""
        if m("fig2c").docking_time < m("fig2d").docking_time:
            note = (f"2c docks {m('fig2d').docking_time - m('fig2c').docking_time:.1f} s sooner than 2d: "
                    "2d is fast, not the fastest to dock.")
        return ev, holds, note

    add(FIG2, "c4_docks_fast", "IROS 2018 Sec. V-1, Fig. 2d",
        "... and the docking problem is also solved fast",
        "docking time of 2d < both beta = 1 cases (2a, 2b)", c4_fast_dock)

    def best() -> tuple[dict[str, Any], bool, str]:
        both = {n: max(m(n).docking_time, m(n).localization_time) for n in FIG2}
        ev: dict[str, Any] = {f"{n} docked and localized from [s]": both[n] for n in FIG2}
        winner = min(FIG2, key=lambda n: both[n])
        fastest_loc = min(FIG2, key=lambda n: m(n).localization_time)
        fastest_dock = min(FIG2, key=lambda n: m(n).docking_time)
        ev["fastest to localize"] = fastest_loc
        ev["fastest to dock"] = fastest_dock
        parts = []
        if fastest_dock != "fig2d":
            parts.append(f"{fastest_dock} docks sooner")
        if fastest_loc != "fig2d":
            parts.append(f"{fastest_loc} localizes sooner")
        note = ("By each time alone 2d is not first: " + ", ".join(parts) + ".") if parts else ""
        return ev, winner == "fig2d", note

    add(FIG2, "fig2d_best", "IROS 2018 Sec. V-1, Fig. 2d",
        "Fig. 2d achieves the best performance among the 4 cases in fast localization and navigation",
        "2d has the smallest time from which it is both docked and localized, "
        "max(docking time, localization time)", best)

    def fig3() -> tuple[dict[str, Any], bool, str]:
        r = runs["fig3"]
        exc = r.extra["landmark_excursion_m"]
        ev = {"landmark excursion [m]": exc, "landmark path length [m]": r.extra["landmark_path_length_m"],
              "mean distance, last 100 s [m]": r.metrics.mean_distance_window,
              "max distance, last 100 s [m]": r.extra["max_distance_tail_m"],
              "final distance [m]": r.metrics.final_distance}
        holds = r.extra["max_distance_tail_m"] < 0.1 * exc
        return ev, holds, ""

    add(("fig3",), "fig3_tracks", "IROS 2018 Sec. V-2, Fig. 3",
        "The UAV is still able to track the slowly drifting landmark (19)",
        "the largest distance over the last 100 s is below 10% of the landmark's excursion "
        "(largest distance from where it started)", fig3)

    def ideal3d() -> tuple[dict[str, Any], bool, str]:
        mm = m("journal_3d_ideal")
        ev = {"docking time (d < 0.5 m) [s]": mm.docking_time, "final distance [m]": mm.final_distance,
              "initial distance [m]": mm.initial_distance, "final error [m]": mm.final_error}
        return ev, mm.docked and mm.final_distance < 0.01 * mm.initial_distance, ""

    add(("journal_3d_ideal",), "journal_3d_converges", "TCST 2020, 3D ideal case",
        "3D docking with the spatial excitation converges",
        "d stays below 0.5 m from some time on and ends below 1% of d_0", ideal3d)

    def noisy3d() -> tuple[dict[str, Any], bool, str]:
        r = runs["journal_3d_noisy"]
        t3 = r.extra["time_below_3m_s"]
        ev = {"time after which d stays below 3 m [s]": t3,
              "mean distance, last 100 s [m]": r.metrics.mean_distance_window,
              "rejected readings": r.metrics.rejections}
        note = ""
        if r.metrics.rejections:
            neg = int(r.extra["negative_distance_readings"])
            note = (f"{r.metrics.rejections} readings were rejected by the navigator, {neg} of them "
                    "negative distances (distance noise on a true distance close to 0).")
        return ev, math.isfinite(t3), note

    add(("journal_3d_noisy",), "journal_noisy_within_3m", "TCST 2020, 3D noisy moving-landmark case",
        "With noisy sensors and a moving landmark, d_k stays below 3 m after some time",
        "the time after which d stays below 3 m to the end of the run exists", noisy3d)

    for name in ("journal_relative", "journal_relative_c10"):
        def rel(name: str = name) -> tuple[dict[str, Any], bool, str]:
            r = runs[name]
            ev = {"alpha_bar [m]": r.extra["alpha_bar_m"],
                  "time from which ||q - q_star|| <= alpha_bar [s]": r.extra["time_within_alpha_bar_s"],
                  "max ||q - q_star||, last 50 s [m]": r.extra["max_offset_error_last_50s_m"]}
            t_in = r.extra["time_within_alpha_bar_s"]
            holds = math.isfinite(t_in) and t_in <= r.extra["duration_s"] - BOUND_HOLD
            return ev, holds, ""

        source = f"TCST 2020, relative docking (C = {runs[name].gains['C']:g})" if name in runs else ""
        add((name,), f"{name}_bound", source, "Relative docking: ||q_k - q_star|| is ultimately bounded by "
            "alpha_bar = (C/beta)(1 + |1 - T beta|)/(2 - T beta)",
            "||q - q_star|| stays <= alpha_bar from some time on, and at least over the last 50 s", rel)
    return tuple(claims)


# -- files ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReproductionFiles:
    """Paths written by :func:`write_reproduction`."""

    report: Path
    summary: Path
    metrics_table: Path
    figures: tuple[Path, ...]


def write_reproduction(
    rep: Reproduction, out_dir: str | Path, *, figures: bool = True, dpi: int = 80,
    progress: ProgressFactory | None = None, command: str = REPRODUCE_COMMAND,
) -> ReproductionFiles:
    """Write ``summary.json``, ``metrics.md``, ``reproduction.md`` and ``figures/*.png``.

    Parameters
    ----------
    rep : Reproduction
    out_dir : path
        Created if missing (its parent must exist). All the files appear, or none
        (:mod:`rangedock._outputs`).
    figures : bool
        Draw the figures (needs matplotlib, the ``plot`` extra).
    dpi : int
        Resolution of the PNGs (80 keeps the committed report small).
    progress : callable, optional
        A progress bar factory for the figures, as in :func:`reproduce`.
    command : str
        The command that made the files, named in the report's header and in summary.json
        (default :data:`REPRODUCE_COMMAND`, the one that makes the committed docs/).
    """
    out = Path(out_dir)
    figure_paths: dict[str, list[Path]] = {}
    with Outputs() as files:
        files.folder(out)
        if figures:
            figure_paths = _write_figures(rep, files, out / "figures", dpi=dpi, progress=progress)
        summary, table, report = out / "summary.json", out / "metrics.md", out / "reproduction.md"
        text = json.dumps({**rep.to_dict(), "command": command}, indent=2) + "\n"
        files.write(summary, lambda tmp: tmp.write_text(text, encoding="utf-8"))
        files.write(table, lambda tmp: tmp.write_text(rep.metrics_table(), encoding="utf-8"))
        markdown = _report_markdown(rep, figure_paths, out, command)
        files.write(report, lambda tmp: tmp.write_text(markdown, encoding="utf-8"))
    return ReproductionFiles(
        report=report, summary=summary, metrics_table=table,
        figures=tuple(p for ps in figure_paths.values() for p in ps),
    )


def _write_figures(
    rep: Reproduction, files: Outputs, folder: Path, *, dpi: int, progress: ProgressFactory | None
) -> dict[str, list[Path]]:
    from .. import plotting as P
    from ..plotting._mpl import pyplot

    plt = pyplot()
    files.folder(folder)
    paths: dict[str, list[Path]] = {}

    def save(key: str, fig: Any, filename: str) -> None:
        path = folder / filename
        try:
            files.write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
        finally:
            plt.close(fig)
        paths.setdefault(key, []).append(path)

    trajs = rep.trajectories
    with _bar(progress, len(trajs) + 1, "figures") as bar:
        fig2 = [trajs[n] for n in FIG2 if n in trajs]
        if fig2:
            save("fig2", P.plot_states_comparison(fig2), "fig2_states.png")
        for name, tr in trajs.items():
            save(name, P.plot_overview(tr), f"{name}_overview.png")
            save(name, P.plot_lyapunov(tr), f"{name}_lyapunov.png")
            sc = rep.scenarios[name]
            if sc.params.docking_offset is not None:
                bound = rep.runs[name].extra["alpha_bar_m"]
                save(name, P.plot_offset_error(tr, sc.params.docking_offset, bound), f"{name}_offset.png")
            bar.update()
        bar.update()
    return paths


def _report_markdown(
    rep: Reproduction, figs: Mapping[str, Sequence[Path]], out: Path, command: str = REPRODUCE_COMMAND
) -> str:
    from .._version import __version__

    lines = [
        "# Reproduction of the paper's simulations",
        "",
        f"Generated by `{command}` (rangedock {__version__}); do not edit by hand, "
        "run the command again. The numbers below are computed from the runs, the verdicts from "
        "the numbers (`rangedock.paper.evaluate_claims`). Raw numbers: "
        "[summary.json](summary.json); metrics alone: [metrics.md](metrics.md).",
        "",
        "Definitions (one rule for every engine: docs/user-guide.md, \"What docked means\"): "
        "*docking time* is the first time after which the true distance stays below "
        "the docking radius (1 m for Fig. 2, 0.5 m for Fig. 3 and the journal's ideal case, 3 m "
        "for the noisy case), and for Section VI, whose navigator stops at a terminal distance "
        "d_eps = 1.5 m, the time the navigator declared DOCKED; *localization time* the first time after which "
        "||q_tilde|| stays below 0.5 m; *time / bound* the docking time over (d_0 - radius) / U, "
        "the fastest any controller within the speed limit could get there; *overshoot* the "
        "largest excursion of a component of q past the landmark, on the side opposite to where "
        "it started: our measure of an oscillating path (see `rangedock.paper.path_shape`, "
        "which also reports zero crossings and the turning angle).",
        "",
        f"**All claims shown by our runs: {'yes' if rep.all_claims_hold else 'no'}** "
        f"({sum(c.holds for c in rep.claims)} of {len(rep.claims)}).",
        "",
    ]
    outside = [r for r in rep.runs.values() if not r.in_proven_region]
    if outside:
        lines += ["## Outside the proven region", ""]
        lines.append(
            "These shipped scenarios break condition (9) or (10), so Theorem IV.1 does not guarantee "
            "them; they are shipped with `enforce_conditions = false` (loading them warns a "
            "`ParameterWarning`). The paper says its condition (18) holds for Fig. 2a and 2b; with "
            "C = beta = 1 they sit on the boundary of (10), C < beta, so strictly it does not."
        )
        lines.append("")
        for r in outside:
            lines.append(f"* **{r.name}** ({r.reference}): " + "; ".join(r.condition_messages))
        lines.append("")
    lines += ["## Claims", "", rep.claims_table(), ""]
    for c in rep.claims:
        lines.append(f"* **{c.key}** - {'shown' if c.holds else 'NOT shown'}. Criterion: {c.criterion}."
                     + (f" {c.note}" if c.note else ""))
    lines += ["", "## Metrics of every shipped scenario", "", rep.metrics_table(), ""]
    if "fig2" in figs:
        lines += ["## Fig. 2: the four static cases", "",
                  "Rows top to bottom: 2a, 2b, 2c, 2d; red q, blue q_hat, green q_tilde, as in the paper.", ""]
        for p in figs["fig2"]:
            lines.append(f"![Fig. 2]({p.relative_to(out).as_posix()})")
        lines.append("")
    for name, run in rep.runs.items():
        lines += [f"## {name}: {run.reference}", "", run.description, ""]
        g = run.gains
        lines.append(
            f"T = {g['T']:g} s, U = {g['U']:g} m/s, alpha = {g['alpha']:g}, beta = {g['beta']:g}, "
            f"C = {g['C']:g}, d_eps = {g['d_eps']:g} m; "
            f"{'inside' if run.in_proven_region else '**outside**'} the proven region of (9)-(10)."
        )
        lines.append("")
        for p in figs.get(name, []):
            lines.append(f"![{name}]({p.relative_to(out).as_posix()})")
        lines.append("")
    lines += flight_section(out)
    return "\n".join(lines)


#: Written by ``benchmarks/flight.py --update-doc`` into docs/: the Section VI flights on SITL.
FLIGHT_TABLE = "flight-table.md"


def flight_section(out: Path) -> list[str]:
    """The report's section on Section VI flown by a real autopilot (ArduCopter SITL), from
    ``out/flight-table.md`` when the flight benchmark has written it there (it needs SITL, so the
    report includes its last results rather than flying); none otherwise."""
    table = Path(out) / FLIGHT_TABLE
    if not table.is_file():
        return []
    return ["## Section VI on a real autopilot: ArduCopter SITL", "",
            table.read_text(encoding="utf-8").strip(), ""]
