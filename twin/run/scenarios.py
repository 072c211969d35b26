"""Scenarios as data, and the one registry that names them.

A :class:`Scenario` says what drives the catheter and for how long: a bending reference for the
controller (closed loop: ``step``, ``circle``, ``planar-step``, ``planar-sine``, ``waypoints``;
thesis 4.5, Fig 4.18), or an input per tendon (open loop: the thesis' constant-current pulses
``pulse-slow`` / ``pulse-fast``, Fig 2.19/2.22/2.23, and ``open-loop`` duty tables). The ``arc``
statics check is registered here too, as a ``check`` that makes its own run folder.

Adding a scenario is one definition: a builder and one :func:`register_scenario` call naming the
options it reads; the CLI takes its choices, help and option checks from :data:`SCENARIOS`.

Example:
    >>> sc = make_scenario("step", theta_deg=40.0)
    >>> sc.reference_at(0.0)          # (theta_rad, phi_rad)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import InvalidInput, UnknownName
from twin.params import TwinParams
from twin.run.tables import THETA_REACHABLE_DEG, read_duty_csv, read_waypoints_csv

__all__ = [
    "Scenario",
    "ScenarioEntry",
    "SCENARIOS",
    "SCENARIO_KINDS",
    "SCENARIO_OPTIONS",
    "register_scenario",
    "duty_table_scenario",
    "scenario_names",
    "make_scenario",
    "step_scenario",
    "planar_step_scenario",
    "planar_sine_scenario",
    "circle_scenario",
    "waypoints_scenario",
    "pulse_scenario",
    "open_loop_scenario",
    "THETA_REACHABLE_DEG",
]

SCENARIO_KINDS = ("closed-loop", "open-loop", "check")

SCENARIO_OPTIONS: dict[str, str] = {
    "theta_deg": "--theta",
    "phi_deg": "--phi",
    "current_a": "--current",
    "input_path": "--input",
    "waypoints_path": "--file",
    "points_path": "--points",
    "duration_s": "--duration",
}
"""Builder keyword -> the CLI option that sets it."""


@dataclass(frozen=True)
class Scenario:
    """One experiment: what drives the catheter, for how long, and what to measure.

    Exactly one of ``reference_at`` (closed loop) and ``input_at`` (open loop) is set.

    Attributes:
        name: The registry name.
        duration_s: Time to run [s].
        description: One line for the summary.
        reference_at: t [s] -> (theta_rad, phi_rad), for the controller.
        input_at: t [s] -> 4 inputs in tendon order, in ``input_kind`` units.
        input_kind: ``"duty"`` (PWM, [0, 1]) or ``"current"`` (constant current [A], driven as the
            PWM duty of the same mean i^2, ``(i / i_max)^2``, thesis 4.5/4.6).
        guarded: Whether the inputs pass the safety guard (the thesis' constant-current
            characterisation ran unguarded, section 2.7: its 0.32 A pulses peak near 100 C).
        pulse_period_s: Pulse period for the per-cycle metrics, or None.
        pulse_on_fraction: Fraction of the period the pulse is on.
        tracking_window_s: (t0, t1) of the RMS tracking errors, or None.
        step: True for a set-point step (rise, settling, overshoot, steady state are measured).
        options: The options that made it, for the summary.
        targets_m: Tip targets in the base frame [m] (a path of points), or None.
        target_windows_s: (t0, t1) of each target: when the reference asks for it.
        reference_stale: () -> True while a live reference source is stale (held), or None.
    """

    name: str
    duration_s: float
    description: str = ""
    reference_at: Callable[[float], tuple[float, float]] | None = None
    input_at: Callable[[float], np.ndarray] | None = None
    input_kind: str = "duty"
    guarded: bool = True
    pulse_period_s: float | None = None
    pulse_on_fraction: float = 0.5
    tracking_window_s: tuple[float, float] | None = None
    step: bool = False
    options: dict[str, Any] = field(default_factory=dict)
    targets_m: tuple[tuple[float, float, float], ...] | None = None
    target_windows_s: tuple[tuple[float, float], ...] | None = None
    reference_stale: Callable[[], bool] | None = None

    def __post_init__(self) -> None:
        if (self.reference_at is None) == (self.input_at is None):
            raise InvalidInput(
                f"scenario {self.name!r}: give exactly one of reference_at, input_at"
            )
        if self.input_kind not in ("duty", "current"):
            raise InvalidInput(f"scenario {self.name!r}: input_kind {self.input_kind!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise InvalidInput(
                f"--duration {self.duration_s!r}: must be a positive number of seconds"
            )

    @property
    def closed_loop(self) -> bool:
        """True when a controller follows :attr:`reference_at`."""
        return self.reference_at is not None

    def with_duration(self, duration_s: float | None) -> Scenario:
        """The same scenario run for ``duration_s`` (None: unchanged); the tracking window is cut."""
        if duration_s is None:
            return self
        window = self.tracking_window_s
        return dataclasses.replace(
            self,
            duration_s=duration_s,
            tracking_window_s=None if window is None else (window[0], min(window[1], duration_s)),
        )


@dataclass(frozen=True)
class ScenarioEntry:
    """A registered scenario.

    Attributes:
        name: CLI name.
        kind: ``closed-loop``, ``open-loop`` or ``check``.
        summary: One line for ``--help``.
        options: Builder keywords it reads (keys of :data:`SCENARIO_OPTIONS`).
        build: keyword options -> :class:`Scenario` (loop scenarios).
        check: (params, out_dir) -> summary, for ``check`` scenarios that make their own folder.
        needs_params: The builder takes ``params`` (the run's parameters), e.g. to build a model.
    """

    name: str
    kind: str
    summary: str
    options: frozenset[str]
    build: Callable[..., Scenario] | None = None
    check: Callable[[TwinParams, Path], dict[str, Any]] | None = None
    needs_params: bool = False


SCENARIOS: dict[str, ScenarioEntry] = {}
"""Every scenario by name, in registration order."""


def register_scenario(
    name: str,
    kind: str,
    summary: str,
    options: tuple[str, ...] = (),
    *,
    build: Callable[..., Scenario] | None = None,
    check: Callable[[TwinParams, Path], dict[str, Any]] | None = None,
    needs_params: bool = False,
    replace: bool = False,
) -> ScenarioEntry:
    """Add a scenario to :data:`SCENARIOS` (one call per scenario).

    Raises:
        InvalidInput: a taken name (unless ``replace``), an unknown kind or option, or a builder
            missing for the kind.
    """
    if name in SCENARIOS and not replace:
        raise InvalidInput(f"scenario {name!r} is already registered")
    if kind not in SCENARIO_KINDS:
        raise InvalidInput(f"scenario kind {kind!r}; expected one of {', '.join(SCENARIO_KINDS)}")
    unknown = set(options) - set(SCENARIO_OPTIONS)
    if unknown:
        raise InvalidInput(f"scenario {name!r}: unknown options {sorted(unknown)}")
    if (check is None) == (kind == "check") or (build is None) == (kind != "check"):
        raise InvalidInput(f"scenario {name!r}: a {kind} scenario needs exactly its builder")
    entry = ScenarioEntry(name, kind, summary, frozenset(options), build, check, needs_params)
    SCENARIOS[name] = entry
    return entry


def scenario_names(kind: str | None = None) -> tuple[str, ...]:
    """Registered names (of one kind), in registration order."""
    return tuple(n for n, e in SCENARIOS.items() if kind is None or e.kind == kind)


def scenario_entry(name: str) -> ScenarioEntry:
    """The entry called ``name``; unknown names list the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise UnknownName(
            f"unknown scenario {name!r}; expected one of {', '.join(scenario_names())}"
        ) from None


def make_scenario(name: str, params: TwinParams | None = None, **options: Any) -> Scenario:
    """Build the loop scenario ``name`` from its options (None means: the scenario's default).

    ``params`` (default: the packaged parameters) reaches the builders that ask for it.

    Raises:
        UnknownName: no such scenario.
        InvalidInput: a ``check`` scenario (it has no loop), an option the scenario does not use,
            or an invalid value.
    """
    entry = scenario_entry(name)
    if entry.build is None:
        raise InvalidInput(f"{name!r} is a {entry.kind}, not a loop scenario")
    given = {k: v for k, v in options.items() if v is not None}
    unused = sorted(set(given) - entry.options - {"duration_s"})
    if unused:
        flags = ", ".join(SCENARIO_OPTIONS.get(k, k) for k in unused)
        used = ", ".join(SCENARIO_OPTIONS[k] for k in sorted(entry.options)) or "none"
        raise InvalidInput(f"{name} does not use {flags} (its options: {used})")
    duration = given.pop("duration_s", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InvalidInput(f"--duration {duration!r}: must be a positive number of seconds")
    if entry.needs_params:
        from twin.params import load_params

        given["params"] = params if params is not None else load_params()
    if "duration_s" in entry.options:
        return entry.build(**given, duration_s=duration)
    return entry.build(**given).with_duration(duration)


# ----------------------------------------------------------------------------------------------
# Closed loop: a (theta, phi) reference as a function of time (thesis 4.5, Fig 4.18)
# ----------------------------------------------------------------------------------------------


def _check_angle(name: str, value_deg: float, lo: float, hi: float) -> float:
    if not (math.isfinite(value_deg) and lo <= value_deg <= hi):
        raise InvalidInput(f"{name} = {value_deg!r} deg: allowed [{lo}, {hi}] deg")
    return math.radians(value_deg)


def step_scenario(
    theta_deg: float = 60.0, phi_deg: float = 45.0, duration_s: float = 60.0
) -> Scenario:
    """Set-point regulation from straight (thesis 4.5 hardware: theta 60 deg, phi 45 deg)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    ph = _check_angle("--phi", phi_deg, -180.0, 180.0)
    return Scenario(
        name="step",
        duration_s=duration_s,
        reference_at=lambda t: (th, ph),
        step=True,
        description=f"step to theta {theta_deg:g} deg, phi {phi_deg:g} deg",
        options={"theta_ref_deg": theta_deg, "phi_ref_deg": phi_deg},
    )


def planar_step_scenario(theta_deg: float = 50.0, duration_s: float = 60.0) -> Scenario:
    """xz-plane step 0 -> theta_xz (thesis simulated HRNN-FF vs PID, 0 -> 50 deg)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    return Scenario(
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
) -> Scenario:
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

    return Scenario(
        name="planar-sine",
        duration_s=periods * period,
        reference_at=ref,
        tracking_window_s=(period, periods * period),
        description=f"xz-plane {mean_deg:g} +- {amplitude_deg:g} deg at {frequency_hz:g} Hz",
        options={"frequency_hz": frequency_hz},
    )


def circle_scenario(
    theta_deg: float = 45.0, rate_deg_s: float = 4.3, settle_s: float = 30.0, hold_s: float = 10.0
) -> Scenario:
    """theta fixed, phi ramped through one revolution after settling (thesis Fig 4.18-4.19)."""
    th = _check_angle("--theta", theta_deg, 0.0, THETA_REACHABLE_DEG)
    revolution_s = 360.0 / rate_deg_s
    rate = math.radians(rate_deg_s)

    def ref(t: float) -> tuple[float, float]:
        phase = rate * min(max(t - settle_s, 0.0), revolution_s)
        return th, math.remainder(phase, 2 * math.pi)

    return Scenario(
        name="circle",
        duration_s=settle_s + revolution_s + hold_s,
        reference_at=ref,
        tracking_window_s=(settle_s, settle_s + revolution_s),
        description=f"theta {theta_deg:g} deg, phi ramp {rate_deg_s:g} deg/s, one revolution",
        options={"theta_ref_deg": theta_deg, "phi_rate_deg_s": rate_deg_s},
    )


def waypoints_scenario(path: Path, duration_s: float | None = None) -> Scenario:
    """Linear interpolation between waypoint rows (a joystick or planner recording)."""
    t, theta_deg, phi_deg = read_waypoints_csv(path)
    duration = float(t[-1]) if duration_s is None else duration_s
    # phi between rows takes the short way round (170 -> -170 deg passes 180, not 0)
    phi_unwrapped = np.degrees(np.unwrap(np.radians(phi_deg)))
    th, ph = np.radians(theta_deg), np.radians(phi_unwrapped)

    def ref(x: float) -> tuple[float, float]:
        return float(np.interp(x, t, th)), math.remainder(float(np.interp(x, t, ph)), 2 * math.pi)

    return Scenario(
        name="waypoints",
        duration_s=duration,
        reference_at=ref,
        tracking_window_s=(float(t[1]), duration),
        description=f"waypoints {path} ({len(t)} rows)",
    )


# ----------------------------------------------------------------------------------------------
# Open loop: inputs per tendon as a function of time (thesis 2.7, Figs 2.19-2.23)
# ----------------------------------------------------------------------------------------------

PULSE_SCENARIOS: Mapping[str, tuple[float, tuple[float, float], float, float]] = {
    # name: (period [s], thesis current range [A], default duration [s], default current [A])
    "pulse-slow": (1.0 / 0.0043, (0.20, 0.32), 1.0 / 0.0043, 0.28),
    "pulse-fast": (10.0, (0.26, 0.30), 80.0, 0.30),
}


def pulse_scenario(
    name: str, current_a: float | None = None, duration_s: float | None = None
) -> Scenario:
    """Constant-current square pulses on ``xz+`` (50 % duty), thesis Fig 2.19/2.22/2.23."""
    if name not in PULSE_SCENARIOS:
        raise UnknownName(f"unknown pulse scenario {name!r}; expected {', '.join(PULSE_SCENARIOS)}")
    period, (lo, hi), default_duration, default_current = PULSE_SCENARIOS[name]
    current = default_current if current_a is None else current_a
    if not (math.isfinite(current) and lo - 1e-12 <= current <= hi + 1e-12):
        raise InvalidInput(f"{name}: --current {current!r} A outside the thesis range {lo}-{hi} A")

    def input_at(t: float) -> np.ndarray:
        on = (t % period) < 0.5 * period
        return np.array([current if on else 0.0, 0.0, 0.0, 0.0])

    return Scenario(
        name=name,
        duration_s=default_duration if duration_s is None else duration_s,
        input_kind="current",
        input_at=input_at,
        guarded=False,
        pulse_period_s=period,
        description=f"{current:.2f} A pulses on xz+ at {1.0 / period:.4g} Hz",
        options={"current_a": current},
    )


def duty_table_scenario(
    times_s: np.ndarray, duties: np.ndarray, name: str, description: str
) -> Scenario:
    """Play duty rows (shape (rows, 4)) from their times on, each held until the next (ZOH); the
    run lasts until the last row's time."""
    times = np.asarray(times_s, dtype=float)
    table = np.asarray(duties, dtype=float)
    if times.ndim != 1 or table.shape != (len(times), 4) or len(times) < 2:
        raise InvalidInput(f"{name}: duty table of (rows, 4) with >= 2 rows expected")
    if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(table)):
        raise InvalidInput(f"{name}: times must increase and duties be finite")
    if np.any(table < 0) or np.any(table > 1):
        raise InvalidInput(f"{name}: duties must lie in [0, 1]")

    def input_at(t: float) -> np.ndarray:
        i = int(np.searchsorted(times, t, side="right")) - 1
        return table[i] if i >= 0 else np.zeros(4)

    return Scenario(
        name=name, duration_s=float(times[-1]), input_at=input_at, description=description
    )


def open_loop_scenario(path: Path, duration_s: float | None = None) -> Scenario:
    """Play a duty table: each row holds until the next (zero-order hold)."""
    times, duties = read_duty_csv(path)
    duration = float(times[-1]) if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInput(
            f"duration {duration!r} s: must be positive (last row time or --duration)"
        )
    if len(times) < 2:  # a single row holds for the whole run
        times, duties = np.array([times[0], duration]), np.vstack([duties, duties])
    scenario = duty_table_scenario(
        times, duties, "open-loop", f"duty table {path} ({len(times)} rows)"
    )
    return dataclasses.replace(scenario, duration_s=duration)


def _needs(path: Path | None, option: str, columns: str, name: str) -> Path:
    if path is None:
        raise InvalidInput(f"{name} needs {option} FILE.csv (columns {columns})")
    return Path(path)


def _arc_check(params: TwinParams, out_dir: Path) -> dict[str, Any]:
    from twin.run.arc import run_arc  # the statics need MuJoCo; loaded when the check runs

    return run_arc(params, out_dir)


register_scenario(
    "arc",
    "check",
    "statics check: each tendon's tension against the analytic arc (thesis Fig 2.10)",
    check=_arc_check,
)
register_scenario(
    "pulse-slow",
    "open-loop",
    "0.0043 Hz constant-current pulses on xz+ (thesis Fig 2.19/2.23), 0.20-0.32 A",
    ("current_a", "duration_s"),
    build=lambda current_a=None, duration_s=None: pulse_scenario(
        "pulse-slow", current_a, duration_s
    ),
)
register_scenario(
    "pulse-fast",
    "open-loop",
    "0.1 Hz constant-current pulses on xz+ (thesis Fig 2.22), 0.26-0.30 A",
    ("current_a", "duration_s"),
    build=lambda current_a=None, duration_s=None: pulse_scenario(
        "pulse-fast", current_a, duration_s
    ),
)
register_scenario(
    "open-loop",
    "open-loop",
    "a duty table t_s, xz+, xz-, yz+, yz- (--input), zero-order hold",
    ("input_path", "duration_s"),
    build=lambda input_path=None, duration_s=None: open_loop_scenario(
        _needs(input_path, "--input", "t_s, xz+, xz-, yz+, yz-", "open-loop"), duration_s
    ),
)
register_scenario(
    "step",
    "closed-loop",
    "set-point step from straight (thesis 4.5: theta 60 deg, phi 45 deg)",
    ("theta_deg", "phi_deg"),
    build=lambda theta_deg=60.0, phi_deg=45.0: step_scenario(theta_deg, phi_deg),
)
register_scenario(
    "circle",
    "closed-loop",
    "theta 45 deg, phi ramped 4.3 deg/s through one revolution (thesis Fig 4.18)",
    ("theta_deg",),
    build=lambda theta_deg=45.0: circle_scenario(theta_deg),
)
register_scenario(
    "planar-step",
    "closed-loop",
    "xz-plane step 0 -> 50 deg",
    ("theta_deg",),
    build=lambda theta_deg=50.0: planar_step_scenario(theta_deg),
)
register_scenario(
    "planar-sine",
    "closed-loop",
    "xz plane 30 +- 20 deg at 0.02 Hz, three periods",
    build=lambda: planar_sine_scenario(),
)
register_scenario(
    "waypoints",
    "closed-loop",
    "t_s, theta_deg, phi_deg rows (--file), linearly interpolated",
    ("waypoints_path", "duration_s"),
    build=lambda waypoints_path=None, duration_s=None: waypoints_scenario(
        _needs(waypoints_path, "--file", "t_s, theta_deg, phi_deg", "waypoints"), duration_s
    ),
)
