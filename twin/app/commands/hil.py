"""``catheter-twin rig serve`` (the virtual rig) and ``catheter-twin hil`` (a real-time run on a rig).

Exit codes of ``hil``: 0 done, 2 bad input (unknown backend, no rig at the address, bad channel map:
nothing was energised), 4 a latched fault stopped the run (the log holds it up to the fault).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin.app.compose import HRNN_MODELS_HELP, hrnn_models_option
from twin.app.hil import IO_KINDS, run_hil
from twin.errors import FaultError, InvalidInput
from twin.params import load_params
from twin.run.folder import default_run_dir
from twin.run.scenarios import make_scenario, scenario_names
from twin.run.sensors import sensor_names

__all__ = ["register", "FAULT_EXIT"]

FAULT_EXIT = 4


def _serve(args: argparse.Namespace) -> int:
    from twin.io.rig_server import VirtualRig
    from twin.thermal.thermocouple import ThermocoupleSpec

    rig = VirtualRig(
        load_params(args.params),
        host=args.host,
        port=args.port,
        deliver="none" if args.no_render else args.deliver,
        camera_rate_hz=args.camera_rate,
        thermocouples=ThermocoupleSpec() if args.thermocouples else None,
        seed=args.seed,
    )
    port = rig.bind()

    def ready(p: int) -> None:
        if args.port_file:
            Path(args.port_file).write_text(f"{p}\n", encoding="utf-8")
        print(f"rig: listening on {args.host}:{p} (Ctrl-C to stop)", flush=True)

    try:
        rig.serve(args.seconds, on_ready=ready)
    except KeyboardInterrupt:
        pass
    print(f"rig: stopped after {rig.time_s:.1f} s (port {port})", file=sys.stderr)
    return 0


def _live_scenario(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The ``live`` scenario: set-points streamed as JSON lines (tcp:PORT or stdin)."""
    from twin.run.references import LiveReference, parse_live_source
    from twin.run.scenarios import Scenario

    if not args.live or args.duration is None:
        raise InvalidInput("hil live needs --live tcp:PORT|stdin and --duration S")
    kind, port = parse_live_source(args.live)
    live = LiveReference(stale_s=args.live_stale)
    where = "stdin"
    if kind == "tcp":
        where = f"127.0.0.1:{live.listen_tcp(port)}"
    else:
        live.listen_stdin()
    print(f'live: send JSON lines {{"theta_deg": .., "phi_deg": ..}} to {where}', flush=True)
    scenario = Scenario(
        name="live",
        duration_s=args.duration,
        reference_at=live.reference_at,
        reference_stale=live.stale,
        description=f"live set-points from {where}",
    )
    return scenario, live


def _hil_replay(args: argparse.Namespace, hrnn_models: Path | None) -> int:
    """``hil --io replay --log LOG.h5``: a recorded run played back at its own pace, in real time."""
    from twin.io.replay import ReplayBackend, load_recorded_log
    from twin.run.scenarios import Scenario
    from twin.run.sensors import sensor_entry

    if not args.log:
        raise InvalidInput("--io replay needs --log LOG.h5")
    recorded = load_recorded_log(args.log)
    backend = ReplayBackend(recorded, deliver=sensor_entry(args.sensor).needs)
    t = recorded.data["t_s"]
    scenario = Scenario(
        name="replay",
        duration_s=float(t[-1] - t[0]),
        reference_at=backend.recorded_reference_at(),
        description=f"real-time replay of {args.log}",
    )
    out = Path(args.out) if args.out else default_run_dir("hil-replay")
    try:
        summary = run_hil(
            scenario,
            recorded.params,
            out,
            args.controller,
            io="replay",
            sensor=args.sensor,
            backend=backend,
            hrnn_models=hrnn_models,
        )
    except FaultError as fault:
        print(f"catheter-twin: fault: {fault.reason} (log in {out})", file=sys.stderr)
        return FAULT_EXIT
    print(json.dumps(summary) if args.json else f"hil replay of {args.log} -> {out}")
    return 0


