"""Speed of the full SMA loop without rendering, against bare ``mj_step`` on the same model."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from twin.params import TwinParams
from twin.sim import Twin

__all__ = ["run"]


def run(quick: bool = False) -> dict[str, float]:
    params = TwinParams()
    tw = Twin(params, seed=0)
    seconds = 4.0 if quick else 20.0
    periods = int(seconds / tw.control_period_s)
    duty = np.array([1.0, 0.0, 0.0, 0.0])
    t0 = time.perf_counter()
    for _ in range(periods):
        tw.step(duty)
    loop_wall = time.perf_counter() - t0
    steps = periods * round(tw.control_period_s / params.sim.timestep_s)
    # bare mj_step on the same model and state (tendon springs as the loop left them)
    data = mujoco.MjData(tw.model)
    mujoco.mj_copyData(data, tw.model, tw.data)
    t0 = time.perf_counter()
    mujoco.mj_step(tw.model, data, steps)
    bare_wall = time.perf_counter() - t0
    return {
        "loop_real_time_factor": tw.time_s / loop_wall,
        "loop_cost_over_mj_step": loop_wall / bare_wall,
        "loop_us_per_physics_step": 1e6 * loop_wall / steps,
    }
