"""Vision speeds and accuracy: stereo render time, tracker time, tracking error on clean renders.

Keys: ``render_ms_per_stereo_frame`` (both 640x480 views, median), ``tracker_ms_per_pair``
(median), ``tracker_error_median_mm`` / ``tracker_error_max_mm`` (tracked marker centre against
site ``tip_marker`` over random bends with theta up to 90 deg), ``tracker_detection_rate``.
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from twin.model.builder import build_scene_spec
from twin.params import TwinParams

__all__ = ["run"]


def run(quick: bool = False) -> dict[str, float]:
    from twin.vision.calibration import calibration_from_model
    from twin.vision.render import StereoRenderer, set_bend
    from twin.vision.tracker import TipTracker

    model = build_scene_spec(TwinParams()).compile()
    data = mujoco.MjData(model)
    calib = calibration_from_model(model)
    tracker = TipTracker(calib)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip_marker")
    n = 10 if quick else 50
    rng = np.random.default_rng(0)
    render_s, track_s, errors = [], [], []
    valid = 0
    with StereoRenderer(model) as renderer:
        renderer.render(data)  # context and shader warm-up
        for _ in range(n):
            set_bend(
                model,
                data,
                math.radians(90.0) * math.sqrt(rng.uniform()),
                rng.uniform(-1, 1) * math.pi,
            )
            t0 = time.perf_counter()
            frames = renderer.render(data)
            t1 = time.perf_counter()
            m = tracker.measure(frames)
            t2 = time.perf_counter()
            render_s.append(t1 - t0)
            track_s.append(t2 - t1)
            if m.valid:
                valid += 1
                errors.append(float(np.linalg.norm(m.tip - data.site_xpos[sid])))
    err = np.asarray(errors) * 1e3 if errors else np.zeros(1)
    return {
        "render_ms_per_stereo_frame": float(np.median(render_s) * 1e3),
        "tracker_ms_per_pair": float(np.median(track_s) * 1e3),
        "tracker_error_median_mm": float(np.median(err)),
        "tracker_error_max_mm": float(np.max(err)),
        "tracker_detection_rate": valid / n,
    }