def _hil(args: argparse.Namespace) -> int:
    if args.io not in IO_KINDS:
        raise InvalidInput(f"unknown --io {args.io!r}; expected one of {', '.join(IO_KINDS)}")
    hrnn_models = hrnn_models_option(args.controller, args.hrnn_models)
    params = load_params(args.params)
    live = None
    if args.io == "replay":
        return _hil_replay(args, hrnn_models)
    if args.scenario is None:
        raise InvalidInput("hil needs a SCENARIO (or --io replay --log LOG.h5)")
    if args.scenario == "live":
        scenario, live = _live_scenario(args)
    else:
        if args.live:
            raise InvalidInput("--live goes with the scenario `live`")
        scenario = make_scenario(
            args.scenario,
            theta_deg=args.theta,
            phi_deg=args.phi,
            duration_s=args.duration,
            waypoints_path=Path(args.file) if args.file else None,
            params=params,
        )
    out = Path(args.out) if args.out else default_run_dir(f"hil-{args.scenario}")
    from twin.io.cameras import camera_source

    camera = camera_source(args.camera)  # checked for every backend: a bad spec fails first
    backend = None
    if args.io == "nidaqmx":
        from twin.io.daq import DaqBackend, load_channel_map

        if not args.channels:
            raise InvalidInput("--io nidaqmx needs --channels MAP.toml")
        if camera is None and args.sensor == "camera":
            raise InvalidInput("--io nidaqmx with the camera sensor needs --camera opencv:A,B")
        backend = DaqBackend(load_channel_map(args.channels), camera=camera)
    elif camera is not None:
        raise InvalidInput("--io virtual renders its own frames: use --camera rendered")
    try:
        summary = run_hil(
            scenario,
            params,
            out,
            args.controller,
            io=args.io,
            rig=args.rig,
            sensor=args.sensor,
            seed=args.seed,
            backend=backend,
            hrnn_models=hrnn_models,
        )
    except FaultError as fault:
        print(
            f"catheter-twin: fault: {fault.reason} (outputs zeroed; log in {out})", file=sys.stderr
        )
        return FAULT_EXIT
    finally:
        if live is not None:
            live.close()
    if args.json:
        print(json.dumps(summary))
    else:
        keys = ("rise_time_s", "steady_state_error_theta_deg", "steady_state_error_phi_deg")
        parts = [f"{k}={summary[k]:.3g}" for k in keys if isinstance(summary.get(k), float)]
        print(
            f"hil {scenario.name} [{summary['controller']}, {args.io}]: "
            + ", ".join(parts)
            + f"; jitter p99 {summary['loop_jitter_ms_p99']:.2f} ms, deadline misses "
            f"{summary['deadline_miss_fraction']:.3%} -> {out}"
        )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("rig", help="the virtual rig: the twin in real time behind a socket")
    rsub = r.add_subparsers(dest="rig_command", metavar="ACTION", required=True)
    s = rsub.add_parser("serve", help="serve the virtual rig on loopback (one client at a time)")
    s.add_argument("--host", default="127.0.0.1", help="loopback address (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=5555, help="TCP port (0: any free one)")
    s.add_argument("--port-file", default=None, help="write the port here once listening")
    s.add_argument(
        "--deliver",
        choices=("frames", "tip"),
        default="frames",
        help="camera frames or a tip sensor",
    )
    s.add_argument("--no-render", action="store_true", help="no cameras, no tip: duties in only")
    s.add_argument("--camera-rate", type=float, default=5.0, help="camera frames per second")
    s.add_argument("--thermocouples", action="store_true", help="report K-type readings")
    s.add_argument(
        "--seed", type=int, default=0, help="tendon scatter seed (a reset may change it)"
    )
    s.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="stop after this rig time [s] (default: run until stopped)",
    )
    s.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    s.set_defaults(func=_serve)

    h = sub.add_parser("hil", help="run a closed-loop scenario in real time on a rig")
    h.add_argument(
        "scenario",
        nargs="?",
        choices=(*scenario_names("closed-loop"), "live"),
        help="closed-loop scenario, or live (set-points streamed with --live); none with "
        "--io replay",
    )
    h.add_argument("--log", default=None, help="--io replay: the recorded log.h5")
    h.add_argument("--live", default=None, help="live: tcp:PORT (loopback) or stdin")
    h.add_argument(
        "--live-stale",
        type=float,
        default=1.0,
        help="live: a set-point older than this is stale [s]",
    )
    h.add_argument("--io", default="virtual", help=f"backend: {', '.join(IO_KINDS)}")
    h.add_argument("--rig", default=None, help="virtual rig HOST:PORT (default none)")
    h.add_argument("--channels", default=None, help="nidaqmx: channel map TOML")
    h.add_argument(
        "--camera",
        default="rendered",
        help="rendered (the rig's own), opencv:A,B (two webcams), file:PATH.mp4 or png:DIR",
    )
    h.add_argument("--sensor", choices=sensor_names(), default="camera", help="tip sensor")
    h.add_argument(
        "--controller", default="pi", help="pi (default), pid, pid-thesis, hrnn-ff, hrnn-ff+pi, off"
    )
    h.add_argument("--hrnn-models", default=None, metavar="DIR", help=HRNN_MODELS_HELP)
    h.add_argument(
        "--theta",
        type=float,
        default=None,
        help="step/circle: theta reference [deg] (default: the scenario's)",
    )
    h.add_argument(
        "--phi", type=float, default=None, help="step: phi reference [deg] (default: 45)"
    )
    h.add_argument("--file", default=None, help="waypoints CSV")
    h.add_argument(
        "--duration", type=float, default=None, help="run time [s] (default: the scenario's)"
    )
    h.add_argument("--seed", type=int, default=0, help="the virtual rig's scatter seed")
    h.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    h.add_argument("--out", default=None, help="run folder (default: runs/hil-<scenario>-<time>)")
    h.add_argument("--json", action="store_true", help="print the summary as JSON")
    h.set_defaults(func=_hil)
