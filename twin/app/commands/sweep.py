"""``catheter-twin sweep SPEC.toml --out DIR``: a grid or Monte Carlo sweep of runs on the twin.

Exit codes: 0 every case ran; 1 some case failed (the table is written, failures included);
2 bad input (the spec, the folder, the engine), before anything is written; 130 / 143 after
Ctrl-C / SIGTERM, with the table of the cases finished so far.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin.app.sweep import CASES_DIR, RESULTS_PARQUET, run_sweep
from twin.app.sweep_cases import load_spec
from twin.app.sweep_engines import ENGINES, check_engine, default_workers
from twin.app.sweep_spec import Case, example_names
from twin.run.interrupts import sigterm_as_interrupt

__all__ = ["register"]

_EPILOG = """examples:
  catheter-twin sweep pi-vs-pid --out sweeps/pi-vs-pid      # a packaged example
  catheter-twin sweep pi-vs-pid --out sweeps/pi-vs-pid      # again: resumes, skips what is done
  catheter-twin sweep my.toml --out sweeps/mine --workers 2
  catheter-twin sweep my.toml --out sweeps/mine --engine ray --address auto
  catheter-twin sweep my.toml --out x --dry-run             # check the spec, list its cases

SPEC may name a packaged example instead of a file: {examples}
the spec format: docs/sweep.md
"""


def _varying(cases: list[Case]) -> list[str]:
    keys = list(dict.fromkeys(k for c in cases for k in c.options))
    return [k for k in keys if len({json.dumps(c.options.get(k)) for c in cases}) > 1] or keys[:1]


def _dry_run(cases: list[Case], as_json: bool) -> int:
    if as_json:
        print(json.dumps([{"id": c.id, "options": c.options} for c in cases]))
        return 0
    keys = _varying(cases)
    for c in cases:
        print(c.id, " ".join(f"{k}={c.options.get(k)}" for k in keys))
    print(f"{len(cases)} cases", file=sys.stderr)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    check_engine(args.engine, args.workers, args.address)
    spec = load_spec(args.spec)
    if args.dry_run:
        return _dry_run(list(spec.cases), args.json)
    out = Path(args.out)
    with sigterm_as_interrupt():
        outcome = run_sweep(
            spec, out, engine=args.engine, workers=args.workers, address=args.address
        )
    if args.json:
        print(json.dumps(outcome.to_dict()))
    else:
        print(
            f"sweep {spec.name}: {outcome.cases} cases: {outcome.ran} run, {outcome.skipped} "
            f"already done, {outcome.failed} failed, {outcome.wall_s:.1f} s -> "
            f"{out / RESULTS_PARQUET}"
        )
    if outcome.failed:
        print(
            f"catheter-twin sweep: {outcome.failed} case(s) failed: the error column of "
            f"{out / 'results.csv'}, tracebacks in {out / CASES_DIR}/<id>/error.txt",
            file=sys.stderr,
        )
    return 1 if outcome.failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    from twin.app.cli import DescriptionAndDefaultsFormatter

    p = sub.add_parser(
        "sweep",
        help="a grid / Monte Carlo sweep of runs: one run folder per case, a results table, plots",
        description=(
            "Run every case of a sweep spec (a TOML file: [base] options, [grid] axes,\n"
            "[monte_carlo] seeds) on the twin, one run folder per case under DIR/cases/, then\n"
            "write DIR/results.parquet, DIR/results.csv and DIR/plots/. Rerun on the same DIR\n"
            "to resume: finished cases are skipped.\n\n"
            "exit 0: every case ran; 1: some case failed (recorded in the table);\n"
            "2: bad input (nothing written); 130/143: interrupted (the table of what finished)"
        ),
        epilog=_EPILOG.format(examples=", ".join(example_names()) or "(none installed)"),
        formatter_class=DescriptionAndDefaultsFormatter,
    )
    p.add_argument(
        "spec",
        metavar="SPEC",
        help="the sweep spec (TOML; docs/sweep.md), or a packaged example's name",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="the sweep folder: new, empty, or this sweep's (resume)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="local: a process pool on this machine; ray: Ray tasks (pip install "
        "'catheter-twin[ray]')",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help=f"runs at once (default: local one per core, {default_workers()} here; "
        "ray: the cluster's CPUs)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="ray: a running cluster (e.g. auto, ray://HOST:10001); default: start a local one",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="check the spec and list its cases; write nothing"
    )
    p.add_argument("--json", action="store_true", help="print the outcome (or the cases) as JSON")
    p.set_defaults(func=_sweep)
