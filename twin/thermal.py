"""Tendon temperatures: the identified two-lag model (2.22) and the physical model (2.15-2.21).

Two models of the same thing, vectorised over the four tendons (order ``TENDON_NAMES``):

* :class:`TwoLagThermal`, the thesis' identified model (2.22),
  ``T(s) / j(s) = g1 / (tau1 s + 1) + g2 / (tau2 s + 1)``, with ``T`` the rise above ambient [K] and
  ``j = i^2`` [A^2] (equations.md 0: read as watts it would give a 409 K rise at 0.25 A). Its two
  modes are discretised exactly (zero-order hold) for any step, and its modal state is public,
  because the HRNN feed-forward controller propagates the passive tendon's free response (thesis
  4.3, step 4).
* :class:`SleeveThermal`, the physical model: the tendon heat balance (2.15) with Joule heating
  ``i^2 R(x)``, phase-dependent resistance (2.16) and latent heat ``+H xdot`` (sign as corrected in
  equations.md 1.2), coupled to the Teflon sleeve's integral model (2.20/2.21); or, with
  ``bare_wire=True``, the wire alone losing heat by convection. Both are linear in the temperatures,
  so a step with constant inputs is exact (matrix exponential); :meth:`SleeveThermal.simulate`
  integrates time-varying inputs with ``scipy.integrate.solve_ivp`` and books every energy flow.

PWM (thesis 4.5/4.6): a duty ``u`` in [0, 1] gives the mean ``i^2 = u i_max^2`` with ``i_max`` from
:attr:`twin.params.ThermalParams.max_current_a`, so 100 % duty settles at ``+full_duty_rise_k``
(78 K) and the quasi-static map is ``u = T / c`` (:func:`duty_for_rise`). The PWM period (kHz on
the rig) is far below ``tau1 = 3 s``, so the mean is what the wire sees.

Example:
    >>> from twin.params import load_params
    >>> th = TwoLagThermal(load_params().thermal)
    >>> th.step_duty([1.0, 0.0, 0.0, 0.0], 600.0)[0] - 297.0   # ~ +78 K
"""

from __future__ import annotations

import copy as _copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES, ThermalParams, TwinParams

