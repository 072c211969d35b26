"""Camera sources behind one interface: webcams, a recorded video, a folder of PNG frames.

A hardware backend takes its frames from a :class:`CameraSource`; the tracker and its calibration
file are the ones the twin uses. (The twin and the virtual rig render their own frames:
``twin.vision.render``.) Spec strings, as on the command line (:func:`camera_source`):

* ``opencv:0,1`` or ``opencv:URL_A,URL_B``: two ``cv2.VideoCapture`` devices (``cam_xz``,
  ``cam_yz``), fixed exposure and white balance where the driver allows, frame timestamps;
* ``file:PATH.mp4``: a side-by-side recording (``cameras.mp4`` of a run: ``cam_xz`` left; its
  labels and tip ring are light grey and green, which the tracker ignores);
* ``png:DIR``: the PNG frames of ``--save-frames`` (``cam_xz_000000.png`` ...).
* ``rendered``: none here: the backend brings its own rendered frames (virtual rig).

Every source delivers at most ``rate_hz`` frame pairs per second of the loop's clock and None in
between, as the thesis' 5 Hz webcams did.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from twin.errors import HardwareError, InvalidInput
from twin.params import CAMERA_NAMES

__all__ = [
    "CameraSource",
    "OpenCVCameras",
    "VideoFileCameras",
    "PngFolderCameras",
    "camera_source",
]

Frames = dict[str, NDArray[np.uint8]]


class CameraSource(Protocol):
    """Frame pairs on demand."""

    def open(self) -> None: ...

    def grab(self, t_s: float) -> Frames | None:
        """A new frame pair when one is due at loop time ``t_s``, else None."""
        ...

    def close(self) -> None: ...


class _Paced:
    def __init__(self, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InvalidInput(f"camera rate {rate_hz!r} Hz: must be > 0")
        self.period_s = 1.0 / rate_hz
        self._next = -math.inf

    def due(self, t_s: float) -> bool:
        if t_s < self._next - 1e-9:
            return False
        self._next = (math.floor(t_s / self.period_s + 1e-9) + 1.0) * self.period_s
        return True


class OpenCVCameras(_Paced):
    """Two webcams through ``cv2.VideoCapture`` (device indices or stream URLs).

    Args:
        devices: ``cam_xz``'s and ``cam_yz``'s device (index or URL).
        rate_hz: Frame pairs per second.
        size: (width, height) asked of the driver.
        exposure: Manual exposure value (driver units) or None to leave it; auto exposure and auto
            white balance are switched off where the driver allows, so the tracker's threshold holds.
        white_balance_k: Manual white balance [K] or None.

    Attributes:
        timestamps_ms: The drivers' timestamps of the last pair (``CAP_PROP_POS_MSEC``).
    """

    def __init__(
        self,
        devices: tuple[int | str, int | str],
        rate_hz: float = 5.0,
        size: tuple[int, int] = (640, 480),
        exposure: float | None = None,
        white_balance_k: float | None = None,
    ) -> None:
        super().__init__(rate_hz)
        self.devices = devices
        self.size = size
        self.exposure = exposure
        self.white_balance_k = white_balance_k
        self._caps: list[Any] = []
        self.timestamps_ms: tuple[float, float] = (0.0, 0.0)

    def open(self) -> None:
        import cv2

        for dev in self.devices:
            cap = cv2.VideoCapture(dev)
            if not cap.isOpened():
                self.close()
                raise HardwareError(f"camera {dev!r} cannot be opened (cv2.VideoCapture)")
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
            cap.set(cv2.CAP_PROP_AUTO_WB, 0)
            if self.white_balance_k is not None:
                cap.set(cv2.CAP_PROP_WB_TEMPERATURE, self.white_balance_k)
            if self.exposure is not None:
                cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)  # V4L2: 1 = manual
                cap.set(cv2.CAP_PROP_EXPOSURE, self.exposure)
            self._caps.append(cap)

    def grab(self, t_s: float) -> Frames | None:
        import cv2

        if not self.due(t_s):
            return None
        for cap in self._caps:  # grab both first, then decode: the pair is close in time
            cap.grab()
        frames: Frames = {}
        stamps = []
        for name, cap in zip(CAMERA_NAMES, self._caps, strict=True):
            ok, image = cap.retrieve()
            if not ok:
                return None  # a dropped frame: the tracker holds; the fault monitor counts
            frames[name] = image
            stamps.append(float(cap.get(cv2.CAP_PROP_POS_MSEC)))
        self.timestamps_ms = (stamps[0], stamps[1])
        return frames

    def close(self) -> None:
        for cap in self._caps:
            cap.release()
        self._caps = []


class VideoFileCameras(_Paced):
    """A side-by-side recording (``cam_xz`` left half, ``cam_yz`` right), frame by frame."""

    def __init__(self, path: str | Path, rate_hz: float = 5.0) -> None:
        super().__init__(rate_hz)
        self.path = Path(path)
        self._cap: Any = None

    def open(self) -> None:
        import cv2

        if not self.path.is_file():
            raise InvalidInput(f"camera file {self.path} does not exist")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise InvalidInput(f"camera file {self.path} cannot be decoded")

    def grab(self, t_s: float) -> Frames | None:
        if self._cap is None or not self.due(t_s):
            return None
        ok, image = self._cap.read()
        if not ok:
            return None  # the recording ended: frames stop, which the fault monitor catches
        half = image.shape[1] // 2
        return {CAMERA_NAMES[0]: image[:, :half].copy(), CAMERA_NAMES[1]: image[:, half:].copy()}

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class PngFolderCameras(_Paced):
    """The PNG frames of a run's ``--save-frames`` folder, in order."""

    def __init__(self, folder: str | Path, rate_hz: float = 5.0) -> None:
        super().__init__(rate_hz)
        self.folder = Path(folder)
        self._index = 0

    def open(self) -> None:
        if not (self.folder / f"{CAMERA_NAMES[0]}_000000.png").exists():
            raise InvalidInput(f"no {CAMERA_NAMES[0]}_000000.png in {self.folder}")
        self._index = 0

    def grab(self, t_s: float) -> Frames | None:
        import cv2

        if not self.due(t_s):
            return None
        frames: Frames = {}
        for name in CAMERA_NAMES:
            image = cv2.imread(str(self.folder / f"{name}_{self._index:06d}.png"), cv2.IMREAD_COLOR)
            if image is None:
                return None
            frames[name] = np.asarray(image, dtype=np.uint8)
        self._index += 1
        return frames

    def close(self) -> None:
        """Nothing to release."""


def camera_source(spec: str, rate_hz: float = 5.0) -> CameraSource | None:
    """The source a spec names (module docstring); ``rendered`` gives None (the backend's own)."""
    kind, _, rest = spec.partition(":")
    if kind == "rendered" and not rest:
        return None
    if kind == "opencv" and rest:
        parts = rest.split(",")
        if len(parts) != 2 or not all(parts):
            raise InvalidInput(f"camera {spec!r}: opencv:A,B names two devices (cam_xz, cam_yz)")
        devices = tuple(int(p) if p.isdigit() else p for p in parts)
        return OpenCVCameras((devices[0], devices[1]), rate_hz)
    if kind == "file" and rest:
        return VideoFileCameras(rest, rate_hz)
    if kind == "png" and rest:
        return PngFolderCameras(rest, rate_hz)
    raise InvalidInput(
        f"unknown camera {spec!r}; expected rendered, opencv:A,B, file:PATH or png:DIR"
    )
