"""The off-screen OpenGL context of the renderer, chosen explicitly (no environment tricks).

MuJoCo's ``mujoco.Renderer`` picks its GL backend once, from ``MUJOCO_GL``, when MuJoCo is first
imported, and falls back to GLFW (which needs a display). The twin renders on headless machines,
so :class:`twin.vision.render.StereoRenderer` makes its own context here instead: the backend named
by the caller, else ``MUJOCO_GL`` when the user set it, else EGL on Linux (GPU or Mesa llvmpipe)
and the platform default elsewhere. Nothing is changed in MuJoCo or in the process environment.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from twin.errors import InvalidParameter

__all__ = ["GL_BACKENDS", "default_gl_backend", "make_offscreen_context"]

GL_BACKENDS = ("egl", "osmesa", "glfw", "cgl")


def default_gl_backend() -> str:
    """``MUJOCO_GL`` when set to a backend, else ``egl`` on Linux, ``cgl`` on macOS, ``glfw``."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen in GL_BACKENDS:
        return chosen
    if sys.platform.startswith("linux"):
        return "egl"
    return "cgl" if sys.platform == "darwin" else "glfw"


def make_offscreen_context(width: int, height: int, backend: str | None = None) -> Any:
    """A current off-screen GL context of at least ``width`` x ``height`` pixels.

    Raises:
        InvalidParameter: an unknown backend name.
        RuntimeError, OSError, ImportError: the platform cannot make that context (no EGL
            library, no display for GLFW); the message is MuJoCo's.
    """
    name = backend or default_gl_backend()
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext  # type: ignore[no-redef]
    elif name == "glfw":
        from mujoco.glfw import GLContext  # type: ignore[no-redef]
    elif name == "cgl":
        from mujoco.cgl import GLContext  # type: ignore[no-redef]
    else:
        raise InvalidParameter(f"GL backend {name!r}; expected one of {', '.join(GL_BACKENDS)}")
    context = GLContext(width, height)
    context.make_current()
    return context
