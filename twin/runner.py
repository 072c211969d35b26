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
from twin.model import build_scene_spec
from twin.params import TwinParams
from twin.plots import plot_run
from twin.record import RunRecorder, check_writable
from twin.scenarios import Scenario, pulse_metrics
from twin.sim import Twin
from twin.sma.hrnn import ThreePhaseNeurons

__all__ = ["run_open_loop", "versions", "sigterm_as_interrupt"]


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


def run_open_loop(
    scenario: Scenario,
    params: TwinParams,
    out_dir: Path,
    *,
    seed: int = 0,
    progress: bool | None = None,
    neurons: ThreePhaseNeurons | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` open loop; writes ``log.h5``, ``summary.json`` and plots in ``out_dir``."""
    check_writable(out_dir)
    tw = Twin(params, neurons, seed=seed)
    n_periods = int(round(scenario.duration_s / tw.control_period_s))
    attrs = {
        "model_xml": build_scene_spec(params).to_xml(),
        "params_json": json.dumps(params.to_dict()),
        "scenario": scenario.name,
        "seed": seed,
    }
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "description": scenario.description,
        "seed": seed,
        "complete": False,
        "duration_s": 0.0,
        "versions": versions(),
        **scenario.options,
    }
    show = sys.stderr.isatty() if progress is None else progress
    wall0 = time.perf_counter()
    with sigterm_as_interrupt(), RunRecorder(out_dir, attrs) as rec:
        rec.summary = summary
        rec.append(_row(tw))
        for _ in tqdm(range(n_periods), disable=not show, unit="step", desc=scenario.name):
            u = scenario.input_at(tw.time_s)
            if scenario.input_kind == "current":
                tw.step(current_a=u)
            else:
                tw.step(u)
            rec.append(_row(tw))
            summary["duration_s"] = tw.time_s
        wall = time.perf_counter() - wall0
        log = rec.arrays()
        summary.update(
            duration_s=tw.time_s,
            wall_time_s=wall,
            real_time_factor=tw.time_s / wall if wall > 0 else float("inf"),
            max_temperature_c=np.max(log["temperature_c"], axis=0).tolist(),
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
