"""The README's quick start is what CI runs, and it opens the README."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"## Quick start\s*\n+```bash\n(.*?)```", text, re.S)
    assert m, "README must have a 'Quick start' heading followed by a bash block"
    return [line for line in m.group(1).splitlines() if line.strip()]


def test_quick_start_has_exactly_two_commands():
    assert len(quick_start_commands()) == 2


def test_ci_runs_the_readme_install_and_test_commands():
    install, tests = quick_start_commands()
    ci = (ROOT / ".ci" / "run").read_text()
    install_part, sep, main_job = install.partition(" && .venv/bin/catheter-twin run ")
    assert sep and main_job, "command 1 installs, then runs the main job"
    assert install_part in ci
    assert tests.startswith(".venv/bin/python -m pytest")
    assert tests in ci or tests.replace("pytest", "pytest -q -p no:cacheprovider") in ci


def test_quick_start_comes_first():
    text = (ROOT / "README.md").read_text()
    first_heading = re.search(r"^## .*$", text, re.M)
    assert first_heading and first_heading.group(0) == "## Quick start"
