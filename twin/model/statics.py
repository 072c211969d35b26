"""Static checks of the chain against the constant-curvature arc (thesis 2.1-2.9, Fig 2.10).

A constant tension P on one tendon gives a uniform moment M = a P, so the analytic arc has
theta = P a L / (E I) (thesis 2.8). :func:`settle` drives the scene's tendon motors with fixed
tensions until the chain is at rest; :func:`arc_check` compares the settled tips with the arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from twin import kinematics
from twin.errors import PhysicsError
from twin.model.builder import compile_scene
from twin.model.physics import check_state
from twin.params import TENDON_NAMES, TwinParams, tendon_index

__all__ = ["ArcResult", "settle", "tension_for_angle", "arc_check", "BEND_PHI_RAD"]

BEND_PHI_RAD = {"xz+": math.pi / 2, "xz-": -math.pi / 2, "yz+": 0.0, "yz-": math.pi}
"""phi of the bend each tendon produces alone (xz+ bends towards +x: theta_xz > 0)."""


def tension_for_angle(params: TwinParams, theta_rad: float) -> float:
    """The tendon tension [N] that bends the tube to ``theta_rad``: P = theta E I / (a L) (2.8)."""
    return (
        theta_rad
        * params.tube.bending_stiffness_nm2
        / (params.tendon.offset_m * params.tube.length_m)
    )


def settle(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tensions_n: np.ndarray,
    *,
    tol_rad_s: float = 1e-9,
    max_time_s: float = 20.0,
) -> None:
    """Hold ``tensions_n`` (tendon order) on the motors from the current state until at rest."""
    data.ctrl[:] = np.asarray(tensions_n, dtype=float)
    chunk = max(1, int(round(0.1 / model.opt.timestep)))
    while data.time < max_time_s:
        mujoco.mj_step(model, data, chunk)
        check_state(model, data)
        if np.max(np.abs(data.qvel)) < tol_rad_s:
            return
    raise PhysicsError(
        f"chain did not settle within {max_time_s} s (|qvel| = "
        f"{np.max(np.abs(data.qvel)):.3g} rad/s)"
    )


@dataclass(frozen=True)
class ArcResult:
    tendon: str
    theta_target_deg: float
    tension_n: float
    tip_m: tuple[float, float, float]
    tip_arc_m: tuple[float, float, float]
    tip_error_m: float
    tip_error_percent_l: float
    theta_deg: float
    tendon_length_change_m: tuple[float, float, float, float]
    orientation: str


def arc_check(
    params: TwinParams,
    angles_deg: tuple[float, ...] = (15.0, 45.0, 90.0),
    tendons: tuple[str, ...] = TENDON_NAMES,
    *,
    orientation: str = "none",
) -> list[ArcResult]:
    """Settle each tendon at the tension of each analytic angle; compare with the arc.

    Args:
        orientation: The rig's orientation to gravity to settle in (``rig.orientation``):
            ``"none"`` by default, since the analytic arc (2.8) has no weight; pass
            ``params.rig.orientation`` for the parameters' own (tip-up: 47.2 deg instead of
            45.0 deg at the 45 deg tension).
    """
    params = params.replace(rig={"orientation": orientation})
    model = compile_scene(params)
    data = mujoco.MjData(model)
    length = params.tube.length_m
    tip_site = model.site("tip").id
    results = []
    for tendon in tendons:
        index = tendon_index(tendon)
        for deg in angles_deg:
            mujoco.mj_resetData(model, data)
            mujoco.mj_forward(model, data)
            straight = data.ten_length.copy()
            tensions = np.zeros(4)
            tensions[index] = tension_for_angle(params, math.radians(deg))
            settle(model, data, tensions)
            tip = data.site_xpos[tip_site].copy()
            arc = kinematics.tip_position(math.radians(deg), BEND_PHI_RAD[tendon], length)
            err = float(np.linalg.norm(tip - arc))
            theta, _ = kinematics.tip_to_bend(tip, length)
            results.append(
                ArcResult(
                    tendon=tendon,
                    theta_target_deg=deg,
                    tension_n=float(tensions[index]),
                    tip_m=tuple(tip),
                    tip_arc_m=tuple(arc),
                    tip_error_m=err,
                    tip_error_percent_l=100.0 * err / length,
                    theta_deg=math.degrees(float(theta)),
                    tendon_length_change_m=tuple(data.ten_length - straight),
                    orientation=orientation,
                )
            )
    return results
