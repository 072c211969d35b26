"""Camera calibration of the two-camera rig: exact from the MuJoCo scene, or from board images.

Two sources, one file format, so the tracker runs unchanged on the twin and on the rig:

* :func:`calibration_from_model`: the exact pinhole model of the scene cameras (vision-hil.md 1.1).
  MuJoCo cameras look along their -z axis with +y up; OpenCV cameras look along +z with +y down, so
  ``R = diag(1, -1, -1) @ cam_xmat.T``, ``t = -R @ cam_xpos``. ``fovy`` is the vertical field of view,
  pixels are square, ``f = (H / 2) / tan(fovy / 2)`` and the principal point is at
  ``((W - 1) / 2, (H - 1) / 2)`` because OpenCV puts pixel centres on integer coordinates (with
  ``W / 2`` every triangulated point carries a 0.28 mm bias).
* :func:`calibrate_intrinsics` + :func:`camera_pose_from_board`: the lab procedure. Views of a
  chessboard -> ``cv2.calibrateCamera`` (intrinsics, distortion); one view of the board at a known pose
  in the catheter base frame -> ``cv2.solvePnP`` -> the camera's pose in the base frame, the frame the
  twin uses. :func:`render_board_images` photographs a board in the twin so the procedure is tested.

The JSON file (``save_calibration`` / ``load_calibration``): ``{"format": "catheter-twin-calibration",
"version": 1, "cameras": [{name, width, height, K (3x3), dist (5), R (3x3, world -> camera, OpenCV
axes), t (3, m)}, ...], "marker_diameter_m", "tube_length_m", "base_box_m": {"min", "max"} or null,
"id_marks": {camera: [[u, v, radius_px], ...]}, "source"}``. Everything is validated on load.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import DataFileError, InvalidInput, UnknownName
from twin.params import CAMERA_NAMES

__all__ = [
    "CALIBRATION_FORMAT",
    "CameraCalibration",
    "RigCalibration",
    "ChessboardSpec",
    "camera_from_model",
    "calibration_from_model",
    "calibration_from_params",
    "save_calibration",
    "load_calibration",
    "calibrate_intrinsics",
    "camera_pose_from_board",
    "find_board_corners",
    "calibrate_from_board_dir",
]

CALIBRATION_FORMAT = "catheter-twin-calibration"
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraCalibration:
    """Pinhole model of one camera: ``x ~ K [R | t] X`` (OpenCV axes) plus lens distortion.

    Attributes:
        name: camera name (``cam_xz`` or ``cam_yz``).
        width: image width [px].
        height: image height [px].
        K: 3x3 intrinsic matrix [px].
        dist: 5 distortion coefficients (k1, k2, p1, p2, k3).
        R: 3x3 rotation, world (catheter base frame) -> camera.
        t: translation [m], world -> camera.
    """

    name: str
    width: int
    height: int
    K: NDArray[np.float64]
    dist: NDArray[np.float64]
    R: NDArray[np.float64]
    t: NDArray[np.float64]

    def __post_init__(self) -> None:
        where = f"camera {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise DataFileError(f"{where}: name must be a non-empty string")
        for key in ("width", "height"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 16 <= v <= 16384:
                raise DataFileError(f"{where}: {key} = {v!r}; expected an integer in [16, 16384]")
        shapes = {"K": (3, 3), "dist": (5,), "R": (3, 3), "t": (3,)}
        for key, shape in shapes.items():
            try:
                arr = np.array(getattr(self, key), dtype=float)
            except (TypeError, ValueError) as exc:
                raise DataFileError(f"{where}: {key} is not numeric ({exc})") from None
            if arr.shape != shape:
                raise DataFileError(f"{where}: {key} has shape {arr.shape}; expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise DataFileError(f"{where}: {key} holds NaN or inf")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        k = self.K
        if not (k[0, 0] > 0 and k[1, 1] > 0 and k[1, 0] == 0 and k[2, 0] == 0 and k[2, 1] == 0):
            raise DataFileError(f"{where}: K must be upper triangular with positive focal lengths")
        if not np.allclose(k[2], [0.0, 0.0, 1.0]):
            raise DataFileError(f"{where}: K's last row must be [0, 0, 1], got {k[2].tolist()}")
        if not np.allclose(self.R @ self.R.T, np.eye(3), atol=1e-6) or np.linalg.det(self.R) < 0:
            raise DataFileError(f"{where}: R is not a rotation matrix (R R^T != I or det < 0)")

    @property
    def P(self) -> NDArray[np.float64]:
        """3x4 projection matrix ``K [R | t]`` (no distortion)."""
        return self.K @ np.column_stack([self.R, self.t])

    @property
    def position_m(self) -> NDArray[np.float64]:
        """Camera centre in the world frame [m]."""
        return -self.R.T @ self.t

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    def depth(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """Depth along the optical axis [m] of world points, shape (...)."""
        p = np.asarray(points_m, dtype=float)
        return p @ self.R[2] + self.t[2]

    def project(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates (..., 2) of world points (..., 3), with distortion."""
        p = np.asarray(points_m, dtype=float)
        flat = p.reshape(-1, 3)
        if self.has_distortion:
            rvec, _ = cv2.Rodrigues(self.R)
            uv, _ = cv2.projectPoints(flat, rvec, self.t, self.K, self.dist)
            out = uv.reshape(-1, 2)
        else:
            cam = flat @ self.R.T + self.t
            z = cam[:, 2:3]
            out = (cam[:, :2] / z) @ self.K[:2, :2].T + self.K[:2, 2]
        return np.asarray(out, dtype=float).reshape(p.shape[:-1] + (2,))

    def normalise(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Undistorted normalised image coordinates (..., 2) of pixels (..., 2)."""
        px = np.asarray(pixels, dtype=float)
        flat = px.reshape(-1, 1, 2)
        if self.has_distortion:
            n = cv2.undistortPoints(flat, self.K, self.dist).reshape(-1, 2)
        else:
            kinv = np.linalg.inv(self.K)
            h = np.column_stack([flat.reshape(-1, 2), np.ones(len(flat))]) @ kinv.T
            n = h[:, :2] / h[:, 2:3]
        return np.asarray(n, dtype=float).reshape(px.shape)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "width": int(self.width),
            "height": int(self.height),
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Any) -> CameraCalibration:
        if not isinstance(data, Mapping):
            raise DataFileError(f"camera entry must be an object, got {type(data).__name__}")
        need = ("name", "width", "height", "K", "dist", "R", "t")
        missing = [k for k in need if k not in data]
        if missing:
            raise DataFileError(f"camera entry lacks {', '.join(missing)}; needs {', '.join(need)}")
        return cls(**{k: data[k] for k in need})


@dataclass(frozen=True)
class RigCalibration:
    """Both cameras plus what the tracker needs to know about the scene.

    Attributes:
        cameras: the cameras, ``cam_xz`` then ``cam_yz``.
        marker_diameter_m: diameter of the black tip ball [m].
        tube_length_m: catheter length L [m] (bend inverse and workspace gate).
        base_box_m: axis-aligned box (min, max) [m] around the black base clamp, ignored by the
            tracker; None if there is none.
        id_marks: per camera, black identity marks ``(u, v, radius_px)`` expected in that view
            (they tell a swapped pair); empty if the rig has none.
        source: how it was made ("model", "board", ...).
    """

    cameras: tuple[CameraCalibration, ...]
    marker_diameter_m: float = 3.4e-3
    tube_length_m: float = 0.132
    base_box_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    id_marks: dict[str, tuple[tuple[float, float, float], ...]] = field(default_factory=dict)
    source: str = "unknown"

    def __post_init__(self) -> None:
        names = [c.name for c in self.cameras]
        if sorted(names) != sorted(CAMERA_NAMES):
            raise DataFileError(f"calibration cameras {names}: expected {', '.join(CAMERA_NAMES)}")
        object.__setattr__(
            self, "cameras", tuple(sorted(self.cameras, key=lambda c: CAMERA_NAMES.index(c.name)))
        )
        for key in ("marker_diameter_m", "tube_length_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 10:
                raise DataFileError(f"calibration {key} = {v!r}; expected a number in (0, 10) m")
        if self.base_box_m is not None:
            box = np.asarray(self.base_box_m, dtype=float)
            if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[0] > box[1]):
                raise DataFileError(
                    f"calibration base_box_m = {self.base_box_m!r}; expected [[min xyz], [max xyz]]"
                )
            lo, hi = box.tolist()
            object.__setattr__(self, "base_box_m", (tuple(lo), tuple(hi)))
        marks: dict[str, tuple[tuple[float, float, float], ...]] = {}
        for name, entries in dict(self.id_marks).items():
            if name not in CAMERA_NAMES:
                raise DataFileError(f"calibration id_marks: unknown camera {name!r}")
            arr = (
                np.asarray(entries, dtype=float).reshape(-1, 3)
                if len(entries)
                else np.zeros((0, 3))
            )
            if not np.all(np.isfinite(arr)) or np.any(arr[:, 2] <= 0):
                raise DataFileError(f"calibration id_marks[{name}]: expected [[u, v, r>0], ...]")
            marks[name] = tuple((float(u), float(v), float(r)) for u, v, r in arr)
        object.__setattr__(self, "id_marks", marks)

    def camera(self, name: str) -> CameraCalibration:
        for c in self.cameras:
            if c.name == name:
                return c
        raise UnknownName(f"unknown camera {name!r}; expected one of {', '.join(CAMERA_NAMES)}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "version": 1,
            "source": self.source,
            "cameras": [c.to_dict() for c in self.cameras],
            "marker_diameter_m": self.marker_diameter_m,
            "tube_length_m": self.tube_length_m,
            "base_box_m": None
            if self.base_box_m is None
            else {"min": list(self.base_box_m[0]), "max": list(self.base_box_m[1])},
            "id_marks": {k: [list(m) for m in v] for k, v in self.id_marks.items()},
        }

    @classmethod
    def from_dict(cls, data: Any) -> RigCalibration:
        if not isinstance(data, Mapping):
            raise DataFileError("calibration must be a JSON object")
        if data.get("format") != CALIBRATION_FORMAT:
            raise DataFileError(
                f"calibration format {data.get('format')!r}; expected {CALIBRATION_FORMAT!r}"
            )
        if data.get("version") != 1:
            raise DataFileError(f"calibration version {data.get('version')!r}; expected 1")
        cams = data.get("cameras")
        if not isinstance(cams, list):
            raise DataFileError("calibration 'cameras' must be a list of camera objects")
        box = data.get("base_box_m")
        if box is not None:
            if not isinstance(box, Mapping) or "min" not in box or "max" not in box:
                raise DataFileError("calibration base_box_m must be null or {min: [..], max: [..]}")
            box = (box["min"], box["max"])
        marks = data.get("id_marks", {})
        if not isinstance(marks, Mapping):
            raise DataFileError("calibration id_marks must be an object {camera: [[u, v, r]]}")
        try:
            return cls(
                cameras=tuple(CameraCalibration.from_dict(c) for c in cams),
                marker_diameter_m=data.get("marker_diameter_m", 3.4e-3),
                tube_length_m=data.get("tube_length_m", 0.132),
                base_box_m=box,
                id_marks=dict(marks),
                source=str(data.get("source", "unknown")),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, DataFileError):
                raise
            raise DataFileError(f"malformed calibration: {exc}") from None


def save_calibration(calib: RigCalibration, path: str | Path) -> None:
    """Write ``calib`` as JSON (a temporary file, then a rename: never half a file).

    Raises:
        InvalidInput: the file cannot be written there (the folder is missing or read-only).
    """
    out = Path(path)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        tmp.write_text(json.dumps(calib.to_dict(), indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InvalidInput(f"cannot write calibration {out}: {exc.strerror}") from None


def load_calibration(path: str | Path) -> RigCalibration:
    """Read and validate a calibration file; any problem raises :class:`DataFileError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataFileError(f"cannot read calibration {p}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{p}: not valid JSON: {exc}") from None
    try:
        return RigCalibration.from_dict(data)
    except DataFileError as exc:
        raise DataFileError(f"{p}: {exc}") from None


# --------------------------------------------------------------------------- exact, from MuJoCo


def camera_from_model(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    name: str,
    width: int | None = None,
    height: int | None = None,
) -> CameraCalibration:
    """Exact pinhole model of MuJoCo camera ``name`` rendered at ``width`` x ``height``.

    ``data`` must have had ``mj_forward`` (or ``mj_kinematics``) run so ``cam_xpos``/``cam_xmat``
    are set. Size defaults to the camera's ``resolution`` attribute.
    """
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cid < 0:
        raise UnknownName(f"model has no camera {name!r}")
    res = model.cam_resolution[cid]
    w = int(width if width is not None else res[0])
    h = int(height if height is not None else res[1])
    sensor = model.cam_sensorsize[cid]
    if sensor[0] > 0 and sensor[1] > 0:  # calibrated-camera attributes: focal/principal [length]
        fx_l, fy_l, cx_l, cy_l = model.cam_intrinsic[cid]
        fx, fy = fx_l / sensor[0] * w, fy_l / sensor[1] * h
        cx, cy = (w - 1) / 2.0 - cx_l / sensor[0] * w, (h - 1) / 2.0 + cy_l / sensor[1] * h
    else:
        fx = fy = (h / 2.0) / math.tan(math.radians(float(model.cam_fovy[cid])) / 2.0)
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    R = _MJ_TO_CV @ data.cam_xmat[cid].reshape(3, 3).T
    t = -R @ data.cam_xpos[cid]
    return CameraCalibration(name=name, width=w, height=h, K=K, dist=np.zeros(5), R=R, t=t)


def calibration_from_params(params: Any) -> RigCalibration:
    """The exact calibration of the scene the parameters build (the twin's rig cameras)."""
    from twin.model.builder import compile_scene

    return calibration_from_model(compile_scene(params))


def calibration_from_model(
    model: mujoco.MjModel, width: int | None = None, height: int | None = None
) -> RigCalibration:
    """Exact calibration of the catheter scene ``model`` (cameras, marker, base, id marks).

    The scene is evaluated at ``qpos0`` (straight tube): the cameras are fixed to the world, and the
    tube length is the base-to-tip distance of the straight tube.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cams = tuple(camera_from_model(model, data, n, width, height) for n in CAMERA_NAMES)

    def site(name: str) -> NDArray[np.float64]:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            raise UnknownName(f"model has no site {name!r}")
        return np.asarray(data.site_xpos[sid], dtype=float)

    length = float(np.linalg.norm(site("tip") - site("base")))
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tip_marker")
    if gid < 0:
        raise UnknownName("model has no geom 'tip_marker'")
    marker_d = 2.0 * float(model.geom_size[gid][0])
    base_box = None
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "base_clamp")
    if bid >= 0:
        base_box = _geom_box(model, data, bid)
    marks: dict[str, tuple[tuple[float, float, float], ...]] = {}
    for cam in cams:
        mid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"id_mark_{cam.name}")
        if mid < 0:
            continue
        centre = np.asarray(data.geom_xpos[mid], dtype=float)
        half = float(model.geom_size[mid][0])
        u, v = cam.project(centre)
        r = cam.K[0, 0] * half / float(cam.depth(centre))
        marks[cam.name] = ((float(u), float(v), r),)
    return RigCalibration(
        cameras=cams,
        marker_diameter_m=marker_d,
        tube_length_m=length,
        base_box_m=base_box,
        id_marks=marks,
        source="model",
    )


def _geom_box(
    model: mujoco.MjModel, data: mujoco.MjData, gid: int
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """World axis-aligned bounding box of a box/cylinder geom."""
    size = model.geom_size[gid]
    if model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        half = np.array([size[0], size[0], size[1]])
    else:
        half = np.asarray(size, dtype=float)
    rot = data.geom_xmat[gid].reshape(3, 3)
    extent = np.abs(rot) @ half
    c = data.geom_xpos[gid]
    lo, hi = c - extent, c + extent
    return (tuple(float(x) for x in lo), tuple(float(x) for x in hi))  # type: ignore[return-value]


# --------------------------------------------------------------------------- lab procedure


@dataclass(frozen=True)
class ChessboardSpec:
    """A planar chessboard: ``inner_corners`` (columns, rows) and the square size [m].

    Board frame: origin at the first inner corner, x along the columns, y along the rows, z = 0 on
    the board (the printed face), as OpenCV returns the corners row by row.
    """

    inner_corners: tuple[int, int] = (9, 6)
    square_m: float = 0.008

    def __post_init__(self) -> None:
        cols, rows = self.inner_corners
        if cols < 3 or rows < 3:
            raise InvalidInput(f"chessboard inner_corners {self.inner_corners}: need >= 3 x 3")
        if not 0 < self.square_m < 1:
            raise InvalidInput(f"chessboard square_m = {self.square_m!r}; expected (0, 1) m")

    def object_points(self) -> NDArray[np.float32]:
        cols, rows = self.inner_corners
        grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)


def _grey(image: NDArray[Any]) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


def find_board_corners(image: NDArray[Any], board: ChessboardSpec) -> NDArray[np.float32] | None:
    """Sub-pixel inner corners (N x 2) of ``board`` in ``image``, or None if not found."""
    grey = _grey(image)
    # the sector-based detector orders the corners by the board's colours (no 180-degree flips on
    # a board with an odd number of squares); its accuracy mode fails on some views, so retry
    ok, corners = cv2.findChessboardCornersSB(
        grey, board.inner_corners, flags=cv2.CALIB_CB_ACCURACY
    )
    if not ok:
        ok, corners = cv2.findChessboardCornersSB(grey, board.inner_corners)
    if not ok:
        return None
    return np.asarray(corners, dtype=np.float32).reshape(-1, 2)


@dataclass(frozen=True)
class IntrinsicsResult:
    K: NDArray[np.float64]
    dist: NDArray[np.float64]
    rms_px: float
    per_view_px: tuple[float, ...]
    n_views: int


def calibrate_intrinsics(
    images: Sequence[NDArray[Any]],
    board: ChessboardSpec,
    *,
    fix_distortion: bool = False,
    max_view_error_px: float = 0.5,
) -> IntrinsicsResult:
    """``cv2.calibrateCamera`` on the views of ``board`` where it is found.

    Views whose reprojection RMS exceeds ``max_view_error_px`` are dropped and the calibration is
    redone (vision-hil.md 1.3). ``fix_distortion`` pins all distortion terms to zero (a simulated
    pinhole camera); otherwise k1, k2, p1, p2 are estimated and k3 is fixed.
    """
    if not images:
        raise InvalidInput("calibrate_intrinsics: no images")
    size = _grey(images[0]).shape[::-1]
    obj, img = [], []
    for im in images:
        if _grey(im).shape[::-1] != size:
            raise InvalidInput(f"calibration images differ in size: {size} vs {im.shape[1::-1]}")
        c = find_board_corners(im, board)
        if c is not None:
            obj.append(board.object_points())
            img.append(c.reshape(-1, 1, 2))
    if len(obj) < 3:
        raise InvalidInput(f"chessboard found in {len(obj)} of {len(images)} images; need >= 3")
    flags = cv2.CALIB_FIX_K3
    if fix_distortion:
        flags |= (
            cv2.CALIB_FIX_K1
            | cv2.CALIB_FIX_K2
            | cv2.CALIB_ZERO_TANGENT_DIST
            | cv2.CALIB_FIX_ASPECT_RATIO
        )
    for _ in range(2):
        k0 = np.eye(3)
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, k0, None, flags=flags)
        errs = []
        for o, i, rv, tv in zip(obj, img, rvecs, tvecs, strict=True):
            proj, _ = cv2.projectPoints(o, rv, tv, K, dist)
            errs.append(float(np.sqrt(np.mean(np.sum((proj - i) ** 2, axis=-1)))))
        keep = [e <= max_view_error_px for e in errs]
        if all(keep) or sum(keep) < 3:
            break
        obj = [o for o, k in zip(obj, keep, strict=True) if k]
        img = [i for i, k in zip(img, keep, strict=True) if k]
    d = np.zeros(5)
    flat = np.asarray(dist, dtype=float).ravel()
    d[: min(5, flat.size)] = flat[:5]
    return IntrinsicsResult(
        K=np.asarray(K, dtype=float),
        dist=d,
        rms_px=float(rms),
        per_view_px=tuple(errs),
        n_views=len(obj),
    )


def camera_pose_from_board(
    image: NDArray[Any],
    board: ChessboardSpec,
    board_to_world_R: ArrayLike,
    board_to_world_t: ArrayLike,
    K: ArrayLike,
    dist: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Camera pose in the world frame from one view of ``board`` placed at a known world pose.

    Returns ``(R, t, rms_px)`` with world -> camera ``x_c = R x_w + t``. The board pose maps board
    coordinates to the world: ``x_w = R_wb x_b + t_wb``.
    """
    corners = find_board_corners(image, board)
    if corners is None:
        raise InvalidInput("chessboard not found in the pose image")
    K = np.asarray(K, dtype=float)
    dist = np.asarray(dist, dtype=float)
    obj = board.object_points().astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, corners.astype(np.float64), K, dist)
    if not ok:
        raise InvalidInput("solvePnP failed on the pose image")
    rvec, tvec = cv2.solvePnPRefineLM(obj, corners.astype(np.float64), K, dist, rvec, tvec)
    r_cb, _ = cv2.Rodrigues(rvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners) ** 2, axis=-1))))
    r_wb = np.asarray(board_to_world_R, dtype=float)
    t_wb = np.asarray(board_to_world_t, dtype=float).ravel()
    # x_c = R_cb x_b + t_cb and x_b = R_wb^T (x_w - t_wb)
    R = r_cb @ r_wb.T
    t = tvec.ravel() - R @ t_wb
    return R, t, rms


def calibrate_from_board_dir(
    directory: str | Path, base: RigCalibration | None = None
) -> RigCalibration:
    """The lab procedure on a folder of board images.

    Layout: ``board.json`` = ``{"inner_corners": [cols, rows], "square_m": s, "fix_distortion":
    bool, "poses": {camera: {"R": 3x3 board -> world, "t": [m]}}, "marker_diameter_m",
    "tube_length_m", "base_box_m"}`` (the last three optional); per camera ``<camera>/intrinsics/
    *.png`` (board views for the intrinsics) and ``<camera>/pose.png`` (the board at its known pose).
    """
    root = Path(directory)
    meta_path = root / "board.json"
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataFileError(f"cannot read {meta_path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{meta_path}: not valid JSON: {exc}") from None
    try:
        board = ChessboardSpec(tuple(meta["inner_corners"]), float(meta["square_m"]))
        poses = meta["poses"]
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFileError(
            f"{meta_path}: needs inner_corners, square_m and poses ({exc})"
        ) from None
    cams = []
    for name in CAMERA_NAMES:
        files = sorted((root / name / "intrinsics").glob("*.png"))
        if not files:
            raise DataFileError(f"{root / name / 'intrinsics'}: no PNG board views")
        images = [_read(f) for f in files]
        intr = calibrate_intrinsics(
            images, board, fix_distortion=bool(meta.get("fix_distortion", False))
        )
        if name not in poses:
            raise DataFileError(f"{meta_path}: poses lacks camera {name!r}")
        pose = poses[name]
        pose_img = _read(root / name / "pose.png")
        R, t, _ = camera_pose_from_board(pose_img, board, pose["R"], pose["t"], intr.K, intr.dist)
        h, w = pose_img.shape[:2]
        cams.append(CameraCalibration(name, w, h, intr.K, intr.dist, R, t))
    box = meta.get("base_box_m")
    return RigCalibration(
        cameras=tuple(cams),
        marker_diameter_m=float(
            meta.get("marker_diameter_m", base.marker_diameter_m if base else 3.4e-3)
        ),
        tube_length_m=float(meta.get("tube_length_m", base.tube_length_m if base else 0.132)),
        base_box_m=(box["min"], box["max"]) if box else (base.base_box_m if base else None),
        id_marks=dict(meta.get("id_marks", {})),
        source="board",
    )


def _read(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataFileError(f"cannot read image {path}")
    return np.asarray(img)
