"""``catheter-twin tune`` (or ``python -m twin.commands.tune``): tune the PI / PID on the twin.

The tuning method is :func:`controllers.tuning.tune` (Ziegler-Nichols open loop, then Nelder-Mead
on a closed-loop step cost); this module supplies the plant: one plane of :class:`twin.sim.Twin`
(default parameters with the seeded tendon scatter), driven through the antagonistic split with the
other plane's tendons off and measured by the true tip sampled and held at the camera rate (what
the 5 Hz cameras give, without rendering: the tracker's error is small next to the hold, see
docs/controllers.md). Every experiment starts from a freshly reset twin, so the result is
deterministic; ``docs/controllers.md`` records the command that produced ``TWIN_TUNED_GAINS``.

Like ``twin/commands/run.py``, this is one of the command modules allowed to import ``controllers``
(lazily); ``controllers`` itself never imports the simulator.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from twin.errors import InvalidInput
from twin.measurement import TipMeasurement
from twin.params import TwinParams, load_params

__all__ = ["register", "twin_duty_plant", "tune_on_twin", "main"]

DEFAULT_REFERENCE_DEG = 45.0
"""Plane step of the tuning cost: the circle's plane amplitude (and ~ the step's 42.4 deg)."""
DEFAULT_LAMBDA_S = 3.0
"""IMC closed-loop time constant of the start: the fast thermal mode (2.22, tau1 = 3 s)."""
DEFAULT_CIRCLE_WEIGHT = 2000.0
"""Cost per unit of relative RMS error on the circle plane: 1 deg RMS on 45 deg costs 44, about the
step's ITAE (docs/controllers.md)."""
DEFAULT_CIRCLE_PERIOD_S = 360.0 / 4.3
"""One revolution of the thesis circle at 4.3 deg/s (Fig 4.18) [s]."""
DEFAULT_CHATTER_WEIGHT = 200.0
"""Cost per unit of mean |du| per period: a relay-like answer (|du| ~ 0.05) costs ~10, a smooth
step ~0.1 (docs/controllers.md)."""


def twin_duty_plant(
    params: TwinParams, seed: int = 0
) -> Callable[[], Callable[[Any], TipMeasurement]]:
    """A :data:`controllers.tuning.DutyStep` factory on one reused twin, reset per experiment.

    Each call resets the twin (straight, ambient, wires installed, scatter from ``seed``) and returns
    ``step(duty) -> TipMeasurement`` that advances one control period and reads the true tip.
    """
    from twin.sensors import TruthSensor
    from twin.sim import Twin

    tw = Twin(params, seed=seed)
    sensor = TruthSensor(tw)

    def make() -> Callable[[Any], TipMeasurement]:
        tw.reset(seed)

        def step(duty: Any) -> TipMeasurement:
            tw.step(duty)
            return sensor.measure()

        return step

    return make


def tune_on_twin(
    kind: str,
    *,
    params: TwinParams | None = None,
    plane: str = "xz",
    seed: int = 0,
    camera_rate_hz: float | None = 5.0,
    reference_deg: float = DEFAULT_REFERENCE_DEG,
    duration_s: float = 60.0,
    identify_s: float = 90.0,
    step_command: float = 0.6,
    max_evaluations: int = 40,
    initial_rule: str = "surrogate",
    closed_loop_time_s: float = DEFAULT_LAMBDA_S,
    chatter_weight: float = DEFAULT_CHATTER_WEIGHT,
    circle_weight: float = DEFAULT_CIRCLE_WEIGHT,
    circle_period_s: float = DEFAULT_CIRCLE_PERIOD_S,
    log: Callable[[Any, float], None] | None = None,
) -> Any:
    """:func:`controllers.tuning.tune` on one plane of the twin; returns its ``TuningResult``.

    Args:
        kind: "pi" or "pid".
        params: twin parameters (default: the model's file, scatter on).
        plane: "xz" or "yz".
        seed: scatter seed of the twin.
        camera_rate_hz: sample-and-hold rate of the measurement, None for every control period.
        reference_deg: closed-loop plane step of the cost [deg].
        duration_s, identify_s: closed-loop and open-loop experiment lengths [s].
        step_command: open-loop identification step (duty of the plane's + tendon).
        max_evaluations: closed-loop runs allowed to Nelder-Mead.
        initial_rule: start of Nelder-Mead: "surrogate" (default: the provisional
            ``SURROGATE_GAINS``, tuned on the thermal surrogate), "imc" or "ziegler-nichols".
        closed_loop_time_s: lambda of the IMC start [s].
        chatter_weight: weight of mean |du| in the cost (:class:`controllers.tuning.TuningCost`).
        circle_weight: weight of the circle-plane tracking task (relative RMS error of
            ``reference_deg`` sin(2 pi t / ``circle_period_s``) over one period); 0 leaves it out.
        circle_period_s: its period [s] (the thesis circle: 360 deg at 4.3 deg/s, 83.7 s).
        log: called with (gains, cost) after every evaluation.
    """
    from controllers.pid import SURROGATE_GAINS
    from controllers.tuning import TrackingTask, TuningCost, plane_plant, sine_reference, tune

    if camera_rate_hz is not None and not (math.isfinite(camera_rate_hz) and camera_rate_hz > 0):
        raise InvalidInput(f"camera rate {camera_rate_hz!r} Hz: must be > 0 (or None)")
    p = params or load_params()
    plant = plane_plant(twin_duty_plant(p, seed), plane)
    amplitude = math.radians(reference_deg)
    tracking = (
        TrackingTask(
            sine_reference(amplitude, circle_period_s),
            circle_period_s,
            amplitude,
            circle_weight,
        )
        if circle_weight > 0
        else None
    )
    return tune(
        plant,
        kind,
        step_command=step_command,
        reference_rad=math.radians(reference_deg),
        identify_s=identify_s,
        duration_s=duration_s,
        max_evaluations=max_evaluations,
        cost=TuningCost(chatter_weight=chatter_weight),
        initial_rule="imc" if initial_rule == "surrogate" else initial_rule,
        initial_gains=SURROGATE_GAINS[kind] if initial_rule == "surrogate" else None,
        closed_loop_time_s=closed_loop_time_s,
        tracking=tracking,
        ts_s=p.loop.control_period_s,
        sample_period_s=None if camera_rate_hz is None else 1.0 / camera_rate_hz,
        log=log,
    )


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
    p.add_argument("--kind", choices=("pi", "pid", "both"), default="both")
    p.add_argument("--plane", choices=("xz", "yz"), default="xz")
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
    """``python -m twin.commands.tune``: the ``tune`` sub-command on its own."""
    from twin.errors import TwinError

    parser = argparse.ArgumentParser(prog="python -m twin.commands.tune")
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
