"""The identified two-lag thermal model of the tendons (thesis 2.22), exact for any step.

``T(s) / j(s) = g1 / (tau1 s + 1) + g2 / (tau2 s + 1)``, with ``T`` the rise above ambient [K] and
``j = i^2`` [A^2] (equations.md 0: read as watts it would give a 409 K rise at 0.25 A), vectorised
over the four tendons (order ``TENDON_NAMES``). Its two modes are discretised exactly (zero-order
hold) for any step, and its modal state is public, because the HRNN feed-forward controller
propagates the passive tendon's free response (thesis 4.3, step 4) and the thermal observer
(:mod:`twin.thermal.observer`) runs it on the commanded duties.

Example:
    >>> from twin.params import load_params
    >>> th = TwoLagThermal(load_params().thermal)
    >>> th.step_duty([1.0, 0.0, 0.0, 0.0], 600.0)[0] - 297.0   # ~ +78 K
"""

from __future__ import annotations

import copy as _copy
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput
from twin.params import ThermalParams, TwinParams
from twin.thermal.pwm import (
    as_tendon_vector,
    check_tendon_range,
    check_time_step,
    current_to_current_squared,
    duty_to_current_squared,
)

__all__ = ["TwoLagThermal", "rise_time_63_s"]

FloatArray = NDArray[np.float64]


def rise_time_63_s(times_s: ArrayLike, rise: ArrayLike, final: float | None = None) -> float:
    """First time the step response ``rise`` reaches 63.2 % of ``final`` (default: its last value).

    Linear interpolation between samples; the responses start from 0.
    """
    t = np.asarray(times_s, dtype=float)
    y = np.asarray(rise, dtype=float)
    target = (1.0 - math.exp(-1.0)) * (y[-1] if final is None else final)
    k = int(np.argmax(y >= target))
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (target - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))


