"""Scenarios as data: what drives the twin, for how long, and what to measure.

Open-loop scenarios (this module) give a duty or a constant current per tendon as a function of
time. ``pulse-slow`` and ``pulse-fast`` are the thesis' constant-current experiments (Fig 2.19/2.23
and Fig 2.22); ``open-loop`` plays an arbitrary duty table from a CSV file.
"""

from __future__ import annotations

import csv
import dataclasses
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


def read_time_table(
    path: Path,
    header: list[str],
    what: str,
    check_row: Callable[[list[float]], str | None] = lambda values: None,
) -> np.ndarray:
    """Rows of numbers under ``header`` with a strictly increasing first column (time [s]).

    Raises :class:`InvalidInput` naming the file and line for an unreadable file, a wrong header, a
    wrong column count, non-numeric or non-finite values, times that do not increase, or a row that
    ``check_row`` rejects (it returns the reason, or None).
    """
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise InvalidInput(f"cannot read {what} file {path}: {exc.strerror}") from exc
    if not rows or [c.strip() for c in rows[0]] != header:
        raise InvalidInput(f"{path}:1: header must be {', '.join(header)}")
    data: list[list[float]] = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise InvalidInput(f"{path}:{lineno}: expected {len(header)} columns, got {len(row)}")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise InvalidInput(f"{path}:{lineno}: non-numeric value in {row}") from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidInput(f"{path}:{lineno}: NaN or infinite value in {row}")
        reason = check_row(values)
        if reason:
            raise InvalidInput(f"{path}:{lineno}: {reason}")
        if data and values[0] <= data[-1][0]:
            raise InvalidInput(f"{path}:{lineno}: time {values[0]} does not increase")
        data.append(values)
    if not data:
        raise InvalidInput(f"{path}: no data rows")
    return np.asarray(data)


def read_duty_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``t_s, xz+, xz-, yz+, yz-`` rows; returns (times (n,), duties (n, 4)).

    Duties outside [0, 1] are rejected (see :func:`read_time_table` for the other checks).
    """

    def check(values: list[float]) -> str | None:
        if any(not 0.0 <= v <= 1.0 for v in values[1:]):
            return f"duties must be in [0, 1], got {values[1:]}"
        return None

    table = read_time_table(path, ["t_s", *TENDON_NAMES], "input", check)
    return table[:, 0], table[:, 1:]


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
        f"unknown scenario {name!r}; expected one of arc, "
        f"{', '.join(OPEN_LOOP_SCENARIOS + CLOSED_LOOP_SCENARIOS)}"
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


# ----------------------------------------------------------------------------------------------
# Closed-loop scenarios: a (theta, phi) reference as a function of time (thesis 4.5, Fig 4.18)
# ----------------------------------------------------------------------------------------------

THETA_REACHABLE_DEG = 90.0
"""Largest reference the twin accepts unclipped: the thesis' maximum bend (thesis-facts.md)."""


@dataclass(frozen=True)
class ClosedLoopScenario:
    """A closed-loop experiment.

    Attributes:
        name: The CLI name.
        duration_s: Simulated time.
        reference_at: t [s] -> (theta_rad, phi_rad).
        tracking_window_s: (t0, t1) over which RMS errors are taken, or None (a step).
        step: True for a set-point step (rise, settling, overshoot and steady state are measured).
        description: One line for the summary.
        clipped_rows: Reference samples clipped to the reachable range (reported in the summary).
    """

    name: str
    duration_s: float
    reference_at: Callable[[float], tuple[float, float]]
    tracking_window_s: tuple[float, float] | None = None
    step: bool = False
    description: str = ""
    options: dict[str, float] = field(default_factory=dict)
    clipped_rows: int = 0


CLOSED_LOOP_SCENARIOS = ("step", "circle", "planar-step", "planar-sine", "waypoints")


def _check_angle(name: str, value_deg: float, lo: float, hi: float) -> float:
    if not (math.isfinite(value_deg) and lo <= value_deg <= hi):
        raise InvalidInput(f"{name} = {value_deg!r} deg: allowed [{lo}, {hi}] deg")
    return math.radians(value_deg)


def step_scenario(theta_deg: float = 60.0, phi_deg: float = 45.0, duration_s: float = 60.0):
    """Set-point regulation from straight (thesis 4.5 hardware: theta 60 deg, phi 45 deg)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    ph = _check_angle("--phi", phi_deg, -180.0, 180.0)
    return ClosedLoopScenario(
        name="step",
        duration_s=duration_s,
        reference_at=lambda t: (th, ph),
        step=True,
        description=f"step to theta {theta_deg:g} deg, phi {phi_deg:g} deg",
        options={"theta_ref_deg": theta_deg, "phi_ref_deg": phi_deg},
    )


def planar_step_scenario(theta_deg: float = 50.0, duration_s: float = 60.0) -> ClosedLoopScenario:
    """xz-plane step 0 -> theta_xz (thesis simulated HRNN-FF vs PID, 0 -> 50 deg)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    return ClosedLoopScenario(
        name="planar-step",
        duration_s=duration_s,
        reference_at=lambda t: (th, math.pi / 2),
        step=True,
        description=f"xz-plane step 0 -> {theta_deg:g} deg",
        options={"theta_ref_deg": theta_deg, "phi_ref_deg": 90.0},
    )


