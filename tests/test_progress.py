"""Progress: a bar on a terminal, plain lines in a file or CI, never on stdout."""

from __future__ import annotations

import io
import json
import re

import pytest

from twin.app.cli import main
from twin.errors import InvalidParameter
from twin.run.progress import LINES_PER_RUN, progress_periods, resolve_progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_mode_follows_the_stream_unless_asked():
    assert resolve_progress(None, io.StringIO()) == "lines"
    assert resolve_progress(None, _Tty()) == "bar"
    assert resolve_progress(True, io.StringIO()) == "lines"
    assert resolve_progress(False, _Tty()) == "off"
    assert resolve_progress("off", _Tty()) == "off"
    with pytest.raises(InvalidParameter, match="allowed"):
        resolve_progress("loud")


def test_lines_come_at_each_tenth_and_end_at_the_last_sample():
    out = io.StringIO()
    seen = list(progress_periods(501, 0.02, "lines", "step", stream=out))
    assert seen == list(range(501))
    lines = out.getvalue().splitlines()
    assert len(lines) == LINES_PER_RUN
    assert lines[0].startswith("step: 1.0/10.0 s simulated (10 %)")
    assert lines[-1].startswith("step: 10.0/10.0 s simulated (100 %)")
    off = io.StringIO()
    assert list(progress_periods(5, None, "off", stream=off)) == list(range(5))
    assert off.getvalue() == ""


def test_a_run_without_a_terminal_prints_lines_on_stderr_and_json_on_stdout(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "step", "--sensor", "truth", "--duration", "2", "--no-render", "--json"]
    assert main([*args, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["complete"] is True  # stdout is the JSON alone
    lines = [ln for ln in captured.err.splitlines() if re.match(r"step: [\d.]+/2\.0 s", ln)]
    assert len(lines) == LINES_PER_RUN, captured.err
    assert "(100 %)" in lines[-1]
