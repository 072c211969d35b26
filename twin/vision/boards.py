"""Chessboards in the twin: the lab's calibration boards as MuJoCo bodies, rendered by the rig cameras.

The lab calibrates its webcams from chessboard images (:func:`twin.vision.calibration.
calibrate_from_board_dir`); :func:`render_board_images` makes such images from the twin's own
cameras, so the procedure can be tested end to end. Kept apart from ``calibration`` because it
renders (the tracker and the calibration maths run on the rig without OpenGL).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from twin.params import CAMERA_NAMES
from twin.vision.calibration import ChessboardSpec, calibration_from_model

__all__ = ["add_board", "render_board_images"]


def add_board(
    spec: mujoco.MjSpec, board: ChessboardSpec, name: str = "calib_board"
) -> tuple[float, float]:
    """Add a mocap chessboard (a checker texture on a thin box) to ``spec``.

    The board has one more square than inner corners in each direction; its body frame is the
    board frame of :class:`ChessboardSpec` (OpenCV's: origin at the first inner corner, x along a
    row, y down the columns, printed face at z = 0 looking towards -z). Returns the half-size.
    """
    cols, rows = board.inner_corners
    nx, ny = cols + 1, rows + 1
    s = board.square_m
    px = 32  # texels per square: sharp edges at calibration distances
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D)
    pattern = (np.add.outer(np.arange(ny * px) // px, np.arange(nx * px) // px) % 2).astype(
        np.uint8
    )
    pattern = np.where(pattern == 0, 20, 235).astype(np.uint8)
    rgb = np.repeat(pattern[:, :, None], 3, axis=2)
    # white margin of one square around the pattern, so the outer squares have contrast
    rgb = np.pad(rgb, ((px, px), (px, px), (0, 0)), constant_values=235)
    tex.width, tex.height, tex.nchannel = rgb.shape[1], rgb.shape[0], 3
    tex.data = rgb[::-1].tobytes()  # MuJoCo's texture rows run bottom-up
    mat = spec.add_material(name=f"{name}_mat")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_tex"
    mat.specular = 0.0
    mat.emission = 0.5
    hx, hy = (nx + 2) * s / 2.0, (ny + 2) * s / 2.0
    body = spec.worldbody.add_body(name=name, mocap=True)
    # board frame origin = first inner corner: the pattern's centre sits at ((cols-1)/2, (rows-1)/2)s
    # the texture's first inner corner (OpenCV's origin) lies at the far corner of the unrotated
    # box, so the geom is turned half a turn about the board normal
    body.add_geom(
        name=f"{name}_geom",
        quat=[0.0, 0.0, 0.0, 1.0],
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[(cols - 1) * s / 2.0, (rows - 1) * s / 2.0, 0.0005],
        size=[hx, hy, 0.0005],
        material=f"{name}_mat",
        contype=0,
        conaffinity=0,
    )
    return hx, hy


def _facing_rotation(cam_xmat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Board axes (columns x, y, z in the world) facing a MuJoCo camera: x = image right,
    y = image down, z = away from the camera (OpenCV's board frame)."""
    m = cam_xmat.reshape(3, 3)
    return np.column_stack([m[:, 0], -m[:, 1], -m[:, 2]])


def _rot(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    out = np.zeros(9)
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, axis, angle)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)


def render_board_images(
    spec: mujoco.MjSpec,
    out_dir: str | Path,
    board: ChessboardSpec | None = None,
    n_views: int = 12,
    seed: int = 0,
    width: int | None = None,
    height: int | None = None,
) -> Path:
    """Photograph a chessboard in the twin and write a board folder for
    :func:`calibrate_from_board_dir` (the lab procedure, with the twin as the lab).

    ``spec`` is the scene spec (``build_scene_spec(params)``); a mocap board is added, placed at
    ``n_views`` random tilted poses in front of each camera, then at a known pose facing it.
    """
    from twin.vision.render import StereoRenderer

    board = board or ChessboardSpec()
    rng = np.random.default_rng(seed)
    spec = spec.copy() if hasattr(spec, "copy") else spec
    add_board(spec, board)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = Path(out_dir)
    renderer = StereoRenderer(model, width=width, height=height)
    cols, rows = board.inner_corners
    centre_b = np.array([(cols - 1) / 2.0, (rows - 1) / 2.0, 0.0]) * board.square_m
    mocap = int(model.body("calib_board").mocapid[0])
    poses: dict[str, dict[str, Any]] = {}
    truth: dict[str, list[dict[str, Any]]] = {}  # the intrinsics views' poses, for checking
    try:
        for name in CAMERA_NAMES:
            cid = model.camera(name).id
            cam_pos = np.asarray(data.cam_xpos[cid], dtype=float)
            axis = -data.cam_xmat[cid].reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
            folder = out / name / "intrinsics"
            folder.mkdir(parents=True, exist_ok=True)
            for k in range(n_views + 1):
                known = k == n_views
                dist = 0.2 if known else rng.uniform(0.15, 0.2)
                r_face = _facing_rotation(data.cam_xmat[cid])
                if not known:
                    tilt_axis = rng.normal(size=3)
                    tilt_axis -= tilt_axis @ axis * axis
                    tilt = rng.uniform(0.35, 0.85)  # strong tilts pin down the focal length
                    r_face = _rot(tilt_axis / np.linalg.norm(tilt_axis), tilt) @ (
                        r_face @ _rot(np.array([0.0, 0.0, 1.0]), rng.uniform(-0.4, 0.4))
                    )
                centre_w = cam_pos + axis * dist
                if not known:  # spread the views over the image: the principal point
                    m = data.cam_xmat[cid].reshape(3, 3)
                    centre_w = centre_w + dist * (
                        m[:, 0] * rng.uniform(-0.06, 0.06) + m[:, 1] * rng.uniform(-0.04, 0.04)
                    )
                t_wb = centre_w - r_face @ centre_b
                q = np.zeros(4)
                mujoco.mju_mat2Quat(q, r_face.flatten())
                data.mocap_pos[mocap] = t_wb
                data.mocap_quat[mocap] = q
                mujoco.mj_forward(model, data)
                img = renderer.render(data)[name]
                path = (out / name / "pose.png") if known else folder / f"view_{k:02d}.png"
                cv2.imwrite(str(path), img)
                entry = {"R": r_face.tolist(), "t": t_wb.tolist()}
                if known:
                    poses[name] = entry
                else:
                    truth.setdefault(name, []).append(entry)
    finally:
        renderer.close()
    base = calibration_from_model(model, width, height)
    meta = {
        "inner_corners": list(board.inner_corners),
        "square_m": board.square_m,
        "fix_distortion": True,
        "poses": poses,
        "view_poses_truth": truth,
        "marker_diameter_m": base.marker_diameter_m,
        "tube_length_m": base.tube_length_m,
        "base_box_m": None
        if base.base_box_m is None
        else {"min": list(base.base_box_m[0]), "max": list(base.base_box_m[1])},
        "id_marks": {k: [list(m) for m in v] for k, v in base.id_marks.items()},
    }
    (out / "board.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return out
