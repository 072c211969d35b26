"""Time per control step of the HRNN feed-forward controller (thesis 4.3) on the packaged models.

The controller closes the loop on its own xz model (the model as the plant, thesis 4.4) for a
0 -> 50 deg planar step: every period runs the observer G and a slice of the look-ahead G^-1.
Keys: ``hrnn_ff_ms_p50`` / ``hrnn_ff_ms_p99`` / ``hrnn_ff_ms_max`` (wall time of one
``HrnnFeedForwardController.update``, both planes), ``hrnn_ff_periods``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from controllers.hrnn_ff import HrnnFeedForwardController
from twin.app.plane_models import load_plane_models
from twin.measurement import Reference, TipMeasurement
from twin.params import TwinParams
from twin.thermal.twolag import TwoLagThermal

__all__ = ["run"]


def run(quick: bool = False) -> dict[str, float]:
    params = TwinParams()
    models = load_plane_models(params)
    ctrl = HrnnFeedForwardController(models, params.thermal)
    ts = params.loop.control_period_s
    ambient = params.thermal.ambient_temperature_k
    plant = models["xz"].stepper()
    plant.install(ambient, ambient)
    thermal = TwoLagThermal(params.thermal, 2)
    reference = Reference(math.radians(50.0), math.radians(90.0))
    seconds = []
    n = round((10.0 if quick else 40.0) / ts)
    for k in range(n):
        t = k * ts
        start = time.perf_counter()
        duty = ctrl.update(t, TipMeasurement.invalid(t, "feed-forward"), reference)
        seconds.append(time.perf_counter() - start)
        thermal.step_duty(duty[:2], ts)
        plant.advance(*(float(v) for v in thermal.temperature_k))
    ms = np.asarray(seconds) * 1e3
    return {
        "hrnn_ff_ms_p50": float(np.percentile(ms, 50)),
        "hrnn_ff_ms_p99": float(np.percentile(ms, 99)),
        "hrnn_ff_ms_max": float(ms.max()),
        "hrnn_ff_periods": float(n),
    }
