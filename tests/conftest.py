"""Shared test set-up: the ``render`` marker's skip, and vision fixtures.

The renderer makes its own off-screen context (``twin/vision/gl.py``: EGL unless ``MUJOCO_GL`` names
another backend), so nothing needs setting here. Tests marked ``render`` are skipped (not failed)
when no such context can be made on this machine, unless ``CATHETER_TWIN_STRICT_RENDER=1`` (set by
``.ci/run``): then the session stops with the reason, since a CI run whose render tests were all
skipped would pass without having checked a single image.
"""

from __future__ import annotations

import functools
import os

import pytest


@functools.cache
def egl_problem() -> str:
    """Why off-screen rendering does not work here ("" when it does)."""
    try:
        import mujoco

        from twin.vision.render import StereoRenderer

        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom type='sphere' size='0.1'/>"
            "<camera name='c' pos='0 -1 0' xyaxes='1 0 0 0 0 1'/></worldbody></mujoco>"
        )
        renderer = StereoRenderer(model, 16, 16, cameras=("c",))
        try:
            renderer.render(mujoco.MjData(model))
        finally:
            renderer.close()
    except Exception as exc:  # any failure to make a context means: no rendering here
        return f"{type(exc).__name__}: {exc}"
    return ""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not any("render" in item.keywords for item in items):
        return
    problem = egl_problem()
    if not problem:
        return
    if os.environ.get("CATHETER_TWIN_STRICT_RENDER") == "1":
        raise pytest.UsageError(
            f"CATHETER_TWIN_STRICT_RENDER=1 but off-screen OpenGL (EGL) is unavailable: {problem}"
        )
    skip = pytest.mark.skip(reason=f"off-screen OpenGL (EGL) unavailable: {problem}")
    for item in items:
        if "render" in item.keywords:
            item.add_marker(skip)


# ----------------------------------------------------------------------------- vision fixtures


@pytest.fixture(scope="session")
def vision_scene():  # type: ignore[no-untyped-def]
    """(model, data, exact calibration) of the default scene (TwinParams defaults)."""
    import mujoco

    from twin.model.builder import build_scene_spec
    from twin.params import TwinParams
    from twin.vision.calibration import calibration_from_model

    model = build_scene_spec(TwinParams()).compile()
    return model, mujoco.MjData(model), calibration_from_model(model)


@pytest.fixture(scope="session")
def stereo_renderer(vision_scene):  # type: ignore[no-untyped-def]
    """One clean 640x480 renderer of the default scene for the whole session."""
    from twin.vision.render import StereoRenderer

    renderer = StereoRenderer(vision_scene[0])
    yield renderer
    renderer.close()
