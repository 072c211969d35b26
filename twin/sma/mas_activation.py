"""Where the MAS wells must vanish so that the thermally activated plateaus sit at sigma_M, sigma_A.

In the MAS model (:mod:`twin.sma.mas`) a phase is left at the rate
``p = exp(-V dG / (k_B T)) / tau``; its barrier ``dG`` vanishes where its well disappears, at the
landscape's break stress. A loading at a finite rate does not wait for that: on a strain-driven
plateau the stress settles where the transformation keeps pace with the imposed strain, i.e. a
barrier of a few ``k_B T / V`` short of the break stress (at V = 5e-23 m^3 and 0.01 /s, ~1.1 MPa:
reverse plateaus 191.1 / 226.1 MPa at 85 / 95 C for break stresses at 190 / 225 MPa). The
measured plateaus are the thesis' numbers, so the break stresses lie beyond them by the offsets
computed here: the landscape is calibrated, at a stated loading, to its own measurement.

Near a break stress both barriers are exact quadratics of the five-parabola energy
(equations.md 1.2; ``k`` the connector's curvature, ``|k| = (s_A - s_M) / (eps_M - eps_A)``):

    dG_+A(sigma) = (sigma - s_M)^2 (1/|k| + 1/E_M) / 2      (M+ -> A, sigma >= s_M)
    dG_A+(sigma) = (s_A - sigma)^2 (1/|k| + 1/E_A) / 2      (A -> M+, sigma <= s_A)

On the plateau of a loop at strain rate ``eps_dot`` the phase fraction moves at
``eps_dot / (eps_T + sigma (1/E_M - 1/E_A))`` (2.14 at constant stress), and at half transformation
(the middle of the plateau, where :func:`twin.sma.mas.loop_plateaus` reads it) half the wire is
the phase being left: ``p(sigma) / 2`` equals that rate. So the barrier at the plateau is

    dG* = (k_B T / V) ln(tau^-1 (eps_T + sigma (1/E_M - 1/E_A)) / (2 eps_dot))

and ``s_M = sigma_M - d_M``, ``s_A = sigma_A + d_A`` with ``d = sqrt(2 dG* / (1/|k| + 1/E))``.
``|k|`` depends on ``d_M + d_A`` (by ~2 MPa in 60 MPa), so the two are found by a fixed-point
iteration that contracts by ~0.02 a step. Measured (:func:`twin.sma.mas.measured_plateaus`, 85 and
95 C): 189.997 / 249.992 and 224.994 / 284.990 MPa at the calibration rate. The plateaus depend on
the loading only through the logarithm: at a tenth of the rate both move inwards by 0.20-0.21 MPa
(more time to cross a higher barrier), at ten times outwards by 0.25 MPa.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["BOLTZMANN_J_K", "activation_offsets_pa"]

BOLTZMANN_J_K = 1.380649e-23

FloatArray = NDArray[np.float64]

_TOLERANCE_PA = 1e-3
_MAX_ITERATIONS = 50


def activation_offsets_pa(
    sigma_m_pa: ArrayLike,
    sigma_a_pa: ArrayLike,
    temperature_k: ArrayLike,
    strain_rate_per_s: float,
    *,
    youngs_modulus_austenite_pa: float,
    youngs_modulus_martensite_pa: float,
    transformation_strain: float,
    relaxation_time_s: float,
    layer_volume_m3: float,
) -> tuple[FloatArray, FloatArray]:
    """``(d_M, d_A)`` [Pa], >= 0: the M+ well must vanish at ``sigma_M - d_M`` and the A well at
    ``sigma_A + d_A`` for a strain loop at ``strain_rate_per_s`` to show its reverse plateau at
    ``sigma_M`` and its forward plateau at ``sigma_A`` (module docstring).

    The rate must leave a barrier (``2 eps_dot < eps_T / tau``); the caller checks it.
    """
    e_a, e_m, e_t = youngs_modulus_austenite_pa, youngs_modulus_martensite_pa, transformation_strain
    sm = np.asarray(sigma_m_pa, dtype=float)
    sa = np.asarray(sigma_a_pa, dtype=float)
    temp = np.asarray(temperature_k, dtype=float)
    shape = np.broadcast(sm, sa, temp).shape
    log_rate = math.log(2.0 * relaxation_time_s * strain_rate_per_s)
    steps = (1.0 / e_m - 1.0 / e_a, 1.0 / e_m, 1.0 / e_a)
    if sm.size == sa.size == temp.size == 1:
        # one grain at one temperature (a solver's right-hand side): plain floats, ~20x cheaper
        # than numpy on one-element arrays
        d = _offsets_one(
            float(sm.ravel()[0]),
            float(sa.ravel()[0]),
            BOLTZMANN_J_K * float(temp.ravel()[0]) / layer_volume_m3,
            log_rate,
            e_t,
            steps,
        )
        return np.full(shape, d[0]), np.full(shape, d[1])
    thermal = BOLTZMANN_J_K * temp / layer_volume_m3
    # the barrier at the plateau; eps_T + sigma (1/E_M - 1/E_A) is the strain per unit fraction
    g_m = thermal * (np.log(e_t + np.maximum(sm, 0.0) * steps[0]) - log_rate)
    g_a = thermal * (np.log(e_t + np.maximum(sa, 0.0) * steps[0]) - log_rate)
    d_m, d_a = np.zeros(shape), np.zeros(shape)
    for _ in range(_MAX_ITERATIONS):
        s_m, s_a = sm - d_m, sa + d_a
        inv_k = (s_m * steps[1] + e_t - s_a * steps[2]) / (s_a - s_m)  # 1/|k| of the connector
        new_m = np.sqrt(2.0 * g_m / (inv_k + steps[1]))
        new_a = np.sqrt(2.0 * g_a / (inv_k + steps[2]))
        change = float(np.max(np.abs(new_m - d_m) + np.abs(new_a - d_a)))
        d_m, d_a = new_m, new_a
        if change < _TOLERANCE_PA:
            break
    return d_m, d_a


def _offsets_one(
    sm: float,
    sa: float,
    thermal: float,
    log_rate: float,
    e_t: float,
    steps: tuple[float, float, float],
) -> tuple[float, float]:
    """:func:`activation_offsets_pa` of one grain at one temperature, in floats (the same steps)."""
    g_m = thermal * (math.log(e_t + max(sm, 0.0) * steps[0]) - log_rate)
    g_a = thermal * (math.log(e_t + max(sa, 0.0) * steps[0]) - log_rate)
    d_m = d_a = 0.0
    for _ in range(_MAX_ITERATIONS):
        s_m, s_a = sm - d_m, sa + d_a
        inv_k = (s_m * steps[1] + e_t - s_a * steps[2]) / (s_a - s_m)
        new_m = math.sqrt(2.0 * g_m / (inv_k + steps[1]))
        new_a = math.sqrt(2.0 * g_a / (inv_k + steps[2]))
        change = abs(new_m - d_m) + abs(new_a - d_a)
        d_m, d_a = new_m, new_a
        if change < _TOLERANCE_PA:
            break
    return d_m, d_a
