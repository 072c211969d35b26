"""``catheter-twin reproduce [--quick] --out DIR``: every thesis experiment the twin covers, with
the thesis' value, the twin's, the band and a verdict per row (docs/reproduce.md).

Exit codes: 0 the report is written (whatever its verdicts: it is a report); 2 bad input (the
folder is a file or not empty, an unknown experiment, a bad parameter file), before anything is
written; 130 / 143 after Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin.app.reproduce import experiment_names, reproduce
from twin.params import ORIENTATIONS, load_params
from twin.records.report import format_value, report_dict
from twin.run.interrupts import sigterm_as_interrupt

__all__ = ["register"]


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _reproduce(args: argparse.Namespace) -> int:
    from twin.app.reproduce import check_out_dir

    out = Path(args.out)
    check_out_dir(out)  # before the parameters load: a file as --out is refused first
    params = load_params(args.params)
    if args.orientation is not None:
        params = params.replace(rig={"orientation": args.orientation})
    with sigterm_as_interrupt():
        outcome = reproduce(
            out,
            quick=args.quick,
            params=params,
            params_path=args.params,
            only=args.only,
            progress=None if args.json else _progress,
        )
    report = outcome.report
    if args.json:
        print(json.dumps(report_dict(report)))
        return 0
    for r in report.rows:
        mark = {"pass": "pass", "fail": "FAIL", "error": "ERROR"}.get(r.verdict, r.verdict)
        print(
            f"{mark:>5}  {r.figure.id:<50} {format_value(r.value, r.figure.unit):>14}  "
            f"band {r.band.text(r.figure.unit)}"
        )
    c = report.counts()
    print(
        f"reproduce ({report.mode}): {c['pass']} pass, {c['fail']} fail, {c['error']} error of "
        f"{len(report.rows)} rows in {report.wall_s:.0f} s -> {outcome.files['report.md']}, "
        f"{outcome.files['report.html']}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from twin.app.cli import DescriptionAndDefaultsFormatter

    p = sub.add_parser(
        "reproduce",
        help="run every thesis experiment the twin covers; report.md / report.html with verdicts",
        description=(
            "Run the thesis experiments the twin covers (arc statics, thermal 2.22 and sleeve,\n"
            "MAS plateaus, PCB pair, slow and fast pulses, step, circle, planar step and sine\n"
            "with the HRNN feed-forward, IK and the ablation path) and write DIR/report.md,\n"
            "DIR/report.html, DIR/report.json and the figures (PNG), run folders in DIR/runs/.\n"
            "Each row: the thesis section or figure, the quantity, the thesis value, the twin's,\n"
            "the band, the verdict, the orientation to gravity. docs/reproduce.md explains them.\n\n"
            "exit 0: the report is written (also when a verdict fails); 2: bad input (nothing\n"
            "written); 130/143: interrupted"
        ),
        formatter_class=DescriptionAndDefaultsFormatter,
    )
    p.add_argument("--out", required=True, metavar="DIR", help="the report folder: new or empty")
    p.add_argument(
        "--quick",
        action="store_true",
        help="closed-loop runs with the truth sensor instead of the cameras (about 1.5 minutes "
        "on 2 cores instead of about 4)",
    )
    p.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        default=None,
        help=f"run only these experiments: {', '.join(experiment_names())} (default: all)",
    )
    p.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    p.add_argument(
        "--orientation",
        choices=tuple(ORIENTATIONS),
        default=None,
        help="the rig's orientation to gravity for the MuJoCo runs (default: the parameters')",
    )
    p.add_argument("--json", action="store_true", help="print the report's rows as JSON")
    p.set_defaults(func=_reproduce)
