"""Camera frames of a run as a video and as PNG files.

:class:`VideoRecorder` writes both views side by side into one H.264 MP4 (``yuv420p``, the
``moov`` atom first, so browsers play it and start before it is fully loaded; encoded with PyAV's
bundled FFmpeg/libx264) and, on request, each view as PNG frames named
``<camera>_<index:06d>.png`` (the index is the log's ``frame_index``), so a replay can feed the very
images back to the tracker (:class:`twin.io.replay.ReplayBackend`).

The PNG frames are the raw views. The video frames are annotated for a reader: the camera name,
the time and, when the caller passes the tracker's measurement of the frame, the tracked tip (a
ring with ticks around the pixel the tracker found in each view) or a red "no tip" label. The
annotation colours are never darker than :data:`ANNOTATION_MIN_GREY` in grey, far above the
tracker's dark threshold (30 % of the white backdrop), so a recording played back through
``file:cameras.mp4`` (:mod:`twin.io.cameras`) still tracks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np
from av.video.reformatter import Interpolation
from numpy.typing import NDArray

from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.measurement import TipMeasurement
from twin.params import CAMERA_NAMES

__all__ = [
    "VideoRecorder",
    "side_by_side",
    "frame_png_path",
    "annotate_views",
    "VIDEO_CODEC",
    "ANNOTATION_MIN_GREY",
]

Image = NDArray[np.uint8]

VIDEO_CODEC = "libx264"
"""The encoder (FFmpeg's libx264, bundled in PyAV's wheels); the stream's codec is ``h264``."""

_CRF = 18
"""libx264 constant-rate factor: visually lossless for the rendered views at ~1 MB per minute."""

ANNOTATION_MIN_GREY = 100
"""The darkest grey level [DN] of any annotation drawn on a video frame."""

_BT601 = 6  # AVCOL_SPC/PRI/TRC_SMPTE170M
_LIMITED_RANGE = 1  # AVCOL_RANGE_MPEG

_TEXT = (110, 110, 110)  # BGR, grey 110
_TIP = (0, 190, 0)  # grey 112
_NO_TIP = (70, 70, 235)  # grey 119
_SEAM = (190, 190, 190)


def frame_png_path(png_dir: Path, camera: str, index: int) -> Path:
    """Where :class:`VideoRecorder` puts view ``camera`` of frame ``index``."""
    return Path(png_dir) / f"{camera}_{index:06d}.png"


def _bgr(img: Image) -> Image:
    return img if img.ndim == 3 else np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.uint8)


def side_by_side(frames: Mapping[str, Image], order: Sequence[str] = CAMERA_NAMES) -> Image:
    """The views next to each other (``cam_xz`` left, ``cam_yz`` right), as one BGR image."""
    views = []
    for name in order:
        if name not in frames:
            raise UnknownName(f"frame set lacks camera {name!r}; has {', '.join(frames)}")
        views.append(_bgr(np.asarray(frames[name])))
    heights = {v.shape[0] for v in views}
    if len(heights) != 1:
        raise InvalidInput(f"views differ in height: {sorted(heights)}")
    return np.ascontiguousarray(np.hstack(views))


