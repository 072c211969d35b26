"""Camera sources for hardware runs: a recorded video, a PNG folder, webcams (error paths here)."""

from __future__ import annotations

import pytest

from twin.app.compose import run_on_twin
from twin.errors import HardwareError, InvalidInput
from twin.io.cameras import OpenCVCameras, PngFolderCameras, VideoFileCameras, camera_source
from twin.io.twin_backend import TwinBackend
from twin.params import CAMERA_NAMES, load_params
from twin.run.scenarios import step_scenario
from twin.vision.tracker import TipTracker

PARAMS = load_params()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("cams") / "run"
    run_on_twin(
        step_scenario(40.0, 30.0, duration_s=2.0),
        PARAMS,
        out,
        "pi",
        sensor="camera",
        save_frames=True,
    )
    return out


@pytest.mark.render
@pytest.mark.parametrize("kind", ["png", "file"])
def test_recorded_frames_come_back_at_the_camera_rate_and_track(recorded, kind):
    source = camera_source(
        f"png:{recorded / 'frames'}" if kind == "png" else f"file:{recorded / 'cameras.mp4'}"
    )
    assert isinstance(source, PngFolderCameras if kind == "png" else VideoFileCameras)
    tracker = TipTracker(TwinBackend(PARAMS).calibration())
    source.open()
    got = []
    for k in range(50):  # 1 s of control periods at 50 Hz
        frames = source.grab(k * 0.02)
        if frames is not None:
            assert set(frames) == set(CAMERA_NAMES) and frames["cam_xz"].shape == (480, 640, 3)
            got.append(tracker.measure(frames, t_s=k * 0.02))
    source.close()
    assert len(got) == 5  # 5 Hz
    assert all(m.valid for m in got), [m.reason for m in got]


def test_camera_specs_and_missing_devices_give_clear_errors(tmp_path):
    assert camera_source("rendered") is None
    assert isinstance(camera_source("opencv:0,1"), OpenCVCameras)
    for bad in ("opencv:0", "webcam", "file:", "png"):
        with pytest.raises(InvalidInput):
            camera_source(bad)
    with pytest.raises(InvalidInput, match="does not exist"):
        VideoFileCameras(tmp_path / "none.mp4").open()
    with pytest.raises(InvalidInput, match="cam_xz_000000.png"):
        PngFolderCameras(tmp_path).open()
    with pytest.raises(HardwareError, match="cannot be opened"):
        OpenCVCameras((str(tmp_path / "no-such-device"), str(tmp_path / "no-such-device"))).open()
