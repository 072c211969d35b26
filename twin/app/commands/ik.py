"""``catheter-twin ik --target X Y Z``: the bending that puts the tip on a 3-D point (mink IK).

Exit codes: 0 reachable, 3 unreachable (the nearest reachable point is printed), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math

from twin.app.targeting import make_ik
from twin.errors import InvalidInput
from twin.params import load_params

__all__ = ["register", "UNREACHABLE_EXIT"]

UNREACHABLE_EXIT = 3


def _ik(args: argparse.Namespace) -> int:
    values = [*args.target, *(args.approach or [])]
    if not all(math.isfinite(v) for v in values):
        raise InvalidInput(f"--target / --approach must be finite numbers, got {values}")
    ik = make_ik(load_params(args.params), args.segments)
    result = ik.solve(args.target, approach=args.approach)
    report = {
        "reachable": result.reachable,
        "theta_deg": math.degrees(result.theta_rad),
        "phi_deg": math.degrees(result.phi_rad),
        "segments": [
            {"theta_deg": math.degrees(th), "phi_deg": math.degrees(ph)}
            for th, ph in result.bends_rad
        ],
        "tip_m": [float(v) for v in result.tip_m],
        "residual_mm": result.residual_m * 1e3,
        "approach_error_deg": None
        if result.approach_error_rad is None
        else math.degrees(result.approach_error_rad),
        "reason": result.reason,
        "iterations": result.iterations,
        "seconds": result.seconds,
    }
    if args.json:
        print(json.dumps(report))
    else:
        bends = "; ".join(
            f"theta {s['theta_deg']:.2f} deg, phi {s['phi_deg']:.2f} deg"
            for s in report["segments"]
        )
        tip = ", ".join(f"{v * 1e3:.2f}" for v in result.tip_m)
        state = "reachable" if result.reachable else f"NOT reachable ({result.reason}); nearest"
        print(f"{state}: {bends}; tip ({tip}) mm, residual {report['residual_mm']:.3g} mm")
    return 0 if result.reachable else UNREACHABLE_EXIT


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ik",
        help="inverse kinematics: the bend (theta, phi per segment) that puts the tip on a point",
        description="Exit 0 when the target is reachable, 3 when not (the nearest reachable "
        "point is printed), 2 for bad input.",
    )
    p.add_argument(
        "--target",
        type=float,
        nargs=3,
        required=True,
        metavar=("X", "Y", "Z"),
        help="tip target in the base frame [m] (z along the straight tube)",
    )
    p.add_argument(
        "--approach",
        type=float,
        nargs=3,
        default=None,
        metavar=("DX", "DY", "DZ"),
        help="wanted tip direction (two or more segments; default: free)",
    )
    p.add_argument(
        "--segments", type=int, default=1, help="independently bent segments (default 1)"
    )
    p.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    p.add_argument("--json", action="store_true", help="print the answer as JSON")
    p.set_defaults(func=_ik)