class TwoLagThermal:
    """Identified thermal model (2.22) of ``n`` tendons, discretised exactly (ZOH).

    Each tendon has two modes ``z_k`` [K] with ``tau_k dz_k/dt = -z_k + g_k j``; the temperature is
    ``T = T_ambient + z_1 + z_2``. Over a step ``dt`` with ``j`` held, the exact update is
    ``z_k <- a_k z_k + g_k (1 - a_k) j`` with ``a_k = exp(-dt / tau_k)``: no error at any ``dt``.

    Attributes:
        params: the :class:`ThermalParams` in use.
        n: number of tendons.
    """

    def __init__(self, params: ThermalParams | TwinParams, n_tendons: int = 4) -> None:
        self.params: ThermalParams = params.thermal if isinstance(params, TwinParams) else params
        if n_tendons < 1:
            raise InvalidInput(f"n_tendons = {n_tendons!r}: must be >= 1")
        self.n = int(n_tendons)
        p = self.params
        self._gains = np.array([p.gain_fast_k_a2, p.gain_slow_k_a2])
        self._taus = np.array([p.time_constant_fast_s, p.time_constant_slow_s])
        self._modes = np.zeros((self.n, 2))
        self._zoh_cache: dict[float, tuple[FloatArray, FloatArray]] = {}

    # state ------------------------------------------------------------------------------------
    @property
    def modes(self) -> FloatArray:
        """Modal state (n, 2) [K]: column 0 the fast (g1, tau1) mode, column 1 the slow one."""
        return self._modes.copy()

    @modes.setter
    def modes(self, value: ArrayLike) -> None:
        self.set_state(value)

    @property
    def rise_k(self) -> FloatArray:
        """Temperature rise above ambient [K], shape (n,)."""
        return self._modes.sum(axis=1)

    @property
    def temperature_k(self) -> FloatArray:
        """Absolute tendon temperature [K], shape (n,)."""
        return self.params.ambient_temperature_k + self.rise_k

    def get_state(self) -> FloatArray:
        """A copy of the modal state (n, 2) [K]."""
        return self._modes.copy()

    def set_state(self, modes: ArrayLike) -> None:
        """Set the modal state (n, 2) [K]; raises :class:`InvalidInput` on shape or NaN."""
        m = np.asarray(modes, dtype=float)
        if m.shape != (self.n, 2):
            raise InvalidInput(f"thermal modes: expected shape ({self.n}, 2), got {m.shape}")
        if not np.all(np.isfinite(m)):
            raise InvalidInput(f"thermal modes must be finite, got {m.tolist()}")
        self._modes = m.copy()

    def copy(self) -> TwoLagThermal:
        """An independent copy (same parameters, copied state)."""
        return _copy.deepcopy(self)

    def reset(self, temperature_k: ArrayLike | None = None) -> None:
        """Back to ambient, or to the steady state of a given absolute temperature [K].

        A steady state at rise ``T`` has modes ``T g_k / (g1 + g2)`` (the ones constant ``j``
        settles to), so a reset to ``T`` followed by ``j = T / (g1 + g2)`` stays put.
        """
        if temperature_k is None:
            self._modes = np.zeros((self.n, 2))
            return
        rise = as_tendon_vector(temperature_k, self.n, "temperature", "K")
        rise = rise - self.params.ambient_temperature_k
        self._modes = rise[:, None] * (self._gains / self._gains.sum())[None, :]

    # dynamics ---------------------------------------------------------------------------------
    def step(self, current_squared_a2: ArrayLike, dt_s: float) -> FloatArray:
        """Advance ``dt_s`` with ``j = i^2`` [A^2] held (ZOH, exact); returns ``temperature_k``.

        Implements (2.22) discretised: ``z_k <- exp(-dt/tau_k) z_k - expm1(-dt/tau_k) g_k j``.

        Raises:
            InvalidInput: ``j`` NaN or negative, or ``dt_s`` negative / NaN.
        """
        j = as_tendon_vector(current_squared_a2, self.n, "current squared", "A^2")
        check_tendon_range(j, 0.0, math.inf, "current squared", "A^2")
        return self.advance_unchecked(j, check_time_step(dt_s))

    def advance_unchecked(self, current_squared_a2: FloatArray, dt_s: float) -> FloatArray:
        """:meth:`step` without its checks (``j`` of shape (n,), finite and >= 0, ``dt_s`` >= 0)."""
        a_row, gain_row = self.zoh_rows(dt_s)
        return self.advance_zoh(a_row, current_squared_a2[:, None] * gain_row)

    def zoh_rows(self, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """``(a_k, g_k (1 - a_k))`` per tendon, shape (n, 2), for the step ``dt_s`` (cached)."""
        hit = self._zoh_cache.get(dt_s)
        if hit is None:
            a = np.exp(-dt_s / self._taus)
            one_minus_a = -np.expm1(-dt_s / self._taus)
            # full (n, 2) rows: same-shape ufuncs skip numpy's broadcasting machinery
            hit = (
                np.tile(a, (self.n, 1)),
                np.tile(self._gains * one_minus_a, (self.n, 1)),
            )
            if len(self._zoh_cache) < 64:
                self._zoh_cache[dt_s] = hit
        return hit

    def advance_zoh(self, a_row: FloatArray, drive: FloatArray) -> FloatArray:
        """The exact update ``z <- a z + drive`` with ``drive = g (1 - a) j`` of shape (n, 2)
        (the Twin's hot loop keeps it while ``j`` and the step stay); returns ``temperature_k``."""
        modes = self._modes * a_row
        modes += drive
        self._modes = modes
        # T_ambient + z_1 + z_2 (the sum of two terms, as rise_k's sum over the modes)
        return self.params.ambient_temperature_k + (modes[:, 0] + modes[:, 1])

    def step_duty(self, duty: ArrayLike, dt_s: float) -> FloatArray:
        """Advance with PWM duty ``u`` in [0, 1] per tendon (mean ``i^2 = u i_max^2``)."""
        return self.step(duty_to_current_squared(duty, self.params, self.n), dt_s)

    def step_current(self, current_a: ArrayLike, dt_s: float) -> FloatArray:
        """Advance with a constant current [A] per tendon, in [0, ``max_current_a``]."""
        return self.step(current_to_current_squared(current_a, self.params, self.n), dt_s)

    def free_response(self, times_s: ArrayLike) -> FloatArray:
        """Absolute temperatures [K], shape (len(times), n), if ``j = 0`` from now on.

        The inverse Laplace transform of (2.22) from the present modal state:
        ``T(t) = T_ambient + sum_k z_k exp(-t / tau_k)``; the state is not changed.
        """
        t = np.asarray(times_s, dtype=float).reshape(-1)
        if not np.all(np.isfinite(t)) or np.any(t < 0):
            raise InvalidInput("free_response times_s must be finite and >= 0")
        decay = np.exp(-t[:, None] / self._taus[None, :])  # (m, 2)
        return self.params.ambient_temperature_k + decay @ self._modes.T

    def step_response_k(self, current_squared_a2: float, times_s: ArrayLike) -> FloatArray:
        """Analytic rise [K] from ambient under constant ``j``: ``sum g_k j (1 - e^(-t/tau_k))``."""
        t = np.asarray(times_s, dtype=float)
        out = np.zeros_like(t)
        for g, tau in zip(self._gains, self._taus, strict=True):
            out = out - g * current_squared_a2 * np.expm1(-t / tau)
        return out

    @property
    def steady_gain_k_a2(self) -> float:
        """Static gain g1 + g2 [K/A^2]."""
        return float(self._gains.sum())
