"""Realistic workloads: whole runs through THE loop, with the guard, the observer and the log.

``loop_real_time_factor`` (benchmarks/loop.py) times the plugin loop alone (one tendon at constant
duty, no controller, guard or log); these keys time what a user runs: the thesis step (60 deg,
45 deg, PI) with the truth sensor, and through the rendered cameras with and without webcam
realism, each from its summary's ``real_time_factor`` (loop wall time, the twin's set-up excluded).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from twin.app.compose import run_on_twin
from twin.params import TwinParams
from twin.run.scenarios import step_scenario

__all__ = ["run"]


def _rtf(seconds: float, sensor: str, realism: bool = False) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_on_twin(
            step_scenario(duration_s=seconds),
            TwinParams(),
            Path(tmp) / "run",
            "pi",
            sensor=sensor,
            realism=realism,
            video=False,
            progress=False,
        )
    return float(summary["real_time_factor"])


def run(quick: bool = False) -> dict[str, float]:
    seconds = 5.0 if quick else 20.0
    return {
        "step_truth_real_time_factor": _rtf(seconds, "truth"),
        "step_camera_real_time_factor": _rtf(seconds / 2, "camera"),
        "step_camera_realism_real_time_factor": _rtf(seconds / 2, "camera", realism=True),
    }
