"""The twin's eyes: off-screen rig cameras, the OpenCV tip tracker, and camera calibration.

``render`` needs off-screen OpenGL (``MUJOCO_GL=egl`` by default); ``tracker`` and
``calibration`` are plain OpenCV/numpy and run on the rig as they run on the twin.
"""

from __future__ import annotations

from twin.vision.calibration import (
    CameraCalibration,
    ChessboardSpec,
    RigCalibration,
    calibrate_from_board_dir,
    calibrate_intrinsics,
    calibration_from_model,
    camera_from_model,
    camera_pose_from_board,
    load_calibration,
    render_board_images,
    save_calibration,
)
from twin.vision.tracker import TipTracker, TrackerConfig, ViewBlob

__all__ = [
    "CameraCalibration",
    "ChessboardSpec",
    "RigCalibration",
    "calibrate_from_board_dir",
    "calibrate_intrinsics",
    "calibration_from_model",
    "camera_from_model",
    "camera_pose_from_board",
    "load_calibration",
    "render_board_images",
    "save_calibration",
    "TipTracker",
    "TrackerConfig",
    "ViewBlob",
    "StereoRenderer",
    "VideoRecorder",
    "WebcamRealism",
]


def __getattr__(name: str) -> object:
    """Rendering names load on first use, so importing the tracker never touches OpenGL."""
    if name in ("StereoRenderer", "VideoRecorder", "WebcamRealism"):
        from twin.vision import render

        return getattr(render, name)
    raise AttributeError(f"module 'twin.vision' has no attribute {name!r}")
