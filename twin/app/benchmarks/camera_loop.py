"""Real-time factor of the twin with the cameras in the loop (render + track at the camera rate).

Runs THE loop (:func:`twin.run.loop.run_loop`) on the twin backend with the camera sensor, as a run
does, minus the log file: the duty sweeps xz+ and yz+ so the tracker follows a moving tip; the
controller's own cost (< 0.2 ms per update, summary.json ``controller_time_ms_p99``) is left out.
"""

from __future__ import annotations

import numpy as np

from twin.app.compose import DEFAULT_CAMERA_RATE_HZ
from twin.io.twin_backend import TwinBackend
from twin.params import TwinParams
from twin.run.loop import OpenLoopDrive, run_loop
from twin.run.sensors import make_sensor
from twin.thermal.observer import ThermalObserver

__all__ = ["run", "camera_loop_real_time_factor"]


def camera_loop_real_time_factor(camera_rate_hz: float, seconds: float) -> float:
    """Simulated over wall time for ``seconds`` of a bending tube tracked at ``camera_rate_hz``."""
    params = TwinParams()
    backend = TwinBackend(params, deliver="frames", camera_rate_hz=camera_rate_hz, seed=0)
    periods = int(round(seconds / backend.control_period_s))
    period_s = backend.control_period_s

    def sweep(t: float) -> np.ndarray:
        u = 0.5 + 0.5 * np.sin(2 * np.pi * t / (periods * period_s))
        return np.array([u, 0.0, 1.0 - u, 0.0])

    backend.configure()  # the twin's set-up (wire installation) is not part of the loop's speed
    result = run_loop(
        backend,
        OpenLoopDrive(sweep),
        periods,
        sensor=make_sensor("camera", backend.calibration()),
        observer=ThermalObserver(params),
        guard=None,
    )
    return result.t_end_s / result.wall_s


def run(quick: bool = False) -> dict[str, float]:
    return {
        "camera_loop_real_time_factor": camera_loop_real_time_factor(
            DEFAULT_CAMERA_RATE_HZ, 4.0 if quick else 10.0
        ),
        "camera_rate_hz": DEFAULT_CAMERA_RATE_HZ,
    }
