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


def _bench(args: argparse.Namespace) -> int:
    results = collect(args.quick, args.only)
    if args.json:
        print(json.dumps(results))
    else:
        for key, value in results.items():
            print(f"{key:>36}: {value:.4g}" if isinstance(value, float) else f"{key:>36}: {value}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure speed (physics, SMA loop, rendering, tracker)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="shorter runs (noisier numbers)")
    p.add_argument("--only", nargs="*", help="benchmark modules to run (default: all)")
    p.set_defaults(func=_bench)
