"""Scenarios as data: what drives the twin, for how long, and what to measure.

Open-loop scenarios (this module) give a duty or a constant current per tendon as a function of
time. ``pulse-slow`` and ``pulse-fast`` are the thesis' constant-current experiments (Fig 2.19/2.23
and Fig 2.22); ``open-loop`` plays an arbitrary duty table from a CSV file.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twin.errors import InvalidInput, UnknownName
from twin.params import TENDON_NAMES

__all__ = [
    "Scenario",
    "OPEN_LOOP_SCENARIOS",
    "pulse_scenario",
    "open_loop_scenario",
    "read_duty_csv",
    "get_scenario",
    "pulse_metrics",
]


@dataclass(frozen=True)
class Scenario:
    """An open-loop experiment.

    Attributes:
        name: The CLI name.
        duration_s: Simulated time.
        input_kind: ``"current"`` (A) or ``"duty"`` (PWM, [0, 1]).
        input_at: t [s] -> the 4 inputs in tendon order.
        pulse_period_s: For pulse scenarios, the pulse period (metrics per cycle), else None.
        description: One line for ``--help`` and the summary.
    """

    name: str
    duration_s: float
    input_kind: str
    input_at: Callable[[float], np.ndarray]
    pulse_period_s: float | None = None
    pulse_on_fraction: float = 0.5
    description: str = ""
    options: dict[str, float] = field(default_factory=dict)


def pulse_scenario(name: str, current_a: float, duration_s: float | None = None) -> Scenario:
    """Constant-current square pulses on ``xz+`` (50 % duty), thesis Fig 2.19/2.22/2.23."""
    if name == "pulse-slow":
        period, allowed, default_duration = 1.0 / 0.0043, (0.20, 0.32), 1.0 / 0.0043
    elif name == "pulse-fast":
        period, allowed, default_duration = 10.0, (0.26, 0.30), 80.0
    else:
        raise UnknownName(f"unknown pulse scenario {name!r}")
    lo, hi = allowed
    if not (math.isfinite(current_a) and lo - 1e-12 <= current_a <= hi + 1e-12):
        raise InvalidInput(
            f"{name}: --current {current_a!r} A outside the thesis range {lo}-{hi} A"
        )
    duration = default_duration if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInput(f"--duration {duration_s!r}: must be a positive number of seconds")

    def input_at(t: float) -> np.ndarray:
        on = (t % period) < 0.5 * period
        return np.array([current_a if on else 0.0, 0.0, 0.0, 0.0])

    return Scenario(
        name=name,
        duration_s=duration,
        input_kind="current",
        input_at=input_at,
        pulse_period_s=period,
        description=f"{current_a:.2f} A pulses on xz+ at {1.0 / period:.4g} Hz",
        options={"current_a": current_a},
    )


def read_duty_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``t_s, xz+, xz-, yz+, yz-`` rows; returns (times (n,), duties (n, 4)).

    Raises :class:`InvalidInput` naming the file and line for a wrong header, non-numeric or
    non-finite values, duties outside [0, 1], or times that do not increase.
    """
    expected = ["t_s", *TENDON_NAMES]
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise InvalidInput(f"cannot read input file {path}: {exc.strerror}") from exc
    if not rows or [c.strip() for c in rows[0]] != expected:
        raise InvalidInput(f"{path}:1: header must be {', '.join(expected)}")
    times: list[float] = []
    duties: list[list[float]] = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 5:
            raise InvalidInput(f"{path}:{lineno}: expected 5 columns, got {len(row)}")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise InvalidInput(f"{path}:{lineno}: non-numeric value in {row}") from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidInput(f"{path}:{lineno}: NaN or infinite value in {row}")
        if any(not 0.0 <= v <= 1.0 for v in values[1:]):
            raise InvalidInput(f"{path}:{lineno}: duties must be in [0, 1], got {values[1:]}")
        if times and values[0] <= times[-1]:
            raise InvalidInput(f"{path}:{lineno}: time {values[0]} does not increase")
        times.append(values[0])
        duties.append(values[1:])
    if not times:
        raise InvalidInput(f"{path}: no data rows")
    return np.asarray(times), np.asarray(duties)


