"""``catheter-twin tune`` (or ``python -m twin.app.commands.tune``): tune the PI / PID on the twin.

The plant and the method are :mod:`twin.app.tuning`; this module is the command line around them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twin.app.compose import HRNN_MODELS_HELP
from twin.app.tuning import (
    DEFAULT_CHATTER_WEIGHT,
    DEFAULT_CIRCLE_WEIGHT,
    DEFAULT_LAMBDA_S,
    DEFAULT_REFERENCE_DEG,
    TUNABLE_KINDS,
    tune_on_twin,
)
from twin.errors import InvalidInput
from twin.params import load_params

__all__ = ["register", "main"]


def _result_dict(kind: str, res: Any, args: argparse.Namespace, wall_s: float) -> dict[str, Any]:
    g = res.gains
    return {
        "kind": kind,
        "gains": {"kp": g.kp, "ki": g.ki, "kd": g.kd},
        "gains_per_degree": {
            "kp": g.kp * math.pi / 180,
            "ki": g.ki * math.pi / 180,
            "kd": g.kd * math.pi / 180,
        },
        "cost": res.cost,
        "initial_gains": {
            "kp": res.initial_gains.kp,
            "ki": res.initial_gains.ki,
            "kd": res.initial_gains.kd,
        },
        "initial_cost": res.initial_cost,
        "fopdt": {
            "gain_rad_per_duty": res.model.gain,
            "time_constant_s": res.model.time_constant_s,
            "dead_time_s": res.model.dead_time_s,
            "rms_residual_rad": res.model.rms_residual,
        },
        "max_sensitivity": res.max_sensitivity,
        "evaluations": res.evaluations,
        "plane": args.plane,
        "seed": args.seed,
        "camera_rate_hz": args.camera_rate,
        "reference_deg": args.reference,
        "duration_s": args.duration,
        "identify_s": args.identify,
        "max_evaluations": args.max_evaluations,
        "initial_rule": args.rule,
        "closed_loop_time_s": args.closed_loop_time,
        "chatter_weight": args.chatter_weight,
        "circle_weight": args.circle_weight,
        "wall_time_s": wall_s,
    }


def _tune(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.camera_rate) and args.camera_rate >= 0):
        raise InvalidInput(f"--camera-rate {args.camera_rate!r} Hz: must be >= 0 (0: no hold)")
    for name in ("duration", "identify"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise InvalidInput(f"--{name} {value!r} s: must be a positive number of seconds")
    if args.max_evaluations < 1:
        raise InvalidInput(f"--max-evaluations {args.max_evaluations}: must be >= 1")
    if args.hrnn_models is not None and args.kind != "hrnn-ff+pi":
        raise InvalidInput("--hrnn-models goes with --kind hrnn-ff+pi")
    params = load_params(args.params)
    kinds = ("pi", "pid") if args.kind == "both" else (args.kind,)
    results = []
    for kind in kinds:

        def log(g: Any, c: float, kind: str = kind) -> None:
            if args.verbose:
                print(
                    f"{kind}: kp={g.kp:.4g} ki={g.ki:.4g} kd={g.kd:.4g} cost={c:.5g}",
                    file=sys.stderr,
                    flush=True,
                )

        t0 = time.perf_counter()
        res = tune_on_twin(
            kind,
            params=params,
            plane=args.plane,
            seed=args.seed,
            camera_rate_hz=args.camera_rate if args.camera_rate > 0 else None,
            reference_deg=args.reference,
            duration_s=args.duration,
            identify_s=args.identify,
            max_evaluations=args.max_evaluations,
            initial_rule=args.rule,
            closed_loop_time_s=args.closed_loop_time,
            chatter_weight=args.chatter_weight,
            circle_weight=args.circle_weight,
            log=log,
            hrnn_models=None if args.hrnn_models is None else Path(args.hrnn_models),
        )
        results.append(_result_dict(kind, res, args, time.perf_counter() - t0))
        g = res.gains
        if not args.json:
            print(
                f"{kind}: PidGains(kp={g.kp:.4f}, ki={g.ki:.4f}, kd={g.kd:.4f})  cost "
                f"{res.cost:.4g} (start {res.initial_cost:.4g}), Ms "
                f"{res.max_sensitivity:.2f}, FOPDT K={res.model.gain:.3f} rad/duty "
                f"T={res.model.time_constant_s:.2f} s L={res.model.dead_time_s:.2f} s, "
                f"{res.evaluations} runs"
            )
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(results))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="tune the PI / PID gains on one plane of the twin")
    p.add_argument(
        "--kind",
        choices=(*TUNABLE_KINDS, "both"),
        default="both",
        help="controller form(s) to tune (both: pi and pid; hrnn-ff+pi: the residual PI of the "
        "HRNN feed-forward controller, with the feed-forward in the loop)",
    )
    p.add_argument("--hrnn-models", default=None, metavar="DIR", help=HRNN_MODELS_HELP)
    p.add_argument(
        "--plane", choices=("xz", "yz"), default="xz", help="plane to identify and tune on"
    )
    p.add_argument("--params", default=None, help="parameter TOML (default: the model's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tendon scatter")
    p.add_argument(
        "--camera-rate",
        type=float,
        default=5.0,
        help="sample-and-hold rate of the measurement [Hz]; 0 measures every period",
    )
    p.add_argument(
        "--reference",
        type=float,
        default=DEFAULT_REFERENCE_DEG,
        help="closed-loop plane step of the cost [deg]",
    )
    p.add_argument("--duration", type=float, default=60.0, help="closed-loop run length [s]")
    p.add_argument(
        "--identify", type=float, default=90.0, help="open-loop identification step length [s]"
    )
    p.add_argument("--max-evaluations", type=int, default=40, help="Nelder-Mead budget")
    p.add_argument(
        "--rule",
        choices=("surrogate", "imc", "ziegler-nichols"),
        default="surrogate",
        help="start of Nelder-Mead",
    )
    p.add_argument(
        "--closed-loop-time",
        type=float,
        default=DEFAULT_LAMBDA_S,
        help="IMC lambda of the start [s]",
    )
    p.add_argument(
        "--chatter-weight",
        type=float,
        default=DEFAULT_CHATTER_WEIGHT,
        help="cost weight of mean |du|",
    )
    p.add_argument(
        "--circle-weight",
        type=float,
        default=DEFAULT_CIRCLE_WEIGHT,
        help="cost weight of the circle-plane tracking task (0: step only)",
    )
    p.add_argument("--out", default=None, help="write the results as JSON to this file")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("-v", "--verbose", action="store_true", help="print every evaluation")
    p.set_defaults(func=_tune)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m twin.app.commands.tune``: the ``tune`` sub-command on its own."""
    from twin.errors import TwinError

    parser = argparse.ArgumentParser(prog="python -m twin.app.commands.tune")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["tune", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args))
    except TwinError as exc:
        print(f"tune: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
