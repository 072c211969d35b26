"""Seelecke-Muller-Achenbach (MAS) model of a single-crystal SMA wire, and a grain polycrystal.

Implements the thesis' phase kinetics (2.10-2.12), the linear transformation stresses (2.13) and
the constitutive law (2.14), with the transition probabilities reconstructed in equations.md 1.2
from the five-parabola free energy ``psi(eps, T)``: parabolas for M- (centred at ``-eps_T``),
A (at 0, raised by ``beta(T)``) and M+ (at ``+eps_T``), joined by two concave C1 connectors between
the break strains ``eps_A = s_A / E_A`` and ``eps_M = s_M / E_M + eps_T`` (``s``: the break
stresses, below). Every stationary point of the Gibbs energy ``G = psi - sigma eps`` is clipped to
its strain interval, so a well that has lost its minimum sits on its boundary and its barrier is
zero:

    p_ab = (1 / tau) exp(-V (G_saddle(a->b) - G_well(a)) / (k_B T))

The A well disappears at the break stress ``s_A`` and the M+ well at ``s_M``. A loading at a finite
rate switches a few ``k_B T / V`` of barrier before a well vanishes (~1.1 MPa at the layer volume
``V = 5e-23 m^3``), so the break stresses lie beyond the thesis' transformation stresses by the
activation offsets of :mod:`twin.sma.mas_activation`: ``s_M = sigma_M(T) - d_M``,
``s_A = sigma_A(T) + d_A``, solved so that the isothermal strain loop at
``MasMaterial.plateau_strain_rate_per_s`` (0.01 /s, :func:`plateau_loop`) shows its reverse and
forward plateaus at ``sigma_M(T)`` and ``sigma_A(T) = sigma_M(T) + Delta`` (190 / 250 MPa at 85 C,
225 / 285 MPa at 95 C, within 0.02 MPa). ``plateau_strain_rate_per_s = None`` puts the break
stresses at ``sigma_M``, ``sigma_A`` themselves (each plateau then ~1.1 MPa early).

Overflow: barriers are >= 0 (a saddle is a maximum along the path, so it is never below the
well it leaves; rounding can make it -1e-9, hence a clip at 0, i.e. at most the attempt rate
``1/tau``). The exponent is also clipped at -700: ``exp(-700) / tau ~ 1e-302 /s`` is zero for any
run, and nothing underflows into denormals. No ``exp`` of a positive number is ever taken.

Drives: stress (:func:`simulate_stress`), strain (:func:`simulate_strain`), each with a
temperature history; the equations are stiff (rates jump from 0 to 100/s within ~1 MPa), so
``solve_ivp`` with BDF (default) or Radau integrates them (LSODA returned NaN at the reversal
of a sampled strain ramp; a non-finite state raises :class:`PhysicsError`).

Polycrystal: ``offsets_pa`` shifts each grain's ``sigma_M`` and ``sigma_A`` (e.g. 21 grains
spread uniformly over +-40 MPa, :func:`grain_offsets`); grains share the stress in a stress-driven
run (series, Reuss: the strains average) and the strain in a strain-driven run (parallel, Voigt:
the stresses average). Equal volume fractions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from twin.errors import InvalidInput, InvalidParameter, PhysicsError
from twin.params import SmaParams
from twin.sma.mas_activation import BOLTZMANN_J_K, activation_offsets_pa
from twin.thermal.sleeve import SleeveThermal, tendon_resistance_ohm

__all__ = [
    "BOLTZMANN_J_K",
    "PLATEAU_STRAIN_RATE_PER_S",
    "PLATEAU_WINDOW",
    "MasMaterial",
    "MasRun",
    "free_energy",
    "barriers",
    "transition_rates",
    "stress_from_strain",
    "strain_from_stress",
    "grain_offsets",
    "simulate_strain",
    "simulate_stress",
    "loop_plateaus",
    "plateau_loop",
    "measured_plateaus",
    "simulate_heated_wire",
]

PLATEAU_STRAIN_RATE_PER_S = 0.01
"""The loading at which the plateaus are calibrated [1/s]: the isothermal strain loop
0 -> 6 % -> 0 in 12 s (:func:`plateau_loop`). The thesis states no rate (its stresses are read off
quasi-static curves); the plateaus depend on it only logarithmically (docs/decisions.md)."""
PLATEAU_WINDOW = (0.02, 0.04)
"""Strains over which :func:`measured_plateaus` takes the median stress of each branch: the middle
of the 5.3 % transformation, where the calibration puts the plateau."""
_EXP_FLOOR = -700.0  # exp(-700) ~ 1e-304: rates below 1e-302 /s are zero for every run

FloatArray = NDArray[np.float64]
History = float | Callable[[float], float] | tuple[ArrayLike, ArrayLike]
"""A signal of time: a constant, a function ``t -> value``, or samples ``(times_s, values)``
(linear interpolation, held constant outside)."""


@dataclass(frozen=True)
class MasMaterial:
    """MAS constants (Table 2.1, section 2.5). SI units; temperatures absolute [K].

    ``sigma_M(T) = sigma_m_ref_pa + stress_slope_pa_k (T - reference_temperature_k)`` (2.13) and
    ``sigma_A(T) = sigma_M(T) + hysteresis_width_pa``: the plateaus the wire shows, measured on the
    isothermal strain loop at ``plateau_strain_rate_per_s`` [1/s]; the energy landscape's wells
    vanish beyond them (:meth:`break_stresses_pa`). ``plateau_strain_rate_per_s = None``: the
    wells vanish at ``sigma_M``, ``sigma_A`` themselves (no activation offset).
    """

    youngs_modulus_austenite_pa: float = 70e9
    youngs_modulus_martensite_pa: float = 30e9
    transformation_strain: float = 0.053
    relaxation_time_s: float = 0.01
    sigma_m_ref_pa: float = 190e6
    reference_temperature_k: float = 358.15
    stress_slope_pa_k: float = 3.5e6
    hysteresis_width_pa: float = 60e6
    layer_volume_m3: float = 5e-23
    plateau_strain_rate_per_s: float | None = PLATEAU_STRAIN_RATE_PER_S

    def __post_init__(self) -> None:
        rate = self.plateau_strain_rate_per_s
        if rate is None:
            return
        top = 0.5 * self.transformation_strain / self.relaxation_time_s
        if isinstance(rate, bool) or not (math.isfinite(rate) and 0.0 < rate < top):
            raise InvalidParameter(
                f"MasMaterial.plateau_strain_rate_per_s = {rate!r} /s: must be None or in "
                f"(0, {top:g}) /s (above, the attempt rate 1/tau cannot keep pace: no barrier)"
            )

    @classmethod
    def from_params(cls, sma: SmaParams) -> MasMaterial:
        """The material of the twin's :class:`SmaParams` (sigma_M at 85 C and 95 C, Delta)."""
        return cls(
            youngs_modulus_austenite_pa=sma.youngs_modulus_austenite_pa,
            youngs_modulus_martensite_pa=sma.youngs_modulus_martensite_pa,
            transformation_strain=sma.transformation_strain,
            relaxation_time_s=sma.relaxation_time_s,
            sigma_m_ref_pa=sma.sigma_m_at_85c_pa,
            reference_temperature_k=273.15 + 85.0,
            stress_slope_pa_k=sma.stress_slope_pa_k,
            hysteresis_width_pa=sma.hysteresis_width_pa,
            layer_volume_m3=sma.layer_volume_m3,
        )

    def sigma_m_pa(self, temperature_k: ArrayLike, offset_pa: ArrayLike = 0.0) -> FloatArray:
        """Reverse (M -> A) transformation stress [Pa] (2.13)."""
        t = np.asarray(temperature_k, dtype=float)
        return np.asarray(
            self.sigma_m_ref_pa
            + self.stress_slope_pa_k * (t - self.reference_temperature_k)
            + np.asarray(offset_pa, dtype=float),
            dtype=float,
        )

    def sigma_a_pa(self, temperature_k: ArrayLike, offset_pa: ArrayLike = 0.0) -> FloatArray:
        """Forward (A -> M) transformation stress [Pa]: ``sigma_M + Delta`` (2.13)."""
        return self.sigma_m_pa(temperature_k, offset_pa) + self.hysteresis_width_pa

    def break_stresses_pa(
        self, temperature_k: ArrayLike, offset_pa: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """``(s_M, s_A)`` [Pa]: where the M+ and the A well of the landscape vanish.

        ``sigma_M - d_M`` and ``sigma_A + d_A``, with the activation offsets solved for the
        calibration loading (:func:`twin.sma.mas_activation.activation_offsets_pa`).
        """
        sm = self.sigma_m_pa(temperature_k, offset_pa)
        sa = sm + self.hysteresis_width_pa
        if self.plateau_strain_rate_per_s is None:
            return sm, sa
        d_m, d_a = activation_offsets_pa(
            sm,
            sa,
            temperature_k,
            self.plateau_strain_rate_per_s,
            youngs_modulus_austenite_pa=self.youngs_modulus_austenite_pa,
            youngs_modulus_martensite_pa=self.youngs_modulus_martensite_pa,
            transformation_strain=self.transformation_strain,
            relaxation_time_s=self.relaxation_time_s,
            layer_volume_m3=self.layer_volume_m3,
        )
        return sm - d_m, sa + d_a

    @property
    def lowest_temperature_k(self) -> float:
        """Below this ``sigma_A <= 0`` and the A well of the construction is empty."""
        return (
            self.reference_temperature_k
            - (self.sigma_m_ref_pa + self.hysteresis_width_pa) / self.stress_slope_pa_k
        )


def _check_temperature(mat: MasMaterial, temperature_k: float, offsets: FloatArray) -> None:
    t_min = mat.lowest_temperature_k - float(np.min(offsets, initial=0.0)) / mat.stress_slope_pa_k
    if not math.isfinite(temperature_k) or temperature_k <= t_min:
        raise InvalidInput(
            f"MAS temperature = {temperature_k!r} K: must be finite and above {t_min:.2f} K, "
            "where sigma_A(T) of every grain is still > 0"
        )


@functools.lru_cache(maxsize=1024)
def _break_stresses_at(
    mat: MasMaterial, temperature_k: float, ndim: int, offsets: tuple[float, ...]
) -> tuple[FloatArray, FloatArray]:
    """:meth:`MasMaterial.break_stresses_pa` memoised (an isothermal run asks for the same ones at
    every evaluation; the activation offsets take a few iterations). Read-only arrays."""
    off = np.asarray(offsets, dtype=float).reshape((-1,) if ndim else ())
    sm, sa = mat.break_stresses_pa(temperature_k, off)
    for a in (sm, sa):
        a.setflags(write=False)
    return sm, sa


def _landscape(
    mat: MasMaterial, temperature_k: ArrayLike, offset_pa: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """(s_M, s_A, eps_A, eps_M, beta) of the five-parabola free energy (break stresses s)."""
    e_a, e_m, e_t = (
        mat.youngs_modulus_austenite_pa,
        mat.youngs_modulus_martensite_pa,
        mat.transformation_strain,
    )
    t = np.asarray(temperature_k, dtype=float)
    off = np.asarray(offset_pa, dtype=float)
    if t.ndim == 0 and off.ndim <= 1:  # a solver's right-hand side: the same (T, grains) again
        sm, sa = _break_stresses_at(mat, float(t), off.ndim, tuple(off.ravel().tolist()))
    else:
        sm, sa = mat.break_stresses_pa(t, off)
    eps_a = sa / e_a
    eps_m = sm / e_m + e_t
    beta = 0.5 * (e_m * (e_t - eps_a) * (e_t - eps_m) - e_a * eps_a * eps_m)
    return sm, sa, eps_a, eps_m, beta


def free_energy(
    strain: ArrayLike, temperature_k: float, mat: MasMaterial, offset_pa: float = 0.0
) -> FloatArray:
    """Helmholtz free energy density ``psi(eps, T)`` [J/m^3] of the five parabolas (C1)."""
    eps = np.asarray(strain, dtype=float)
    sm, sa, eps_a, eps_m, beta = _landscape(mat, temperature_k, offset_pa)
    e_a, e_m, e_t = (
        mat.youngs_modulus_austenite_pa,
        mat.youngs_modulus_martensite_pa,
        mat.transformation_strain,
    )
    k = (sm - sa) / (eps_m - eps_a)
    a = np.abs(eps)  # psi is even in eps
    psi_m = 0.5 * e_m * (a - e_t) ** 2
    psi_a = 0.5 * e_a * a**2 + beta
    d = a - eps_a
    psi_c = 0.5 * e_a * eps_a**2 + beta + sa * d + 0.5 * k * d**2
    out = np.where(a <= eps_a, psi_a, np.where(a >= eps_m, psi_m, psi_c))
    return np.asarray(out, dtype=float)


def _half_barriers(
    sigma: FloatArray,
    sm: FloatArray,
    sa: FloatArray,
    eps_a: FloatArray,
    eps_m: FloatArray,
    beta: FloatArray,
    mat: MasMaterial,
) -> tuple[FloatArray, FloatArray]:
    """Barriers [J/m^3] M+ -> A and A -> M+ at stress ``sigma`` (the M- side is ``-sigma``)."""
    e_a, e_m, e_t = (
        mat.youngs_modulus_austenite_pa,
        mat.youngs_modulus_martensite_pa,
        mat.transformation_strain,
    )
    em = np.maximum(e_t + sigma / e_m, eps_m)  # M+ well, clipped to eps >= eps_M
    g_m = 0.5 * e_m * (em - e_t) ** 2 - sigma * em
    ea = np.clip(sigma / e_a, -eps_a, eps_a)  # A well, clipped to |eps| <= eps_A
    g_a = 0.5 * e_a * ea**2 + beta - sigma * ea
    k = (sm - sa) / (eps_m - eps_a)  # connector curvature, < 0
    es = np.clip(eps_a + (sigma - sa) / k, eps_a, eps_m)  # saddle on the connector
    d = es - eps_a
    g_s = 0.5 * e_a * eps_a**2 + beta + sa * d + 0.5 * k * d**2 - sigma * es
    return np.maximum(g_s - g_m, 0.0), np.maximum(g_s - g_a, 0.0)


def barriers(
    stress_pa: ArrayLike, temperature_k: float, mat: MasMaterial, offset_pa: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Energy barriers [J/m^3] ``(dG_+A, dG_A+, dG_-A, dG_A-)``, each >= 0 (equations.md 1.2)."""
    s = np.asarray(stress_pa, dtype=float)
    land = _landscape(mat, temperature_k, offset_pa)
    p_a, a_p = _half_barriers(s, *land, mat)
    m_a, a_m = _half_barriers(-s, *land, mat)
    return p_a, a_p, m_a, a_m


def transition_rates(
    stress_pa: ArrayLike, temperature_k: float, mat: MasMaterial, offset_pa: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Transition probabilities [1/s] ``(p_+A, p_A+, p_-A, p_A-)`` of (2.10/2.11).

    ``p = exp(-V dG / (k_B T)) / tau``, the exponent clipped to [-700, 0] (module docstring).
    """
    scale = mat.layer_volume_m3 / (BOLTZMANN_J_K * float(temperature_k))
    out = []
    for dg in barriers(stress_pa, temperature_k, mat, offset_pa):
        z = np.clip(-scale * dg, _EXP_FLOOR, 0.0)
        out.append(np.exp(z) / mat.relaxation_time_s)
    return out[0], out[1], out[2], out[3]


def _compliance(x_plus: FloatArray, x_minus: FloatArray, mat: MasMaterial) -> FloatArray:
    xa = 1.0 - x_plus - x_minus
    return np.asarray(
        (x_plus + x_minus) / mat.youngs_modulus_martensite_pa
        + xa / mat.youngs_modulus_austenite_pa,
        dtype=float,
    )


def stress_from_strain(
    strain: ArrayLike, x_plus: ArrayLike, x_minus: ArrayLike, mat: MasMaterial
) -> FloatArray:
    """Stress [Pa] from strain and phase fractions, (2.14) solved for sigma."""
    xp = np.asarray(x_plus, dtype=float)
    xm = np.asarray(x_minus, dtype=float)
    eps = np.asarray(strain, dtype=float)
    return np.asarray(
        (eps - mat.transformation_strain * (xp - xm)) / _compliance(xp, xm, mat), dtype=float
    )


def strain_from_stress(
    stress_pa: ArrayLike, x_plus: ArrayLike, x_minus: ArrayLike, mat: MasMaterial
) -> FloatArray:
    """Strain from stress and phase fractions (2.14)."""
    xp = np.asarray(x_plus, dtype=float)
    xm = np.asarray(x_minus, dtype=float)
    s = np.asarray(stress_pa, dtype=float)
    return np.asarray(
        s * _compliance(xp, xm, mat) + mat.transformation_strain * (xp - xm), dtype=float
    )


def grain_offsets(n_grains: int, half_spread_pa: float) -> FloatArray:
    """``n_grains`` transformation-stress offsets spread evenly over ``+-half_spread_pa``."""
    if n_grains < 1:
        raise InvalidInput(f"n_grains = {n_grains!r}: must be >= 1")
    if n_grains == 1:
        return np.zeros(1)
    return np.linspace(-half_spread_pa, half_spread_pa, n_grains)


@dataclass(frozen=True)
class MasRun:
    """A MAS simulation; grain arrays are (len(t), n_grains).

    Attributes:
        t_s: times (m,).
        temperature_k: temperature (m,).
        stress_pa: wire stress (m,) (the mean over grains in a strain-driven polycrystal).
        strain: wire strain (m,) (the mean over grains in a stress-driven polycrystal).
        x_plus, x_minus: phase fractions per grain.
        n_rhs: right-hand-side evaluations the solver used.
    """

    t_s: FloatArray
    temperature_k: FloatArray
    stress_pa: FloatArray
    strain: FloatArray
    x_plus: FloatArray
    x_minus: FloatArray
    n_rhs: int

    @property
    def x_austenite(self) -> FloatArray:
        return 1.0 - self.x_plus - self.x_minus


def _history(value: History, what: str) -> Callable[[float], float]:
    if callable(value):
        return value
    if isinstance(value, tuple):
        ts = np.asarray(value[0], dtype=float)
        vs = np.asarray(value[1], dtype=float)
        if ts.ndim != 1 or ts.shape != vs.shape or ts.size < 1 or np.any(np.diff(ts) <= 0):
            raise InvalidInput(f"{what}: expected (times, values), equal lengths, times increasing")
        if not np.all(np.isfinite(vs)):
            raise InvalidInput(f"{what}: values must be finite")
        return lambda t: float(np.interp(t, ts, vs))
    v = float(value)
    if not math.isfinite(v):
        raise InvalidInput(f"{what} = {value!r}: must be finite")
    return lambda t: v


def _initial(x0: tuple[ArrayLike, ArrayLike], offsets: FloatArray) -> tuple[FloatArray, FloatArray]:
    g = offsets.size
    xp = np.broadcast_to(np.asarray(x0[0], dtype=float), (g,)).copy()
    xm = np.broadcast_to(np.asarray(x0[1], dtype=float), (g,)).copy()
    if np.any(xp < 0) or np.any(xm < 0) or np.any(xp + xm > 1.0 + 1e-12):
        raise InvalidInput(
            f"initial phase fractions x+ = {xp}, x- = {xm}: need x+, x- >= 0, sum <= 1"
        )
    return xp, xm


def _simulate(
    times_s: ArrayLike,
    temperature_k: History,
    mat: MasMaterial,
    offsets_pa: ArrayLike | None,
    x0: tuple[ArrayLike, ArrayLike],
    stress_of: Callable[[float, FloatArray, FloatArray], FloatArray],
    method: str,
    rtol: float,
    atol: float,
    max_step_s: float | None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int]:
    t = np.asarray(times_s, dtype=float).reshape(-1)
    if t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise InvalidInput("MAS: times_s must be finite and strictly increasing (>= 2 samples)")
    offsets = np.zeros(1) if offsets_pa is None else np.asarray(offsets_pa, dtype=float).ravel()
    g = offsets.size
    temp = _history(temperature_k, "temperature_k")
    xp0, xm0 = _initial(x0, offsets)

    def rhs(tt: float, y: FloatArray) -> FloatArray:
        xp, xm = np.clip(y[:g], 0.0, 1.0), np.clip(y[g:], 0.0, 1.0)
        temp_k = temp(tt)
        _check_temperature(mat, temp_k, offsets)
        s = stress_of(tt, xp, xm)
        p_pa, p_ap, p_ma, p_am = transition_rates(s, temp_k, mat, offsets)
        xa = 1.0 - xp - xm
        return np.concatenate([-p_pa * xp + p_ap * xa, -p_ma * xm + p_am * xa])

    max_step = float(np.min(np.diff(t))) if max_step_s is None else max_step_s
    # grains interact only through the imposed signal: a 2x2-block Jacobian pattern, so the
    # finite-difference Jacobian costs 2 evaluations whatever the number of grains
    block = np.eye(g, dtype=bool)
    extra = {"jac_sparsity": np.block([[block, block], [block, block]])}
    sol = solve_ivp(
        rhs,
        (t[0], t[-1]),
        np.concatenate([xp0, xm0]),
        method=method,
        t_eval=t,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        **(extra if method in ("Radau", "BDF") else {}),
    )
    if not sol.success:
        raise PhysicsError(f"MAS: solve_ivp ({method}) failed: {sol.message}")
    if not np.all(np.isfinite(sol.y)):
        bad = int(np.argmax(~np.all(np.isfinite(sol.y), axis=0)))
        raise PhysicsError(
            f"MAS: solve_ivp ({method}) returned a non-finite state at t = {t[bad]!r} s; "
            "BDF and Radau are robust at input kinks, LSODA has been seen to fail there"
        )
    xp = np.clip(sol.y[:g].T, 0.0, 1.0)
    xm = np.clip(sol.y[g:].T, 0.0, 1.0)
    temps = np.array([temp(tt) for tt in t])
    return t, temps, xp, xm, int(sol.nfev)


def simulate_strain(
    times_s: ArrayLike,
    strain: History,
    temperature_k: History,
    mat: MasMaterial,
    *,
    offsets_pa: ArrayLike | None = None,
    x0: tuple[ArrayLike, ArrayLike] = (0.0, 0.0),
    method: str = "BDF",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step_s: float | None = None,
) -> MasRun:
    """Strain-driven MAS wire: the stress follows from (2.14), the phases from (2.10/2.11).

    Args:
        times_s: output times; the solver's step is capped at their smallest spacing unless
            ``max_step_s`` is given (so it cannot step over a kink of a sampled input).
        strain: the imposed strain history.
        temperature_k: the temperature history [K].
        mat: material constants.
        offsets_pa: per-grain shifts of the transformation stresses (polycrystal, same strain).
        x0: initial (x+, x-), scalars or per grain; default austenite.
        method: ``solve_ivp`` method (BDF, Radau; the system is stiff).
    """
    eps = _history(strain, "strain")

    def stress_of(tt: float, xp: FloatArray, xm: FloatArray) -> FloatArray:
        return stress_from_strain(eps(tt), xp, xm, mat)

    t, temps, xp, xm, nfev = _simulate(
        times_s, temperature_k, mat, offsets_pa, x0, stress_of, method, rtol, atol, max_step_s
    )
    eps_t = np.array([eps(tt) for tt in t])
    sig = stress_from_strain(eps_t[:, None], xp, xm, mat).mean(axis=1)
    return MasRun(t, temps, sig, eps_t, xp, xm, nfev)


def simulate_stress(
    times_s: ArrayLike,
    stress_pa: History,
    temperature_k: History,
    mat: MasMaterial,
    *,
    offsets_pa: ArrayLike | None = None,
    x0: tuple[ArrayLike, ArrayLike] = (0.0, 0.0),
    method: str = "BDF",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step_s: float | None = None,
) -> MasRun:
    """Stress-driven MAS wire (grains in series share the stress; the strain is their mean).

    Arguments as :func:`simulate_strain`, with ``stress_pa`` the imposed stress history [Pa].
    """
    sig = _history(stress_pa, "stress_pa")

    def stress_of(tt: float, xp: FloatArray, xm: FloatArray) -> FloatArray:
        return np.full(xp.shape, sig(tt))

    t, temps, xp, xm, nfev = _simulate(
        times_s, temperature_k, mat, offsets_pa, x0, stress_of, method, rtol, atol, max_step_s
    )
    sig_t = np.array([sig(tt) for tt in t])
    eps = strain_from_stress(sig_t[:, None], xp, xm, mat).mean(axis=1)
    return MasRun(t, temps, sig_t, eps, xp, xm, nfev)


def loop_plateaus(run: MasRun, strain_lo: float, strain_hi: float) -> tuple[float, float]:
    """Median stress [Pa] of the loading and the unloading branch for strains in [lo, hi].

    The loading branch is where the strain increases. For a strain-driven loop through the
    transformation, these are the forward (``sigma_A``) and reverse (``sigma_M``) plateaus.
    """
    d = np.gradient(run.strain)
    win = (run.strain >= strain_lo) & (run.strain <= strain_hi)
    up = win & (d > 0)
    down = win & (d < 0)
    if not up.any() or not down.any():
        raise InvalidInput(
            f"loop_plateaus: no loading and unloading samples with strain in [{strain_lo}, "
            f"{strain_hi}]"
        )
    return float(np.median(run.stress_pa[up])), float(np.median(run.stress_pa[down]))


def plateau_loop(
    mat: MasMaterial,
    temperature_k: float,
    *,
    strain_rate_per_s: float | None = None,
    max_strain: float = 0.06,
    samples: int = 241,
) -> MasRun:
    """The isothermal strain loop 0 -> ``max_strain`` -> 0 of austenite at a constant rate.

    The rate is the material's calibration rate (``plateau_strain_rate_per_s``, else
    :data:`PLATEAU_STRAIN_RATE_PER_S`) unless ``strain_rate_per_s`` is given; the default loop
    takes 12 s. The twin measures on it the plateaus it compares with the thesis' sigma_M(T)
    and sigma_A(T) (section 2.5).
    """
    rate = strain_rate_per_s
    if rate is None:
        rate = mat.plateau_strain_rate_per_s
    if rate is None:
        rate = PLATEAU_STRAIN_RATE_PER_S
    if not (math.isfinite(rate) and rate > 0 and math.isfinite(max_strain) and max_strain > 0):
        raise InvalidInput(
            f"plateau_loop: strain rate {rate!r} /s and max strain {max_strain!r} must be > 0"
        )
    half = max_strain / rate
    t = np.linspace(0.0, 2.0 * half, samples)
    eps = (t, np.interp(t, [0.0, half, 2.0 * half], [0.0, max_strain, 0.0]))
    return simulate_strain(t, eps, temperature_k, mat)


def measured_plateaus(
    mat: MasMaterial, temperature_k: float, *, strain_rate_per_s: float | None = None
) -> tuple[float, float]:
    """(forward, reverse) plateau stresses [Pa] of :func:`plateau_loop`, read over
    :data:`PLATEAU_WINDOW`: ``(sigma_A(T), sigma_M(T))`` at the calibration rate."""
    run = plateau_loop(mat, temperature_k, strain_rate_per_s=strain_rate_per_s)
    return loop_plateaus(run, *PLATEAU_WINDOW)


def simulate_heated_wire(
    times_s: ArrayLike,
    current_a: History,
    stress_pa: History,
    thermal: SleeveThermal,
    mat: MasMaterial,
    *,
    x0: tuple[float, float] = (1.0, 0.0),
    method: str = "BDF",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step_s: float | None = None,
) -> MasRun:
    """One Joule-heated wire under a stress history: MAS coupled two-way to the thermal model.

    The thermal model (:class:`twin.thermal.sleeve.SleeveThermal`, sleeve or bare wire, tendon 0 of its
    state as the start) is driven by ``i^2 R(x)`` (2.16) plus the latent heat
    ``H V_w (dx+/dt + dx-/dt)`` (2.15, sign corrected), and its wire temperature drives the phase
    kinetics (2.10/2.11): the thesis' complete single-tendon model of section 2.7. This is the
    Fig 2.16/2.17 experiment: a dead load on a wire heated by a constant current.

    Args:
        current_a: the current history [A] (its sign does not matter).
        stress_pa: the stress history [Pa] (a dead load is a constant).
        thermal: a physical thermal model; it is not modified.
        x0: initial (x+, x-), default detwinned M+.
    """
    t = np.asarray(times_s, dtype=float).reshape(-1)
    if t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise InvalidInput("MAS: times_s must be finite and strictly increasing (>= 2 samples)")
    cur = _history(current_a, "current_a")
    sig = _history(stress_pa, "stress_pa")
    offsets = np.zeros(1)
    xp0, xm0 = _initial(x0, offsets)
    a_mat, b_vec = thermal.system_matrices
    m = b_vec.size
    amb = thermal.ambient_temperature_k
    latent = thermal.params.sma.latent_heat_j_m3 * thermal.wire_volume_m3
    t_floor = mat.lowest_temperature_k + 1.0

    def rates(tt: float, y: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        xp, xm = np.clip(y[m : m + 1], 0.0, 1.0), np.clip(y[m + 1 :], 0.0, 1.0)
        # a Newton iterate may try any temperature; the rates are evaluated within the model's
        # range, the accepted trajectory is checked below
        temp_k = max(amb + float(y[0]), t_floor)
        p_pa, p_ap, p_ma, p_am = transition_rates(sig(tt), temp_k, mat)
        xa = 1.0 - xp - xm
        dxp, dxm = -p_pa * xp + p_ap * xa, -p_ma * xm + p_am * xa
        i = cur(tt)
        power = i * i * float(tendon_resistance_ohm(thermal.params, xp[0], xm[0]))
        return dxp, dxm, power + latent * float(dxp[0] + dxm[0])

    def rhs(tt: float, y: FloatArray) -> FloatArray:
        dxp, dxm, power = rates(tt, y)
        return np.concatenate([a_mat @ y[:m] + b_vec * power, dxp, dxm])

    y0 = np.concatenate([thermal.get_state()[0], xp0, xm0])
    sol = solve_ivp(
        rhs,
        (t[0], t[-1]),
        y0,
        method=method,
        t_eval=t,
        rtol=rtol,
        atol=atol,
        max_step=float(np.min(np.diff(t))) if max_step_s is None else max_step_s,
    )
    if not sol.success or not np.all(np.isfinite(sol.y)):
        raise PhysicsError(f"MAS heated wire: solve_ivp ({method}) failed: {sol.message}")
    for temp_k in amb + sol.y[0]:
        _check_temperature(mat, float(temp_k), offsets)
    xp = np.clip(sol.y[m : m + 1].T, 0.0, 1.0)
    xm = np.clip(sol.y[m + 1 :].T, 0.0, 1.0)
    sig_t = np.array([sig(tt) for tt in t])
    eps = strain_from_stress(sig_t[:, None], xp, xm, mat).mean(axis=1)
    return MasRun(t, amb + sol.y[0], sig_t, eps, xp, xm, int(sol.nfev))
