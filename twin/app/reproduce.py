"""``catheter-twin reproduce``: every thesis experiment the twin covers, against the thesis' values.

Each experiment here runs what already exists (the registered scenarios through
:func:`twin.app.compose.run_scenario`, the ``arc`` check, the thermal models of :mod:`twin.thermal`,
the MAS model of :mod:`twin.sma.mas`, the PCB pair of :mod:`twin.sma.material`, the IK of
:mod:`twin.app.targeting`) on the current parameters and the current default material, and
returns its values under the ids of the thesis-figure table (``twin/data/thesis_figures.toml``,
:mod:`twin.records.thesis_figures`). Nothing about the twin is hard-coded here: the thesis' values
and bands come from the table, the twin's from this run. :func:`reproduce` joins the two into
rows with verdicts and writes ``report.md``, ``report.html``, ``report.json`` and the figures
(:mod:`twin.records.report`).

The experiments, in report order (thesis sections):

* ``arc`` - statics against the analytic arc (2.3, Fig 2.10)
* ``thermal`` - the identified model 2.22 and the sleeve model 2.15-2.21 (2.6, 2.7.2)
* ``mas`` - the plateaus of the MAS single crystal (2.4-2.5, Fig 2.13)
* ``pcb`` - the quasi-static antagonistic pair of the default material (2.8, 3.8.2)
* ``pulse-slow`` - 0.0043 Hz pulses at 0.20, 0.24, 0.28, 0.32 A (2.7.2, Figs 2.19, 2.23)
* ``pulse-fast`` - 0.1 Hz pulses at 0.30 A (2.7.2, Fig 2.22)
* ``step`` - PI and PID regulation to theta 60 deg, phi 45 deg (4.5.1, Figs 4.16-4.17)
* ``circle`` - PI and PID on the circle (4.5.2, Figs 4.18-4.20)
* ``planar-step`` - HRNN feed-forward (packaged models), with PI, and the thesis PID (4.4.1, 4.4.3)
* ``planar-sine`` - HRNN feed-forward against the thesis PID (4.4.2, 4.4.3)
* ``ik`` - the IK against the closed-form inverse and the ablation path (4.5.2, Fig 4.18)

``quick`` measures the tip of the closed-loop runs with the ``truth`` sensor instead of the two
rendered cameras (everything else is the same); the full mode runs them through the cameras and
the tracker at 5 Hz, as the thesis' hardware did.
"""

from __future__ import annotations

import hashlib
import math
import platform
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from twin.app import targeting  # registers the ablation-path scenario
from twin.app.compose import run_scenario
from twin.errors import InvalidInput, UnknownName
from twin.params import KELVIN_OFFSET, TwinParams, load_params
from twin.records.report import Report, ReportRow, ReportSection, write_report
from twin.records.report_plots import Line, Panel, panels_figure, save_figure
from twin.records.thesis_figures import ThesisFigure, load_thesis_figures

__all__ = [
    "Experiment",
    "Measured",
    "Context",
    "EXPERIMENTS",
    "experiment_names",
    "check_out_dir",
    "reproduce",
    "ReproduceOutcome",
    "QUICK_NOTE",
    "FULL_NOTE",
    "STEP_CONTROLLERS",
    "PULSE_SLOW_CURRENTS_A",
    "pair_heating_curve",
]

PULSE_SLOW_CURRENTS_A = (0.20, 0.24, 0.28, 0.32)
"""The slow-pulse currents (thesis 2.7.2: 0.20-0.32 A), the ones tests/test_open_loop_plant.py runs."""
RESIDUAL_CURRENT_A = 0.28
"""The current whose residual bend and time constants are reported (the scenario's default)."""
STEP_CONTROLLERS = ("pi", "pid")
"""The thesis' hardware controllers (4.5): the twin-tuned PI and PID."""
THESIS_PID = "pid-thesis"
"""The thesis' PID gains (4.8), the HRNN feed-forward's comparison in the simulated 4.4.3."""
IK_TARGETS = 200
IK_SEED = 7
"""Random reachable IK targets (theta 1-89 deg, any phi) and their seed, as tests/test_ik.py."""
PCB_STEP_K = 0.5
"""Temperature step of the quasi-static pair (twin.sma.material.antagonistic_check's default)."""

QUICK_NOTE = (
    "Quick mode: the closed-loop runs (step, circle, planar step and sine, ablation path) "
    "measure the tip with the truth sensor (the twin's own tip, exact, every 20 ms period) "
    "instead of the two rendered cameras and the OpenCV tracker at 5 Hz. Durations, currents, "
    "controllers, seeds and everything else are the full mode's. The thesis' hardware bars "
    "(step, circle) were measured through cameras, so their quick verdicts are not the camera "
    "verdicts; run without --quick for those."
)
FULL_NOTE = (
    "Full mode: the closed-loop runs measure the tip through the two rendered cameras (640x480) "
    "and the OpenCV tracker at 5 Hz, as the thesis rig did; open-loop runs need no tip sensor."
)

_NO_MECHANICS = "none (a model without mechanics)"


# ------------------------------------------------------------------------------------------------
# The experiment protocol
# ------------------------------------------------------------------------------------------------


@dataclass
class Context:
    """What an experiment runs on and where it writes.

    Attributes:
        params: The parameters of every run.
        out_dir: The report folder (figures go here, run folders under ``runs/``).
        quick: Quick mode (:data:`QUICK_NOTE`).
        progress: Called with one line of progress (or None).
    """

    params: TwinParams
    out_dir: Path
    quick: bool
    progress: Callable[[str], None] | None = None

    @property
    def sensor(self) -> str:
        """The tip sensor of the closed-loop runs."""
        return "truth" if self.quick else "camera"

    def run_dir(self, *parts: str) -> Path:
        """A new run folder ``runs/<parts...>`` inside the report folder."""
        return self.out_dir.joinpath("runs", *parts)

    def rel(self, path: Path) -> str:
        """``path`` relative to the report folder (as the report links it)."""
        return Path(path).relative_to(self.out_dir).as_posix()

    def say(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)


