"""Tip sensors of the twin: the truth, and the rendered cameras with the hardware tracker.

A controller sees only :class:`twin.measurement.TipMeasurement` objects. ``truth`` reads the
simulator's tip every control period; ``camera`` renders both views at the camera rate
(``twin/vision/render.py``), runs the same :class:`TipTracker` the rig runs, and holds the last
measurement between frames, as the thesis' 5 Hz vision did (thesis-facts.md: sensing).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from twin.errors import UnknownName
from twin.measurement import TipMeasurement
from twin.sim import Twin

if TYPE_CHECKING:
    from twin.vision.render import WebcamRealism

__all__ = ["SENSORS", "TruthSensor", "CameraSensor", "make_sensor"]

SENSORS = ("camera", "truth")


class TruthSensor:
    """The simulator's own tip (site ``tip_marker``), every call; never invalid."""

    name = "truth"
    camera_rate_hz: float | None = None

    def __init__(self, twin: Twin) -> None:
        self.twin = twin

    def measure(self) -> TipMeasurement:
        theta, phi = self.twin.bend()
        tip = self.twin.tip()
        return TipMeasurement(
            t_s=self.twin.time_s,
            valid=True,
            tip_m=(float(tip[0]), float(tip[1]), float(tip[2])),
            theta_rad=theta,
            phi_rad=phi,
        )

    def close(self) -> None:
        """Nothing to release."""


class CameraSensor:
    """Rendered stereo views -> :class:`TipTracker`, at ``camera_rate_hz``, held between frames.

    Args:
        twin: The simulated catheter (its model holds the rig cameras).
        camera_rate_hz: Frames per second of both cameras.
        realism: Webcam effects (noise, blur, gain), or None for clean renders.
        video_path: Side-by-side MP4 of every frame, or None.
        png_dir: PNG frames per view, or None.
        seed: Seed of the webcam noise.
    """

    name = "camera"

    def __init__(
        self,
        twin: Twin,
        camera_rate_hz: float = 5.0,
        *,
        realism: WebcamRealism | None = None,
        video_path: Path | None = None,
        png_dir: Path | None = None,
        seed: int = 0,
    ) -> None:
        from twin.vision.calibration import calibration_from_model
        from twin.vision.render import StereoRenderer, VideoRecorder
        from twin.vision.tracker import TipTracker

        self.twin = twin
        self.camera_rate_hz = float(camera_rate_hz)
        self.renderer = StereoRenderer(
            twin.model,
            camera_rate_hz=camera_rate_hz,
            realism=realism,
            seed=seed,  # type: ignore[arg-type]
        )
        self.tracker = TipTracker(calibration_from_model(twin.model))
        self.video = (
            VideoRecorder(video_path, fps=camera_rate_hz, png_dir=png_dir)
            if video_path is not None or png_dir is not None
            else None
        )
        self.last = TipMeasurement.invalid(0.0, "not measured yet")
        self.frames = 0
        self.invalid_frames = 0

    def measure(self) -> TipMeasurement:
        """A new tracker measurement when a frame is due, else the held one."""
        frames = self.renderer.render_if_due(self.twin.data, self.twin.time_s)
        if frames is None:
            return self.last
        previous = self.last if self.last.valid else None
        self.last = self.tracker.measure(frames, t_s=self.twin.time_s, previous=previous)
        self.frames += 1
        self.invalid_frames += int(not self.last.valid)
        if self.video is not None:
            self.video.write(frames)
        return self.last

    def close(self) -> None:
        if self.video is not None:
            self.video.close()
        self.renderer.close()


def make_sensor(
    name: str,
    twin: Twin,
    *,
    camera_rate_hz: float = 5.0,
    realism: WebcamRealism | None = None,
    video_path: Path | None = None,
    png_dir: Path | None = None,
    seed: int = 0,
) -> TruthSensor | CameraSensor:
    """The sensor called ``name`` (``camera`` or ``truth``)."""
    if name == "truth":
        return TruthSensor(twin)
    if name == "camera":
        return CameraSensor(
            twin, camera_rate_hz, realism=realism, video_path=video_path, png_dir=png_dir, seed=seed
        )
    raise UnknownName(f"unknown sensor {name!r}; expected one of {', '.join(SENSORS)}")
