"""Every command's --help: each option explained, its default shown once, no raw markup."""

from __future__ import annotations

import argparse
import re

import pytest

from twin.app.cli import build_parser


def _commands() -> dict[str, argparse.ArgumentParser]:
    found: dict[str, argparse.ArgumentParser] = {}

    def walk(prefix: str, parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    found[f"{prefix} {name}".strip()] = sub
                    walk(f"{prefix} {name}", sub)

    walk("", build_parser())
    return found


COMMANDS = _commands()


def test_every_command_is_found():
    assert {"run", "replay", "plot", "bench", "hil", "tune", "ik", "calibrate"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_explains_every_option_and_shows_each_default_once(name):
    parser = COMMANDS[name]
    text = parser.format_help()
    assert "(default: None)" not in text and "(default: False)" not in text
    assert "``" not in text and ":class:" not in text and ":func:" not in text
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        assert action.help, f"{name} {action.option_strings[-1]} has no help"
        shown = parser._get_formatter()._expand_help(action)
        assert len(re.findall(r"default", shown, flags=re.I)) <= 1, f"{name}: {shown!r}"
        meaningful = action.default not in (None, False) and not isinstance(
            action, argparse._VersionAction
        )
        if meaningful:
            assert "default" in shown.lower(), f"{name} {action.option_strings[-1]}: {shown!r}"


def test_the_readme_lists_every_command():
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    missing = [n for n in COMMANDS if not re.search(rf"catheter-twin {re.escape(n)}\b", readme)]
    # sub-actions may be listed as `hrnn eval` after a `catheter-twin hrnn fit` on the same line
    missing = [n for n in missing if f"`{n.split()[-1]} " not in readme and f"`{n} " not in readme]
    assert not missing, missing
