"""The ``catheter-twin`` command line: one sub-command module per area under ``twin/app/commands``.

Errors the package raises on purpose (:class:`twin.errors.TwinError`) print one line and exit 2;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from twin.errors import TwinError

__all__ = ["main", "build_parser", "DescriptionAndDefaultsFormatter"]

# Each module defines ``register(subparsers)``, which adds its sub-command(s) with a ``func``.
COMMAND_MODULES = (
    "twin.app.commands.model",
    "twin.app.commands.run",
    "twin.app.commands.hrnn",
    "twin.app.commands.vision",
    "twin.app.commands.tune",
    "twin.app.commands.identify",
    "twin.app.commands.ik",
    "twin.app.commands.hil",
    "twin.app.commands.bench",
    "twin.app.commands.sweep",
    "twin.app.commands.reproduce",
)


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends ``(default: X)`` where it says something: not when the help already names the
    default, nor for None (the help says what happens then) or a flag's False."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if "default" in text.lower() or default is None or default is False:
            return text
        if isinstance(default, str) and default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


class DescriptionAndDefaultsFormatter(_DefaultsFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults as above, and a description printed as written (a command's usage examples)."""


class _Parser(argparse.ArgumentParser):
    """Sub-command parsers whose --help shows every option's default."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]


def build_parser() -> argparse.ArgumentParser:
    import twin

    parser = argparse.ArgumentParser(
        prog="catheter-twin",
        description="MuJoCo digital twin of an SMA-actuated robotic catheter.",
    )
    parser.add_argument("--version", action="version", version=f"catheter-twin {twin.__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # an area not built yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except TwinError as exc:
        print(f"catheter-twin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        from twin.run.interrupts import Terminated

        terminated = isinstance(exc, Terminated)
        print(f"catheter-twin: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 143 if terminated else 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