def _text(img: Image, text: str, org: tuple[int, int], scale: float, colour: Any) -> None:
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def _text_width(text: str, scale: float) -> int:
    (w, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return int(w)


def _tip_marker(img: Image, u: float, v: float, radius: int) -> None:
    """A ring around (u, v) with four ticks outside it: the ball itself stays visible."""
    shift = 4
    one = 1 << shift
    c = (int(round(u * one)), int(round(v * one)))
    cv2.circle(img, c, radius * one, _TIP, 1, cv2.LINE_AA, shift)
    for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        a = (c[0] + du * radius * one, c[1] + dv * radius * one)
        b = (c[0] + du * 2 * radius * one, c[1] + dv * 2 * radius * one)
        cv2.line(img, a, b, _TIP, 1, cv2.LINE_AA, shift)


def annotate_views(
    frames: Mapping[str, Image],
    order: Sequence[str] = CAMERA_NAMES,
    *,
    t_s: float | None = None,
    measurement: TipMeasurement | None = None,
) -> Image:
    """The side-by-side image (:func:`side_by_side`, a copy) with the annotations of the video:
    each view's camera name (bottom left) and ``t_s`` (bottom right), a thin seam between the
    views, and ``measurement``'s tip: a ring at the tracker's pixel in each view it has one for
    when valid, a red "no tip" label with the reason when invalid; nothing without one."""
    if t_s is not None and not math.isfinite(t_s):
        raise InvalidInput(f"video frame time t_s = {t_s!r}: must be finite")
    if measurement is not None and not isinstance(measurement, TipMeasurement):
        raise InvalidInput(
            f"video frame measurement is a {type(measurement).__name__}; expected TipMeasurement"
        )
    img = side_by_side(frames, order)
    h = img.shape[0]
    scale = max(0.35, 0.5 * h / 480)
    margin = max(4, round(8 * h / 480))
    radius = max(6, round(12 * h / 480))
    x0 = 0
    for k, name in enumerate(order):
        w = int(np.asarray(frames[name]).shape[1])
        if k > 0:
            cv2.line(img, (x0, 0), (x0, h - 1), _SEAM, 1)
        base = h - margin
        _text(img, name, (x0 + margin, base), scale, _TEXT)
        if t_s is not None:
            label = f"t = {t_s:.2f} s"
            _text(img, label, (x0 + w - margin - _text_width(label, scale), base), scale, _TEXT)
        if measurement is not None and measurement.valid:
            uv = measurement.pixels.get(name)
            if uv is not None and all(math.isfinite(float(c)) for c in uv):
                _tip_marker(img, x0 + float(uv[0]), float(uv[1]), radius)
        elif measurement is not None:
            reason = measurement.reason
            label = reason if reason.startswith("no tip") else f"no tip: {reason}".rstrip(": ")
            while len(label) > 8 and _text_width(label, scale) > w - 2 * margin:
                label = label[:-4] + "..."
            _text(img, label, (x0 + margin, margin + round(14 * scale / 0.5)), scale, _NO_TIP)
        x0 += w
    return img


class VideoRecorder:
    """Both views side by side into one H.264 MP4, and optionally PNG frames per view.

    Usage::

        with VideoRecorder("run/video.mp4", fps=25, png_dir="run/frames") as rec:
            rec.write(renderer.render(data), t_s=t, measurement=tracker.measure(frames))

    The video's width and height must be even (``yuv420p``): an odd-sized frame is padded by one
    edge pixel. The PNG frames are the views as given.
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
        self._container: Any = None
        self._stream: Any = None
        self._size: tuple[int, int] | None = None
        self.frames_written = 0
        if self.png_dir is not None:
            self.png_dir.mkdir(parents=True, exist_ok=True)

    def _open(self, w: int, h: int) -> None:
        assert self.path is not None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rate = Fraction(self.fps).limit_denominator(1001)
        try:
            container = av.open(
                str(self.path), mode="w", format="mp4", options={"movflags": "+faststart"}
            )
        except (OSError, av.FFmpegError) as exc:
            raise InvalidInput(f"cannot open video file {self.path}: {exc}") from exc
        try:
            stream: Any = container.add_stream(VIDEO_CODEC, rate=rate)
            stream.width, stream.height = w + w % 2, h + h % 2
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": str(_CRF), "preset": "medium"}
            cc = stream.codec_context  # tagged as converted: BT.601, limited (TV) range
            cc.colorspace = cc.color_primaries = cc.color_trc = _BT601
            cc.color_range = _LIMITED_RANGE
        except Exception as exc:
            container.close()
            raise InvalidInput(
                f"cannot encode H.264 into {self.path} ({VIDEO_CODEC}): {exc}"
            ) from exc
        self._container, self._stream, self._size = container, stream, (w, h)

    def write(
        self,
        frames: Mapping[str, Image],
        *,
        t_s: float | None = None,
        measurement: TipMeasurement | None = None,
    ) -> None:
        """Append one stereo frame: ``t_s`` [s] and the tracker's ``measurement`` of it, when
        given, are drawn on the video frame (:func:`annotate_views`), never on the PNG frames."""
        if self.path is not None:
            combined = annotate_views(frames, self.order, t_s=t_s, measurement=measurement)
            h, w = combined.shape[:2]
            if self._container is None:
                self._open(w, h)
            if self._size != (w, h):
                raise InvalidInput(f"frame size {w}x{h} differs from the video's {self._size}")
            if w % 2 or h % 2:
                padded = cv2.copyMakeBorder(combined, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)
                combined = np.asarray(padded, dtype=np.uint8)
            frame = av.VideoFrame.from_ndarray(combined, format="bgr24").reformat(
                format="yuv420p",
                dst_colorspace="itu601",
                dst_color_range="MPEG",
                # without accurate rounding white comes back as (250, 253, 251)
                interpolation=Interpolation.BILINEAR | Interpolation.ACCURATE_RND,
            )
            frame.pts = self.frames_written
            frame.time_base = 1 / self._stream.average_rate
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
        else:
            side_by_side(frames, self.order)  # the same checks with PNG frames only
        if self.png_dir is not None:
            for name in self.order:
                path = frame_png_path(self.png_dir, name, self.frames_written)
                if not cv2.imwrite(str(path), np.asarray(frames[name])):
                    raise InvalidInput(f"cannot write PNG frame {path}")
        self.frames_written += 1

    def close(self) -> None:
        """Flush the encoder and finish the MP4 (idempotent)."""
        if self._container is not None:
            container, stream = self._container, self._stream
            self._container = self._stream = None
            try:
                for packet in stream.encode():
                    container.mux(packet)
            finally:
                container.close()

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
