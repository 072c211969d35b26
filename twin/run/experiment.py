"""One experiment as a run folder: the loop on a backend, then the log, the metrics and the plots.

:func:`run_experiment` is what every run goes through, on the twin, on a replayed log and on the
rig: it writes the header, runs :func:`twin.run.loop.run_loop` with the safety guard and the
thermal observer, records every row into ``log.h5`` as it goes, and on the way out (the end, an
error, Ctrl-C, SIGTERM) closes the log and writes ``summary.json`` with the metrics of what ran.
The backend, the tip sensor and the controller come from the caller (``twin.app`` composes them),
so this module knows no simulator and no controller.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import FaultError, InvalidInput
from twin.io.protocol import IOBackend
from twin.io.safety import SafetyFlag, SafetyGuard
from twin.params import KELVIN_OFFSET, TENDON_NAMES, TwinParams
from twin.records.log import RunRecorder, check_writable
from twin.records.metrics import (
    path_metrics,
    pulse_metrics,
    step_metrics,
    tendon_energy_j,
    tracking_metrics,
)
from twin.records.plots import plot_run, plot_tracking
from twin.records.video import VideoRecorder
from twin.run.folder import run_header
from twin.run.interrupts import sigterm_as_interrupt
from twin.run.loop import ClosedLoopDrive, Drive, LoopResult, OpenLoopDrive, run_loop
from twin.run.progress import resolve_progress
from twin.run.scenarios import Scenario
from twin.thermal.observer import ThermalObserver

__all__ = ["run_experiment", "make_drive", "n_periods_for"]


def make_drive(scenario: Scenario, params: TwinParams, controller: Any | None) -> Drive:
    """The drive of ``scenario``: ``controller`` on its reference, or its input table."""
    if scenario.reference_at is not None:
        if controller is None:
            raise InvalidInput(f"{scenario.name} is a closed-loop scenario: it needs a controller")
        return ClosedLoopDrive(controller, scenario.reference_at, scenario.reference_stale)
    if scenario.input_at is None:  # Scenario's own check makes this unreachable
        raise InvalidInput(f"scenario {scenario.name!r} has neither a reference nor an input")
    return OpenLoopDrive(scenario.input_at, scenario.input_kind, params.thermal.max_current_a)


def n_periods_for(duration_s: float, control_period_s: float) -> int:
    """Control periods in ``duration_s`` (rounded)."""
    return int(round(duration_s / control_period_s))


def _totals(result: LoopResult, log: dict[str, np.ndarray]) -> dict[str, Any]:
    temps = log["temperature_c"]
    if not np.any(np.isfinite(temps)):  # no true temperatures (hardware): what the loop saw
        temps = log["temperature_measured_c"]
        if not np.any(np.isfinite(temps)):
            temps = log["temperature_estimate_c"]
    return {
        "duration_s": result.t_end_s,
        "wall_time_s": result.wall_s,
        "real_time_factor": result.t_end_s / result.wall_s if result.wall_s > 0 else float("inf"),
        "max_temperature_c": np.nanmax(temps, axis=0).tolist() if len(temps) else [],
    }


def _closed_loop_metrics(
    scenario: Scenario, params: TwinParams, log: dict[str, np.ndarray]
) -> dict[str, Any]:
    t = log["t_s"]
    out: dict[str, Any] = {
        "energy_j": tendon_energy_j(
            t,
            log["current_a"],
            log["fraction_austenite"],
            params.tube.length_m,
            params.tendon.area_m2,
            params.sma.resistivity_martensite_ohm_m,
            params.sma.resistivity_austenite_ohm_m,
        ),
        "measurement_invalid_fraction": float(1.0 - np.mean(log["measurement_valid"])),
    }
    if scenario.step:
        out.update(
            step_metrics(
                t,
                log["theta_deg"],
                log["phi_deg"],
                float(log["theta_ref_deg"][-1]),
                float(log["phi_ref_deg"][-1]),
            )
        )
    if scenario.targets_m is not None and scenario.target_windows_s is not None:
        out.update(
            path_metrics(
                t, log["tip_true_m"], np.asarray(scenario.targets_m), scenario.target_windows_s
            )
        )
    if scenario.tracking_window_s is not None:
        out.update(
            tracking_metrics(
                t,
                log["theta_deg"],
                log["phi_deg"],
                log["theta_ref_deg"],
                log["phi_ref_deg"],
                scenario.tracking_window_s,
            )
        )
    return out


def _one_schema(summary: dict[str, Any]) -> dict[str, Any]:
    """summary.json in one schema for every run type: temperatures in C, per-tendon values keyed
    by tendon name, ``duration_s`` to the microsecond, a step that never settled says so."""
    for key in ("max_temperature_c", "energy_j"):
        value = summary.get(key)
        if isinstance(value, list) and len(value) == len(TENDON_NAMES):
            summary[key] = dict(zip(TENDON_NAMES, value, strict=True))
    if "peak_temperature_k" in summary:
        summary["peak_temperature_c"] = summary.pop("peak_temperature_k") - KELVIN_OFFSET
        summary["peak_temperature_c_per_cycle"] = [
            t - KELVIN_OFFSET for t in summary.pop("peak_temperature_k_per_cycle", [])
        ]
    if isinstance(summary.get("duration_s"), float):
        summary["duration_s"] = round(summary["duration_s"], 6)
    if "settling_time_s" in summary:
        settled = isinstance(summary["settling_time_s"], float) and math.isfinite(
            summary["settling_time_s"]
        )
        summary["settled"] = settled
        if not settled:  # no steady state to report an error of
            summary["steady_state_error_theta_deg"] = None
            summary["steady_state_error_phi_deg"] = None
    return summary


def run_experiment(
    scenario: Scenario,
    backend: IOBackend,
    params: TwinParams,
    out_dir: Path,
    *,
    controller: Any | None = None,
    sensor: Any | None = None,
    seed: int = 0,
    control_period_s: float | None = None,
    video_fps: float | None = None,
    save_frames: bool = False,
    guard: SafetyGuard | None = None,
    progress: bool | str | None = None,
    summary_extra: dict[str, Any] | None = None,
    pacer: Any | None = None,
    monitor: Any | None = None,
    latch_faults: bool = False,
    plots: bool = True,
) -> dict[str, Any]:
    """Run ``scenario`` on ``backend`` and write its run folder ``out_dir``; returns the summary.

    Args:
        scenario: What drives the catheter (:mod:`twin.run.scenarios`).
        backend: Any IO backend (twin, replay, rig); opened and closed here.
        params: The parameters of the run (guard limits, thermal observer, log attributes).
        out_dir: The run folder; must be new or empty.
        controller: The controller of a closed-loop scenario (the ``controllers`` protocol).
        sensor: The tip sensor (:mod:`twin.run.sensors`), None for an open-loop run without one.
        seed: The seed the backend was built with (for the header).
        control_period_s: Ts [s] (default ``params.loop.control_period_s``).
        video_fps: Write the frames the backend delivers into ``cameras.mp4`` at this rate.
        save_frames: Also write each frame's views as PNGs into ``frames/``.
        guard: The safety guard (default: from ``params``); unguarded scenarios get none.
        progress: None: a bar when stderr is a terminal, else a plain line per tenth of the
            run; False: none; or a mode of :func:`twin.run.progress.resolve_progress`.
        summary_extra: More header keys (sensor, backend, camera rate, ...).
        pacer: Real-time pacing (:class:`twin.run.pacing.RealTimePacer`); its jitter and deadline
            misses go into the summary.
        monitor: Fault detection (:class:`twin.run.faults.FaultMonitor`).
        latch_faults: Faults stop the run: the summary says which (``fault``, ``fault_t_s``,
            ``complete: false``) and :class:`twin.errors.FaultError` is raised after the folder
            is written.
        plots: Write the run's PNG plots (``catheter-twin plot LOG.h5`` makes them later).
    """
    check_writable(out_dir)
    ts = control_period_s if control_period_s is not None else params.loop.control_period_s
    drive = make_drive(scenario, params, controller)
    if not scenario.guarded:
        guard = None
    elif guard is None:
        guard = SafetyGuard.from_params(params)
    options = dict(scenario.options)
    extra: dict[str, Any] = {"controller": drive.name if scenario.closed_loop else None}
    extra.update(summary_extra or {})
    attrs, summary = run_header(scenario.name, scenario.description, params, seed, options, **extra)
    show = resolve_progress(progress)
    n = n_periods_for(scenario.duration_s, ts)
    limit_c = None if guard is None else guard.temperature_limit_c  # drawn on the plots
    sinks: list[VideoRecorder] = []
    if video_fps is not None or save_frames:
        sinks.append(
            VideoRecorder(
                out_dir / "cameras.mp4" if video_fps is not None else None,
                fps=video_fps or 5.0,
                png_dir=out_dir / "frames" if save_frames else None,
            )
        )
    try:
        with sigterm_as_interrupt(), RunRecorder(out_dir, attrs) as rec:
            rec.summary = summary
            rec.set_dataset_attributes(
                "safety_flags",
                bits=json.dumps({f.name: int(f.value) for f in SafetyFlag if f.value}),
            )

            def keep_duration(index: int, sample: Any) -> None:
                summary["duration_s"] = sample.t_s

            try:
                result = run_loop(
                    backend,
                    drive,
                    n,
                    sensor=sensor,
                    observer=ThermalObserver(params),
                    guard=guard,
                    recorder=rec,
                    frame_sinks=sinks,
                    progress=show,
                    description=scenario.name,
                    period_s=ts,
                    on_period=keep_duration,
                    pacer=pacer,
                    monitor=monitor,
                    latch_faults=latch_faults,
                )
            except KeyboardInterrupt:  # Ctrl-C or SIGTERM: keep what ran, plotted and measured
                log = rec.arrays()
                if len(log["t_s"]) > 1:
                    summary.update(partial_metrics=True, duration_s=float(log["t_s"][-1]))
                if len(log["t_s"]) > 1 and plots:
                    with contextlib.suppress(Exception):  # never let a plot hide the interrupt
                        plot_run(
                            log,
                            out_dir,
                            f"{scenario.name} (interrupted)",
                            temperature_limit_c=limit_c,
                        )
                raise
            except FaultError as fault:
                log = rec.arrays()
                summary.update(
                    fault=fault.reason,
                    fault_t_s=fault.t_s,
                    rows_logged=int(len(log["t_s"])),
                    safety_events=guard.summary() if guard is not None else "off",
                )
                if pacer is not None:
                    summary.update(pacer.summary())
                rec.abort(summary, f"fault: {fault.reason}")
                raise
            log = rec.arrays()
            summary.update(_totals(result, log))
            if pacer is not None:
                summary.update(pacer.summary())
            if guard is not None:
                summary["safety_events"] = guard.summary()
            else:
                summary["safety_events"] = {
                    "guard": "off",
                    "reason": "constant-current characterisation (thesis 2.7)",
                    "events": {},
                    "flagged_steps": {},
                    "steps": result.periods,
                }
            title = scenario.name
            if scenario.closed_loop:
                summary.update(
                    _closed_loop_metrics(scenario, params, log),
                    controller_time_ms_p99=float(np.percentile(result.controller_s, 99) * 1e3)
                    if result.controller_s
                    else 0.0,
                )
                title = f"{scenario.name} ({drive.name}, {getattr(sensor, 'name', 'no sensor')})"
            elif scenario.pulse_period_s is not None:
                summary.update(
                    pulse_metrics(
                        log["t_s"],
                        log["theta_deg"],
                        log["temperature_c"] + KELVIN_OFFSET,
                        scenario.pulse_period_s,
                        scenario.pulse_on_fraction,
                    )
                )
            if not scenario.closed_loop:
                title = f"{scenario.name}: {scenario.description}"
            if plots:
                plot_run(log, out_dir, title, temperature_limit_c=limit_c)
            if plots and scenario.closed_loop:
                plot_tracking(
                    log, out_dir, title, params.tube.length_m, scenario.targets_m, metrics=summary
                )
            rec.finish(_one_schema(summary))
    finally:
        for sink in sinks:
            with contextlib.suppress(Exception):
                sink.close()
    return rec.summary
