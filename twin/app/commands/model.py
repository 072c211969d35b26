"""``catheter-twin model build|check|timestep``: regenerate and inspect the MJCF files, and
measure the physics step against h = 1 ms."""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import mujoco

from twin.app.timestep import (
    CANDIDATE_STEPS_S,
    HRNN_PERIOD_S,
    markdown_table,
    study,
    timestep_params,
)
from twin.errors import InvalidInput, PhysicsError
from twin.model.builder import MODEL_DIR, compile_scene, write_model_files
from twin.model.physics import step
from twin.params import load_params

__all__ = ["register", "structural_counts"]


def structural_counts(model: mujoco.MjModel) -> dict[str, int]:
    """The counts a golden test pins (menagerie habit)."""
    return {
        "nbody": model.nbody,
        "njnt": model.njnt,
        "nq": model.nq,
        "ntendon": model.ntendon,
        "nu": model.nu,
        "nsite": model.nsite,
        "ncam": model.ncam,
        "ngeom": model.ngeom,
        "nlight": model.nlight,
    }


def _build(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    out = Path(args.out)
    paths = write_model_files(params, out)
    for p in paths:
        print(f"wrote {p}")
    return 0


def _check(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise InvalidInput(f"--seconds {args.seconds!r}: allowed (0, 3600] s")
    scene = Path(args.scene) if args.scene else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = compile_scene(load_params()) if scene is None else compile_scene(path=scene)
    data = mujoco.MjData(model)
    problems = [str(w.message) for w in caught]
    missing = [
        f"{kind} {name!r}"
        for kind, obj, names in (
            ("tendon", mujoco.mjtObj.mjOBJ_TENDON, ("xz+", "xz-", "yz+", "yz-")),
            ("site", mujoco.mjtObj.mjOBJ_SITE, ("base", "tip")),
        )
        for name in names
        if mujoco.mj_name2id(model, obj, name) < 0
    ]
    if missing:
        problems.append(f"not a catheter scene: no {', '.join(missing)}")
    try:
        step(model, data, int(round(args.seconds / model.opt.timestep)))
    except PhysicsError as exc:
        problems.append(str(exc))
    report = {
        "scene": str(scene) if scene else "default parameters",
        **structural_counts(model),
        "warnings": problems,
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(" ".join(f"{k}={v}" for k, v in report.items() if k not in ("warnings",)))
        print("warnings: " + ("; ".join(problems) if problems else "none"))
    return 1 if problems else 0


def _timestep(args: argparse.Namespace) -> int:
    steps = [v / 1e3 for v in args.steps_ms]
    periods = [v / 1e3 for v in args.hrnn_ms]
    params = load_params(args.params)
    for h in steps:
        timestep_params(params, h)  # refuse a step that does not divide Ts before any run
    rows = study(params, steps, hrnn_periods_s=periods, quick=args.quick)
    if args.json:
        print(json.dumps(rows))
    else:
        print(markdown_table(rows))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="build or check the MJCF catheter and scene")
    msub = p.add_subparsers(dest="model_command", metavar="ACTION", required=True)
    b = msub.add_parser(
        "build", help="write catheter.xml and scene.xml (default: ./models/catheter)"
    )
    b.add_argument("--params", default=None, help="parameter TOML (default: the model's)")
    b.add_argument("--out", default=str(MODEL_DIR), help="output folder")
    b.set_defaults(func=_build)
    c = msub.add_parser("check", help="load a scene, step it, print counts and warnings")
    c.add_argument(
        "scene",
        nargs="?",
        default=None,
        help="scene XML (default: built from the default parameters)",
    )
    c.add_argument("--seconds", type=float, default=1.0, help="simulated time to step")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_check)
    t = msub.add_parser(
        "timestep",
        help="each physics step against h = 1 ms, open and closed loop (the step's decision)",
    )
    t.add_argument(
        "--steps-ms",
        type=float,
        nargs="+",
        default=[1e3 * h for h in CANDIDATE_STEPS_S],
        help="candidate physics steps [ms]; each must divide Ts",
    )
    t.add_argument(
        "--hrnn-ms",
        type=float,
        nargs="+",
        default=[1e3 * HRNN_PERIOD_S],
        help="HRNN update periods [ms] tried with each step (multiples of it; default 5)",
    )
    t.add_argument("--quick", action="store_true", help="20 s runs instead of 60 s")
    t.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    t.add_argument("--json", action="store_true", help="print the rows as one JSON document")
    t.set_defaults(func=_timestep)