def planar_sine_scenario(
    mean_deg: float = 30.0,
    amplitude_deg: float = 20.0,
    frequency_hz: float = 0.02,
    periods: float = 3.0,
) -> ClosedLoopScenario:
    """xz-plane sinusoid theta_xz = mean + amplitude sin(2 pi f t) (thesis: 30 +- 20 deg)."""
    if not (0.0 <= mean_deg - amplitude_deg and mean_deg + amplitude_deg <= THETA_REACHABLE_DEG):
        raise InvalidInput(
            f"planar-sine {mean_deg} +- {amplitude_deg} deg leaves [0, {THETA_REACHABLE_DEG}] deg"
        )
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise InvalidInput(f"frequency {frequency_hz!r} Hz: must be positive")
    period = 1.0 / frequency_hz

    def ref(t: float) -> tuple[float, float]:
        return math.radians(
            mean_deg + amplitude_deg * math.sin(2 * math.pi * t / period)
        ), math.pi / 2

    return ClosedLoopScenario(
        name="planar-sine",
        duration_s=periods * period,
        reference_at=ref,
        tracking_window_s=(period, periods * period),
        description=f"xz-plane {mean_deg:g} +- {amplitude_deg:g} deg at {frequency_hz:g} Hz",
        options={"frequency_hz": frequency_hz},
    )


def circle_scenario(
    theta_deg: float = 45.0, rate_deg_s: float = 4.3, settle_s: float = 30.0, hold_s: float = 10.0
) -> ClosedLoopScenario:
    """theta fixed, phi ramped through one revolution after settling (thesis Fig 4.18-4.19)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    revolution_s = 360.0 / rate_deg_s
    rate = math.radians(rate_deg_s)

    def ref(t: float) -> tuple[float, float]:
        phase = rate * min(max(t - settle_s, 0.0), revolution_s)
        return th, math.remainder(phase, 2 * math.pi)

    return ClosedLoopScenario(
        name="circle",
        duration_s=settle_s + revolution_s + hold_s,
        reference_at=ref,
        tracking_window_s=(settle_s, settle_s + revolution_s),
        description=f"theta {theta_deg:g} deg, phi ramp {rate_deg_s:g} deg/s, one revolution",
        options={"theta_ref_deg": theta_deg, "phi_rate_deg_s": rate_deg_s},
    )


def read_waypoints_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Rows ``t_s, theta_deg, phi_deg`` -> (t, theta_deg, phi_deg, rows clipped to 90 deg).

    A negative theta is rejected (see :func:`read_time_table` for the other checks); theta above the
    reachable 90 deg is clipped and counted (the summary reports it).
    """

    def check(values: list[float]) -> str | None:
        return f"theta_deg {values[1]} is negative" if values[1] < 0 else None

    arr = read_time_table(path, ["t_s", "theta_deg", "phi_deg"], "waypoints", check)
    if len(arr) < 2:
        raise InvalidInput(f"{path}: needs at least two waypoints")
    clipped = int(np.sum(arr[:, 1] > THETA_REACHABLE_DEG))
    return arr[:, 0], np.minimum(arr[:, 1], THETA_REACHABLE_DEG), arr[:, 2], clipped


def waypoints_scenario(path: Path, duration_s: float | None = None) -> ClosedLoopScenario:
    """Linear interpolation between waypoint rows (a joystick or planner recording)."""
    t, theta_deg, phi_deg, clipped = read_waypoints_csv(path)
    duration = float(t[-1]) if duration_s is None else duration_s
    th, ph = np.radians(theta_deg), np.radians(phi_deg)

    def ref(x: float) -> tuple[float, float]:
        return float(np.interp(x, t, th)), math.remainder(float(np.interp(x, t, ph)), 2 * math.pi)

    return ClosedLoopScenario(
        name="waypoints",
        duration_s=duration,
        reference_at=ref,
        tracking_window_s=(float(t[1]), duration),
        description=f"waypoints {path} ({len(t)} rows)",
        clipped_rows=clipped,
    )


def get_closed_loop_scenario(
    name: str,
    *,
    theta_deg: float | None = None,
    phi_deg: float | None = None,
    duration_s: float | None = None,
    path: Path | None = None,
) -> ClosedLoopScenario:
    """The closed-loop scenario called ``name``; its options from the CLI."""
    if name == "step":
        sc = step_scenario(
            60.0 if theta_deg is None else theta_deg, 45.0 if phi_deg is None else phi_deg
        )
    elif name == "planar-step":
        sc = planar_step_scenario(50.0 if theta_deg is None else theta_deg)
    elif name == "planar-sine":
        sc = planar_sine_scenario()
    elif name == "circle":
        sc = circle_scenario(45.0 if theta_deg is None else theta_deg)
    elif name == "waypoints":
        if path is None:
            raise InvalidInput("waypoints needs --file F.csv (columns t_s, theta_deg, phi_deg)")
        return waypoints_scenario(path, duration_s)
    else:
        raise UnknownName(
            f"unknown closed-loop scenario {name!r}; expected one of "
            f"{', '.join(CLOSED_LOOP_SCENARIOS)}"
        )
    if duration_s is not None:
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise InvalidInput(f"--duration {duration_s!r}: must be a positive number of seconds")
        window = sc.tracking_window_s
        sc = dataclasses.replace(
            sc,
            duration_s=duration_s,
            tracking_window_s=None if window is None else (window[0], min(window[1], duration_s)),
        )
    return sc
