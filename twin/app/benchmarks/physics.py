"""Speed of the bare chain: physics steps per second and real-time factor (no SMA, no rendering)."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from twin.model.builder import compile_scene
from twin.params import TwinParams

__all__ = ["run", "bare_step_seconds"]


def bare_step_seconds(params: TwinParams, n_steps: int) -> float:
    """Median wall time [s] of one ``mj_step`` over three runs of ``n_steps`` with 1 N on xz+."""
    model = compile_scene(params)
    data = mujoco.MjData(model)
    data.ctrl[0] = 1.0
    mujoco.mj_step(model, data, 100)  # warm up
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, n_steps)
        times.append((time.perf_counter() - t0) / n_steps)
    return float(np.median(times))


def run(quick: bool = False) -> dict[str, float]:
    params = TwinParams()
    per_step = bare_step_seconds(params, 2000 if quick else 10000)
    return {
        "physics_steps_per_s": 1.0 / per_step,
        "physics_real_time_factor": params.sim.timestep_s / per_step,
    }
