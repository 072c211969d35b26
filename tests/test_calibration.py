"""Camera calibration: exact from MuJoCo, the file format, and the lab procedure on board images."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from twin.errors import DataFileError
from twin.model.builder import build_scene_spec
from twin.params import TwinParams
from twin.vision.boards import render_board_images
from twin.vision.calibration import (
    CameraCalibration,
    ChessboardSpec,
    RigCalibration,
    calibrate_from_board_dir,
    calibration_from_model,
    load_calibration,
    save_calibration,
)
from twin.vision.render import set_bend
from twin.vision.tracker import TipTracker

PARAMS = TwinParams()


@pytest.fixture(scope="module")
def model_and_calib():  # type: ignore[no-untyped-def]
    model = build_scene_spec(PARAMS).compile()
    return model, calibration_from_model(model)


def test_intrinsics_follow_the_vertical_fov_with_pixel_centre_principal_point(model_and_calib):  # type: ignore[no-untyped-def]
    _, calib = model_and_calib
    for cam in calib.cameras:
        p = PARAMS.rig.camera(cam.name)
        f = (p.height_px / 2.0) / math.tan(math.radians(p.fovy_deg) / 2.0)
        np.testing.assert_allclose(cam.K, [[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]], rtol=1e-12)
        np.testing.assert_allclose(cam.position_m, p.position_m, atol=1e-9)
        assert (cam.width, cam.height) == (640, 480)


def test_other_render_sizes_scale_the_intrinsics():  # type: ignore[no-untyped-def]
    model = build_scene_spec(PARAMS).compile()
    small = calibration_from_model(model, 320, 240).camera("cam_xz")
    big = calibration_from_model(model).camera("cam_xz")
    assert small.K[0, 0] == pytest.approx(big.K[0, 0] / 2.0)
    assert (small.K[0, 2], small.K[1, 2]) == (159.5, 119.5)


def test_projection_agrees_with_mujoco_camprojection_sensor():  # type: ignore[no-untyped-def]
    # an independent reference: MuJoCo's own camera model (pixel-edge convention, hence -0.5)
    spec = build_scene_spec(PARAMS)
    for cam in ("cam_xz", "cam_yz"):
        s = spec.add_sensor(name=f"proj_{cam}", type=mujoco.mjtSensor.mjSENS_CAMPROJECTION)
        s.objtype = mujoco.mjtObj.mjOBJ_SITE
        s.objname = "tip_marker"
        s.reftype = mujoco.mjtObj.mjOBJ_CAMERA
        s.refname = cam
    model = spec.compile()
    data = mujoco.MjData(model)
    calib = calibration_from_model(model)
    for theta, phi in ((0.0, 0.0), (1.2, 0.4), (1.5, -2.5)):
        set_bend(model, data, theta, phi)
        tip = data.site("tip_marker").xpos
        for cam in calib.cameras:
            sensed = data.sensor(f"proj_{cam.name}").data - 0.5
            np.testing.assert_allclose(cam.project(tip), sensed, atol=1e-6)


def test_image_axes_follow_the_rig_convention(model_and_calib):  # type: ignore[no-untyped-def]
    _, calib = model_and_calib
    xz, yz = calib.camera("cam_xz"), calib.camera("cam_yz")
    p = np.array([0.0, 0.0, 0.08])
    dx, dy, dz = (np.eye(3)[i] * 0.01 for i in range(3))
    assert xz.project(p + dx)[0] > xz.project(p)[0]  # cam_xz: image right = +x
    assert yz.project(p + dy)[0] > yz.project(p)[0]  # cam_yz: image right = +y
    for cam in (xz, yz):
        assert cam.project(p + dz)[1] < cam.project(p)[1]  # +z is up
        assert cam.depth(p) > 0


def test_calibration_file_round_trips(model_and_calib, tmp_path):  # type: ignore[no-untyped-def]
    _, calib = model_and_calib
    path = tmp_path / "calib.json"
    save_calibration(calib, path)
    back = load_calibration(path)
    for a, b in zip(calib.cameras, back.cameras, strict=True):
        for key in ("K", "dist", "R", "t"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert back.id_marks == calib.id_marks and back.base_box_m == calib.base_box_m
    assert back.marker_diameter_m == calib.marker_diameter_m


def _corrupt(doc: dict, what: str) -> dict:  # type: ignore[type-arg]
    cam = doc["cameras"][0]
    if what == "missing K":
        del cam["K"]
    elif what == "K shape":
        cam["K"] = [[1, 0, 0], [0, 1, 0]]
    elif what == "nan t":
        cam["t"] = [0.0, float("nan"), 0.0]
    elif what == "R not a rotation":
        cam["R"] = [[2, 0, 0], [0, 1, 0], [0, 0, 1]]
    elif what == "negative focal":
        cam["K"][0][0] = -5.0
    elif what == "dist length":
        cam["dist"] = [0.0] * 4
    elif what == "one camera":
        doc["cameras"] = doc["cameras"][:1]
    elif what == "format":
        doc["format"] = "something else"
    elif what == "width":
        cam["width"] = "640"
    elif what == "base box":
        doc["base_box_m"] = {"min": [0, 0, 0], "max": [-1, 0, 0]}
    return doc


@pytest.mark.parametrize(
    "what",
    [
        "missing K",
        "K shape",
        "nan t",
        "R not a rotation",
        "negative focal",
        "dist length",
        "one camera",
        "format",
        "width",
        "base box",
    ],
)
def test_malformed_calibration_files_are_rejected(model_and_calib, tmp_path, what):  # type: ignore[no-untyped-def]
    _, calib = model_and_calib
    doc = json.loads(json.dumps(calib.to_dict()))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_corrupt(doc, what)))
    with pytest.raises(DataFileError):
        load_calibration(path)


def test_unreadable_or_non_json_files_are_data_file_errors(tmp_path):  # type: ignore[no-untyped-def]
    with pytest.raises(DataFileError, match="cannot read"):
        load_calibration(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataFileError, match="not valid JSON"):
        load_calibration(bad)


def test_camera_rejects_a_reflection():  # type: ignore[no-untyped-def]
    with pytest.raises(DataFileError, match="rotation"):
        CameraCalibration("cam_xz", 640, 480, np.eye(3), np.zeros(5), -np.eye(3), np.zeros(3))


def test_chessboard_spec_validates():  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="3 x 3"):
        ChessboardSpec((2, 5), 0.01)
    assert ChessboardSpec((9, 6), 0.01).object_points().shape == (54, 3)


# ----------------------------------------------------------------------------- lab procedure


@pytest.fixture(scope="module")
def board_dir(tmp_path_factory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("boards")
    return render_board_images(build_scene_spec(PARAMS), out, n_views=12, seed=0)


@pytest.mark.render
def test_board_procedure_recovers_the_exact_calibration(board_dir, model_and_calib):  # type: ignore[no-untyped-def]
    _, exact = model_and_calib
    lab = calibrate_from_board_dir(board_dir)
    assert lab.source == "board"
    for got, want in zip(lab.cameras, exact.cameras, strict=True):
        for i in (0, 1):
            assert abs(got.K[i, i] / want.K[i, i] - 1.0) < 0.005, (got.name, got.K, want.K)
            assert abs(got.K[i, 2] - want.K[i, 2]) < 0.5, (got.name, got.K, want.K)
        d_rot = got.R @ want.R.T
        angle = math.degrees(math.acos(np.clip((np.trace(d_rot) - 1.0) / 2.0, -1.0, 1.0)))
        assert angle < 0.1
        assert np.linalg.norm(got.position_m - want.position_m) < 1e-3


@pytest.mark.render
def test_tracker_with_the_board_calibration_stays_within_0p3_mm(board_dir, model_and_calib):  # type: ignore[no-untyped-def]
    from twin.vision.render import StereoRenderer

    model, _ = model_and_calib
    data = mujoco.MjData(model)
    tracker = TipTracker(calibrate_from_board_dir(board_dir))
    with StereoRenderer(model) as renderer:
        for theta, phi in ((0.3, 0.2), (1.0, 2.0), (1.5, -1.0), (1.57, 0.8)):
            set_bend(model, data, theta, phi)
            m = tracker.measure(renderer.render(data))
            assert m.valid, m.reason
            assert np.linalg.norm(m.tip - data.site("tip_marker").xpos) < 0.3e-3


@pytest.mark.render
def test_calibrate_cli_from_model_and_from_board_images(board_dir, tmp_path):  # type: ignore[no-untyped-def]
    from twin.model.builder import write_model_files

    write_model_files(PARAMS, tmp_path / "model")
    scene = tmp_path / "model" / "scene.xml"
    base = [sys.executable, "-m", "twin.app.cli", "calibrate"]
    a = subprocess.run(
        base + ["--from-model", str(scene), "--out", str(tmp_path / "a.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert a.returncode == 0, a.stderr
    exact = load_calibration(tmp_path / "a.json")
    assert isinstance(exact, RigCalibration) and exact.source == "model"
    b = subprocess.run(
        base + ["--board-images", str(board_dir), "--out", str(tmp_path / "b.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert b.returncode == 0, b.stderr
    lab = load_calibration(tmp_path / "b.json")
    assert abs(lab.cameras[0].K[0, 0] / exact.cameras[0].K[0, 0] - 1.0) < 0.005
    c = subprocess.run(base + ["--out", str(tmp_path / "c.json")], capture_output=True, text=True)
    assert c.returncode == 2 and "--from-model" in c.stderr


def test_every_public_vision_name_imports():  # type: ignore[no-untyped-def]
    import twin.vision

    for name in twin.vision.__all__:
        assert getattr(twin.vision, name) is not None
    with pytest.raises(AttributeError):
        twin.vision.not_a_name  # noqa: B018
