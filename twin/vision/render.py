"""Off-screen rendering of the rig cameras, optional webcam realism, and video recording.

The twin "sees" the catheter as the lab webcams do: :class:`StereoRenderer` renders ``cam_xz`` and
``cam_yz`` off-screen (its own EGL context on a headless machine, :mod:`twin.vision.gl`) and
returns BGR ``uint8`` images, the layout ``cv2.VideoCapture`` gives, so the tracker cannot tell the
two apart. :class:`WebcamRealism` adds what a real webcam does to a frame (gain/exposure, black
level, blur, sensor noise) with a seeded ``numpy.random.Generator``. Videos of the frames are the
records' job (:mod:`twin.records.video`).

GL reads rows bottom-up; :meth:`StereoRenderer.render_clean` flips them so row 0 is the top, as a
webcam delivers it (vision-hil.md 1.1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.params import CAMERA_NAMES
from twin.vision.gl import make_offscreen_context

__all__ = [
    "WebcamRealism",
    "StereoRenderer",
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

    def apply(
        self, image: Image, rng: np.random.Generator, noise: NoisePool | None = None
    ) -> Image:
        """The webcam's frame of a clean render (BGR uint8).

        Args:
            image: The clean render.
            rng: The seeded generator: fresh noise from it, or the offset into ``noise``.
            noise: A :class:`NoisePool` (what the renderer uses: the same Gaussian per pixel at
                a thirtieth of the cost); None draws fresh samples.
        """
        img: NDArray[Any] = image.astype(np.float32)
        if self.blur_sigma_px > 0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), self.blur_sigma_px))
        if self.noise_std_dn > 0:
            if noise is not None:
                sample = noise.window(img.shape, rng)
            else:
                sample = rng.standard_normal(size=img.shape, dtype=np.float32)
            # gain I + offset + std N in one pass
            img = cv2.addWeighted(img, self.gain, sample, self.noise_std_dn, self.offset_dn)
        else:
            img = img * np.float32(self.gain) + np.float32(self.offset_dn)
        np.clip(img, 0.0, 255.0, out=img)
        return np.asarray(cv2.convertScaleAbs(img))  # rounds to nearest; >= 0 after the clip


class NoisePool:
    """Standard normal samples drawn once; each frame adds a window at a random offset.

    Drawing 921,600 normals per 640x480 view cost ~20 ms (the whole of the realism's cost, and
    more than the render); a window of a pool four frames long costs nothing. Every frame's
    noise is i.i.d. N(0, 1) per pixel and channel, different frames take different windows (the
    offset is drawn from the renderer's seeded generator, so a seed still gives the same frames);
    what a window shares with another is a shifted copy, which nothing downstream can use.
    """

    def __init__(self, rng: np.random.Generator, frame_size: int, frames: int = 4) -> None:
        self.frame_size = int(frame_size)
        self.samples = rng.standard_normal(self.frame_size * frames, dtype=np.float32)

    def window(self, shape: tuple[int, ...], rng: np.random.Generator) -> NDArray[np.float32]:
        size = int(np.prod(shape))
        if size > self.samples.size:
            raise InvalidInput(f"noise pool of {self.samples.size} samples; a frame needs {size}")
        start = int(rng.integers(0, self.samples.size - size + 1))
        return self.samples[start : start + size].reshape(shape)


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
        gl_backend: "egl", "osmesa", "glfw" or "cgl"; None: ``MUJOCO_GL`` if set, else EGL on
            Linux (:func:`twin.vision.gl.default_gl_backend`).

    The renderer owns its GL context and MuJoCo render context (the arithmetic of
    ``mujoco.Renderer``: a 10000-geom scene, 150 % fonts, the off-screen buffer, fixed cameras).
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
        gl_backend: str | None = None,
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
        self._noise = (
            NoisePool(self.rng, self.width * self.height * 3)
            if realism is not None and realism.noise_std_dn > 0
            else None
        )
        self.period_s = None if camera_rate_hz is None else 1.0 / camera_rate_hz
        self._next_t = -np.inf
        self.option = mujoco.MjvOption()  # default groups: catheter and rig only, no sites
        self._gl: Any = make_offscreen_context(self.width, self.height, gl_backend)
        self._scene = mujoco.MjvScene(model=model, maxgeom=10000)
        self._context: Any = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._cameras: dict[str, mujoco.MjvCamera] = {}
        for name in self.cameras:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            self._cameras[name] = cam
        self.frames_rendered = 0

    def _render_rgb(self, data: mujoco.MjData, camera: str) -> Image:
        if self._context is None:
            raise InvalidInput("StereoRenderer is closed")
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model,
            data,
            self.option,
            None,
            self._cameras[camera],
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )
        mujoco.mjr_render(self._rect, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._context)
        return rgb  # GL rows start at the bottom

    def render_clean(self, data: mujoco.MjData) -> dict[str, Image]:
        """Both views without webcam effects (BGR uint8, H x W x 3)."""
        out: dict[str, Image] = {}
        for name in self.cameras:
            rgb_bottom_up = self._render_rgb(data, name)
            # BGR, row 0 at the top: OpenCV's two copies take 0.1 ms where numpy's copy of the
            # reversed view took 3 ms (docs/decisions.md 2026-12-20)
            bgr = cv2.cvtColor(rgb_bottom_up, cv2.COLOR_RGB2BGR)
            out[name] = np.asarray(cv2.flip(bgr, 0), dtype=np.uint8)
        self.frames_rendered += 1
        return out

    def render(self, data: mujoco.MjData) -> dict[str, Image]:
        """Both views as the webcams would deliver them (BGR uint8, H x W x 3)."""
        frames = self.render_clean(data)
        if self.realism is not None:
            frames = {k: self.realism.apply(v, self.rng, self._noise) for k, v in frames.items()}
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
        if self._gl is not None:
            self._gl.make_current()
        return gl_renderer_string()

    def close(self) -> None:
        """Free the render context and the GL context (idempotent)."""
        if getattr(self, "_context", None) is not None:
            self._gl.make_current()
            self._context.free()
            self._context = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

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
