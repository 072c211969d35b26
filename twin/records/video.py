"""Camera frames of a run as a video and as PNG files.

:class:`VideoRecorder` writes both views side by side into one MP4 (``mp4v``) and, on request, each
view as PNG frames named ``<camera>_<index:06d>.png`` (the index is the log's ``frame_index``), so a
replay can feed the very images back to the tracker (:class:`twin.io.replay.ReplayBackend`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.params import CAMERA_NAMES

__all__ = ["VideoRecorder", "side_by_side", "frame_png_path"]

Image = NDArray[np.uint8]


def frame_png_path(png_dir: Path, camera: str, index: int) -> Path:
    """Where :class:`VideoRecorder` puts view ``camera`` of frame ``index``."""
    return Path(png_dir) / f"{camera}_{index:06d}.png"


def side_by_side(frames: Mapping[str, Image], order: Sequence[str] = CAMERA_NAMES) -> Image:
    """The views next to each other (``cam_xz`` left, ``cam_yz`` right), as one BGR image."""
    views = []
    for name in order:
        if name not in frames:
            raise UnknownName(f"frame set lacks camera {name!r}; has {', '.join(frames)}")
        img = frames[name]
        views.append(img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    heights = {v.shape[0] for v in views}
    if len(heights) != 1:
        raise InvalidInput(f"views differ in height: {sorted(heights)}")
    return np.ascontiguousarray(np.hstack(views))


class VideoRecorder:
    """Both views side by side into one MP4 (``mp4v``), and optionally PNG frames per view.

    Usage::

        with VideoRecorder("run/video.mp4", fps=25, png_dir="run/frames") as rec:
            rec.write(renderer.render(data))
    """

    def __init__(
        self,
        path: str | Path | None,
        fps: float,
        png_dir: str | Path | None = None,
        order: Sequence[str] = CAMERA_NAMES,
    ) -> None:
        if not (0 < fps <= 1000):
            raise InvalidParameter(f"VideoRecorder fps = {fps!r}; allowed (0, 1000]")
        if path is None and png_dir is None:
            raise InvalidParameter("VideoRecorder needs a video path, a PNG folder, or both")
        self.path = None if path is None else Path(path)
        self.fps = float(fps)
        self.png_dir = None if png_dir is None else Path(png_dir)
        self.order = tuple(order)
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self.frames_written = 0
        if self.png_dir is not None:
            self.png_dir.mkdir(parents=True, exist_ok=True)

    def write(self, frames: Mapping[str, Image]) -> None:
        """Append one stereo frame."""
        combined = side_by_side(frames, self.order)
        h, w = combined.shape[:2]
        if self.path is not None:
            if self._writer is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                fourcc = cv2.VideoWriter.fourcc(*"mp4v")
                self._writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, (w, h))
                if not self._writer.isOpened():
                    raise InvalidInput(f"cannot open video writer for {self.path} (mp4v)")
                self._size = (w, h)
            if self._size != (w, h):
                raise InvalidInput(f"frame size {w}x{h} differs from the video's {self._size}")
            self._writer.write(combined)
        if self.png_dir is not None:
            for name in self.order:
                cv2.imwrite(
                    str(frame_png_path(self.png_dir, name, self.frames_written)), frames[name]
                )
        self.frames_written += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
