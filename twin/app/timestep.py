"""The physics step chosen by measurement: each candidate h against h = 1 ms, open and closed loop.

``catheter-twin model timestep`` runs the same scenarios at every candidate physics step h and
HRNN period (every h x ``hrnn_update_steps``), and reports, against the h = 1 ms run with the
HRNN every 5 ms:

- open loop: 75 % duty on xz+ for 40 s, then 20 s of cooling (the thesis' bend and residual);
- closed loop, truth sensor: the thesis step (60, 45 deg) under ``pi`` and ``pid-thesis``, and the
  circle under ``pid``;

the largest distance of the plane angles (theta sin phi, theta cos phi) [deg] from the reference
over the run, the closed-loop metrics, the peak temperature and the real-time factor. The choice
and its table are in docs/decisions.md (2026-12-16, "physics step").
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import InvalidInput
from twin.kinematics import plane_angles
from twin.params import TwinParams

__all__ = [
    "HRNN_PERIOD_S",
    "CANDIDATE_STEPS_S",
    "BAR_DEG",
    "timestep_params",
    "study",
    "markdown_table",
]

HRNN_PERIOD_S = 0.005
"""The HRNN update period of the reference (and of a candidate unless told otherwise) [s]."""
CANDIDATE_STEPS_S = (0.001, 0.0025, 0.005, 0.01)
"""Physics steps that divide Ts = 20 ms."""
REFERENCE_STEP_S = 0.001
BAR_DEG = 0.3
"""Largest distance from the h = 1 ms run allowed over every scenario (issue 15)."""

CLOSED_LOOP_CASES = (("step", "pi"), ("step", "pid-thesis"), ("circle", "pid"))


def timestep_params(
    base: TwinParams, timestep_s: float, hrnn_period_s: float = HRNN_PERIOD_S
) -> TwinParams:
    """``base`` at physics step ``timestep_s`` with the HRNN every ``hrnn_period_s`` (or every
    step when the step is longer)."""
    for name, value in (("physics step", timestep_s), ("HRNN period", hrnn_period_s)):
        if not (math.isfinite(value) and value > 0):
            raise InvalidInput(f"{name} {value!r} s: must be positive")
    period = base.loop.control_period_s
    steps = period / timestep_s
    if abs(steps - round(steps)) > 1e-9:
        raise InvalidInput(
            f"physics step {timestep_s * 1e3:g} ms does not divide Ts = {period * 1e3:g} ms"
        )
    every = max(1, round(hrnn_period_s / timestep_s))
    if hrnn_period_s > timestep_s and abs(every * timestep_s - hrnn_period_s) > 1e-12:
        raise InvalidInput(
            f"HRNN period {hrnn_period_s * 1e3:g} ms is not a multiple of the physics step "
            f"{timestep_s * 1e3:g} ms"
        )
    return base.replace(sim={"timestep_s": timestep_s}, loop={"hrnn_update_steps": every})


def _plane_angles_deg(theta_rad: np.ndarray, phi_rad: np.ndarray) -> np.ndarray:
    """Rows of the plane angles (theta_xz, theta_yz) [deg] (:func:`twin.kinematics.plane_angles`):
    their distance is the bend-vector distance, not singular at theta = 0."""
    return np.degrees(np.column_stack(plane_angles(theta_rad, phi_rad)))


def _open_loop(params: TwinParams, seconds: float) -> tuple[np.ndarray, float]:
    from twin.sim.catheter import Twin

    tw = Twin(params, seed=0)
    n = round(seconds / tw.control_period_s)
    on = round(n * 2 / 3)
    duty, off = np.array([0.75, 0.0, 0.0, 0.0]), np.zeros(4)
    bends = []
    t0 = time.perf_counter()
    for k in range(n):
        tw.step(duty if k < on else off)
        bends.append(tw.bend())
    rtf = seconds / (time.perf_counter() - t0)
    theta, phi = np.array(bends).T
    return _plane_angles_deg(theta, phi), rtf


def _closed_loop(
    params: TwinParams, scenario: str, controller: str, seconds: float
) -> tuple[np.ndarray, dict[str, Any]]:
    """``scenario`` under ``controller`` with the truth sensor; the step lasts ``seconds``."""
    from twin.app.compose import run_on_twin
    from twin.records.log import read_log
    from twin.run.scenarios import make_scenario

    options = {"duration_s": seconds} if scenario == "step" else {}
    sc = make_scenario(scenario, params, **options)
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_on_twin(
            sc, params, Path(tmp) / "run", controller, sensor="truth", video=False, progress=False
        )
        log, _ = read_log(Path(tmp) / "run" / "log.h5")
    bend = _plane_angles_deg(np.radians(log["theta_deg"]), np.radians(log["phi_deg"]))
    return bend, summary


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.max(np.linalg.norm(a[:n] - b[:n], axis=1)))


def study(
    base: TwinParams,
    steps_s: Sequence[float] = CANDIDATE_STEPS_S,
    *,
    hrnn_periods_s: Sequence[float] = (HRNN_PERIOD_S,),
    quick: bool = False,
) -> list[dict[str, Any]]:
    """One row per physics step and HRNN period (each period at least the step and a multiple
    of it); the first row is the reference, h = 1 ms with the HRNN every 5 ms, run first."""
    seconds = 20.0 if quick else 60.0
    candidates = [(REFERENCE_STEP_S, HRNN_PERIOD_S)] + [
        (h, max(p, h))
        for h in steps_s
        for p in hrnn_periods_s
        if (p <= h or abs(p / h - round(p / h)) < 1e-9)
        and (abs(h - REFERENCE_STEP_S) > 1e-12 or abs(p - HRNN_PERIOD_S) > 1e-12)
    ]
    candidates = list(dict.fromkeys(candidates))  # a step longer than several periods: once
    reference: dict[str, np.ndarray] = {}
    rows = []
    for h, hrnn_period in candidates:
        params = timestep_params(base, h, hrnn_period)
        row: dict[str, Any] = {
            "timestep_ms": h * 1e3,
            "hrnn_update_steps": params.loop.hrnn_update_steps,
            "hrnn_period_ms": h * params.loop.hrnn_update_steps * 1e3,
        }
        bend, rtf = _open_loop(params, seconds)
        reference.setdefault("open", bend)
        row["open_loop_real_time_factor"] = rtf
        row["open_loop_peak_deg"] = float(np.max(np.linalg.norm(bend, axis=1)))
        row["open_loop_final_deg"] = float(np.linalg.norm(bend[-1]))
        row["open_loop_max_difference_deg"] = _distance(bend, reference["open"])
        for scenario, controller in CLOSED_LOOP_CASES:
            key = f"{scenario}_{controller}"
            bend, summary = _closed_loop(params, scenario, controller, seconds)
            reference.setdefault(key, bend)
            row[f"{key}_max_difference_deg"] = _distance(bend, reference[key])
            row[f"{key}_real_time_factor"] = float(summary["real_time_factor"])
            row[f"{key}_max_temperature_c"] = max(summary["max_temperature_c"].values())
            for metric in ("rise_time_s", "settling_time_s", "overshoot_deg"):
                if metric in summary and scenario == "step":
                    row[f"{key}_{metric}"] = summary[metric]
        rows.append(row)
    return rows


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The decision's table: per step, each scenario's largest difference and the speed."""
    cases = ["open_loop"] + [f"{s}_{c}" for s, c in CLOSED_LOOP_CASES]
    head = "| h [ms] | HRNN every | HRNN period [ms] | " + " | ".join(f"{c} [deg]" for c in cases)
    head += " | open-loop RTF | step_pi RTF | within the bar |"
    lines = [head, "|" + "---|" * (len(cases) + 6)]
    for row in rows:
        diffs = [row[f"{c}_max_difference_deg"] for c in cases]
        ok = "yes" if max(diffs) <= BAR_DEG else "no"
        lines.append(
            f"| {row['timestep_ms']:g} | {row['hrnn_update_steps']} | {row['hrnn_period_ms']:g} | "
            + " | ".join(f"{d:.3f}" for d in diffs)
            + f" | {row['open_loop_real_time_factor']:.1f} | {row['step_pi_real_time_factor']:.1f}"
            + f" | {ok} |"
        )
    return "\n".join(lines)
