"""``catheter-twin run SCENARIO``: run an experiment and write its run folder."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from twin.arcplot import run_arc
from twin.errors import InvalidInput
from twin.params import TwinParams, load_params
from twin.record import check_writable
from twin.runner import DEFAULT_CAMERA_RATE_HZ, run_closed_loop, run_open_loop
from twin.scenarios import (
    CLOSED_LOOP_SCENARIOS,
    OPEN_LOOP_SCENARIOS,
    get_closed_loop_scenario,
    get_scenario,
)
from twin.sensors import SENSORS

__all__ = ["register"]

SCENARIOS = ("arc", *OPEN_LOOP_SCENARIOS, *CLOSED_LOOP_SCENARIOS)


def _default_out(name: str) -> Path:
    return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def _run(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    out = Path(args.out) if args.out else _default_out(args.scenario)
    if args.scenario == "arc":
        check_writable(out)
        summary = run_arc(params, out)
        if args.json:
            print(json.dumps(summary))
        else:
            for row in summary["cases"]:
                print(
                    f"{row['tendon']:>4} {row['theta_target_deg']:5.1f} deg: tip error "
                    f"{row['tip_error_mm']:.3f} mm = {row['tip_error_percent_l']:.3f} % of L"
                )
            print(f"arc: max tip error {summary['max_tip_error_percent_l']:.3f} % of L -> {out}")
        return 0
    if args.no_scatter:
        params = params.replace(loop={"scatter": False})
    if args.scenario in CLOSED_LOOP_SCENARIOS:
        return _run_closed_loop(args, params, out)
    scenario = get_scenario(
        args.scenario,
        current_a=args.current,
        duration_s=args.duration,
        input_path=Path(args.input) if args.input else None,
    )
    summary = run_open_loop(scenario, params, out, seed=args.seed)
    if args.json:
        print(json.dumps(summary))
    else:
        line = (
            f"{scenario.name}: {summary['duration_s']:.1f} s simulated at "
            f"{summary['real_time_factor']:.1f}x real time"
        )
        if "peak_bend_deg" in summary:
            line += (
                f"; peak bend {summary['peak_bend_deg']:.1f} deg, residual "
                f"{summary['residual_bend_deg']:.1f} deg, peak T {summary['peak_temperature_k']:.1f}"
                " K"
            )
        print(f"{line} -> {out}")
    return 0


def _run_closed_loop(args: argparse.Namespace, params: TwinParams, out: Path) -> int:
    # The CLI is the one place where the simulator side meets the controllers package: it turns a
    # controller name into an object; twin.runner only sees the Controller protocol.
    from controllers.registry import make_controller

    scenario = get_closed_loop_scenario(
        args.scenario,
        theta_deg=args.theta,
        phi_deg=args.phi,
        duration_s=args.duration,
        path=Path(args.file) if args.file else None,
    )
    controller = make_controller(args.controller)
    sensor = "truth" if args.no_render else args.sensor
    if not (0 < args.camera_rate <= 60):
        raise InvalidInput(f"--camera-rate {args.camera_rate!r} Hz: allowed (0, 60]")
    summary = run_closed_loop(
        scenario,
        params,
        out,
        controller,
        sensor=sensor,
        camera_rate_hz=args.camera_rate,
        realism=args.realism,
        save_frames=args.save_frames,
        seed=args.seed,
    )
    if args.json:
        print(json.dumps(summary))
    else:
        keys = (
            "rise_time_s",
            "settling_time_s",
            "overshoot_deg",
            "steady_state_error_theta_deg",
            "steady_state_error_phi_deg",
            "rms_error_theta_deg",
            "rms_error_phi_deg",
        )
        parts = [f"{k}={summary[k]:.3g}" for k in keys if isinstance(summary.get(k), float)]
        print(
            f"{scenario.name} [{summary['controller']}, {sensor}]: "
            + ", ".join(parts)
            + f"; {summary['real_time_factor']:.1f}x real time -> {out}"
        )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario and write its run folder")
    p.add_argument(
        "scenario",
        choices=SCENARIOS,
        help="arc: statics check; pulse-slow / pulse-fast: the thesis' current pulses on xz+; "
        "open-loop: a duty table (--input); closed loop: step, circle, planar-step, "
        "planar-sine, waypoints (--file)",
    )
    p.add_argument("--out", default=None, help="run folder (default: runs/<scenario>-<time>)")
    p.add_argument("--params", default=None, help="parameter TOML (default: the model's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tendon scatter")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    p.add_argument("--current", type=float, default=None, help="pulse current [A]")
    p.add_argument("--input", default=None, help="open-loop duty CSV: t_s, xz+, xz-, yz+, yz-")
    p.add_argument("--no-scatter", action="store_true", help="four identical tendons")
    p.add_argument(
        "--no-render",
        action="store_true",
        help="render nothing (closed loop: same as --sensor truth; open loop never renders)",
    )
    p.add_argument("--controller", default="pi", help="closed loop: pi, pid, pid-thesis, off")
    p.add_argument("--sensor", choices=SENSORS, default="camera", help="closed loop: tip sensor")
    p.add_argument(
        "--camera-rate", type=float, default=DEFAULT_CAMERA_RATE_HZ, help="camera frames per second"
    )
    p.add_argument("--realism", action="store_true", help="webcam noise, blur and gain")
    p.add_argument(
        "--save-frames", action="store_true", help="closed loop: PNG frames per view in frames/"
    )
    p.add_argument("--theta", type=float, default=None, help="step/circle: theta reference [deg]")
    p.add_argument("--phi", type=float, default=None, help="step: phi reference [deg]")
    p.add_argument("--file", default=None, help="waypoints CSV: t_s, theta_deg, phi_deg")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run)
