"""Real-time factor of the twin with the cameras in the loop (render + track at the camera rate)."""

from __future__ import annotations

import time

import numpy as np

from twin.params import TwinParams
from twin.sensors import CameraSensor
from twin.sim import Twin

__all__ = ["run", "camera_loop_real_time_factor"]


def camera_loop_real_time_factor(camera_rate_hz: float, seconds: float) -> float:
    """Simulated over wall time for ``seconds`` of a bending tube tracked at ``camera_rate_hz``.

    The duty sweeps xz+ and yz+ so the tracker follows a moving tip; the controller's own cost
    (< 0.2 ms per update, summary.json ``controller_time_ms_p99``) is left out.
    """
    tw = Twin(TwinParams(), seed=0)
    sensor = CameraSensor(tw, camera_rate_hz)
    try:
        periods = int(round(seconds / tw.control_period_s))
        t0 = time.perf_counter()
        for k in range(periods):
            u = 0.5 + 0.5 * np.sin(2 * np.pi * k / periods)
            tw.step(np.array([u, 0.0, 1.0 - u, 0.0]))
            sensor.measure()
        wall = time.perf_counter() - t0
    finally:
        sensor.close()
    return tw.time_s / wall


def run(quick: bool = False) -> dict[str, float]:
    from twin.runner import DEFAULT_CAMERA_RATE_HZ

    return {
        "camera_loop_real_time_factor": camera_loop_real_time_factor(
            DEFAULT_CAMERA_RATE_HZ, 4.0 if quick else 10.0
        ),
        "camera_rate_hz": DEFAULT_CAMERA_RATE_HZ,
    }
