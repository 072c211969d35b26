"""``catheter-twin run SCENARIO``: run an experiment and write its run folder."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from twin.arcplot import run_arc
from twin.params import load_params

__all__ = ["register"]


def _default_out(name: str) -> Path:
    return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def _run(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    out = Path(args.out) if args.out else _default_out(args.scenario)
    if args.scenario == "arc":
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
    raise AssertionError("unreachable: argparse restricts the choices")  # pragma: no cover


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario and write its run folder")
    p.add_argument("scenario", choices=["arc"], help="arc: statics check against the circular arc")
    p.add_argument("--out", default=None, help="run folder (default: runs/<scenario>-<time>)")
    p.add_argument("--params", default=None, help="parameter TOML (default: the model's)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run)