__all__ = [
    "TwoLagThermal",
    "SleeveThermal",
    "SleeveRun",
    "duty_to_current_squared",
    "current_to_current_squared",
    "duty_for_rise",
    "tendon_resistance_ohm",
    "rise_time_63_s",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Input checks and the PWM map
# --------------------------------------------------------------------------------------------


def _tendon_label(i: int, n: int) -> str:
    return f"tendon {TENDON_NAMES[i]}" if n == len(TENDON_NAMES) else f"tendon {i}"


def _as_vector(value: ArrayLike, n: int, what: str, unit: str) -> FloatArray:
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


def _check_range(arr: FloatArray, lo: float, hi: float, what: str, unit: str) -> None:
    bad = np.flatnonzero((arr < lo) | (arr > hi))
    if bad.size:
        i = int(bad[0])
        raise InvalidInput(
            f"{what} of {_tendon_label(i, arr.size)} = {float(arr[i])!r} {unit}: allowed range "
            f"[{lo:g}, {hi:g}]"
        )


def _check_dt(dt_s: float) -> float:
    dt = float(dt_s)
    if not math.isfinite(dt) or dt < 0.0:
        raise InvalidInput(f"time step dt_s = {dt_s!r} s: must be finite and >= 0")
    return dt


def duty_to_current_squared(duty: ArrayLike, params: ThermalParams, n: int = 4) -> FloatArray:
    """Mean ``i^2`` [A^2] of PWM duty ``u`` in [0, 1]: ``u i_max^2`` (thesis 4.5/4.6).

    Raises:
        InvalidInput: a duty that is NaN or outside [0, 1], naming the tendon and the value.
    """
    u = _as_vector(duty, n, "PWM duty", "")
    _check_range(u, 0.0, 1.0, "PWM duty", "")
    return u * params.max_current_a**2


def current_to_current_squared(
    current_a: ArrayLike, params: ThermalParams, n: int = 4
) -> FloatArray:
    """``i^2`` [A^2] of a constant current in [0, i_max] (the driver is unipolar, at most i_max).

    Raises:
        InvalidInput: a current that is NaN, negative or above ``max_current_a``.
    """
    i = _as_vector(current_a, n, "current", "A")
    _check_range(i, 0.0, params.max_current_a, "current", "A")
    return i * i


def duty_for_rise(rise_k: ArrayLike, params: ThermalParams) -> FloatArray:
    """Quasi-static PWM map ``u = T / c`` (4.5), ``T`` the rise above ambient, clipped to [0, 1]."""
    return np.clip(np.asarray(rise_k, dtype=float) / params.full_duty_rise_k, 0.0, 1.0)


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


# --------------------------------------------------------------------------------------------
# The identified two-lag model (2.22)
# --------------------------------------------------------------------------------------------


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
        rise = _as_vector(temperature_k, self.n, "temperature", "K")
        rise = rise - self.params.ambient_temperature_k
        self._modes = rise[:, None] * (self._gains / self._gains.sum())[None, :]

    # dynamics ---------------------------------------------------------------------------------
    def step(self, current_squared_a2: ArrayLike, dt_s: float) -> FloatArray:
        """Advance ``dt_s`` with ``j = i^2`` [A^2] held (ZOH, exact); returns ``temperature_k``.

        Implements (2.22) discretised: ``z_k <- exp(-dt/tau_k) z_k - expm1(-dt/tau_k) g_k j``.

        Raises:
            InvalidInput: ``j`` NaN or negative, or ``dt_s`` negative / NaN.
        """
        j = _as_vector(current_squared_a2, self.n, "current squared", "A^2")
        _check_range(j, 0.0, math.inf, "current squared", "A^2")
        return self._advance(j, _check_dt(dt_s))

    def _advance(self, current_squared_a2: FloatArray, dt_s: float) -> FloatArray:
        """:meth:`step` without its checks (``j`` of shape (n,), finite and >= 0, ``dt_s`` >= 0)."""
        a_row, gain_row = self._zoh_rows(dt_s)
        return self._advance_drive(a_row, current_squared_a2[:, None] * gain_row)

    def _zoh_rows(self, dt_s: float) -> tuple[FloatArray, FloatArray]:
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

    def _advance_drive(self, a_row: FloatArray, drive: FloatArray) -> FloatArray:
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


# --------------------------------------------------------------------------------------------
# The physical model: tendon (2.15, 2.16) in its Teflon sleeve (2.20, 2.21), or bare
# --------------------------------------------------------------------------------------------


def tendon_resistance_ohm(
    params: TwinParams, x_plus: ArrayLike = 0.0, x_minus: ArrayLike = 0.0
) -> FloatArray:
    """Electrical resistance [ohm] from the phase fractions (2.16).

    ``R = (l / A)(lambda_M x+ + lambda_M x- + lambda_A x_A)`` with ``x_A = 1 - x+ - x-``; ``l`` is
    the tube length (the tendon runs along it), ``A`` the wire section. 8.85 ohm in austenite.
    """
    xp = np.asarray(x_plus, dtype=float)
    xm = np.asarray(x_minus, dtype=float)
    s = params.sma
    lam = s.resistivity_martensite_ohm_m * (xp + xm) + s.resistivity_austenite_ohm_m * (
        1.0 - xp - xm
    )
    return np.asarray(params.tube.length_m / params.tendon.area_m2 * lam, dtype=float)


@dataclass(frozen=True)
class SleeveRun:
    """Result of :meth:`SleeveThermal.simulate`; arrays (len(t), n) unless noted. Energies [J].

    Attributes:
        t_s: sample times (m,).
        temperature_k: wire temperature.
        surface_temperature_k: sleeve outer surface temperature (the wire's for a bare wire).
        joule_j: cumulative Joule input, integral of i^2 R(x).
        latent_j: cumulative latent heat released, integral of H V_w (dx+/dt + dx-/dt).
        ambient_j: cumulative heat lost to ambient air.
        stored_j: heat stored in wire and sleeve relative to the initial state (from the temperature
            profile of the model, not from the integrals).
    """

    t_s: FloatArray
    temperature_k: FloatArray
    surface_temperature_k: FloatArray
    joule_j: FloatArray
    latent_j: FloatArray
    ambient_j: FloatArray
    stored_j: FloatArray

    @property
    def energy_residual_j(self) -> FloatArray:
        """Joule + latent - stored - lost; zero for a conservative model."""
        return self.joule_j + self.latent_j - self.stored_j - self.ambient_j


PhaseFn = Callable[[float], tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]]
"""``t -> (x+, x-, dx+/dt, dx-/dt)``, each a scalar or (n,) array."""


