"""``catheter-twin bench [--json] [--quick]``: the project's timing goals, measured in one run.

Each module in ``twin.app.benchmarks`` contributes keys through ``run(quick) -> dict``; ratios (such as
the loop's cost over bare ``mj_step``) are measured inside one run so that machine load cancels.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys

import twin.app.benchmarks
from twin.errors import InvalidInput

__all__ = ["register", "collect"]


def collect(quick: bool, only: list[str] | None = None) -> dict[str, object]:
    results: dict[str, object] = {}
    modules = sorted(pkgutil.iter_modules(twin.app.benchmarks.__path__), key=lambda i: i.name)
    unknown = sorted(set(only or ()) - {i.name for i in modules})
    if unknown:
        raise InvalidInput(
            f"--only {' '.join(unknown)}: no such benchmark; expected {', '.join(i.name for i in modules)}"
        )
    for info in modules:
        if only and info.name not in only:
            continue
        module = importlib.import_module(f"twin.app.benchmarks.{info.name}")
        print(f"bench: {info.name} ...", file=sys.stderr, flush=True)
        results.update(module.run(quick))
    return results


GOALS: dict[str, tuple[str, float]] = {
    "loop_real_time_factor": (">=", 20.0),
    "step_truth_real_time_factor": (">=", 100.0),
    "step_camera_real_time_factor": (">=", 4.0),
    "step_camera_realism_real_time_factor": (">=", 3.0),
    "loop_cost_over_plain_mj_step": ("<=", 1.5),
    "tracker_ms_per_pair": ("<", 5.0),
    "camera_loop_real_time_factor": (">=", 2.0),
    "hrnn_ff_ms_p99": ("<=", 2.0),
    "env_steps_per_s": (">=", 1000.0),
    "sweep_speedup_2_workers": (">=", 1.8),
}
"""The speed goals `--check` holds a run to (docs/decisions.md)."""

TABLE: tuple[tuple[str, str], ...] = (
    ("physics_steps_per_s", "bare chain, plain mj_step"),
    ("loop_real_time_factor", "SMA loop alone, no rendering"),
    ("loop_cost_over_plain_mj_step", "SMA loop per step / plain mj_step"),
    ("loop_cost_over_mj_step", "... / mj_step replaying the loop's own trajectory"),
    ("loop_cost_over_resting_mj_step", "... / mj_step on the resting chain"),
    ("step_truth_real_time_factor", "thesis step, truth sensor, guard and log"),
    ("step_camera_real_time_factor", "thesis step through the cameras at 5 Hz"),
    ("step_camera_realism_real_time_factor", "... with webcam realism"),
    ("hrnn_update_us", "4 tendons x 400 neurons"),
    ("loop_network_evaluations_per_update", "HRNN evaluations per load-line solve (deterministic)"),
    ("render_ms_per_stereo_frame", "640x480, 4x MSAA, llvmpipe"),
    ("tracker_ms_per_pair", "OpenCV tip tracker"),
    ("camera_loop_real_time_factor", "loop + cameras, no controller"),
    ("env_steps_per_s", "Gymnasium env, one step = Ts, truth sensor, no rendering"),
    ("env_overhead_fraction", "... share of the loop, guard, observer and env"),
    ("ik_solve_ms_p50", "mink IK, one segment"),
    ("ik_solve_ms_p99", "mink IK, one segment"),
    ("hrnn_ff_ms_p99", "HRNN feed-forward, one 20 ms control step"),
    ("material_fit_s", "default material, full fit"),
    ("sweep_1_worker_s", "sweep of 8 thesis steps (truth sensor, 60 s each), 1 worker"),
    ("sweep_2_workers_s", "... the same 8 cases, 2 workers"),
    ("sweep_speedup_2_workers", "... 1-worker wall time / 2-worker wall time"),
)
"""The README's speed table, in order (`--markdown`)."""


def check_goals(results: dict[str, object]) -> list[str]:
    """The goals a run missed, in words (missing keys count as missed)."""
    ops = {">=": lambda a, b: a >= b, "<=": lambda a, b: a <= b, "<": lambda a, b: a < b}
    missed = []
    for key, (op, goal) in GOALS.items():
        value = results.get(key)
        if not isinstance(value, float) or not ops[op](value, goal):
            missed.append(f"{key} = {value!r}, goal {op} {goal:g}")
    return missed


def markdown_table(results: dict[str, object]) -> str:
    """The README's speed table from one run's results."""
    lines = ["| key | what | value | goal |", "|---|---|---|---|"]
    for key, what in TABLE:
        value = results.get(key)
        shown = f"{value:.3g}" if isinstance(value, float) else "-"
        goal = " ".join(map(str, GOALS[key])) if key in GOALS else "-"
        lines.append(f"| `{key}` | {what} | {shown} | {goal} |")
    return "\n".join(lines)


def _bench(args: argparse.Namespace) -> int:
    results = collect(args.quick, args.only)
    if args.json:
        print(json.dumps(results))
    elif args.markdown:
        print(markdown_table(results))
    else:
        for key, value in results.items():
            print(f"{key:>36}: {value:.4g}" if isinstance(value, float) else f"{key:>36}: {value}")
    if args.check:
        missed = check_goals(results)
        for line in missed:
            print(f"bench: goal missed: {line}", file=sys.stderr)
        return 1 if missed else 0
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure speed (physics, SMA loop, rendering, tracker)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--markdown", action="store_true", help="print the README's speed table")
    p.add_argument("--check", action="store_true", help="exit 1 when a speed goal is missed")
    p.add_argument("--quick", action="store_true", help="shorter runs (noisier numbers)")
    p.add_argument("--only", nargs="*", help="benchmark modules to run (default: all)")
    p.set_defaults(func=_bench)
