"""Off-screen rendering, webcam realism, video recording, framing, and the golden views.

Golden views (``tests/golden/``): PNGs of both cameras for a few named poses, with the GL renderer
string and the MuJoCo version that made them (``metadata.json``). Geometric checks always run: the
ball centre found in a fresh render must sit within 0.25 px of the one in the golden image (other
GL drivers move it by ~0.04 px, vision-hil.md 2.2) and within 0.3 px of the projected
``tip_marker`` site (measured: median 0.04 px, max 0.2 px over 160 views). Pixels must match
exactly when the GL renderer, MuJoCo and OpenCV are the golden's; otherwise only a coarse check
runs (under 0.5 % of pixels off by more than 16), which catches broken lighting or framing but,
like any global metric, not a 1-px shift of a 9-px ball (vision-hil.md 2.2): the geometric check
does that. That fallback is never silent: it warns (``GoldenStackWarning``, in pytest's warnings
summary), and with ``CATHETER_TWIN_STRICT_RENDER=1`` (set by ``.ci/run``) it fails, as does a
skipped render test (``tests/conftest.py``).

Regenerate after a deliberate change of the scene: ``CATHETER_TWIN_REGEN_GOLDEN=1 pytest
tests/test_render.py -k golden``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from twin.errors import InvalidInput, InvalidParameter
from twin.params import CAMERA_NAMES
from twin.records.video import VideoRecorder, side_by_side
from twin.vision.render import StereoRenderer, WebcamRealism, set_bend
from twin.vision.tracker import TipTracker

GOLDEN_DIR = Path(__file__).parent / "golden"
GOLDEN_POSES = {
    "straight": (0.0, 0.0),
    "xz_plus_60": (60.0, 90.0),
    "yz_minus_45": (45.0, 180.0),
    "diagonal_90": (90.0, 135.0),
}
REGEN = os.environ.get("CATHETER_TWIN_REGEN_GOLDEN") == "1"
STRICT = os.environ.get("CATHETER_TWIN_STRICT_RENDER") == "1"
GOLDEN_STACK = ("gl_renderer", "mujoco_version", "opencv_version")


class GoldenStackWarning(UserWarning):
    """The golden views were made by another GL renderer, MuJoCo or OpenCV: pixels checked coarsely."""


def _tip(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip_marker")].copy()


# ----------------------------------------------------------------------------- geometry only


def test_whole_workspace_is_framed_by_both_cameras(vision_scene):  # type: ignore[no-untyped-def]
    model, _, calib = vision_scene
    data = mujoco.MjData(model)
    r = calib.marker_diameter_m / 2.0
    bodies = [i for i in range(model.nbody) if model.body(i).name.startswith("link_")]
    for theta_deg in (0.0, 45.0, 90.0):
        for phi_deg in range(0, 360, 15):
            set_bend(model, data, math.radians(theta_deg), math.radians(phi_deg))
            tip = _tip(model, data)
            points = np.vstack([data.xpos[bodies], tip + r * np.vstack([np.eye(3), -np.eye(3)])])
            for cam in calib.cameras:
                uv = cam.project(points)
                margin = min(uv[:, 0].min(), uv[:, 1].min())
                margin = min(
                    margin, cam.width - 1 - uv[:, 0].max(), cam.height - 1 - uv[:, 1].max()
                )
                assert margin > 10, (cam.name, theta_deg, phi_deg, margin)
    tip_lateral = float(np.hypot(*tip[:2]))
    assert tip_lateral > 0.083  # theta = 90 deg reaches ~84 mm


# ----------------------------------------------------------------------------- rendering


@pytest.mark.render
def test_renders_both_views_as_bgr_uint8_at_the_requested_size(vision_scene):  # type: ignore[no-untyped-def]
    model, data, _ = vision_scene
    set_bend(model, data, 0.5, 0.3)
    for w, h in ((640, 480), (320, 240)):
        with StereoRenderer(model, width=w, height=h) as r:
            frames = r.render(data)
        assert list(frames) == list(CAMERA_NAMES)
        for img in frames.values():
            assert img.shape == (h, w, 3) and img.dtype == np.uint8
            assert np.median(img) == 255  # white backdrop fills the view
            assert img.min() < 40  # the black ball and clamp are in it


@pytest.mark.render
def test_rendering_is_deterministic_and_follows_the_state(vision_scene, stereo_renderer):  # type: ignore[no-untyped-def]
    model, data, _ = vision_scene
    set_bend(model, data, 0.8, 1.0)
    a = stereo_renderer.render(data)
    b = stereo_renderer.render(data)
    set_bend(model, data, 0.9, 1.0)
    c = stereo_renderer.render(data)
    for name in CAMERA_NAMES:
        np.testing.assert_array_equal(a[name], b[name])
        assert np.any(a[name] != c[name])


@pytest.mark.render
def test_realism_is_seeded_and_does_what_it_says(vision_scene):  # type: ignore[no-untyped-def]
    model, data, _ = vision_scene
    set_bend(model, data, 0.8, 1.0)
    realism = WebcamRealism(gain=0.7, offset_dn=10.0, blur_sigma_px=0.0, noise_std_dn=4.0)
    frames = []
    for seed in (1, 1, 2):
        with StereoRenderer(model, realism=realism, seed=seed) as r:
            frames.append(r.render(data)["cam_xz"])
    np.testing.assert_array_equal(frames[0], frames[1])
    assert np.any(frames[0] != frames[2])
    backdrop = frames[0][200:240, 20:60].astype(float)  # a patch of white backdrop
    assert backdrop.mean() == pytest.approx(0.7 * 255 + 10.0, abs=1.0)
    assert backdrop.std() == pytest.approx(4.0, rel=0.25)
    clean = side_by_side({"cam_xz": frames[0], "cam_yz": frames[0]})
    assert clean.shape == (480, 1280, 3)


def test_realism_blur_softens_edges_and_rejects_bad_values():  # type: ignore[no-untyped-def]
    img = np.full((40, 40, 3), 255, np.uint8)
    img[:, 20:] = 0
    rng = np.random.default_rng(0)
    sharp = np.abs(np.diff(img[20, :, 0].astype(int))).max()
    soft = np.abs(np.diff(WebcamRealism(blur_sigma_px=1.5).apply(img, rng)[20, :, 0].astype(int)))
    assert soft.max() < 0.5 * sharp
    with pytest.raises(InvalidParameter, match="gain"):
        WebcamRealism(gain=0.0)
    with pytest.raises(InvalidParameter, match="noise_std_dn"):
        WebcamRealism(noise_std_dn=float("nan"))


@pytest.mark.render
def test_camera_rate_renders_on_its_time_grid(vision_scene):  # type: ignore[no-untyped-def]
    model, data, _ = vision_scene
    with StereoRenderer(model, width=64, height=48, camera_rate_hz=25.0) as r:
        got = [t for t in np.arange(0.0, 0.2 - 1e-9, 0.002) if r.render_if_due(data, t) is not None]
    np.testing.assert_allclose(got, np.arange(0.0, 0.2 - 1e-9, 0.04), atol=1e-9)


@pytest.mark.render
def test_video_recorder_writes_side_by_side_mp4_and_png_frames(  # type: ignore[no-untyped-def]
    vision_scene, stereo_renderer, tmp_path
):
    """cameras.mp4 is H.264 (yuv420p, moov first) with every frame, annotated (camera, time, a
    ring on the tracked tip, "no tip" when invalid) in colours the tracker still sees through;
    the PNG frames are the raw views, bit for bit."""
    import av

    from twin.measurement import TipMeasurement
    from twin.records.video import annotate_views, frame_png_path

    model, data, calibration = vision_scene
    tracker = TipTracker(calibration)
    path = tmp_path / "run" / "video.mp4"
    raws, shots = [], []
    with VideoRecorder(path, fps=10.0, png_dir=tmp_path / "frames") as rec:
        for k in range(5):
            set_bend(model, data, 0.3 * k, 0.5)
            views = stereo_renderer.render(data)
            raw = {name: view.copy() for name, view in views.items()}
            m = tracker.measure(views, t_s=0.1 * k)
            if k == 4:
                m = TipMeasurement.invalid(0.4, "no tip: test")
            rec.write(views, t_s=0.1 * k, measurement=m)
            assert all(np.array_equal(views[n], raw[n]) for n in CAMERA_NAMES)  # not drawn on
            raws.append(raw)
            shots.append(m)
    assert all(m.valid for m in shots[:4]), [m.reason for m in shots]

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
        pictures = list(container.decode(stream))
    decoded = [f.to_ndarray(format="bgr24") for f in pictures]
    assert len(decoded) == 5 and decoded[0].shape == (480, 1280, 3)
    np.testing.assert_allclose([f.time for f in pictures], np.arange(5) / 10.0)  # 10 fps
    data_bytes = path.read_bytes()
    assert data_bytes.index(b"moov") < data_bytes.index(b"mdat")  # faststart

    pngs = sorted(p.name for p in (tmp_path / "frames").glob("*.png"))
    assert len(pngs) == 10 and pngs[0] == "cam_xz_000000.png"
    for k, raw in enumerate(raws):
        for name in CAMERA_NAMES:
            png = cv2.imread(str(frame_png_path(tmp_path / "frames", name, k)), cv2.IMREAD_COLOR)
            assert np.array_equal(png, raw[name]), f"{name} frame {k} is not the raw view"

    yy, xx = np.mgrid[0:480, 0:1280]
    for k, (raw, m) in enumerate(zip(raws, shots, strict=True)):
        plain = side_by_side(raw).astype(int)
        drawn = annotate_views(raw, t_s=0.1 * k, measurement=m).astype(int)
        changed = np.abs(drawn - plain).max(axis=2) > 40
        near_tip = np.zeros_like(changed)
        for x0, name in zip((0, 640), CAMERA_NAMES, strict=True):
            u, v = m.pixels[name] if m.valid else tracker.measure(raw, t_s=0).pixels[name]
            near = np.hypot(xx - x0 - u, yy - v) < 26
            assert changed[near].any() == m.valid, f"frame {k} {name}: tip ring drawn iff valid"
            near_tip |= near
        labels = (yy > 450) | ((yy < 35) & (not m.valid))
        assert changed[labels].any()  # camera names and times (and "no tip")
        assert not changed[~(near_tip | labels) & (np.abs(xx - 640) > 1)].any()  # nothing else
        # the video is that annotated frame, up to compression, and still tracks
        assert np.abs(decoded[k].astype(int) - drawn).mean() < 1.0
        in_video = np.abs(decoded[k].astype(int) - plain).max(axis=2) > 40
        assert in_video[labels].any() and (in_video[near_tip].any() or not m.valid)
        if m.valid:
            again = tracker.measure({"cam_xz": decoded[k][:, :640], "cam_yz": decoded[k][:, 640:]})
            assert again.valid and math.dist(again.tip_m, m.tip_m) < 5e-5
    red = decoded[4][:35].astype(int)
    assert ((red[..., 2] - red[..., 1]) > 80).any()  # the red "no tip" label


def test_video_recorder_pads_odd_sizes_and_refuses_bad_input(tmp_path):  # type: ignore[no-untyped-def]
    import av

    from twin.errors import InvalidInput

    views = {name: np.full((41, 31, 3), 255, np.uint8) for name in CAMERA_NAMES}
    with VideoRecorder(tmp_path / "odd.mp4", fps=7.5) as rec:
        rec.write(views, t_s=0.0)
        rec.write(views)
        with pytest.raises(InvalidInput, match="t_s"):
            rec.write(views, t_s=float("nan"))
        with pytest.raises(InvalidInput, match="TipMeasurement"):
            rec.write(views, measurement={"cam_xz": (1.0, 2.0)})  # type: ignore[arg-type]
        with pytest.raises(InvalidInput, match="differs"):
            rec.write({name: np.full((40, 30, 3), 255, np.uint8) for name in CAMERA_NAMES})
    with av.open(str(tmp_path / "odd.mp4")) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.width, stream.height) == ("h264", 62, 42)
        assert sum(1 for _ in container.decode(stream)) == 2
    with pytest.raises(InvalidParameter, match="fps"):
        VideoRecorder(tmp_path / "x.mp4", fps=0.0)


# ----------------------------------------------------------------------------- goldens


def golden_problems(
    actual: dict[str, np.ndarray],
    golden: dict[str, np.ndarray],
    expected_px: dict[str, tuple[float, float]],
    tracker: TipTracker,
    exact: bool,
) -> list[str]:
    """What is wrong with ``actual`` against the golden views ([] = nothing)."""
    problems = []
    for name in CAMERA_NAMES:
        a, g = actual[name], golden[name]
        if a.shape != g.shape:
            problems.append(f"{name}: shape {a.shape} != golden {g.shape}")
            continue
        diff = np.abs(a.astype(int) - g.astype(int))
        if exact and diff.max() > 0:
            problems.append(f"{name}: {int((diff.max(axis=2) > 0).sum())} pixels differ")
        if not exact and (diff.max(axis=2) > 16).mean() > 0.005:
            problems.append(f"{name}: {(diff.max(axis=2) > 16).mean():.2%} pixels off by > 16")
        ba, bg = tracker.view_blobs(name, a), tracker.view_blobs(name, g)
        if len(ba) != 1 or len(bg) != 1:
            problems.append(f"{name}: {len(ba)} balls found (golden: {len(bg)})")
            continue
        shift = math.dist(ba[0].uv, bg[0].uv)
        if shift > 0.25:
            problems.append(f"{name}: ball centre {shift:.3f} px from the golden's")
        truth = math.dist(ba[0].uv, expected_px[name])
        if truth > 0.3:
            problems.append(f"{name}: ball centre {truth:.3f} px from the projected site")
    return problems


def golden_is_exact(meta: dict, stack: dict[str, str], strict: bool = STRICT) -> bool:  # type: ignore[type-arg]
    """True when ``stack`` (renderer, MuJoCo, OpenCV) is the one that made the goldens; else warn
    (or, ``strict``, fail) naming what differs, and return False (coarse pixel check)."""
    differ = [
        f"{k} {meta.get(k)!r} -> {stack[k]!r}" for k in GOLDEN_STACK if meta.get(k) != stack[k]
    ]
    if not differ:
        return True
    message = (
        f"golden views were made with another stack ({'; '.join(differ)}): pixels are compared "
        "only coarsely. Look at fresh renders, then regenerate: CATHETER_TWIN_REGEN_GOLDEN=1 "
        "pytest tests/test_render.py -k golden"
    )
    if strict:
        pytest.fail(message)
    warnings.warn(message, GoldenStackWarning, stacklevel=2)
    return False


def _stack(renderer: StereoRenderer) -> dict[str, str]:
    return {
        "gl_renderer": renderer.gl_renderer(),
        "mujoco_version": mujoco.__version__,
        "opencv_version": cv2.__version__,
    }


@pytest.fixture(scope="module")
def golden_renders(vision_scene, stereo_renderer):  # type: ignore[no-untyped-def]
    model, data, calib = vision_scene
    out = {}
    for pose, (theta_deg, phi_deg) in GOLDEN_POSES.items():
        set_bend(model, data, math.radians(theta_deg), math.radians(phi_deg))
        tip = _tip(model, data)
        px = {c.name: tuple(float(v) for v in c.project(tip)) for c in calib.cameras}
        out[pose] = (stereo_renderer.render(data), tip, px)
    return out


def _regenerate(golden_renders, renderer: StereoRenderer) -> None:  # type: ignore[no-untyped-def]
    GOLDEN_DIR.mkdir(exist_ok=True)
    meta = {
        **_stack(renderer),
        "width": renderer.width,
        "height": renderer.height,
        "offsamples": int(renderer.model.vis.quality.offsamples),
        "poses": {},
    }
    for pose, (frames, tip, px) in golden_renders.items():
        for name, img in frames.items():
            cv2.imwrite(str(GOLDEN_DIR / f"{pose}_{name}.png"), img)
        theta_deg, phi_deg = GOLDEN_POSES[pose]
        meta["poses"][pose] = {
            "theta_deg": theta_deg,
            "phi_deg": phi_deg,
            "tip_marker_m": tip.tolist(),
            "tip_px": {k: list(v) for k, v in px.items()},
        }
    (GOLDEN_DIR / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")


def _load_golden() -> tuple[dict, dict[str, dict[str, np.ndarray]]]:  # type: ignore[type-arg]
    meta = json.loads((GOLDEN_DIR / "metadata.json").read_text())
    images = {}
    for pose in meta["poses"]:
        images[pose] = {
            n: cv2.imread(str(GOLDEN_DIR / f"{pose}_{n}.png"), cv2.IMREAD_COLOR)
            for n in CAMERA_NAMES
        }
    return meta, images


@pytest.mark.render
def test_golden_views_still_match(golden_renders, stereo_renderer, vision_scene):  # type: ignore[no-untyped-def]
    if REGEN:
        _regenerate(golden_renders, stereo_renderer)
    meta, images = _load_golden()
    assert set(meta["poses"]) == set(GOLDEN_POSES)
    exact = golden_is_exact(meta, _stack(stereo_renderer))
    tracker = TipTracker(vision_scene[2])
    for pose, (frames, tip, px) in golden_renders.items():
        # the scene itself has not moved: same site position as when the golden was made
        np.testing.assert_allclose(tip, meta["poses"][pose]["tip_marker_m"], atol=1e-9)
        problems = golden_problems(frames, images[pose], px, tracker, exact)
        assert not problems, f"{pose} ({'exact' if exact else 'coarse'}): {problems}"
        m = tracker.measure(images[pose])
        assert m.valid and np.linalg.norm(m.tip - tip) < 0.1e-3


@pytest.mark.parametrize("key", GOLDEN_STACK)
def test_goldens_from_another_stack_warn_or_fail_never_silently(key):  # type: ignore[no-untyped-def]
    meta, _ = _load_golden()
    same = {k: meta[k] for k in GOLDEN_STACK}
    assert golden_is_exact(meta, same, strict=True)
    other = dict(same, **{key: "9.9.9"})
    with pytest.warns(GoldenStackWarning, match=key):
        assert not golden_is_exact(meta, other, strict=False)
    with pytest.raises(pytest.fail.Exception, match=key):
        golden_is_exact(meta, other, strict=True)


def _shift_ball(img: np.ndarray, uv: tuple[float, float], dx: int) -> np.ndarray:
    """Move a 25 x 25 window around the ball ``dx`` pixels to the right."""
    out = img.copy()
    u, v = int(round(uv[0])), int(round(uv[1]))
    win = img[v - 12 : v + 13, u - 12 : u + 13]
    out[v - 12 : v + 13, u - 12 + dx : u + 13 + dx] = win
    return out


@pytest.mark.render
@pytest.mark.parametrize("exact", [True, False])
def test_golden_check_catches_a_one_pixel_tip_shift(golden_renders, vision_scene, exact):  # type: ignore[no-untyped-def]
    meta, images = _load_golden()
    tracker = TipTracker(vision_scene[2])
    frames, _, px = golden_renders["xz_plus_60"]
    golden = images["xz_plus_60"]
    assert not golden_problems(golden, golden, px, tracker, exact)  # the check itself passes
    shifted = dict(golden, cam_xz=_shift_ball(golden["cam_xz"], px["cam_xz"], 1))
    diff = np.abs(shifted["cam_xz"].astype(int) - golden["cam_xz"].astype(int)).max(axis=2)
    assert (diff > 16).mean() < 0.005  # too small for the pixel statistics
    problems = golden_problems(shifted, golden, px, tracker, exact)
    assert any("ball centre" in p for p in problems), problems


def test_the_noise_pool_gives_fresh_gaussian_noise_every_frame():  # type: ignore[no-untyped-def]
    """The renderer's noise comes from windows of a pool drawn once: each frame's noise is
    N(0, std) per pixel, two frames' noise at the same pixel is uncorrelated, a seed repeats."""
    from twin.vision.render import NoisePool

    flat = np.full((120, 160, 3), 128, np.uint8)
    realism = WebcamRealism(noise_std_dn=4.0)

    def frames(seed: int, n: int) -> list[np.ndarray]:
        rng = np.random.default_rng(seed)
        pool = NoisePool(rng, flat.size)
        return [realism.apply(flat, rng, pool).astype(float) - 128.0 for _ in range(n)]

    a = frames(3, 6)
    for f in a:
        assert abs(f.mean()) < 0.1 and f.std() == pytest.approx(4.0, rel=0.05)
    for f, g in zip(a, a[1:], strict=False):
        assert abs(np.corrcoef(f.ravel(), g.ravel())[0, 1]) < 0.05
    np.testing.assert_array_equal(a[2], frames(3, 6)[2])
    with pytest.raises(InvalidInput, match="noise pool"):
        NoisePool(np.random.default_rng(0), 10).window((100,), np.random.default_rng(0))