class SleeveThermal:
    """Physical thermal model of ``n`` tendons: (2.15) + (2.16) + sleeve (2.20/2.21), or bare wire.

    State: temperature rises above ambient, per tendon ``y = (T_s, T_o)`` (wire, sleeve surface)
    for the sleeve model, ``y = (T_s,)`` for the bare wire. The sleeve's temperature is the
    steady log profile between them (2.20), whose stored heat ``w_s T_s + w_o T_o`` splits the
    sleeve's heat capacity into a wire-side and a surface-side share (``w_s = -C_o / ln(r_o/r_i)``,
    ``w_o = C_i / ln(r_o/r_i)``, equations.md 1.3). The balances are

    * wire (2.15): ``m c dT_s/dt = i^2 R(x) + H V_w (dx+/dt + dx-/dt) - G_k (T_s - T_o)``
    * sleeve (2.21): ``w_s dT_s/dt + w_o dT_o/dt = G_k (T_s - T_o) - G_h T_o``

    with ``G_k = 2 pi k l / ln(r_o/r_i)`` and ``G_h = 2 pi h r_o l``. The bare wire:
    ``m c dT_s/dt = P - 2 pi h r_w l T_s``. Both are linear, ``M dy/dt = -K y + e_1 P``.

    Args:
        params: the twin parameters (sections tube, tendon, sleeve, sma, thermal are used).
        n_tendons: number of tendons.
        bare_wire: no sleeve, convection from the wire surface only.
        convection_w_m2k: the convection coefficient; default ``sleeve.convection_w_m2k`` (45).
            A 0.127 mm bare wire in still air sees a larger one (natural convection grows as the
            diameter shrinks); pass it here.
    """

    def __init__(
        self,
        params: TwinParams,
        n_tendons: int = 4,
        *,
        bare_wire: bool = False,
        convection_w_m2k: float | None = None,
    ) -> None:
        if n_tendons < 1:
            raise InvalidInput(f"n_tendons = {n_tendons!r}: must be >= 1")
        h = params.sleeve.convection_w_m2k if convection_w_m2k is None else convection_w_m2k
        if not (math.isfinite(h) and h > 0):
            raise InvalidInput(f"convection_w_m2k = {h!r} W/m^2K: must be > 0")
        self.params = params
        self.n = int(n_tendons)
        self.bare_wire = bool(bare_wire)
        self.convection_w_m2k = float(h)
        sl, sma = params.sleeve, params.sma
        length = params.tube.length_m
        self.wire_volume_m3 = params.tendon.area_m2 * length
        self.wire_capacity_j_k = sma.density_kg_m3 * sma.specific_heat_j_kgk * self.wire_volume_m3
        if self.bare_wire:
            r_w = params.tendon.diameter_m / 2.0
            self.convection_w_k = h * 2.0 * math.pi * r_w * length
            self.conduction_w_k = math.inf
            self.sleeve_capacity_j_k = 0.0
            self._mass = np.array([[self.wire_capacity_j_k]])
            self._stiff = np.array([[self.convection_w_k]])
        else:
            ri, ro = sl.inner_radius_m, sl.outer_radius_m
            lam = math.log(ro / ri)
            rho_c = sl.density_kg_m3 * sl.specific_heat_j_kgk
            # C_o, C_i of (2.21), written without logs of dimensional radii (equations.md 1.3)
            c_o = 2.0 * math.pi * rho_c * length * (ri**2 / 2.0 * lam - (ro**2 - ri**2) / 4.0)
            c_i = 2.0 * math.pi * rho_c * length * (ro**2 / 2.0 * lam - (ro**2 - ri**2) / 4.0)
            self.share_wire_side_j_k = -c_o / lam  # w_s
            self.share_surface_side_j_k = c_i / lam  # w_o
            self.sleeve_capacity_j_k = math.pi * rho_c * length * (ro**2 - ri**2)
            self.conduction_w_k = 2.0 * math.pi * sl.conductivity_w_mk * length / lam
            self.convection_w_k = h * 2.0 * math.pi * ro * length
            gk, gh = self.conduction_w_k, self.convection_w_k
            self._mass = np.array(
                [[self.wire_capacity_j_k, 0.0], [self.share_wire_side_j_k, c_i / lam]]
            )
            self._stiff = np.array([[gk, -gk], [-gk, gk + gh]])
        self._a = -np.linalg.solve(self._mass, self._stiff)  # dy/dt = A y + B P
        self._b = np.linalg.solve(self._mass, np.eye(self._mass.shape[0])[:, 0])
        self._zoh_cache: dict[float, tuple[FloatArray, FloatArray]] = {}
        self._y = np.zeros((self.n, self._mass.shape[0]))

    # properties -------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """States per tendon: 2 with the sleeve, 1 for the bare wire."""
        return int(self._mass.shape[0])

    @property
    def ambient_temperature_k(self) -> float:
        return self.params.thermal.ambient_temperature_k

    @property
    def temperature_k(self) -> FloatArray:
        """Wire temperature [K], shape (n,)."""
        return self.ambient_temperature_k + self._y[:, 0]

    @property
    def surface_temperature_k(self) -> FloatArray:
        """Sleeve outer surface temperature [K] (the wire's for a bare wire), shape (n,)."""
        return self.ambient_temperature_k + self._y[:, -1]

    @property
    def steady_gain_k_w(self) -> float:
        """Static rise of the wire per watt [K/W]: ``1/G_k + 1/G_h`` (series resistances)."""
        return float(np.linalg.solve(self._stiff, np.eye(self.n_states)[:, 0])[0])

    @property
    def system_matrices(self) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` of ``dy/dt = A y + B P`` per tendon, ``y`` the rises [K], ``P`` [W]."""
        return self._a.copy(), self._b.copy()

    @property
    def time_constants_s(self) -> FloatArray:
        """Time constants [s] of the linear model, slowest first (``-1 / eig(A)``)."""
        ev = np.linalg.eigvals(self._a).real
        return np.sort(-1.0 / ev)[::-1]

    def step_response_k(self, power_w: float, times_s: ArrayLike) -> FloatArray:
        """Wire rise [K] from ambient under constant power, exactly (matrix exponential)."""
        t = np.asarray(times_s, dtype=float).reshape(-1)
        ev, vec = np.linalg.eig(self._a)
        coef = np.linalg.solve(vec, -np.linalg.solve(self._a, self._b) * power_w)
        y_ss = -np.linalg.solve(self._a, self._b) * power_w
        out = y_ss[0] - (np.exp(np.outer(t, ev)) * (vec[0] * coef)[None, :]).sum(axis=1).real
        return np.asarray(out, dtype=float)

    def stored_energy_j(self, rise: ArrayLike | None = None) -> FloatArray:
        """Heat [J] stored above ambient in wire + sleeve, per tendon, for states ``rise``."""
        y = self._y if rise is None else np.asarray(rise, dtype=float)
        e = self.wire_capacity_j_k * y[..., 0]
        if not self.bare_wire:
            e = e + self.share_wire_side_j_k * y[..., 0] + self.share_surface_side_j_k * y[..., 1]
        return np.asarray(e, dtype=float)

    # state ------------------------------------------------------------------------------------
    def get_state(self) -> FloatArray:
        """A copy of the state (n, n_states): rises above ambient [K]."""
        return self._y.copy()

    def set_state(self, rise: ArrayLike) -> None:
        y = np.asarray(rise, dtype=float)
        if y.shape != self._y.shape or not np.all(np.isfinite(y)):
            raise InvalidInput(
                f"sleeve thermal state: expected finite values of shape {self._y.shape}, "
                f"got shape {y.shape}"
            )
        self._y = y.copy()

    def copy(self) -> SleeveThermal:
        return _copy.deepcopy(self)

    def reset(self) -> None:
        """Back to ambient."""
        self._y = np.zeros_like(self._y)

    # dynamics ---------------------------------------------------------------------------------
    def heat_input_w(
        self,
        current_squared_a2: ArrayLike,
        x_plus: ArrayLike = 0.0,
        x_minus: ArrayLike = 0.0,
        martensite_rate_1_s: ArrayLike = 0.0,
    ) -> FloatArray:
        """Joule ``i^2 R(x)`` (2.16) plus latent ``H V_w (dx+/dt + dx-/dt)`` [W] per tendon."""
        j = _as_vector(current_squared_a2, self.n, "current squared", "A^2")
        _check_range(j, 0.0, math.inf, "current squared", "A^2")
        r = np.broadcast_to(tendon_resistance_ohm(self.params, x_plus, x_minus), (self.n,))
        lat = self.params.sma.latent_heat_j_m3 * self.wire_volume_m3
        return j * r + lat * np.broadcast_to(np.asarray(martensite_rate_1_s, float), (self.n,))

    def _zoh(self, dt: float) -> tuple[FloatArray, FloatArray]:
        hit = self._zoh_cache.get(dt)
        if hit is None:
            m = self.n_states
            aug = np.zeros((m + 1, m + 1))
            aug[:m, :m] = self._a * dt
            aug[:m, m] = self._b * dt
            e = scipy.linalg.expm(aug)
            hit = (e[:m, :m], e[:m, m])
            if len(self._zoh_cache) < 64:
                self._zoh_cache[dt] = hit
        return hit

    def step(
        self,
        current_squared_a2: ArrayLike,
        dt_s: float,
        x_plus: ArrayLike = 0.0,
        x_minus: ArrayLike = 0.0,
        martensite_rate_1_s: ArrayLike = 0.0,
    ) -> FloatArray:
        """Advance ``dt_s`` with inputs held (exact ZOH); returns the wire ``temperature_k``.

        Args:
            current_squared_a2: ``i^2`` [A^2] per tendon (or one for all).
            dt_s: step [s].
            x_plus, x_minus: phase fractions held over the step (resistance, 2.16).
            martensite_rate_1_s: ``dx+/dt + dx-/dt`` [1/s] held over the step (latent heat).
        """
        p = self.heat_input_w(current_squared_a2, x_plus, x_minus, martensite_rate_1_s)
        dt = _check_dt(dt_s)
        phi, gam = self._zoh(dt)
        self._y = self._y @ phi.T + p[:, None] * gam[None, :]
        return self.temperature_k

    def step_current(self, current_a: ArrayLike, dt_s: float, **phase: ArrayLike) -> FloatArray:
        """:meth:`step` with a constant current [A] in [0, ``max_current_a``]."""
        j = current_to_current_squared(current_a, self.params.thermal, self.n)
        return self.step(j, dt_s, **phase)

    def step_duty(self, duty: ArrayLike, dt_s: float, **phase: ArrayLike) -> FloatArray:
        """:meth:`step` with PWM duty in [0, 1] (mean ``i^2 = u i_max^2``)."""
        return self.step(duty_to_current_squared(duty, self.params.thermal, self.n), dt_s, **phase)

    def simulate(
        self,
        times_s: ArrayLike,
        current_a: Callable[[float], ArrayLike],
        phases: PhaseFn | None = None,
        *,
        method: str = "Radau",
        rtol: float = 1e-9,
        atol: float = 1e-12,
        max_step_s: float = math.inf,
    ) -> SleeveRun:
        """Integrate time-varying inputs with ``solve_ivp`` from the present state; books energy.

        The state is augmented with the cumulative Joule, latent and ambient heats, so the energy
        balance can be checked against the heat stored in the temperature profile. The model's
        state is left at the final time.

        Args:
            times_s: output times, increasing, the first is the start.
            current_a: ``t -> i(t)`` [A] per tendon (its sign does not matter: ``i^2 R``).
            phases: ``t -> (x+, x-, dx+/dt, dx-/dt)``; None means austenite, no transformation.
            method: a ``solve_ivp`` method; the system is linear and mildly stiff
                (time constants ~0.2 s and ~8 s), Radau with the exact Jacobian is the default.
            max_step_s: cap the step (inputs with jumps need it).
        """
        t = np.asarray(times_s, dtype=float).reshape(-1)
        if t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise InvalidInput("simulate: times_s must be finite and strictly increasing (>= 2)")
        n, m = self.n, self.n_states
        lat = self.params.sma.latent_heat_j_m3 * self.wire_volume_m3
        y0 = np.concatenate([self._y.reshape(-1), np.zeros(3 * n)])

        def inputs(tt: float) -> tuple[FloatArray, FloatArray]:
            i = np.broadcast_to(np.asarray(current_a(tt), dtype=float), (n,))
            if phases is None:
                xp, xm, dxp, dxm = 0.0, 0.0, 0.0, 0.0
            else:
                xp, xm, dxp, dxm = phases(tt)  # type: ignore[assignment]
            joule = i * i * tendon_resistance_ohm(self.params, xp, xm)
            latent = lat * (np.asarray(dxp, dtype=float) + np.asarray(dxm, dtype=float))
            return np.broadcast_to(joule, (n,)), np.broadcast_to(latent, (n,))

        def rhs(tt: float, z: FloatArray) -> FloatArray:
            y = z[: n * m].reshape(n, m)
            joule, latent = inputs(tt)
            dy = y @ self._a.T + (joule + latent)[:, None] * self._b[None, :]
            lost = self.convection_w_k * y[:, -1]
            return np.concatenate([dy.reshape(-1), joule, latent, lost])

        jac = np.zeros((n * m + 3 * n, n * m + 3 * n))
        jac[: n * m, : n * m] = np.kron(np.eye(n), self._a)
        for k in range(n):
            jac[n * m + 2 * n + k, k * m + m - 1] = self.convection_w_k
        sol = solve_ivp(
            rhs,
            (t[0], t[-1]),
            y0,
            method=method,
            t_eval=t,
            rtol=rtol,
            atol=atol,
            max_step=max_step_s,
            **({"jac": jac} if method in ("Radau", "BDF", "LSODA") else {}),
        )
        if not sol.success:  # pragma: no cover - linear system
            raise InvalidInput(f"simulate: solve_ivp failed: {sol.message}")
        z = sol.y.T
        y = z[:, : n * m].reshape(-1, n, m)
        self._y = y[-1].copy()
        amb = self.ambient_temperature_k
        return SleeveRun(
            t_s=t,
            temperature_k=amb + y[:, :, 0],
            surface_temperature_k=amb + y[:, :, -1],
            joule_j=z[:, n * m : n * m + n],
            latent_j=z[:, n * m + n : n * m + 2 * n],
            ambient_j=z[:, n * m + 2 * n :],
            stored_j=self.stored_energy_j(y) - self.stored_energy_j(y[0]),
        )
