"""The tip tracker against MuJoCo's ground truth on rendered views, and against bad images."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.errors import InvalidInput, UnknownName
from twin.kinematics import tip_to_bend
from twin.measurement import INVALID_REASONS, TipMeasurement
from twin.params import CAMERA_NAMES
from twin.vision.calibration import save_calibration
from twin.vision.render import WebcamRealism, set_bend
from twin.vision.tracker import TipTracker

pytestmark = pytest.mark.render

N_RANDOM = 42


def _poses() -> list[tuple[float, float]]:
    """Theta up to 90 deg in every direction: the 8 extreme directions, straight, 42 random."""
    rng = np.random.default_rng(20261213)
    poses = [(math.radians(90.0), k * math.pi / 4.0) for k in range(8)] + [(0.0, 0.0)]
    for _ in range(N_RANDOM):
        poses.append(
            (math.radians(90.0) * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi))
        )
    return poses


@pytest.fixture(scope="module")
def rendered(vision_scene, stereo_renderer):  # type: ignore[no-untyped-def]
    """(theta, phi, true tip_marker position, views) for every pose, rendered once."""
    model, data, _ = vision_scene
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip_marker")
    out = []
    for theta, phi in _poses():
        set_bend(model, data, theta, phi)
        out.append((theta, phi, data.site_xpos[sid].copy(), stereo_renderer.render(data)))
    return out


@pytest.fixture(scope="module")
def tracker(vision_scene):  # type: ignore[no-untyped-def]
    return TipTracker(vision_scene[2])


def _pose_views(vision_scene, renderer, theta_deg: float, phi_deg: float):  # type: ignore[no-untyped-def]
    model, data, _ = vision_scene
    set_bend(model, data, math.radians(theta_deg), math.radians(phi_deg))
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip_marker")
    return data.site_xpos[sid].copy(), renderer.render(data)


def _reason_known(m: TipMeasurement) -> bool:
    return any(m.reason.startswith(r) for r in INVALID_REASONS)


# ----------------------------------------------------------------------------- accuracy


CLEAN_MAX_MM, CLEAN_MEDIAN_MM, CLEAN_BIAS_MM = 0.07, 0.025, 0.01
"""What the tracker reaches on clean renders (2026-12-16 over the 51 poses: max 0.046 mm, median
0.015 mm, mean error vector 0.004 mm; with the capsules as 16 x 8 facets 0.055 / 0.016 / 0.005
mm), with a margin; a 0.03 mm bias breaks them."""


def _clean_render_problems(error_vectors_m: list[np.ndarray]) -> list[str]:
    errors_mm = np.linalg.norm(error_vectors_m, axis=1) * 1e3
    bias_mm = float(np.linalg.norm(np.mean(error_vectors_m, axis=0))) * 1e3
    problems = []
    if errors_mm.max() >= CLEAN_MAX_MM:
        problems.append(f"max error {errors_mm.max():.4f} mm")
    if np.median(errors_mm) >= CLEAN_MEDIAN_MM:
        problems.append(f"median error {np.median(errors_mm):.4f} mm")
    if bias_mm >= CLEAN_BIAS_MM:
        problems.append(f"mean error vector {bias_mm:.4f} mm")
    return problems


def test_tracks_every_clean_render_to_what_the_tracker_achieves(rendered, tracker):  # type: ignore[no-untyped-def]
    vectors, theta_errors = [], []
    for theta, phi, truth, views in rendered:
        m = tracker.measure(views)
        assert m.valid, f"theta {math.degrees(theta):.1f} phi {math.degrees(phi):.1f}: {m.reason}"
        vectors.append(m.tip - truth)
        theta_errors.append(abs(m.theta_rad - theta))
        if theta > math.radians(5.0):
            dphi = math.remainder(m.phi_rad - phi, 2.0 * math.pi)
            assert abs(dphi) < math.radians(0.5)
    assert len(vectors) >= 50
    assert not _clean_render_problems(vectors)
    assert math.degrees(max(theta_errors)) < 0.2


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_planted_bias_of_0p03_mm_fails_the_accuracy_bars(rendered, tracker, axis):  # type: ignore[no-untyped-def]
    offset = np.zeros(3)
    offset[axis] = 0.03e-3
    vectors = [tracker.measure(views).tip + offset - truth for _, _, truth, views in rendered]
    assert _clean_render_problems(vectors)


def test_reported_pixels_are_the_projected_marker_centre(rendered, tracker, vision_scene):  # type: ignore[no-untyped-def]
    calib = vision_scene[2]
    for _, _, truth, views in rendered[:12]:
        m = tracker.measure(views)
        for cam in calib.cameras:
            assert np.linalg.norm(np.subtract(m.pixels[cam.name], cam.project(truth))) < 0.3
        assert m.reprojection_px < 0.3


def test_with_webcam_realism_error_stays_below_0p3_mm_and_failures_are_flagged(rendered, tracker):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    valid = 0
    for _, _, truth, views in rendered:
        realism = WebcamRealism(
            gain=float(rng.uniform(0.6, 1.1)),
            offset_dn=float(rng.uniform(0.0, 15.0)),
            blur_sigma_px=float(rng.uniform(0.3, 1.3)),
            noise_std_dn=float(rng.uniform(1.0, 6.0)),
        )
        noisy = {k: realism.apply(v, rng) for k, v in views.items()}
        m = tracker.measure(noisy)
        if m.valid:
            valid += 1
            assert np.linalg.norm(m.tip - truth) < 0.3e-3
        else:
            assert _reason_known(m), m.reason
    assert valid >= 0.9 * len(rendered)


def test_grey_input_gives_the_same_measurement_as_bgr(rendered, tracker):  # type: ignore[no-untyped-def]
    _, _, _, views = rendered[10]
    grey = {k: cv2.cvtColor(v, cv2.COLOR_BGR2GRAY) for k, v in views.items()}
    a, b = tracker.measure(views), tracker.measure(grey)
    assert a.valid and b.valid
    np.testing.assert_allclose(a.tip_m, b.tip_m, atol=1e-12)


def test_pair_as_a_sequence_equals_the_dict_form(rendered, tracker):  # type: ignore[no-untyped-def]
    _, _, _, views = rendered[3]
    a = tracker.measure(views, t_s=1.5)
    b = tracker.measure((views["cam_xz"], views["cam_yz"]), t_s=1.5)
    assert a == b and a.t_s == 1.5


# ----------------------------------------------------------------------------- robustness


@pytest.fixture(scope="module")
def bent(vision_scene, stereo_renderer):  # type: ignore[no-untyped-def]
    """A bent pose and its views: theta 60, phi 30 deg."""
    return _pose_views(vision_scene, stereo_renderer, 60.0, 30.0)


def _paint_disc(img: np.ndarray, uv, radius: float, value: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    out = img.copy()
    shift = 4
    centre = (int(round(uv[0] * (1 << shift))), int(round(uv[1] * (1 << shift))))
    cv2.circle(out, centre, int(round(radius * (1 << shift))), (value,) * 3, -1, cv2.LINE_AA, shift)
    return out


def _apparent_radius(calib, name: str, point) -> float:  # type: ignore[no-untyped-def]
    cam = calib.camera(name)
    return cam.K[0, 0] * calib.marker_diameter_m / 2.0 / float(cam.depth(point))


def test_no_tip_in_a_view_is_invalid_with_a_reason(bent, tracker, vision_scene):  # type: ignore[no-untyped-def]
    truth, views = bent
    calib = vision_scene[2]
    uv = calib.camera("cam_yz").project(truth)
    hidden = dict(views, cam_yz=_paint_disc(views["cam_yz"], uv, 12.0, 255))
    m = tracker.measure(hidden)
    assert not m.valid and m.reason.startswith("no tip")
    assert m.tip_m == (0.0, 0.0, 0.0)


def test_a_second_dark_blob_in_one_view_does_not_move_the_answer(bent, tracker, vision_scene):  # type: ignore[no-untyped-def]
    truth, views = bent
    calib = vision_scene[2]
    r = _apparent_radius(calib, "cam_xz", truth)
    cluttered = dict(views, cam_xz=_paint_disc(views["cam_xz"], (420.0, 180.0), r, 10))
    m = tracker.measure(cluttered)
    assert m.valid, m.reason
    assert np.linalg.norm(m.tip - truth) < 0.1e-3


def test_a_second_ball_seen_by_both_cameras_is_ambiguous_unless_history_decides(  # type: ignore[no-untyped-def]
    bent, tracker, vision_scene
):
    truth, views = bent
    calib = vision_scene[2]
    decoy = truth + np.array([-0.03, -0.025, 0.01])  # another ball in the workspace
    fake = {}
    for name in CAMERA_NAMES:
        uv = calib.camera(name).project(decoy)
        fake[name] = _paint_disc(views[name], uv, _apparent_radius(calib, name, decoy), 8)
    m = tracker.measure(fake)
    assert not m.valid and m.reason.startswith("ambiguous blobs")
    previous = TipMeasurement(t_s=0.0, valid=True, tip_m=tuple(truth + 0.002))
    m2 = tracker.measure(fake, previous=previous)
    assert m2.valid and np.linalg.norm(m2.tip - truth) < 0.1e-3


def test_a_blob_of_the_wrong_size_is_not_taken_for_the_ball(bent, tracker, vision_scene):  # type: ignore[no-untyped-def]
    truth, views = bent
    calib = vision_scene[2]
    decoy = truth + np.array([-0.03, -0.025, 0.01])
    fake = {}
    for name in CAMERA_NAMES:
        cam = calib.camera(name)
        fake[name] = _paint_disc(
            _paint_disc(views[name], cam.project(truth), 14.0, 255),  # hide the real ball
            cam.project(decoy),
            2.0 * _apparent_radius(calib, name, decoy),  # a 6.8 mm ball, not the 3.4 mm marker
            8,
        )
    m = tracker.measure(fake)
    assert not m.valid and _reason_known(m), m.reason


@pytest.mark.parametrize("fraction", [0.5, 0.75])
def test_half_occluded_marker_is_flagged_or_still_right(bent, tracker, vision_scene, fraction):  # type: ignore[no-untyped-def]
    truth, views = bent
    calib = vision_scene[2]
    u, v = calib.camera("cam_xz").project(truth)
    r = _apparent_radius(calib, "cam_xz", truth)
    img = views["cam_xz"].copy()
    cut = int(round(v - r + 2.0 * r * (1.0 - fraction)))  # white card over the lower part
    img[cut : int(v + r + 4), int(u - r - 4) : int(u + r + 5)] = 255
    m = tracker.measure(dict(views, cam_xz=img))
    if fraction >= 0.75:
        assert not m.valid and _reason_known(m), m.reason
    elif m.valid:
        assert np.linalg.norm(m.tip - truth) < 0.3e-3
    else:
        assert _reason_known(m)


@pytest.mark.parametrize("gain", [0.45, 0.7, 1.3])
def test_gain_change_keeps_accuracy(bent, tracker, gain):  # type: ignore[no-untyped-def]
    truth, views = bent
    rng = np.random.default_rng(0)
    changed = {k: WebcamRealism(gain=gain).apply(v, rng) for k, v in views.items()}
    m = tracker.measure(changed)
    assert m.valid, m.reason
    assert np.linalg.norm(m.tip - truth) < 0.1e-3


def test_a_dark_frame_is_invalid(bent, tracker):  # type: ignore[no-untyped-def]
    _, views = bent
    rng = np.random.default_rng(0)
    dark = {k: WebcamRealism(gain=0.1).apply(v, rng) for k, v in views.items()}
    m = tracker.measure(dark)
    assert not m.valid and "too dark" in m.reason


def test_swapped_views_are_invalid_even_where_geometry_cannot_tell(  # type: ignore[no-untyped-def]
    vision_scene, stereo_renderer, tracker
):
    # on the diagonal x = -y the rig is mirror-symmetric: swapped views triangulate consistently
    _, views = _pose_views(vision_scene, stereo_renderer, 60.0, -45.0)
    assert tracker.measure(views).valid
    m = tracker.measure({"cam_xz": views["cam_yz"], "cam_yz": views["cam_xz"]})
    assert not m.valid and "swapped" in m.reason


def test_wrong_image_size_type_or_camera_name_raise_clear_errors(bent, tracker):  # type: ignore[no-untyped-def]
    _, views = bent
    small = cv2.resize(views["cam_xz"], (320, 240))
    with pytest.raises(InvalidInput, match="320x240.*640x480"):
        tracker.measure(dict(views, cam_xz=small))
    with pytest.raises(InvalidInput, match="dtype"):
        tracker.measure(dict(views, cam_xz=views["cam_xz"].astype(np.int32)))
    with pytest.raises(UnknownName, match="cam_zz"):
        tracker.measure({"cam_xz": views["cam_xz"], "cam_zz": views["cam_yz"]})
    with pytest.raises(InvalidInput, match="pair"):
        tracker.measure([views["cam_xz"]])


@settings(max_examples=25, deadline=None)
@given(
    blobs=st.lists(
        st.tuples(st.floats(0, 639), st.floats(0, 479), st.floats(1.0, 40.0), st.integers(0, 200)),
        max_size=6,
    ),
    background=st.integers(0, 255),
)
def test_arbitrary_dark_blobs_never_raise_or_give_nan(blobs, background, vision_scene):  # type: ignore[no-untyped-def]
    tracker = TipTracker(vision_scene[2])
    img = np.full((480, 640, 3), background, dtype=np.uint8)
    for u, v, r, value in blobs:
        img = _paint_disc(img, (u, v), r, value)
    m = tracker.measure((img, img[:, ::-1].copy()))
    assert isinstance(m, TipMeasurement)
    assert all(math.isfinite(x) for x in (*m.tip_m, m.theta_rad, m.phi_rad, m.reprojection_px))
    if not m.valid:
        assert _reason_known(m), m.reason


# ----------------------------------------------------------------------------- CLI


def test_track_cli_prints_the_measurement_as_json(bent, vision_scene, tmp_path):  # type: ignore[no-untyped-def]
    truth, views = bent
    calib_path = tmp_path / "calib.json"
    save_calibration(vision_scene[2], calib_path)
    cv2.imwrite(str(tmp_path / "a.png"), views["cam_xz"])
    cv2.imwrite(str(tmp_path / "b.png"), views["cam_yz"])
    cmd = [sys.executable, "-m", "twin.app.cli", "track", "--calib", str(calib_path)]
    cmd += ["--xz", str(tmp_path / "a.png"), "--yz", str(tmp_path / "b.png"), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert set(report) == {"valid", "tip_m", "theta_deg", "phi_deg", "reprojection_px", "reason"}
    assert report["valid"] is True
    assert np.linalg.norm(np.subtract(report["tip_m"], truth)) < 0.1e-3
    theta, phi = tip_to_bend(truth, vision_scene[2].tube_length_m)
    assert abs(report["theta_deg"] - math.degrees(theta)) < 0.2
    # swapped images: exit 1 and the reason
    cmd[cmd.index("--xz") + 1], cmd[cmd.index("--yz") + 1] = (
        cmd[cmd.index("--yz") + 1],
        cmd[cmd.index("--xz") + 1],
    )
    bad = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and json.loads(bad.stdout)["valid"] is False
