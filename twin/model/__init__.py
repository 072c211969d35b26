"""The catheter model: parameters -> MJCF (MjSpec), the guarded physics step, statics checks."""

from twin.model.builder import (
    build_catheter_spec,
    build_scene_spec,
    catheter_xml,
    compile_scene,
    scene_xml,
    write_model_files,
)
from twin.model.physics import check_state, step
from twin.model.statics import arc_check

__all__ = [
    "arc_check",
    "build_catheter_spec",
    "build_scene_spec",
    "catheter_xml",
    "check_state",
    "compile_scene",
    "scene_xml",
    "step",
    "write_model_files",
]
