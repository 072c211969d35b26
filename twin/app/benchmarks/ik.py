"""Time per inverse-kinematics solve (mink on the one-segment chain), over random reachable targets.

Keys: ``ik_solve_ms_p50`` / ``ik_solve_ms_p99`` (wall time of ``CatheterIK.solve``),
``ik_targets``, and ``ik_max_residual_mm`` (how far the worst solve stayed from its target).
"""

from __future__ import annotations

import math

import numpy as np

from twin.app.targeting import make_ik
from twin.params import TwinParams
from twin.run.tables import THETA_REACHABLE_DEG

__all__ = ["run"]


def run(quick: bool = False) -> dict[str, float]:
    ik = make_ik(TwinParams())
    rng = np.random.default_rng(0)
    n = 50 if quick else 200
    seconds, residuals = [], []
    for _ in range(n):
        theta = math.radians(rng.uniform(0.5, THETA_REACHABLE_DEG - 0.5))
        phi = rng.uniform(-math.pi, math.pi)
        result = ik.solve(ik.tip_for(((theta, phi),)))
        seconds.append(result.seconds)
        residuals.append(result.residual_m)
    return {
        "ik_solve_ms_p50": float(np.percentile(seconds, 50) * 1e3),
        "ik_solve_ms_p99": float(np.percentile(seconds, 99) * 1e3),
        "ik_targets": float(n),
        "ik_max_residual_mm": float(max(residuals) * 1e3),
    }
