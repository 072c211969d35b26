"""The physical thermal model of a tendon: heat balance (2.15, 2.16) in its Teflon sleeve (2.20, 2.21).

The tendon heat balance (2.15) with Joule heating ``i^2 R(x)``, phase-dependent resistance (2.16)
and latent heat ``+H xdot`` (sign as corrected in equations.md 1.2), coupled to the Teflon sleeve's
integral model (2.20/2.21); or, with ``bare_wire=True``, the wire alone losing heat by convection.
Both are linear in the temperatures, so a step with constant inputs is exact (matrix exponential);
:meth:`SleeveThermal.simulate` integrates time-varying inputs with ``scipy.integrate.solve_ivp`` and
books every energy flow. Vectorised over the tendons (order ``TENDON_NAMES``).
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
from twin.params import TwinParams
from twin.thermal.pwm import (
    as_tendon_vector,
    check_tendon_range,
    check_time_step,
    current_to_current_squared,
    duty_to_current_squared,
)

__all__ = ["SleeveThermal", "SleeveRun", "tendon_resistance_ohm"]

FloatArray = NDArray[np.float64]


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
        j = as_tendon_vector(current_squared_a2, self.n, "current squared", "A^2")
        check_tendon_range(j, 0.0, math.inf, "current squared", "A^2")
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
        dt = check_time_step(dt_s)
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
