"""``rangedock check``: do given gains satisfy conditions (9)-(10), by what margin, and what would."""

from __future__ import annotations

import argparse
import warnings

from ..errors import ParameterWarning
from ..params import DockingParams, check_conditions, suggest_gains


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "check",
        help="check gains against conditions (9)-(10) of the paper",
        description="Tell whether gains satisfy condition (9) alpha (T U)^2 < 2 and condition (10) "
        "C < beta < 1/T of the paper (Theorem IV.1: with them, the UAV docks and the estimate "
        "converges, with ideal sensors), by what margin, and what values would satisfy them. "
        "Symbols: T period, U max speed, alpha = Gamma estimator gain, beta control gain, "
        "C excitation gain.",
        epilog="Exit code 0 when (9) and (10) hold, 1 when one fails, 2 for an invalid value "
        "(e.g. a negative period). Example: rangedock check --period 0.1 --max-speed 0.75 "
        "--estimator-gain 10 --control-gain 5 --excitation-gain 4",
    )
    p.add_argument("--period", type=float, required=True, metavar="T", help="sampling period T [s]")
    p.add_argument("--max-speed", type=float, required=True, metavar="U", help="speed limit U [m/s]")
    p.add_argument("--estimator-gain", type=float, required=True, metavar="ALPHA",
                   help="estimator gain alpha, Gamma = alpha I [1/m^2] (journal: gamma)")
    p.add_argument("--control-gain", type=float, required=True, metavar="BETA",
                   help="control gain beta [1/s] (journal: B)")
    p.add_argument("--excitation-gain", type=float, required=True, metavar="C",
                   help="excitation gain C [1/s] (journal: alpha)")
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
        f" (estimator gain must be < {rep.estimator_gain_limit:.2f})"
    )
    print(
        f"condition (10) C < beta < 1/T: {args.excitation_gain:g} < {args.control_gain:g} < "
        f"{rep.control_gain_limit:.6g}  -> {'holds' if rep.holds_10 else 'FAILS'}, margin {rep.margin_10:.6g}"
        f" (min(beta - C, 1/T - beta))"
    )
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
