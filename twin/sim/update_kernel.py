"""The Twin's per-update arithmetic around the HRNN solve, compiled (numba).

:meth:`twin.sim.catheter.Twin.step` runs an HRNN update every ``loop.hrnn_update_steps``
physics steps. Around the load-line solve (:class:`twin.sma.coupling.ImplicitSeriesUpdate`) each
update reads the tendons off MuJoCo, decides whether the network moves, and writes the tendon
springs back; done in numpy on four-element vectors that was two thirds of the update's Python
cost (docs/decisions.md 2026-12-20, "The update's glue compiled"). Two calls:

* :func:`begin_update`: the present tendon lengths and strains (thesis 2.9), the stress of the
  kept linearisation at them (3.19, 3.23), the hold check, and, when the network moves, the number
  of temperature sub-steps and the taut tendons' springs for the load line's slope (the Twin then
  calls :func:`twin.sma.load_line_kernel.load_line_compliance`); when it holds, the coupling is
  written here;
* :func:`write_coupling`: the linearisation (C, X) into MuJoCo, as the tendon's own spring
  (stiffness k = A / (C L), deadband [l_straight - L, l_straight - L (eps_p - X)]) or as the motor
  tension max(0, (eps - X) / C) A.

The arithmetic is the numpy code it replaced, operation by operation, except the two matrix
products (the tendon Jacobian times the joint speeds, P = J D^-1 J^T), which sum in their own
order: within a few ulps (``tests/test_sim.py`` holds the Twin to the loop as first written).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["begin_update", "write_coupling"]


@numba.njit(cache=True, nogil=True)
def write_coupling(  # noqa: PLR0913 (MuJoCo's arrays and the linearisation, no wrapper)
    spring: bool,
    c: np.ndarray,
    x: np.ndarray,
    strain: np.ndarray,
    prestrain: np.ndarray,
    straight_length_m: np.ndarray,
    length_m: float,
    area_m2: float,
    slack_floor_m: np.ndarray,
    write_floor: bool,
    stiffness: np.ndarray,
    lengthspring: np.ndarray,
    ctrl: np.ndarray,
) -> None:
    """Write the coupling of linearisation (C, X) at ``strain`` into MuJoCo's arrays.

    Spring coupling: ``stiffness`` k = A / (C L) and ``lengthspring[:, 1]`` l_rest = l_straight
    - L (eps_p - X), ``lengthspring[:, 0]`` the slack floor l_straight - L when ``write_floor``
    (nothing else writes it within one step). Motor coupling: ``ctrl`` max(0, (eps - X) / C) A.
    """
    for i in range(c.shape[0]):
        if spring:
            stiffness[i] = area_m2 / (c[i] * length_m)
            lengthspring[i, 1] = straight_length_m[i] - (prestrain[i] - x[i]) * length_m
            if write_floor:
                lengthspring[i, 0] = slack_floor_m[i]
        else:
            sigma = (strain[i] - x[i]) / c[i]
            ctrl[i] = (sigma if not sigma < 0.0 else 0.0) * area_m2


@numba.njit(cache=True, nogil=True)
def begin_update(  # noqa: PLR0913 (MuJoCo's arrays, the loop's state and its outputs)
    temperature_k: np.ndarray,
    previous_k: np.ndarray,
    ten_length: np.ndarray,
    jacobian: np.ndarray,
    qvel: np.ndarray,
    h_s: float,
    prestrain: np.ndarray,
    straight_length_m: np.ndarray,
    length_m: float,
    area_m2: float,
    c: np.ndarray,
    x: np.ndarray,
    stress_pa: np.ndarray,
    hold_k: float,
    hold_pa: float,
    max_step_k: float,
    spring: bool,
    coupling_stale: bool,
    slack_floor_m: np.ndarray,
    stiffness: np.ndarray,
    lengthspring: np.ndarray,
    ctrl: np.ndarray,
    length_out: np.ndarray,
    strain_out: np.ndarray,
    predictor_out: np.ndarray,
    taut_stiffness_out: np.ndarray,
) -> int:
    """The start of one HRNN update; returns its number of temperature sub-steps, 0 to hold.

    ``length_out`` gets the present tendon lengths. ``mj_step`` leaves ``ten_length`` (and
    ``ten_J``) at the positions the step started from, one physics step stale: q(k+1) = q(k) + h
    v(k+1) for hinges, so the present length is l(k) + h J(k) v(k+1), exact to second order in
    the step (3e-11 strain at h = 5 ms while the tip swings; recomputing with ``mj_tendon`` costs
    half an ``mj_step``, docs/decisions.md); valid only straight after a step. ``strain_out``
    gets eps = eps_p + (l - l_straight) / L (2.9), ``predictor_out`` sigma = max(0, (eps - X) /
    C) of the kept linearisation (3.19, 3.23). The network holds while the temperature moved less than
    ``hold_k`` since its last update and sigma less than ``hold_pa`` from ``stress_pa``; then the
    coupling is rewritten (:func:`write_coupling`) if ``coupling_stale`` or motor-coupled.
    Otherwise the update takes ceil(|dT|max / ``max_step_k``) sub-steps (at least one) and
    ``taut_stiffness_out`` gets the springs of the taut tendons (zero where slack or
    motor-coupled), for the load line's slope (:func:`twin.sma.load_line_kernel.
    load_line_compliance`, called by the Twin: a compiled function that called it would keep a
    stale copy in numba's cache when that file changes).
    """
    n = ten_length.shape[0]
    d_temperature = 0.0
    d_stress = 0.0
    for i in range(n):
        speed = 0.0
        for d in range(qvel.shape[0]):
            speed += jacobian[i, d] * qvel[d]
        length = ten_length[i] + h_s * speed
        length_out[i] = length
        eps = prestrain[i] + (length - straight_length_m[i]) / length_m
        strain_out[i] = eps
        sigma = (eps - x[i]) / c[i]
        sigma = sigma if not sigma < 0.0 else 0.0
        predictor_out[i] = sigma
        moved_k = abs(temperature_k[i] - previous_k[i])
        moved_pa = abs(sigma - stress_pa[i])
        d_temperature = d_temperature if moved_k <= d_temperature else moved_k  # NaN propagates
        d_stress = d_stress if moved_pa <= d_stress else moved_pa
    if d_temperature < hold_k and d_stress < hold_pa:
        # inputs unchanged: the network holds ((3.12) moves a sigmoid neuron on at a held input)
        if coupling_stale or not spring:
            write_coupling(
                spring, c, x, strain_out, prestrain, straight_length_m, length_m, area_m2,
                slack_floor_m, coupling_stale, stiffness, lengthspring, ctrl,
            )  # fmt: skip
        return 0
    for i in range(n):
        taut_stiffness_out[i] = stiffness[i] if spring and predictor_out[i] > 0.0 else 0.0
    if not math.isfinite(d_temperature):
        return 1
    return max(1, math.ceil(d_temperature / max_step_k))
