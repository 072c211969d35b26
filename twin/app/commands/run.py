"""``catheter-twin run SCENARIO``, ``replay LOG.h5`` and ``plot LOG.h5``.

The scenario choices, their help and which options each one reads come from the scenario registry
(:data:`twin.run.scenarios.SCENARIOS`), the sensor choices from :data:`twin.run.sensors.SENSORS`:
adding either is one definition there, nothing here.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from twin.app import targeting  # noqa: F401  (registers the ablation-path scenario)
from twin.app.checks import check_duration, check_seed
from twin.app.compose import (
    DEFAULT_CAMERA_RATE_HZ,
    DEFAULT_CONTROLLER,
    HRNN_MODELS_HELP,
    hrnn_models_option,
    replay_run,
    run_params,
    run_scenario,
)
from twin.errors import InvalidInput
from twin.params import load_params
from twin.records.log import check_writable, jsonable
from twin.run.folder import default_run_dir
from twin.run.scenarios import SCENARIOS, scenario_entry
from twin.run.sensors import sensor_names

__all__ = ["register"]

_STEP_KEYS = (
    "rise_time_s",
    "settling_time_s",
    "overshoot_deg",
    "steady_state_error_theta_deg",
    "steady_state_error_phi_deg",
    "rms_error_theta_deg",
    "rms_error_phi_deg",
)


def _print_arc(summary: dict[str, Any], out: Path) -> None:
    for row in summary["cases"]:
        print(
            f"{row['tendon']:>4} {row['theta_target_deg']:5.1f} deg: tip error "
            f"{row['tip_error_mm']:.3f} mm = {row['tip_error_percent_l']:.3f} % of L"
        )
    print(f"arc: max tip error {summary['max_tip_error_percent_l']:.3f} % of L -> {out}")


def _print_open_loop(name: str, summary: dict[str, Any], out: Path) -> None:
    line = (
        f"{name}: {summary['duration_s']:.1f} s simulated at "
        f"{summary['real_time_factor']:.1f}x real time"
    )
    if "peak_bend_deg" in summary:
        line += (
            f"; peak bend {summary['peak_bend_deg']:.1f} deg, residual "
            f"{summary['residual_bend_deg']:.1f} deg, peak T {summary['peak_temperature_c']:.1f} C"
        )
    print(f"{line} -> {out}")


def _print_closed_loop(name: str, summary: dict[str, Any], out: Path) -> None:
    parts = [f"{k}={summary[k]:.3g}" for k in _STEP_KEYS if isinstance(summary.get(k), float)]
    print(
        f"{name} [{summary['controller']}, {summary.get('sensor')}]: "
        + ", ".join(parts)
        + f"; {summary['real_time_factor']:.1f}x real time -> {out}"
    )


def _run(args: argparse.Namespace) -> int:
    entry = scenario_entry(args.scenario)
    check_seed(args.seed)
    check_duration(args.duration)
    if entry.kind != "closed-loop":
        unused = [
            f
            for f, v in (
                ("--controller", args.controller),
                ("--sensor", args.sensor),
                ("--camera-rate", args.camera_rate),
                ("--hrnn-models", args.hrnn_models),
            )
            if v is not None
        ]
        if args.realism or args.save_frames:
            unused += ["--realism"] * args.realism + ["--save-frames"] * args.save_frames
        if unused:
            raise InvalidInput(
                f"{args.scenario} is {entry.kind}: it does not use {', '.join(unused)}"
            )
    hrnn_models = hrnn_models_option(args.controller or DEFAULT_CONTROLLER, args.hrnn_models)
    out = Path(args.out) if args.out else default_run_dir(args.scenario)
    if entry.kind == "check":
        if entry.check is None:  # register_scenario guarantees it
            raise InvalidInput(f"{args.scenario}: no check")
        params = load_params(args.params)
        check_writable(out)
        summary = entry.check(params, out)
        print(json.dumps(jsonable(summary))) if args.json else _print_arc(summary, out)
        return 0
    params = run_params(args.params, scatter=not args.no_scatter)
    summary = run_scenario(
        args.scenario,
        params,
        out,
        scenario_options={
            "theta_deg": args.theta,
            "phi_deg": args.phi,
            "current_a": args.current,
            "input_path": Path(args.input) if args.input else None,
            "waypoints_path": Path(args.file) if args.file else None,
            "points_path": Path(args.points) if args.points else None,
            "duration_s": args.duration,
        },
        controller=args.controller,
        sensor="truth" if args.no_render else args.sensor,
        camera_rate_hz=args.camera_rate,
        realism=args.realism,
        save_frames=args.save_frames,
        seed=args.seed,
        hrnn_models=hrnn_models,
    )
    if args.json:
        print(json.dumps(jsonable(summary)))
    elif entry.kind == "closed-loop":
        _print_closed_loop(args.scenario, summary, out)
    else:
        _print_open_loop(args.scenario, summary, out)
    return 0


def _replay(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else default_run_dir("replay")
    summary = replay_run(
        Path(args.log),
        out,
        controller=args.controller,
        sensor=args.sensor,
        hrnn_models=hrnn_models_option(args.controller, args.hrnn_models),
    )
    if args.json:
        print(json.dumps(jsonable(summary)))
    else:
        same = "identical to" if summary["duty_identical"] else "differs from"
        print(
            f"replay [{summary['controller']}, {args.sensor}] of {args.log}: "
            f"{summary['replayed_periods']} periods, duty {same} the recorded "
            f"(max |difference| {summary['duty_max_abs_difference']:.3g}) -> {out}"
        )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from twin.io.replay import load_recorded_log
    from twin.records.plots import plot_run, plot_tracking

    recorded = load_recorded_log(args.log)
    out = Path(args.out) if args.out else recorded.path.parent
    out.mkdir(parents=True, exist_ok=True)
    title = str(recorded.attrs.get("scenario", recorded.path.parent.name))
    try:  # the run's metrics and guard limit, drawn on the plots when its summary is there
        summary = json.loads((recorded.path.parent / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {}
    guard = summary.get("safety_events") if isinstance(summary, dict) else None
    limit_c = guard.get("temperature_limit_c") if isinstance(guard, dict) else None
    paths = plot_run(recorded.data, out, title, temperature_limit_c=limit_c)
    if recorded.has("theta_ref_deg"):
        paths += plot_tracking(
            recorded.data,
            out,
            title,
            recorded.params.tube.length_m,
            metrics=summary if isinstance(summary, dict) else None,
        )
    for p in paths:
        print(f"wrote {p}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario and write its run folder")
    p.add_argument(
        "scenario",
        choices=tuple(SCENARIOS),
        help="; ".join(f"{e.name}: {e.summary}" for e in SCENARIOS.values()),
    )
    p.add_argument("--out", default=None, help="run folder (default: runs/<scenario>-<time>)")
    p.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tendon scatter")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated time [s] (default: the scenario's, e.g. step 60, circle 124)",
    )
    p.add_argument(
        "--current",
        type=float,
        default=None,
        help="pulse current [A] (default: the scenario's, 0.28 slow, 0.30 fast)",
    )
    p.add_argument("--input", default=None, help="open-loop duty CSV: t_s, xz+, xz-, yz+, yz-")
    p.add_argument("--no-scatter", action="store_true", help="four identical tendons")
    p.add_argument(
        "--no-render",
        action="store_true",
        help="render nothing (closed loop: same as --sensor truth; open loop never renders)",
    )
    p.add_argument(
        "--controller",
        default=None,
        help="closed loop: pi (default), pid, pid-thesis, hrnn-ff, hrnn-ff+pi, off",
    )
    p.add_argument("--hrnn-models", default=None, metavar="DIR", help=HRNN_MODELS_HELP)
    p.add_argument(
        "--sensor",
        choices=sensor_names(),
        default=None,
        help="closed loop: tip sensor (default: camera)",
    )
    p.add_argument(
        "--camera-rate",
        type=float,
        default=None,
        help=f"closed loop: camera frames per second (default {DEFAULT_CAMERA_RATE_HZ:g})",
    )
    p.add_argument("--realism", action="store_true", help="webcam noise, blur and gain")
    p.add_argument(
        "--save-frames", action="store_true", help="closed loop: PNG frames per view in frames/"
    )
    p.add_argument(
        "--theta",
        type=float,
        default=None,
        help="step/circle: theta reference [deg] (default: the scenario's, step 60, circle 45)",
    )
    p.add_argument(
        "--phi", type=float, default=None, help="step: phi reference [deg] (default: 45)"
    )
    p.add_argument("--file", default=None, help="waypoints CSV: t_s, theta_deg, phi_deg")
    p.add_argument(
        "--points", default=None, help="ablation-path CSV: x_m, y_m, z_m[, dwell_s] (base frame)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run)

    r = sub.add_parser("replay", help="play a recorded run back through the loop with a controller")
    r.add_argument("log", help="the recorded log.h5")
    r.add_argument("--controller", default=None, help="controller (default: the recorded one)")
    r.add_argument("--hrnn-models", default=None, metavar="DIR", help=HRNN_MODELS_HELP)
    r.add_argument(
        "--sensor",
        choices=sensor_names(),
        default="truth",
        help="truth: the recorded measurements; camera: track the saved frames again",
    )
    r.add_argument("--out", default=None, help="run folder (default: runs/replay-<time>)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.set_defaults(func=_replay)

    q = sub.add_parser("plot", help="re-make a run's plots from its log.h5")
    q.add_argument("log", help="the run's log.h5")
    q.add_argument("--out", default=None, help="folder for the PNGs (default: the log's)")
    q.set_defaults(func=_plot)