@dataclass
class Measured:
    """What an experiment measured.

    Attributes:
        values: Twin value per figure id (in the figure's unit); None: not measured.
        gravity: The orientation to gravity of its values (per id in ``gravities``).
        setup: How its values were measured (per id in ``setups``).
        details: Per id: why a value is missing, or the numbers behind a difference.
        plots: Its figures (file names in the report folder); a row's plot is the first one
            unless ``row_plots`` names another.
        runs: Its run folders (relative to the report folder).
        notes: Lines for the report's section.
    """

    values: dict[str, float | None] = field(default_factory=dict)
    gravity: str = _NO_MECHANICS
    setup: str = ""
    gravities: dict[str, str] = field(default_factory=dict)
    setups: dict[str, str] = field(default_factory=dict)
    details: dict[str, str] = field(default_factory=dict)
    plots: list[str] = field(default_factory=list)
    row_plots: dict[str, str] = field(default_factory=dict)
    runs: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Experiment:
    """One experiment: its name (``--only``), its report title, what it does, and its function."""

    name: str
    title: str
    description: str
    run: Callable[[Context], Measured]


def _gravity_of(summary: dict[str, Any]) -> str:
    """The orientation to gravity a run's summary records, as the report prints it."""
    name = str(summary.get("orientation", "?"))
    g = summary.get("gravity_m_s2")
    if name == "none":
        return "none (no gravity)"
    if isinstance(g, list | tuple) and len(g) == 3:
        return f"{name} (g = {', '.join(f'{float(v):g}' for v in g)} m/s^2)"
    return name


