"""PWM duty and constant current: the thermal models' inputs, checked per tendon.

PWM (thesis 4.5/4.6): a duty ``u`` in [0, 1] gives the mean ``i^2 = u i_max^2`` with ``i_max`` from
:attr:`twin.params.ThermalParams.max_current_a`, so 100 % duty settles at ``+full_duty_rise_k``
(78 K) and the quasi-static map is ``u = T / c`` (:func:`duty_for_rise`). The PWM period (kHz on
the rig) is far below ``tau1 = 3 s``, so the mean is what the wire sees.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES, ThermalParams

__all__ = [
    "duty_to_current_squared",
    "current_to_current_squared",
    "duty_for_rise",
    "as_tendon_vector",
    "check_tendon_range",
    "check_time_step",
]

FloatArray = NDArray[np.float64]


def _tendon_label(i: int, n: int) -> str:
    return f"tendon {TENDON_NAMES[i]}" if n == len(TENDON_NAMES) else f"tendon {i}"


def as_tendon_vector(value: ArrayLike, n: int, what: str, unit: str) -> FloatArray:
    """``value`` as a float vector of length ``n`` (a scalar is broadcast); NaN is rejected."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{what} = {value!r}: expected a number or {n} numbers") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InvalidInput(f"{what}: expected {n} values (one per tendon), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise InvalidInput(
            f"{what} of {_tendon_label(i, n)} = {float(arr[i])!r} {unit}: must be finite"
        )
    return arr


def check_tendon_range(arr: FloatArray, lo: float, hi: float, what: str, unit: str) -> None:
    bad = np.flatnonzero((arr < lo) | (arr > hi))
    if bad.size:
        i = int(bad[0])
        raise InvalidInput(
            f"{what} of {_tendon_label(i, arr.size)} = {float(arr[i])!r} {unit}: allowed range "
            f"[{lo:g}, {hi:g}]"
        )


def check_time_step(dt_s: float) -> float:
    dt = float(dt_s)
    if not math.isfinite(dt) or dt < 0.0:
        raise InvalidInput(f"time step dt_s = {dt_s!r} s: must be finite and >= 0")
    return dt


def duty_to_current_squared(duty: ArrayLike, params: ThermalParams, n: int = 4) -> FloatArray:
    """Mean ``i^2`` [A^2] of PWM duty ``u`` in [0, 1]: ``u i_max^2`` (thesis 4.5/4.6).

    Raises:
        InvalidInput: a duty that is NaN or outside [0, 1], naming the tendon and the value.
    """
    u = as_tendon_vector(duty, n, "PWM duty", "")
    check_tendon_range(u, 0.0, 1.0, "PWM duty", "")
    return u * params.max_current_a**2


def current_to_current_squared(
    current_a: ArrayLike, params: ThermalParams, n: int = 4
) -> FloatArray:
    """``i^2`` [A^2] of a constant current in [0, i_max] (the driver is unipolar, at most i_max).

    Raises:
        InvalidInput: a current that is NaN, negative or above ``max_current_a``.
    """
    i = as_tendon_vector(current_a, n, "current", "A")
    check_tendon_range(i, 0.0, params.max_current_a, "current", "A")
    return i * i


def duty_for_rise(rise_k: ArrayLike, params: ThermalParams) -> FloatArray:
    """Quasi-static PWM map ``u = T / c`` (4.5), ``T`` the rise above ambient, clipped to [0, 1]."""
    return np.clip(np.asarray(rise_k, dtype=float) / params.full_duty_rise_k, 0.0, 1.0)
