"""Tip targeting on the twin: the IK solver built from the parameters, and the ``ablation-path``
scenario (thesis 4.5.2, Fig 4.18: the tip visits points marked on the atrial wall).

Composition: the solver (``controllers.ik``) solves on the twin's own MuJoCo chain
(``twin.model.builder``); the scenario turns each target into a (theta, phi) reference held for the
point's dwell time, which the chosen controller follows through the chosen sensor.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from twin.errors import InvalidInput
from twin.params import TwinParams
from twin.run.scenarios import Scenario, register_scenario
from twin.run.tables import THETA_REACHABLE_DEG, read_points_csv

__all__ = [
    "make_ik",
    "default_ablation_points",
    "ablation_path_scenario",
    "FIRST_DWELL_S",
    "DWELL_S",
]

FIRST_DWELL_S = 25.0
"""Dwell on the first point [s]: the bend from straight (a 45 deg step settles in ~10 s)."""
DWELL_S = 15.0
"""Dwell on every later point [s] (the points of the default path are ~45 deg of phi apart)."""
DEFAULT_PATH_THETA_DEG = 45.0
"""The default path's bend: the thesis circle, theta 45 deg (Fig 4.18)."""
DEFAULT_PATH_POINTS = 8


def make_ik(params: TwinParams, segments: int = 1):  # type: ignore[no-untyped-def]
    """A :class:`controllers.ik.CatheterIK` on the twin's chain; theta_max = the thesis' 90 deg."""
    from controllers.ik import CatheterIK
    from twin.model.builder import build_catheter_spec

    return CatheterIK(build_catheter_spec(params, segments), math.radians(THETA_REACHABLE_DEG))


def default_ablation_points(params: TwinParams) -> np.ndarray:
    """Eight points on a circle in the plane in front of the catheter: the tips of theta 45 deg at
    phi = 0, 45, ..., 315 deg (the thesis circle, Fig 4.18), on the twin's own chain."""
    ik = make_ik(params)
    theta = math.radians(DEFAULT_PATH_THETA_DEG)
    phis = np.radians(np.arange(DEFAULT_PATH_POINTS) * 360.0 / DEFAULT_PATH_POINTS)
    return np.array([ik.tip_for(((theta, float(phi)),)) for phi in phis])


def ablation_path_scenario(
    params: TwinParams,
    points_path: Path | None = None,
    duration_s: float | None = None,
) -> Scenario:
    """Visit tip targets in order: each one solved by the IK, its (theta, phi) held for its dwell.

    Args:
        params: The run's parameters (the IK solves on their chain).
        points_path: CSV ``x_m, y_m, z_m[, dwell_s]`` in the base frame; default: the circle of
            :func:`default_ablation_points`.
        duration_s: Cut the path short (default: the sum of the dwells).

    Raises:
        InvalidInput: a malformed file, or a point the catheter cannot reach (named, with the
            nearest reachable point).
    """
    if points_path is None:
        points, dwell = default_ablation_points(params), None
        source = f"default circle, theta {DEFAULT_PATH_THETA_DEG:g} deg"
    else:
        points, dwell = read_points_csv(points_path)
        source = str(points_path)
    if dwell is None:
        dwell = np.array([FIRST_DWELL_S] + [DWELL_S] * (len(points) - 1))
    ik = make_ik(params)
    bends: list[tuple[float, float]] = []
    for k, point in enumerate(points):
        result = ik.solve(point)
        if not result.reachable:
            near = ", ".join(f"{v:.4f}" for v in result.tip_m)
            raise InvalidInput(
                f"point {k + 1} ({', '.join(f'{v:.4f}' for v in point)}) m is not reachable: "
                f"{result.reason}; nearest reachable ({near}) m, "
                f"{result.residual_m * 1e3:.1f} mm away"
            )
        bends.append(result.bends_rad[0])
    ends = np.cumsum(dwell)
    starts = np.concatenate([[0.0], ends[:-1]])
    windows = tuple((float(a), float(b)) for a, b in zip(starts, ends, strict=True))

    def reference_at(t: float) -> tuple[float, float]:
        k = min(int(np.searchsorted(ends, t, side="right")), len(bends) - 1)
        return bends[k]

    total = float(ends[-1])
    scenario = Scenario(
        name="ablation-path",
        duration_s=total if duration_s is None else duration_s,
        reference_at=reference_at,
        description=f"tip visits {len(points)} points ({source}) through the IK",
        options={"points": len(points)},
        targets_m=tuple((float(x), float(y), float(z)) for x, y, z in points),
        target_windows_s=windows,
    )
    if duration_s is not None:  # keep only the targets whose windows end within the run
        kept = [k for k, (_, t1) in enumerate(windows) if t1 <= duration_s + 1e-9]
        if not kept:
            raise InvalidInput(f"--duration {duration_s} s ends before the first point's dwell")
        scenario = Scenario(
            **{
                **scenario.__dict__,
                "targets_m": tuple(scenario.targets_m[k] for k in kept),  # type: ignore[index]
                "target_windows_s": tuple(windows[k] for k in kept),
            }
        )
    return scenario


register_scenario(
    "ablation-path",
    "closed-loop",
    "the tip visits 3-D points (--points x_m, y_m, z_m[, dwell_s]) through the IK; default: "
    "8 points on the thesis circle",
    ("points_path", "duration_s"),
    build=ablation_path_scenario,
    needs_params=True,
)