def _num(value: Any) -> float | None:
    """A summary value as a float, None where the run measured none (null, NaN)."""
    if value is None or isinstance(value, bool):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _diff(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def _read_log(run_dir: Path) -> dict[str, np.ndarray]:
    from twin.records.log import read_log

    return read_log(run_dir / "log.h5")[0]


def _save(ctx: Context, fig: Any, name: str) -> str:
    save_figure(fig, ctx.out_dir / name)
    return name


def _copy_plot(ctx: Context, source: Path, name: str) -> str | None:
    if not source.is_file():
        return None
    shutil.copyfile(source, ctx.out_dir / name)
    return name


def _closed_loop(
    ctx: Context, scenario: str, controller: str, case: str | None = None
) -> tuple[dict[str, Any], Path]:
    """``catheter-twin run SCENARIO --controller C`` with the mode's sensor, no video."""
    out = ctx.run_dir(scenario, case or controller)
    ctx.say(f"  {scenario} --controller {controller} --sensor {ctx.sensor}")
    summary = run_scenario(
        scenario,
        ctx.params,
        out,
        controller=controller,
        sensor=ctx.sensor,
        video=False,
        progress=False,
    )
    return summary, out


# ------------------------------------------------------------------------------------------------
# The experiments
# ------------------------------------------------------------------------------------------------


def _arc(ctx: Context) -> Measured:
    """Thesis 2.3, Fig 2.10: ``catheter-twin run arc`` (each tendon at the tension of 15, 45 and
    90 deg, settled in MuJoCo, against the constant-curvature arc)."""
    from twin.run.scenarios import scenario_entry

    entry = scenario_entry("arc")
    if entry.check is None:  # register_scenario guarantees it
        raise InvalidInput("arc: no check registered")
    out = ctx.run_dir("arc")
    summary = entry.check(ctx.params, out)
    cases = summary["cases"]
    m = Measured(gravity=_gravity_of(summary), runs=[ctx.rel(out)])
    m.values["arc.tip_error_to_45deg"] = max(
        c["tip_error_percent_l"] for c in cases if c["theta_target_deg"] <= 45.0
    )
    m.values["arc.tip_error_90deg"] = max(
        c["tip_error_percent_l"] for c in cases if c["theta_target_deg"] > 45.0
    )
    m.setup = f"{ctx.params.sim.n_segments}-link chain, 4 tendons"
    plot = _copy_plot(ctx, out / "arc.png", "arc.png")
    m.plots = [plot] if plot else []
    return m


def _thermal(ctx: Context) -> Measured:
    """Thesis 2.22 (the identified two-lag model) and 2.15-2.21 (the physical sleeve model) of
    :mod:`twin.thermal`: the full-duty rise, the 63 % times and the steady gains."""
    from twin.thermal import SleeveThermal, TwoLagThermal, rise_time_63_s, tendon_resistance_ohm

    p = ctx.params
    two = TwoLagThermal(p.thermal, 1)
    for _ in range(3000):  # 300 s at 0.1 s, as the thermal unit test
        two.step_duty(1.0, 0.1)
    m = Measured(setup="twin.thermal, one tendon")
    m.values["thermal.full_duty_rise_k"] = float(two.rise_k[0])
    t = np.linspace(0.0, 120.0, 24001)
    gain_k_a2 = TwoLagThermal(p.thermal, 1).steady_gain_k_a2
    ident = TwoLagThermal(p.thermal, 1).step_response_k(1.0, t)
    m.values["thermal.twolag_t63_s"] = rise_time_63_s(t, ident, gain_k_a2)
    sleeve = SleeveThermal(p, 1)
    sleeve_rise = sleeve.step_response_k(1.0, t)
    m.values["thermal.sleeve_gain_k_w"] = sleeve.steady_gain_k_w
    r_a = float(tendon_resistance_ohm(p))
    m.values["thermal.identified_over_sleeve_gain"] = gain_k_a2 / r_a / sleeve.steady_gain_k_w
    m.details["thermal.identified_over_sleeve_gain"] = (
        f"{gain_k_a2 / r_a:.1f} / {sleeve.steady_gain_k_w:.1f} K/W"
    )
    m.values["thermal.sleeve_t63_s"] = rise_time_63_s(t, sleeve_rise, sleeve.steady_gain_k_w)
    current = RESIDUAL_CURRENT_A
    j = current**2
    panels = [
        Panel(
            "rise above ambient [K]",
            [
                Line(t, ident * j, "identified 2.22"),
                Line(t, sleeve_rise * j * r_a, "sleeve 2.15-2.21 (austenite R)"),
            ],
            xlabel="t [s]",
            title=f"constant {current:.2f} A from ambient",
            vlines=[
                (float(m.values["thermal.twolag_t63_s"] or 0.0), "63 % (2.22)"),
                (float(m.values["thermal.sleeve_t63_s"] or 0.0), "63 % (sleeve)"),
            ],
        )
    ]
    m.plots = [
        _save(ctx, panels_figure("Thermal models (thesis 2.22, 2.15-2.21)", panels), "thermal.png")
    ]
    return m


def _mas(ctx: Context) -> Measured:
    """Thesis 2.4-2.5: the isothermal strain loops of the MAS single crystal at 85 and 95 C
    (:func:`twin.sma.mas.plateau_loop`: 0 -> 6 % -> 0 at the calibration rate); the plateaus are
    the median stresses of the loading and the unloading branch over
    :data:`twin.sma.mas.PLATEAU_WINDOW` (:func:`twin.sma.mas.loop_plateaus`)."""
    from twin.sma.mas import PLATEAU_WINDOW, MasMaterial, loop_plateaus, plateau_loop

    mat = MasMaterial.from_params(ctx.params.sma)
    m = Measured(setup=f"MAS single crystal, layer volume {ctx.params.sma.layer_volume_m3:g} m^3")
    lines, lower = [], {}
    for temp_c in (85.0, 95.0):
        run = plateau_loop(mat, KELVIN_OFFSET + temp_c)
        upper_pa, lower_pa = loop_plateaus(run, *PLATEAU_WINDOW)
        key = f"{temp_c:.0f}c"
        m.values[f"mas.sigma_m_{key}_mpa"] = lower_pa / 1e6
        m.values[f"mas.sigma_a_{key}_mpa"] = upper_pa / 1e6
        m.values[f"mas.width_{key}_mpa"] = (upper_pa - lower_pa) / 1e6
        lower[temp_c] = lower_pa
        lines.append(Line(run.strain * 100.0, run.stress_pa / 1e6, f"{temp_c:.0f} C"))
    m.values["mas.slope_mpa_k"] = (lower[95.0] - lower[85.0]) / 10.0 / 1e6
    panels = [
        Panel(
            "stress [MPa]",
            lines,
            xlabel="strain [%]",
            title="isothermal strain loops; dotted: thesis sigma_M, sigma_A at 85 / 95 C",
            hlines=[(190.0, ""), (250.0, ""), (225.0, ""), (285.0, "")],
        )
    ]
    fig = panels_figure("MAS single crystal (thesis 2.10-2.14)", panels)
    m.plots = [_save(ctx, fig, "mas.png")]
    return m


def pair_heating_curve(
    neurons: Any, ambient_c: float, peak_c: float, step_k: float = PCB_STEP_K
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """The quasi-static pair of :func:`twin.sma.material.antagonistic_check` with its curve:
    xz+ heated from ``ambient_c`` to ``peak_c`` in ``step_k`` steps and cooled back, xz- at
    ambient (:func:`twin.sma.pcb.simulate_pair`, series scheme 3.62-3.71).

    Returns:
        (xz+ temperature [C], theta [deg]) per sample, and antagonistic_check's dict (the bend at
        the peak, the residual, the largest bend [deg]) from the same curve.
    """
    from twin.sma.pcb import simulate_pair

    n = max(2, math.ceil((peak_c - ambient_c) / step_k) + 1)
    up = np.linspace(ambient_c, peak_c, n)
    t_plus = np.concatenate([up, up[::-1][1:]]) + KELVIN_OFFSET
    t_minus = np.full_like(t_plus, ambient_c + KELVIN_OFFSET)
    theta = np.degrees(simulate_pair(neurons, neurons, t_plus, t_minus).theta_rad)
    check = {
        "theta_at_peak_deg": float(theta[n - 1]),
        "residual_deg": float(theta[-1]),
        "max_deg": float(np.max(theta)),
    }
    return t_plus - KELVIN_OFFSET, theta, check


def _pcb(ctx: Context) -> Measured:
    """Thesis 2.8 and 3.8.2: the quasi-static antagonistic pair of the default material (the
    experiment of :func:`twin.sma.material.antagonistic_check`, through
    :func:`pair_heating_curve` to keep its curve for the plot): xz+ heated from 24 C to 95 C and
    back (the material test), and to the 100 % duty steady state (ambient + 78 K)."""
    from twin.sma.material import DEFAULT_MATERIAL, load_material

    neurons = load_material()
    th = ctx.params.thermal
    ambient_c = th.ambient_temperature_k - KELVIN_OFFSET
    full_c = ambient_c + th.full_duty_rise_k
    m = Measured(setup=f"material {DEFAULT_MATERIAL}, xz- at ambient")
    temps, theta, check = pair_heating_curve(neurons, 24.0, 95.0)  # as the material test
    m.values["pcb.theta_at_95c_deg"] = check["theta_at_peak_deg"]
    m.values["pcb.residual_deg"] = check["residual_deg"]
    m.setups["pcb.theta_at_95c_deg"] = m.setups["pcb.residual_deg"] = (
        f"material {DEFAULT_MATERIAL}, xz+ 24 -> 95 -> 24 C, xz- at 24 C"
    )
    lines = [Line(temps, theta, "xz+ to 95.0 C and back")]
    temps, theta, full = pair_heating_curve(neurons, ambient_c, full_c)
    m.values["pcb.theta_full_duty_deg"] = full["theta_at_peak_deg"]
    m.setups["pcb.theta_full_duty_deg"] = (
        f"material {DEFAULT_MATERIAL}, xz+ {ambient_c:.1f} -> {full_c:.1f} C, xz- at ambient"
    )
    lines.append(Line(temps, theta, f"xz+ to {full_c:.1f} C (100 % duty) and back"))
    panels = [
        Panel(
            "bend theta_xz [deg]",
            lines,
            xlabel="xz+ temperature [C]",
            title="quasi-static pair (series scheme 3.62-3.71)",
            bands=[(80.0, 100.0, "80-100 deg (issue 13)"), (5.0, 20.0, "residual 5-20 deg")],
        )
    ]
    m.plots = [_save(ctx, panels_figure("PCB pair (thesis 2.8, 3.8.2)", panels), "pcb.png")]
    return m


def _pulse_slow(ctx: Context) -> Measured:
    """Thesis 2.7.2, Figs 2.19 and 2.23: ``catheter-twin run pulse-slow --current I`` at 0.20,
    0.24, 0.28 and 0.32 A (0.0043 Hz, 50 % on, xz+, unguarded as the thesis' characterisation)."""
    m = Measured()
    peaks, logs = [], []
    summaries = {}
    for current in PULSE_SLOW_CURRENTS_A:
        out = ctx.run_dir("pulse-slow", f"{current:.2f}A")
        ctx.say(f"  pulse-slow --current {current:.2f}")
        s = run_scenario(
            "pulse-slow", ctx.params, out, scenario_options={"current_a": current}, progress=False
        )
        summaries[current] = s
        peaks.append(float(s["peak_bend_deg"]))
        logs.append((current, _read_log(out)))
        m.runs.append(ctx.rel(out))
    m.gravity = _gravity_of(summaries[RESIDUAL_CURRENT_A])
    res = summaries[RESIDUAL_CURRENT_A]
    m.values["pulse-slow.residual_bend_deg"] = _num(res["residual_bend_deg"])
    m.values["pulse-slow.peak_bend_0p32a_deg"] = _num(summaries[0.32]["peak_bend_deg"])
    m.values["pulse-slow.peak_increase_min_deg"] = float(np.min(np.diff(peaks)))
    m.details["pulse-slow.peak_increase_min_deg"] = "peaks " + ", ".join(f"{p:.1f}" for p in peaks)
    m.values["pulse-slow.temperature_t63_s"] = _num(res["temperature_time_constant_s"])
    m.values["pulse-slow.bend_t63_s"] = _num(res["heating_time_constant_s"])
    m.setup = f"{RESIDUAL_CURRENT_A:.2f} A, seed 0"
    m.setups["pulse-slow.peak_bend_0p32a_deg"] = "0.32 A, seed 0"
    m.setups["pulse-slow.peak_increase_min_deg"] = "0.20-0.32 A, seed 0"
    theta = [Line(log["t_s"], log["theta_deg"], f"{c:.2f} A") for c, log in logs]
    temp = [Line(log["t_s"], log["temperature_c"][:, 0], f"{c:.2f} A") for c, log in logs]
    panels = [
        Panel(
            "bend theta [deg]",
            theta,
            title="0.0043 Hz pulses on xz+",
            bands=[(75.0, 100.0, "peak 0.32 A: 75-100"), (5.0, 20.0, "residual 0.28 A: 5-20")],
        ),
        Panel("xz+ temperature [C]", temp, xlabel="t [s]"),
    ]
    fig = panels_figure("pulse-slow (thesis Figs 2.19, 2.23)", panels)
    m.plots = [_save(ctx, fig, "pulse_slow.png")]
    return m


def _pulse_fast(ctx: Context) -> Measured:
    """Thesis 2.7.2, Fig 2.22: ``catheter-twin run pulse-fast`` (0.30 A at 0.1 Hz, 8 cycles)."""
    out = ctx.run_dir("pulse-fast", "0.30A")
    ctx.say("  pulse-fast")
    s = run_scenario("pulse-fast", ctx.params, out, progress=False)
    peaks_k = [p + KELVIN_OFFSET for p in s["peak_temperature_c_per_cycle"]]
    m = Measured(gravity=_gravity_of(s), runs=[ctx.rel(out)], setup="0.30 A, 0.1 Hz, seed 0")
    m.values["pulse-fast.sixth_peak_k"] = peaks_k[5] if len(peaks_k) >= 6 else None
    m.values["pulse-fast.peak_climb_min_k"] = (
        float(np.min(np.diff(peaks_k[:6]))) if len(peaks_k) >= 6 else None
    )
    m.details["pulse-fast.peak_climb_min_k"] = "peaks " + ", ".join(f"{p:.1f}" for p in peaks_k[:6])
    log = _read_log(out)
    period = 10.0
    panels = [
        Panel(
            "xz+ temperature [K]",
            [
                Line(log["t_s"], log["temperature_c"][:, 0] + KELVIN_OFFSET, "twin"),
                Line(period * (np.arange(len(peaks_k)) + 0.5), peaks_k, "cycle peaks", "o"),
            ],
            xlabel="t [s]",
            title="0.30 A pulses at 0.1 Hz on xz+; band: 6th peak 340-360 K",
            bands=[(340.0, 360.0, "")],
        ),
        Panel("bend theta [deg]", [Line(log["t_s"], log["theta_deg"], "twin")], xlabel="t [s]"),
    ]
    m.plots = [_save(ctx, panels_figure("pulse-fast (thesis Fig 2.22)", panels), "pulse_fast.png")]
    return m


def _max_temperature(summary: dict[str, Any]) -> float:
    return float(max(summary["max_temperature_c"].values()))


def _track_panels(
    runs: Sequence[tuple[str, dict[str, np.ndarray]]], planar: bool, title: str
) -> list[Panel]:
    """theta (or theta_xz) and phi against their references, and the hottest tendon."""
    panels = []
    first = runs[0][1]
    if planar:

        def plane(log: dict[str, np.ndarray], key: str) -> np.ndarray:
            return log[f"theta{key}_deg"] * np.sin(np.radians(log[f"phi{key}_deg"]))

        lines = [Line(first["t_s"], plane(first, "_ref"), "reference", "k--")]
        lines += [Line(log["t_s"], plane(log, ""), name) for name, log in runs]
        panels.append(Panel("theta_xz [deg]", lines, title=title))
    else:
        lines = [Line(first["t_s"], first["theta_ref_deg"], "reference", "k--")]
        lines += [Line(log["t_s"], log["theta_deg"], name) for name, log in runs]
        panels.append(Panel("theta [deg]", lines, title=title))
        lines = [Line(first["t_s"], first["phi_ref_deg"], "reference", "k--")]
        for name, log in runs:
            phi = np.where(log["theta_deg"] >= 1.0, log["phi_deg"], np.nan)
            lines.append(Line(log["t_s"], phi, name))
        panels.append(Panel("phi [deg]", lines))
    temps = [Line(log["t_s"], np.max(log["temperature_c"], axis=1), name) for name, log in runs]
    panels.append(Panel("hottest tendon [C]", temps, xlabel="t [s]"))
    return panels


def _step(ctx: Context) -> Measured:
    """Thesis 4.5.1, Figs 4.16-4.17: ``catheter-twin run step`` (theta 60 deg, phi 45 deg, 60 s)
    with the PI and the PID."""
    m = Measured(setup="")
    logs = []
    for c in STEP_CONTROLLERS:
        s, out = _closed_loop(ctx, "step", c)
        m.gravity = _gravity_of(s)
        m.runs.append(ctx.rel(out))
        for key in ("rise_time_s", "steady_state_error_theta_deg", "steady_state_error_phi_deg"):
            fid = f"step.{c}.{key}"
            m.values[fid] = _num(s.get(key))
            if m.values[fid] is None:
                m.details[fid] = "never settled" if key != "rise_time_s" else "never rose"
        m.values[f"step.{c}.max_temperature_c"] = _max_temperature(s)
        for fid in [k for k in m.values if k.startswith(f"step.{c}.")]:
            m.setups[fid] = f"{c}, sensor {ctx.sensor}, seed 0"
        logs.append((c, _read_log(out)))
    panels = _track_panels(logs, False, "step to theta 60 deg, phi 45 deg")
    m.plots = [_save(ctx, panels_figure("step (thesis 4.5.1, Fig 4.16)", panels), "step.png")]
    return m


def _circle(ctx: Context) -> Measured:
    """Thesis 4.5.2, Figs 4.18-4.20: ``catheter-twin run circle`` (theta 45 deg, phi ramped
    4.3 deg/s through one revolution after 30 s) with the PI and the PID."""
    m = Measured()
    logs, hottest = [], []
    for c in STEP_CONTROLLERS:
        s, out = _closed_loop(ctx, "circle", c)
        m.gravity = _gravity_of(s)
        m.runs.append(ctx.rel(out))
        for key in ("rms_error_theta_deg", "rms_error_phi_deg"):
            m.values[f"circle.{c}.{key}"] = _num(s.get(key))
            m.setups[f"circle.{c}.{key}"] = f"{c}, sensor {ctx.sensor}, seed 0"
        hottest.append(_max_temperature(s))
        logs.append((c, _read_log(out)))
    m.values["circle.max_temperature_c"] = max(hottest)
    m.setups["circle.max_temperature_c"] = f"pi and pid, sensor {ctx.sensor}, seed 0"
    panels = _track_panels(logs, False, "theta 45 deg, phi ramp 4.3 deg/s")
    m.plots = [_save(ctx, panels_figure("circle (thesis 4.5.2, Fig 4.19)", panels), "circle.png")]
    return m


def _planar_step(ctx: Context) -> Measured:
    """Thesis 4.4.1 and 4.4.3, Figs 4.5 and 4.10-4.12: ``catheter-twin run planar-step`` (xz plane
    0 -> 50 deg, 60 s) with the HRNN feed-forward (the packaged identified models), the
    feed-forward with the PI on its residual, and the thesis' PID (4.8)."""
    m = Measured()
    runs: dict[str, dict[str, Any]] = {}
    logs = []
    for c in ("hrnn-ff", "hrnn-ff+pi", THESIS_PID):
        s, out = _closed_loop(ctx, "planar-step", c)
        runs[c] = s
        m.gravity = _gravity_of(s)
        m.runs.append(ctx.rel(out))
        logs.append((c, _read_log(out)))
    ff, ffpi, pid = runs["hrnn-ff"], runs["hrnn-ff+pi"], runs[THESIS_PID]
    v = m.values
    v["planar-step.hrnn-ff.rise_time_s"] = _num(ff.get("rise_time_s"))
    v["planar-step.hrnn-ff.overshoot_deg"] = _num(ff.get("overshoot_deg"))
    v["planar-step.hrnn-ff.energy_xz_minus_j"] = _num(ff["energy_j"]["xz-"])
    ff_t, pid_t = ff["max_temperature_c"]["xz+"], pid["max_temperature_c"]["xz+"]
    v["planar-step.hrnn-ff.xz_plus_peak_minus_pid_k"] = _diff(_num(ff_t), _num(pid_t))
    m.details["planar-step.hrnn-ff.xz_plus_peak_minus_pid_k"] = f"{ff_t:.1f} C - {pid_t:.1f} C"
    ff_o, pid_o = _num(ff.get("overshoot_deg")), _num(pid.get("overshoot_deg"))
    v["planar-step.pid.overshoot_minus_hrnn_ff_deg"] = _diff(pid_o, ff_o)
    m.details["planar-step.pid.overshoot_minus_hrnn_ff_deg"] = (
        f"{pid_o if pid_o is not None else float('nan'):.3g} - "
        f"{ff_o if ff_o is not None else float('nan'):.3g} deg"
    )
    v["planar-step.hrnn-ff+pi.rise_time_s"] = _num(ffpi.get("rise_time_s"))
    v["planar-step.hrnn-ff+pi.overshoot_deg"] = _num(ffpi.get("overshoot_deg"))
    sse = _num(ffpi.get("steady_state_error_theta_deg"))
    v["planar-step.hrnn-ff+pi.steady_state_error_theta_deg"] = sse
    if sse is None:
        m.details["planar-step.hrnn-ff+pi.steady_state_error_theta_deg"] = "never settled"
    v["planar-step.hrnn-ff.controller_ms_p99"] = _num(ff.get("controller_time_ms_p99"))
    for fid in v:
        who = fid.split(".")[1]
        name = {"pid": f"{THESIS_PID} vs hrnn-ff"}.get(who, who)
        if fid.endswith("_minus_pid_k"):
            name = f"hrnn-ff vs {THESIS_PID}"
        m.setups[fid] = f"{name}, sensor {ctx.sensor}, seed 0"
    m.setups["planar-step.hrnn-ff.controller_ms_p99"] = f"hrnn-ff on {platform.machine()}"
    panels = _track_panels(logs, True, "xz step 0 -> 50 deg")
    fig = panels_figure("planar-step (thesis 4.4.1, 4.4.3; Figs 4.5, 4.10-4.11)", panels)
    m.plots = [_save(ctx, fig, "planar_step.png")]
    m.notes.append(
        "The packaged HRNN models (twin/data/identified) were identified on the default twin of "
        "their time (their metadata: material, seed 0, cameras); a re-calibrated material makes "
        "them stale until `catheter-twin identify` remakes them."
    )
    return m


def _planar_sine(ctx: Context) -> Measured:
    """Thesis 4.4.2 and 4.4.3, Figs 4.7 and 4.13-4.15: ``catheter-twin run planar-sine`` (xz plane
    30 +- 20 deg at 0.02 Hz, three periods, RMS over the last two) with the HRNN feed-forward and
    the thesis' PID."""
    m = Measured()
    runs, logs = {}, []
    for c in ("hrnn-ff", THESIS_PID):
        s, out = _closed_loop(ctx, "planar-sine", c)
        runs[c] = s
        m.gravity = _gravity_of(s)
        m.runs.append(ctx.rel(out))
        logs.append((c, _read_log(out)))
    ff, pid = runs["hrnn-ff"], runs[THESIS_PID]
    ff_rms, pid_rms = _num(ff.get("rms_error_theta_deg")), _num(pid.get("rms_error_theta_deg"))
    fid = "planar-sine.rms_error_hrnn_ff_minus_pid_deg"
    m.values[fid] = _diff(ff_rms, pid_rms)
    m.details[fid] = f"HRNN-FF {ff_rms:.3g} deg, PID {pid_rms:.3g} deg"
    fid = "planar-sine.hrnn-ff.max_temperature_minus_pid_k"
    m.values[fid] = _max_temperature(ff) - _max_temperature(pid)
    m.details[fid] = f"{_max_temperature(ff):.1f} C - {_max_temperature(pid):.1f} C"
    m.setup = f"hrnn-ff vs {THESIS_PID}, sensor {ctx.sensor}, seed 0"
    panels = _track_panels(logs, True, "xz sinusoid 30 +- 20 deg at 0.02 Hz")
    fig = panels_figure("planar-sine (thesis 4.4.2, 4.4.3; Figs 4.7, 4.13)", panels)
    m.plots = [_save(ctx, fig, "planar_sine.png")]
    return m


def _ik(ctx: Context) -> Measured:
    """The IK (``catheter-twin ik``, :func:`twin.app.targeting.make_ik`) against the closed-form
    constant-curvature inverse (2.33-2.34) over random reachable targets, and the thesis'
    ablation points (4.5.2, Fig 4.18): ``catheter-twin run ablation-path --controller pid``."""
    from twin import kinematics

    ik = targeting.make_ik(ctx.params)
    length = ctx.params.tube.length_m
    rng = np.random.default_rng(IK_SEED)
    tip_err, th_err, ph_err, thetas, unreached = [], [], [], [], 0
    for _ in range(IK_TARGETS):
        theta = math.radians(rng.uniform(1.0, 89.0))
        phi = rng.uniform(-math.pi, math.pi)
        target = ik.tip_for(((theta, phi),))
        result = ik.solve(target)
        unreached += not result.reachable
        cf_theta, cf_phi = kinematics.tip_to_bend(target, length)
        cf_tip = kinematics.tip_position(result.theta_rad, result.phi_rad, length)
        tip_err.append(float(np.linalg.norm(cf_tip - target)) * 1e3)
        th_err.append(abs(math.degrees(result.theta_rad - cf_theta)))
        ph_err.append(abs(math.degrees(math.remainder(result.phi_rad - cf_phi, 2 * math.pi))))
        thetas.append(math.degrees(theta))
    m = Measured(gravity="none (kinematic chain)", setup=f"{IK_TARGETS} targets, seed {IK_SEED}")
    m.values["ik.tip_error_mm"] = max(tip_err)
    m.values["ik.theta_error_deg"] = max(th_err)
    m.values["ik.phi_error_deg"] = max(ph_err)
    if unreached:
        for fid in ("ik.tip_error_mm", "ik.theta_error_deg", "ik.phi_error_deg"):
            m.details[fid] = f"{unreached} targets reported unreachable"
    s, out = _closed_loop(ctx, "ablation-path", "pid")
    m.runs.append(ctx.rel(out))
    for fid in ("ik.ablation_points_missed", "ik.ablation_max_error_mm"):
        m.gravities[fid] = _gravity_of(s)
        m.setups[fid] = f"pid, sensor {ctx.sensor}, seed 0"
    m.values["ik.ablation_points_missed"] = float(s["points_total"] - s["points_reached"])
    m.details["ik.ablation_points_missed"] = f"{s['points_reached']} of {s['points_total']} reached"
    m.values["ik.ablation_max_error_mm"] = _num(s.get("path_max_error_mm"))
    panels = [
        Panel(
            "error vs the closed form",
            [
                Line(thetas, tip_err, "tip [mm]", "."),
                Line(thetas, th_err, "theta [deg]", "."),
                Line(thetas, ph_err, "phi [deg]", "."),
            ],
            xlabel="target theta [deg]",
            title=f"mink IK, {IK_TARGETS} random reachable targets",
        )
    ]
    m.plots = [
        _save(ctx, panels_figure("IK against the constant-curvature inverse", panels), "ik.png")
    ]
    path_plot = _copy_plot(ctx, out / "tip_path.png", "ablation_path.png")
    if path_plot:
        m.plots.append(path_plot)
        m.row_plots["ik.ablation_points_missed"] = path_plot
        m.row_plots["ik.ablation_max_error_mm"] = path_plot
    return m


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "arc",
        "Arc statics (thesis 2.3, Fig 2.10)",
        "Each tendon pulled to the tension of 15, 45 and 90 deg (eq 2.8), settled in MuJoCo "
        "without gravity, against the constant-curvature arc: `catheter-twin run arc`.",
        _arc,
    ),
    Experiment(
        "thermal",
        "Thermal models: 2.22 and the sleeve (thesis 2.6, 2.7.2)",
        "The identified two-lag model 2.22 (exact ZOH) and the physical sleeve model "
        "2.15-2.21 of `twin.thermal`, one tendon from ambient.",
        _thermal,
    ),
    Experiment(
        "mas",
        "MAS plateaus (thesis 2.4-2.5, Fig 2.13)",
        "Isothermal strain loops 0 -> 6 % -> 0 in 12 s of the Seelecke-Muller-Achenbach "
        "single crystal (`twin.sma.mas`) at 85 and 95 C; plateaus are the median stresses of "
        "the loading and unloading branch between 2 and 4 % strain.",
        _mas,
    ),
    Experiment(
        "pcb",
        "PCB pair (thesis 2.8, 3.8.2)",
        "The quasi-static antagonistic pair of the default tendon material (series scheme "
        "3.62-3.71, `twin.sma.material.antagonistic_check`): xz+ heated in 0.5 K steps and "
        "cooled back, xz- held at the start temperature.",
        _pcb,
    ),
    Experiment(
        "pulse-slow",
        "Slow pulses (thesis 2.7.2, Figs 2.19, 2.23)",
        "`catheter-twin run pulse-slow --current I` for I = 0.20, 0.24, 0.28, 0.32 A: 0.0043 "
        "Hz constant-current pulses (50 % on) on xz+ for one period (232.6 s), unguarded like "
        "the thesis' characterisation.",
        _pulse_slow,
    ),
    Experiment(
        "pulse-fast",
        "Fast pulses (thesis 2.7.2, Fig 2.22)",
        "`catheter-twin run pulse-fast`: 0.30 A pulses at 0.1 Hz on xz+, 8 cycles (80 s), "
        "unguarded.",
        _pulse_fast,
    ),
    Experiment(
        "step",
        "Regulation step, PI and PID (thesis 4.5.1, Figs 4.16-4.17)",
        "`catheter-twin run step --controller pi|pid`: theta 60 deg, phi 45 deg from "
        "straight, 60 s, decoupled planes at Ts = 0.02 s.",
        _step,
    ),
    Experiment(
        "circle",
        "Circular trajectory, PI and PID (thesis 4.5.2, Figs 4.18-4.20)",
        "`catheter-twin run circle --controller pi|pid`: theta 45 deg, then phi ramped at 4.3 "
        "deg/s through one revolution (124 s in all); RMS errors over the revolution.",
        _circle,
    ),
    Experiment(
        "planar-step",
        "Planar step: HRNN feed-forward vs PID (thesis 4.4.1, 4.4.3; Figs 4.5, 4.10-4.12)",
        "`catheter-twin run planar-step --controller hrnn-ff|hrnn-ff+pi|pid-thesis`: xz plane "
        "0 -> 50 deg, 60 s; the HRNN controllers run the packaged identified plane models, "
        "pid-thesis the thesis' gains (4.8).",
        _planar_step,
    ),
    Experiment(
        "planar-sine",
        "Planar sinusoid: HRNN feed-forward vs PID (thesis 4.4.2, 4.4.3; Figs 4.7, 4.13-4.15)",
        "`catheter-twin run planar-sine --controller hrnn-ff|pid-thesis`: xz plane 30 +- 20 "
        "deg at 0.02 Hz, three periods; RMS error over the last two.",
        _planar_sine,
    ),
    Experiment(
        "ik",
        "IK and the ablation path (thesis 4.5.2, Fig 4.18)",
        "The mink IK of `catheter-twin ik` (`twin/app/targeting.py`) against the closed-form "
        "constant-curvature inverse over 200 random reachable targets (seed 7), and "
        "`catheter-twin run ablation-path --controller pid`: the tip visits the 8 default "
        "points on the theta 45 deg circle.",
        _ik,
    ),
)
"""Every experiment, in report order."""


