"""Shared test set-up: off-screen rendering through EGL, and the ``render`` marker's skip.

``MUJOCO_GL`` must be set before anything imports mujoco, so it is set here, first. Tests marked
``render`` are skipped (not failed) when no EGL context can be made on this machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import functools  # noqa: E402

import pytest  # noqa: E402


@functools.cache
def egl_problem() -> str:
    """Why off-screen rendering does not work here ("" when it does)."""
    try:
        import mujoco

        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>"
        )
        renderer = mujoco.Renderer(model, 16, 16)
        try:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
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
