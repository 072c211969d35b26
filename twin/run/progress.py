"""Progress of a run: a bar on a terminal, plain lines in a log file or CI, nothing when asked.

A bar (tqdm) redraws one line with carriage returns, which a file or a CI log shows as one line
at the end, or as a thousand; so where stderr is not a terminal the run prints a plain line at
every tenth of its periods instead (``step: 30.0/60.0 s simulated (50 %), 2.1 s wall, 14.3x real
time``). Progress always goes to stderr: stdout stays free for ``--json``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from typing import Literal, TextIO

from tqdm import tqdm

from twin.errors import InvalidParameter

__all__ = ["ProgressMode", "resolve_progress", "progress_periods", "LINES_PER_RUN"]

ProgressMode = Literal["bar", "lines", "off"]
LINES_PER_RUN = 10
"""Plain progress lines a run prints when stderr is not a terminal (one per tenth, the last at 100 %)."""


def resolve_progress(progress: bool | str | None, stream: TextIO | None = None) -> ProgressMode:
    """The mode for ``progress``: None or True -> a bar on a terminal, else lines; False -> off."""
    if progress is False:
        return "off"
    if progress is None or progress is True:
        target = sys.stderr if stream is None else stream
        isatty = getattr(target, "isatty", None)
        return "bar" if callable(isatty) and isatty() else "lines"
    if progress in ("bar", "lines", "off"):
        return progress  # type: ignore[return-value]
    raise InvalidParameter(f"progress = {progress!r}; allowed: bar, lines, off, True, False, None")


def progress_periods(
    n_samples: int,
    period_s: float | None,
    mode: ProgressMode,
    description: str = "",
    stream: TextIO | None = None,
) -> Iterator[int]:
    """``range(n_samples)`` that reports progress in ``mode``.

    ``period_s`` (the control period) turns sample indices into simulated seconds in the lines;
    None reports periods instead.
    """
    if mode == "bar":
        yield from tqdm(range(n_samples), unit="step", desc=description or None)
        return
    if mode == "off" or n_samples <= 0:
        yield from range(n_samples)
        return
    out = sys.stderr if stream is None else stream
    label = f"{description}: " if description else ""
    last = n_samples - 1
    marks = {round(k * last / LINES_PER_RUN) for k in range(1, LINES_PER_RUN + 1)}
    wall0 = time.perf_counter()
    for index in range(n_samples):
        if index in marks:  # before the sample: a loop may stop at its last one
            wall_s = time.perf_counter() - wall0
            percent = 100.0 * index / max(last, 1)
            if period_s is None:
                done, speed = f"{index}/{last} periods", ""
            else:
                sim_s = index * period_s
                done = f"{sim_s:.1f}/{last * period_s:.1f} s simulated"
                speed = f", {sim_s / wall_s:.1f}x real time" if wall_s > 0 else ""
            print(
                f"{label}{done} ({percent:.0f} %), {wall_s:.1f} s wall{speed}",
                file=out,
                flush=True,
            )
        yield index