def experiment_names() -> tuple[str, ...]:
    return tuple(e.name for e in EXPERIMENTS)


# ------------------------------------------------------------------------------------------------
# The report
# ------------------------------------------------------------------------------------------------


def check_out_dir(out_dir: Path) -> None:
    """Refuse, before anything is written, a report folder that is a file, is not empty, or cannot
    be created.

    Raises:
        InvalidInput: one line naming the folder.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInput(f"--out {out}: is an existing file, not a folder; choose a new folder")
    if out.is_dir() and any(out.iterdir()):
        raise InvalidInput(f"--out {out}: folder exists and is not empty; choose a new one")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InvalidInput(f"--out {out}: {parent} is not a folder")


@dataclass(frozen=True)
class ReproduceOutcome:
    """What :func:`reproduce` wrote: the report and its files."""

    report: Report
    files: dict[str, Path]


def _sha256_12(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def _header(
    params: TwinParams, params_path: str | Path | None, quick: bool
) -> list[tuple[str, str]]:
    import mujoco

    import twin
    from twin.sma.material import DEFAULT_MATERIAL, load_material_with_metadata, resolve_material

    material = resolve_material(DEFAULT_MATERIAL)
    _, meta = load_material_with_metadata(DEFAULT_MATERIAL)
    date = meta.get("date", "?") if isinstance(meta, dict) else "?"
    from twin.params import DEFAULT_PARAMS_FILE

    pfile = Path(params_path) if params_path is not None else DEFAULT_PARAMS_FILE
    return [
        ("date", datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")),
        ("catheter-twin", f"{twin.__version__}, MuJoCo {mujoco.__version__}"),
        ("parameters", f"{pfile.name} (sha256 {_sha256_12(pfile)})"),
        ("rig orientation (the MuJoCo runs)", params.rig.orientation_description),
        ("tendon material", f"{material.name} (sha256 {_sha256_12(material)}, made {date})"),
        ("tip sensor of the closed-loop runs", "truth" if quick else "camera, 5 Hz"),
        (
            "machine",
            f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
        ),
    ]


def _rows(
    figures: Sequence[ThesisFigure],
    measured: dict[str, Measured],
    errors: dict[str, str],
    params: TwinParams,
) -> list[ReportRow]:
    rows = []
    for f in figures:
        if f.experiment not in measured and f.experiment not in errors:
            continue
        band = f.band(params)
        m = measured.get(f.experiment)
        if m is None:
            rows.append(ReportRow(f, None, band, "error", "-", detail=errors[f.experiment]))
            continue
        present = f.id in m.values
        value = m.values.get(f.id)
        detail = m.details.get(f.id, "")
        if not present:
            detail = detail or "the experiment did not measure it"
        rows.append(
            ReportRow(
                figure=f,
                value=value,
                band=band,
                verdict=band.verdict(value) if present else "error",
                gravity=m.gravities.get(f.id, m.gravity),
                setup=m.setups.get(f.id, m.setup),
                detail=detail,
                plot=m.row_plots.get(f.id, m.plots[0] if m.plots else None),
            )
        )
    return rows


def reproduce(
    out_dir: Path,
    *,
    quick: bool = False,
    params: TwinParams | None = None,
    params_path: str | Path | None = None,
    only: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    experiments: Sequence[Experiment] | None = None,
) -> ReproduceOutcome:
    """Run the experiments and write the report into ``out_dir`` (new or empty).

    An experiment that raises does not stop the others: its rows get the verdict ``error`` and
    the traceback goes to ``<name>-error.txt``.

    Args:
        out_dir: The report folder.
        quick: Closed-loop runs with the truth sensor (:data:`QUICK_NOTE`).
        params: The parameters (default: ``params_path``, else the packaged ones).
        params_path: The file ``params`` came from, for the header.
        only: Run only these experiments (names of :data:`EXPERIMENTS`).
        progress: Called with a line per experiment (and per run).
        experiments: Replaces :data:`EXPERIMENTS` (tests).

    Raises:
        InvalidInput: ``out_dir`` is a file or a folder that is not empty.
        UnknownName: a name in ``only``.
    """
    catalogue = tuple(EXPERIMENTS if experiments is None else experiments)
    names = [e.name for e in catalogue]
    for name in only or ():
        if name not in names:
            raise UnknownName(f"unknown experiment {name!r}; expected one of {', '.join(names)}")
    chosen = [e for e in catalogue if not only or e.name in only]
    figures = load_thesis_figures()
    out = Path(out_dir)
    check_out_dir(out)
    p = params if params is not None else load_params(params_path)
    header = _header(p, params_path, quick)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(p, out, quick, progress)
    measured: dict[str, Measured] = {}
    errors: dict[str, str] = {}
    sections = []
    start = time.perf_counter()
    for k, exp in enumerate(chosen, 1):
        ctx.say(f"reproduce [{k}/{len(chosen)}] {exp.name}")
        t0 = time.perf_counter()
        error = None
        try:
            m = exp.run(ctx)
            measured[exp.name] = m
        except Exception as exc:  # a report: one failing experiment must not hide the others
            error = f"{type(exc).__name__}: {exc}"
            errors[exp.name] = error
            (out / f"{exp.name}-error.txt").write_text(traceback.format_exc(), encoding="utf-8")
            m = Measured()
        wall = time.perf_counter() - t0
        ctx.say(
            f"reproduce [{k}/{len(chosen)}] {exp.name}: {wall:.1f} s"
            + (f" ({error})" if error else "")
        )
        sections.append(
            ReportSection(
                name=exp.name,
                title=exp.title,
                description=exp.description,
                plots=m.plots,
                runs=m.runs,
                notes=m.notes,
                wall_s=wall,
                error=error,
            )
        )
    wall_s = time.perf_counter() - start
    mode = "quick" if quick else "full"
    report = Report(
        title="catheter-twin reproduce: the thesis' figures on the twin",
        mode=mode + ("" if not only else f" (only {', '.join(e.name for e in chosen)})"),
        mode_note=QUICK_NOTE if quick else FULL_NOTE,
        header=header,
        rows=_rows(figures, measured, errors, p),
        sections=sections,
        wall_s=wall_s,
        extra={"quick": quick, "only": list(only) if only else None},
    )
    files = write_report(report, out)
    return ReproduceOutcome(report, files)
