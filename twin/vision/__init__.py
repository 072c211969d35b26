"""The twin's eyes: off-screen rig cameras, the OpenCV tip tracker, and camera calibration.

``render`` (and ``boards``) need off-screen OpenGL (their own EGL context, :mod:`twin.vision.gl`);
``tracker`` and ``calibration`` are plain OpenCV/numpy and run on the rig as they run on the twin.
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
    "WebcamRealism",
    "render_board_images",
]


def __getattr__(name: str) -> object:
    """Rendering names load on first use, so importing the tracker never touches OpenGL."""
    if name in ("StereoRenderer", "WebcamRealism"):
        from twin.vision import render

        return getattr(render, name)
    if name == "render_board_images":
        from twin.vision import boards

        return boards.render_board_images
    raise AttributeError(f"module 'twin.vision' has no attribute {name!r}")
