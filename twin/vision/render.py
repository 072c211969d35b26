"""Off-screen rendering of the rig cameras, optional webcam realism, and video recording.

The twin "sees" the catheter as the lab webcams do: :class:`StereoRenderer` renders ``cam_xz`` and
``cam_yz`` off-screen (EGL on a headless machine; ``MUJOCO_GL`` defaults to ``egl`` here) and
returns BGR ``uint8`` images, the layout ``cv2.VideoCapture`` gives, so the tracker cannot tell the
two apart. :class:`WebcamRealism` adds what a real webcam does to a frame (gain/exposure, black
level, blur, sensor noise) with a seeded ``numpy.random.Generator``. :class:`VideoRecorder` writes
both views side by side into one MP4 (``mp4v``) and, on request, each view as PNG frames.

``mujoco.Renderer.render`` already returns row 0 at the top (it flips the GL buffer), so no flip is
needed (vision-hil.md 1.1).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402
import sys  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from types import TracebackType  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from twin.errors import InvalidInput, InvalidParameter, UnknownName  # noqa: E402
from twin.params import CAMERA_NAMES  # noqa: E402

__all__ = [
    "WebcamRealism",
    "StereoRenderer",
    "VideoRecorder",
    "side_by_side",
    "gl_renderer_string",
    "set_bend",
]

Image = NDArray[np.uint8]


@dataclass(frozen=True)
class WebcamRealism:
    """What a cheap webcam does to a frame, applied in this order.

    ``out = clip(gain * blur(I) + offset_dn + N(0, noise_std_dn))``, rounded to ``uint8``.

    Attributes:
        gain: exposure x gain relative to the render (1 = unchanged; < 1 darkens the white
            backdrop, as a shorter exposure does).
        offset_dn: black level added to every pixel [digital numbers, 0..255].
        blur_sigma_px: Gaussian blur (defocus, motion) [px]; 0 = none.
        noise_std_dn: Gaussian sensor noise per pixel and channel [DN]; 0 = none.
    """

    gain: float = 1.0
    offset_dn: float = 0.0
    blur_sigma_px: float = 0.0
    noise_std_dn: float = 0.0

    def __post_init__(self) -> None:
        checks = {
            "gain": (self.gain, 0.05, 4.0),
            "offset_dn": (self.offset_dn, -128.0, 128.0),
            "blur_sigma_px": (self.blur_sigma_px, 0.0, 10.0),
            "noise_std_dn": (self.noise_std_dn, 0.0, 64.0),
        }
        for key, (v, lo, hi) in checks.items():
            if not (isinstance(v, int | float) and np.isfinite(v) and lo <= v <= hi):
                raise InvalidParameter(f"WebcamRealism.{key} = {v!r}; allowed range [{lo}, {hi}]")

    @classmethod
    def typical(cls) -> WebcamRealism:
        """A USB webcam in a lit lab: slight under-exposure, defocus and sensor noise."""
        return cls(gain=0.85, offset_dn=6.0, blur_sigma_px=0.8, noise_std_dn=3.0)

    def apply(self, image: Image, rng: np.random.Generator) -> Image:
        img: NDArray[Any] = image.astype(np.float32)
        if self.blur_sigma_px > 0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), self.blur_sigma_px))
        img = img * np.float32(self.gain) + np.float32(self.offset_dn)
        if self.noise_std_dn > 0:
            img += rng.normal(0.0, self.noise_std_dn, size=img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def set_bend(model: mujoco.MjModel, data: mujoco.MjData, theta: float, phi: float) -> None:
    """Constant-curvature pose: theta / N on every hinge pair, split by phi (thesis 2.33/2.34)."""
    n = sum(1 for i in range(model.njnt) if model.joint(i).name.startswith("bend_xz_"))
    data.qpos[:] = 0.0
    for i in range(model.njnt):
        name = model.joint(i).name
        if name.startswith("bend_xz_"):
            data.qpos[model.jnt_qposadr[i]] = theta * math.sin(phi) / n
        elif name.startswith("bend_yz_"):
            data.qpos[model.jnt_qposadr[i]] = theta * math.cos(phi) / n
    mujoco.mj_forward(model, data)


def gl_renderer_string() -> str:
    """``GL_RENDERER`` of the current GL context (call after a render), or "unknown"."""
    try:
        from OpenGL import GL

        raw = GL.glGetString(GL.GL_RENDERER)
    except Exception:  # any PyOpenGL or context failure: the string is only informative
        return "unknown"
    if not raw:
        return "unknown"
    return raw.decode() if isinstance(raw, bytes) else str(raw)


def _use_egl_if_unchosen() -> None:
    """Switch MuJoCo's off-screen context to EGL when nobody chose a backend.

    MuJoCo picks its GL backend when it is first imported; if that happened before
    ``MUJOCO_GL`` was set (another module imported mujoco first) it picked GLFW, which needs a
    display. An explicit ``MUJOCO_GL`` from the user is always respected.
    """
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # pragma: no cover - other MuJoCo layouts keep their choice
        return
    if getattr(gl_context, "_MUJOCO_GL", None) != "" or os.environ.get("MUJOCO_GL") != "egl":
        return
    if sys.platform.startswith("linux"):
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext  # type: ignore[misc,assignment]


class StereoRenderer:
    """Renders the rig cameras of a MuJoCo model off-screen.

    Args:
        model: a compiled catheter scene (``build_scene_spec(params).compile()``).
        width: image width [px]; defaults to the first camera's ``resolution``.
        height: image height [px]; defaults likewise.
        cameras: camera names, in the order of :meth:`render`'s dict.
        realism: webcam effects applied to every frame; None for clean renders.
        seed: seed of the noise generator (same seed, same frames).
        camera_rate_hz: frame rate used by :meth:`render_if_due`; None renders every call.
        offsamples: MSAA samples of the off-screen buffer (None keeps the model's, 4 by default).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int | None = None,
        height: int | None = None,
        cameras: Sequence[str] = CAMERA_NAMES,
        realism: WebcamRealism | None = None,
        seed: int = 0,
        camera_rate_hz: float | None = None,
        offsamples: int | None = None,
    ) -> None:
        self.model = model
        self.cameras = tuple(cameras)
        for name in self.cameras:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                known = [model.camera(i).name for i in range(model.ncam)]
                raise UnknownName(f"model has no camera {name!r}; it has {', '.join(known)}")
        if not self.cameras:
            raise InvalidParameter("StereoRenderer needs at least one camera")
        res = model.cam_resolution[model.camera(self.cameras[0]).id]
        self.width = int(width if width is not None else (res[0] or 640))
        self.height = int(height if height is not None else (res[1] or 480))
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise InvalidParameter(f"render size {self.width}x{self.height}: allowed 16..8192 px")
        if camera_rate_hz is not None and not (0 < camera_rate_hz <= 10000):
            raise InvalidParameter(f"camera_rate_hz = {camera_rate_hz!r}; allowed (0, 10000]")
        # the off-screen buffer must hold the frame; MjModel's visual settings are mutable
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.height)
        if offsamples is not None:
            model.vis.quality.offsamples = int(offsamples)
        self.realism = realism
        self.rng = np.random.default_rng(seed)
        self.period_s = None if camera_rate_hz is None else 1.0 / camera_rate_hz
        self._next_t = -np.inf
        self.option = mujoco.MjvOption()  # default groups: catheter and rig only, no sites
        _use_egl_if_unchosen()
        self._renderer: mujoco.Renderer | None = mujoco.Renderer(model, self.height, self.width)
        self.frames_rendered = 0

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            raise InvalidInput("StereoRenderer is closed")
        return self._renderer

    def render_clean(self, data: mujoco.MjData) -> dict[str, Image]:
        """Both views without webcam effects (BGR uint8, H x W x 3)."""
        out: dict[str, Image] = {}
        r = self.renderer
        for name in self.cameras:
            r.update_scene(data, camera=name, scene_option=self.option)
            rgb = r.render()
            out[name] = np.ascontiguousarray(rgb[:, :, ::-1])
        self.frames_rendered += 1
        return out

    def render(self, data: mujoco.MjData) -> dict[str, Image]:
        """Both views as the webcams would deliver them (BGR uint8, H x W x 3)."""
        frames = self.render_clean(data)
        if self.realism is not None:
            frames = {k: self.realism.apply(v, self.rng) for k, v in frames.items()}
        return frames

    def due(self, t_s: float) -> bool:
        """Whether a frame is due at simulation time ``t_s`` (always with no camera rate)."""
        return self.period_s is None or t_s >= self._next_t - 1e-9

    def render_if_due(self, data: mujoco.MjData, t_s: float) -> dict[str, Image] | None:
        """A frame at the camera rate: the views if one is due at ``t_s``, else None.

        Frame times stay on the grid k / rate (no drift), and a late call renders once.
        """
        if not self.due(t_s):
            return None
        if self.period_s is not None:
            k = np.floor(t_s / self.period_s + 1e-9) + 1.0
            self._next_t = k * self.period_s
        return self.render(data)

    def gl_renderer(self) -> str:
        """The GL renderer string of this renderer's context (e.g. Mesa llvmpipe)."""
        r = self.renderer
        gl_context = getattr(r, "_gl_context", None)
        if gl_context is not None:
            gl_context.make_current()
        return gl_renderer_string()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> StereoRenderer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass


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
                    str(self.png_dir / f"{name}_{self.frames_written:06d}.png"), frames[name]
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
