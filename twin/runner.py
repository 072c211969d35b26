"""Running a scenario on the twin: the loop, the run folder, the summary."""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

import twin
from twin.measurement import Reference, TipMeasurement
from twin.metrics import step_metrics, tendon_energy_j, tracking_metrics
from twin.model import build_scene_spec
from twin.params import TwinParams
from twin.plots import plot_run, plot_tracking
from twin.record import RunRecorder, check_writable
from twin.scenarios import ClosedLoopScenario, Scenario, pulse_metrics
from twin.sensors import make_sensor
from twin.sim import Twin
from twin.sma.hrnn import ThreePhaseNeurons

__all__ = ["run_open_loop", "run_closed_loop", "versions", "sigterm_as_interrupt"]

DEFAULT_CAMERA_RATE_HZ = 5.0
"""The thesis' vision rate; docs/decisions.md has the cost measurement behind the default."""


def versions() -> dict[str, str]:
    return {
        "catheter_twin": twin.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM (``kill``) into KeyboardInterrupt so the run folder is closed cleanly."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _row(tw: Twin) -> dict[str, Any]:
    s = tw.state()
    return {
        "t_s": s.t_s,
        "duty": s.duty,
        "current_a": s.current_a,
        "temperature_c": s.temperature_k - 273.15,
        "stress_pa": s.stress_pa,
        "strain": s.strain,
        "tendon_length_m": s.tendon_length_m,
        "fraction_detwinned": s.fraction_detwinned,
        "fraction_austenite": s.fraction_austenite,
        "tip_true_m": s.tip_m,
        "theta_deg": math.degrees(s.theta_rad),
        "phi_deg": math.degrees(s.phi_rad),
        "measurement_valid": 0,
    }


def _run_header(
    name: str,
    description: str,
    params: TwinParams,
    seed: int,
    options: dict[str, Any],
    **extra: Any,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The log attributes (what replays the run) and the summary's opening keys of one run.

    ``extra`` (controller, sensor, ...) goes into both.
    """
    attrs = {
        "model_xml": build_scene_spec(params).to_xml(),
        "params_json": json.dumps(params.to_dict()),
        "scenario": name,
        "seed": seed,
        **{k: v for k, v in extra.items() if v is not None},
    }
    summary: dict[str, Any] = {
        "scenario": name,
        "description": description,
        **extra,
        "seed": seed,
        "complete": False,
        "duration_s": 0.0,
        "versions": versions(),
        **options,
    }
    return attrs, summary


def _run_totals(tw: Twin, wall_s: float, log: dict[str, np.ndarray]) -> dict[str, Any]:
    """Summary keys every run has: simulated and wall time, real-time factor, peak temperatures."""
    return {
        "duration_s": tw.time_s,
        "wall_time_s": wall_s,
        "real_time_factor": tw.time_s / wall_s if wall_s > 0 else float("inf"),
        "max_temperature_c": np.max(log["temperature_c"], axis=0).tolist(),
    }


def run_open_loop(
    scenario: Scenario,
    params: TwinParams,
    out_dir: Path,
    *,
    seed: int = 0,
    progress: bool | None = None,
    neurons: ThreePhaseNeurons | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` open loop; writes ``log.h5``, ``summary.json`` and plots in ``out_dir``.

    Duty tables pass the :class:`SafetyGuard` like every controller (clamp, one tendon per pair,
    temperature limit); the thesis' constant-current characterisation pulses (``pulse-*``) drive the
    wires as the thesis did, unguarded, and say so in the summary (0.32 A peaks near 100 C).
    """
    from twin.io.safety import SafetyGuard

    check_writable(out_dir)
    guard = SafetyGuard.from_params(params)
    tw = Twin(params, neurons, seed=seed)
    n_periods = int(round(scenario.duration_s / tw.control_period_s))
    attrs, summary = _run_header(
        scenario.name, scenario.description, params, seed, scenario.options
    )
    show = sys.stderr.isatty() if progress is None else progress
    wall0 = time.perf_counter()
    with sigterm_as_interrupt(), RunRecorder(out_dir, attrs) as rec:
        rec.summary = summary
        rec.append(_row(tw))
        for _ in tqdm(range(n_periods), disable=not show, unit="step", desc=scenario.name):
            u = scenario.input_at(tw.time_s)
            flags = 0
            if scenario.input_kind == "current":
                tw.step(current_a=u)
            else:
                u, flags = guard.apply(u, tw.time_s, tw.thermal.temperature_k)
                tw.step(u)
            rec.append({**_row(tw), "safety_flags": flags})
            summary["duration_s"] = tw.time_s
        wall = time.perf_counter() - wall0
        log = rec.arrays()
        summary.update(
            _run_totals(tw, wall, log),
            safety_events=guard.summary()
            if scenario.input_kind == "duty"
            else "off: constant-current characterisation (thesis 2.7)",
        )
        if scenario.pulse_period_s is not None:
            summary.update(
                pulse_metrics(
                    log["t_s"],
                    log["theta_deg"],
                    log["temperature_c"] + 273.15,
                    scenario.pulse_period_s,
                    scenario.pulse_on_fraction,
                )
            )
        plot_run(log, out_dir, f"{scenario.name}: {scenario.description}")
        rec.finish(summary)
    return rec.summary


def run_closed_loop(
    scenario: ClosedLoopScenario,
    params: TwinParams,
    out_dir: Path,
    controller: Any,
    *,
    sensor: str = "camera",
    camera_rate_hz: float = DEFAULT_CAMERA_RATE_HZ,
    realism: bool = False,
    video: bool = True,
    save_frames: bool = False,
    seed: int = 0,
    progress: bool | None = None,
    neurons: ThreePhaseNeurons | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` with ``controller`` closing the loop through ``sensor``.

    Each control period: the sensor's measurement (held between camera frames) and the reference
    go to ``controller.update``; its duty passes the :class:`SafetyGuard` (clamp, pair exclusion,
    temperature limit, invalid-measurement hold) and drives the twin for one period. The controller
    is any object with ``name``, ``reset()`` and ``update(t_s, measurement, reference)`` (the
    ``controllers`` protocol); this module never imports ``controllers``.
    """
    from twin.io.safety import SafetyGuard
    from twin.vision.render import WebcamRealism

    check_writable(out_dir)
    tw = Twin(params, neurons, seed=seed)
    sensor_obj = make_sensor(
        sensor,
        tw,
        camera_rate_hz=camera_rate_hz,
        realism=WebcamRealism.typical() if realism else None,
        video_path=out_dir / "cameras.mp4" if (video and sensor == "camera") else None,
        png_dir=out_dir / "frames" if (save_frames and sensor == "camera") else None,
        seed=seed,
    )
    guard = SafetyGuard.from_params(params)
    controller.reset()
    n_periods = int(round(scenario.duration_s / tw.control_period_s))
    attrs, summary = _run_header(
        scenario.name,
        scenario.description,
        params,
        seed,
        {"reference_clipped_rows": scenario.clipped_rows, **scenario.options},
        controller=str(getattr(controller, "name", type(controller).__name__)),
        sensor=sensor,
        camera_rate_hz=camera_rate_hz if sensor == "camera" else None,
    )
    show = sys.stderr.isatty() if progress is None else progress
    controller_s: list[float] = []
    wall0 = time.perf_counter()
    try:
        with sigterm_as_interrupt(), RunRecorder(out_dir, attrs) as rec:
            rec.summary = summary
            measurement = sensor_obj.measure()
            rec.append(_closed_row(tw, measurement, scenario.reference_at(0.0), 0))
            for _ in tqdm(range(n_periods), disable=not show, unit="step", desc=scenario.name):
                t = tw.time_s
                theta_ref, phi_ref = scenario.reference_at(t)
                c0 = time.perf_counter()
                duty = controller.update(t, measurement, Reference(theta_ref, phi_ref))
                controller_s.append(time.perf_counter() - c0)
                safe, flags = guard.apply(
                    duty, t, tw.thermal.temperature_k, measurement_valid=measurement.valid
                )
                tw.step(safe)
                measurement = sensor_obj.measure()
                rec.append(_closed_row(tw, measurement, (theta_ref, phi_ref), flags))
                summary["duration_s"] = tw.time_s
            wall = time.perf_counter() - wall0
            log = rec.arrays()
            summary.update(
                _run_totals(tw, wall, log),
                **_closed_loop_metrics(scenario, params, log),
                controller_time_ms_p99=float(np.percentile(controller_s, 99) * 1e3)
                if controller_s
                else 0.0,
                safety_events=guard.summary(),
                measurement_invalid_fraction=float(1.0 - np.mean(log["measurement_valid"])),
            )
            plot_run(log, out_dir, f"{scenario.name} ({attrs['controller']}, {sensor})")
            plot_tracking(
                log,
                out_dir,
                f"{scenario.name} ({attrs['controller']}, {sensor})",
                params.tube.length_m,
            )
            rec.finish(summary)
    finally:
        sensor_obj.close()
    return rec.summary


def _closed_row(
    tw: Twin, m: TipMeasurement, reference: tuple[float, float], flags: int
) -> dict[str, Any]:
    row = _row(tw)
    row.update(
        tip_measured_m=np.asarray(m.tip_m) if m.valid else None,
        theta_measured_deg=math.degrees(m.theta_rad) if m.valid else None,
        phi_measured_deg=math.degrees(m.phi_rad) if m.valid else None,
        theta_ref_deg=math.degrees(reference[0]),
        phi_ref_deg=math.degrees(reference[1]),
        measurement_valid=int(m.valid),
        safety_flags=int(flags),
    )
    return row


def _closed_loop_metrics(
    scenario: ClosedLoopScenario, params: TwinParams, log: dict[str, np.ndarray]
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