def open_loop_scenario(path: Path, duration_s: float | None = None) -> Scenario:
    """Play a duty table: each row holds until the next (zero-order hold)."""
    times, duties = read_duty_csv(path)
    duration = float(times[-1]) if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInput(
            f"duration {duration!r} s: must be positive (last row time or --duration)"
        )

    def input_at(t: float) -> np.ndarray:
        i = int(np.searchsorted(times, t, side="right")) - 1
        return duties[i] if i >= 0 else np.zeros(4)

    return Scenario(
        name="open-loop",
        duration_s=duration,
        input_kind="duty",
        input_at=input_at,
        description=f"duty table {path} ({len(times)} rows)",
    )


OPEN_LOOP_SCENARIOS = ("pulse-slow", "pulse-fast", "open-loop")


def get_scenario(
    name: str,
    *,
    current_a: float | None = None,
    duration_s: float | None = None,
    input_path: Path | None = None,
) -> Scenario:
    """The scenario called ``name`` with its options; unknown names list the known ones."""
    if name == "pulse-slow":
        return pulse_scenario(name, 0.28 if current_a is None else current_a, duration_s)
    if name == "pulse-fast":
        return pulse_scenario(name, 0.30 if current_a is None else current_a, duration_s)
    if name == "open-loop":
        if input_path is None:
            raise InvalidInput("open-loop needs --input FILE.csv (columns t_s, xz+, xz-, yz+, yz-)")
        return open_loop_scenario(input_path, duration_s)
    raise UnknownName(
        f"unknown scenario {name!r}; expected one of arc, {', '.join(OPEN_LOOP_SCENARIOS)}"
    )


def _time_to_fraction(t: np.ndarray, y: np.ndarray, fraction: float) -> float:
    """First time (from t[0]) at which y - y[0] reaches ``fraction`` of its maximum rise."""
    rise = y - y[0]
    peak = float(np.max(rise))
    if peak <= 0:
        return float("nan")
    level = fraction * peak
    i = int(np.argmax(rise >= level))
    if i == 0:
        return 0.0
    # linear interpolation between the samples around the crossing
    t0, t1, r0, r1 = t[i - 1], t[i], rise[i - 1], rise[i]
    return float(t0 + (level - r0) * (t1 - t0) / (r1 - r0) - t[0])


def pulse_metrics(
    t_s: np.ndarray,
    theta_deg: np.ndarray,
    temperature_k: np.ndarray,
    period_s: float,
    on_fraction: float = 0.5,
) -> dict[str, object]:
    """Metrics of a pulse run on xz+ (issue: heating and temperature time constants, peaks)."""
    on_s = on_fraction * period_s
    first_on = t_s < on_s
    temp = temperature_k[:, 0]
    metrics: dict[str, object] = {
        "heating_time_constant_s": _time_to_fraction(t_s[first_on], theta_deg[first_on], 0.632),
        "temperature_time_constant_s": _time_to_fraction(t_s[first_on], temp[first_on], 0.632),
        "peak_bend_deg": float(np.max(theta_deg)),
        "peak_temperature_k": float(np.max(temp)),
    }
    first_cycle = t_s < period_s
    metrics["residual_bend_deg"] = (
        float(theta_deg[first_cycle][-1]) if t_s[-1] >= period_s - 1.0 else float("nan")
    )
    peaks = []
    n_cycles = int(math.ceil(t_s[-1] / period_s))
    for k in range(n_cycles):
        sel = (t_s >= k * period_s) & (t_s < (k + 1) * period_s)
        if np.any(sel):
            peaks.append(float(np.max(temp[sel])))
    metrics["peak_temperature_k_per_cycle"] = peaks
    return metrics
