"""``rangedock check``: check gains against conditions (9)-(10) of the paper.

Tell whether gains satisfy condition (9) alpha (T U)^2 < 2 and condition (10) C < beta < 1/T of
the paper (Theorem IV.1: with them, the UAV docks and the estimate converges, with ideal
sensors), by what margin, and what values would satisfy them. Symbols: T period, U max speed,
alpha = Gamma estimator gain, beta control gain, C excitation gain.
"""

from __future__ import annotations

import argparse
import warnings

from ..errors import ParameterWarning
from ..params import DockingParams, check_conditions, gain_bound, suggest_gains
from ._common import add_gain_arguments, command


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(sub, "check", __doc__, failure="when (9) or (10) fails (or C = 0)",
                example="rangedock check --period 0.1 --max-speed 0.75 --estimator-gain 10 --control-gain 5 "
                "--excitation-gain 4")
    add_gain_arguments(p, required=True)
    p.add_argument("--dimension", type=int, choices=(2, 3), default=2,
                   help="m: 2 (planar excitation, Remark III.2) or 3 (the journal's spatial signal), used to "
                   "validate the parameters as DockingParams would; (9)-(10) do not depend on it. Default 2")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    excitation = "planar" if args.dimension == 2 else "spatial"
    from .. import excitation as exc

    # Constructing the parameters validates every value (positive period, ...); an invalid one
    # raises ParameterError, which main() reports with exit code 2.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        DockingParams(
            period=args.period, max_speed=args.max_speed, estimator_gain=args.estimator_gain,
            control_gain=args.control_gain, excitation_gain=args.excitation_gain,
            excitation=exc.planar() if excitation == "planar" else exc.spatial(), enforce_conditions=False,
        )
    rep = check_conditions(args.period, args.max_speed, args.estimator_gain, args.control_gain, args.excitation_gain)
    T, U = args.period, args.max_speed
    print(f"T = {T:g} s, U = {U:g} m/s, alpha = {args.estimator_gain:g}, beta = {args.control_gain:g}, "
          f"C = {args.excitation_gain:g}, m = {args.dimension}")
    print(
        f"condition (9)  alpha (T U)^2 < 2: {args.estimator_gain:g} * ({T:g} * {U:g})^2 = {rep.condition_9:.6g}"
        f"  -> {'holds' if rep.holds_9 else 'FAILS'}, margin {rep.margin_9:.6g}"
        f" (estimator gain must be {gain_bound(rep.estimator_gain_limit)})"
    )
    # (10) is the chain C < beta < 1/T; Theorem IV.1 also needs C > 0 (persistent excitation),
    # which ConditionReport folds into holds_10. Print each part with its own verdict.
    C, beta = args.excitation_gain, args.control_gain
    broken = [part for part, ok in (("C < beta", C < beta), ("beta < 1/T", beta < rep.control_gain_limit)) if not ok]
    print(
        f"condition (10) C < beta < 1/T: {C:g} < {beta:g} < {rep.control_gain_limit:.6g}  -> "
        + (f"FAILS ({' and '.join(broken)} fails)" if broken else "holds")
        + f", margin {rep.margin_10:.6g} (min(beta - C, 1/T - beta))"
    )
    if C <= 0.0:
        print(f"excitation C > 0: C = {C:g}  -> FAILS (without the excitation (8) the estimate is not "
              "persistently excited)")
    if rep.holds:
        print("(9) and (10) hold: Theorem IV.1 applies (docking and localization with ideal sensors).")
        return 0
    for msg in rep.messages:
        print(f"  {msg}")
    s = suggest_gains(args.period, args.estimator_gain, args.control_gain, args.excitation_gain, rep)
    fixed = check_conditions(T, U, s["estimator_gain"], s["control_gain"], s["excitation_gain"])
    if fixed.holds:
        print(
            "these would satisfy both: "
            f"--estimator-gain {s['estimator_gain']:.6g} --control-gain {s['control_gain']:.6g} "
            f"--excitation-gain {s['excitation_gain']:.6g} (with the same period and max speed)"
        )
    print("outside the proven region; DockingParams(..., enforce_conditions=False) runs it with a warning.")
    return 1
