"""Tendon materials: named HRNN files, and the calibration of the measured wire to the thesis wire.

Two files live in ``twin/data/materials/`` (package data; provenance in ``models/materials/README.md``):

* ``flexinol.npz``: the raw fit of a three-phase, stress-based HRNN to the three measured Flexinol
  isobaric curves (``twin/data/flexinol``).
* ``flexinol_thesis.npz`` (the default): the same network mapped by :func:`calibrate` to the
  thesis wire: sigma_M(85 C) = 190 MPa and sigma_M(95 C) = 225 MPa by the thesis' own definition,
  where the optimal load line of one tendon on the tube crosses the unloading curves (section 2.5,
  Figs 2.13b/2.14; :class:`ThesisTargets`, :func:`load_line_stresses`). The measured wire
  transforms 10-20 K higher and its thresholds move about twice as fast with stress (~8 MPa/K).

The calibration (:class:`Calibration`) keeps the neurons' spread in temperature at the pivot
stress and changes how the thresholds move with stress: one slope a for all neurons, the thesis'
stress hysteresis Delta = 60 MPa for each, T_f moved so that the neuron's forward threshold at the
pivot stress lies ``temperature_offset_k`` lower than before; then the room-temperature floors
(no neuron austenitic, none recovering at zero stress, at 24 C). :func:`fit_calibration` solves
(offset, a) for the two load-line stresses.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons, load_hrnn

__all__ = [
    "DEFAULT_MATERIAL",
    "MATERIALS_ENV",
    "Calibration",
    "ThesisTargets",
    "calibrate",
    "fit_calibration",
    "isobaric_cycle",
    "transformation_temperatures",
    "material_dirs",
    "material_names",
    "resolve_material",
    "load_material",
    "load_material_with_metadata",
    "antagonistic_check",
    "characteristics",
    "plot_fit",
    "build_default_materials",
]

DEFAULT_MATERIAL = "flexinol_thesis"
"""Name of the default tendon material (the calibrated Flexinol fit)."""

MATERIALS_ENV = "CATHETER_TWIN_MATERIALS"
"""Environment variable naming an extra folder searched first for material files."""

_KELVIN = 273.15


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def material_dirs() -> list[Path]:
    """Folders searched for ``<name>.npz``, in order: ``$CATHETER_TWIN_MATERIALS`` (if set), the
    the packaged ``twin/data/materials``."""
    here = Path(__file__).resolve()
    dirs = []
    env = os.environ.get(MATERIALS_ENV)
    if env:
        dirs.append(Path(env))
    dirs.append(here.parents[1] / "data" / "materials")
    return dirs


def material_names() -> list[str]:
    """Names of the material files that can be loaded by name."""
    names: set[str] = set()
    for d in material_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.npz"))
    return sorted(names)


def resolve_material(name_or_path: str | Path = DEFAULT_MATERIAL) -> Path:
    """The file of a material: an existing path as given, else ``<name>.npz`` in
    :func:`material_dirs`.

    Raises:
        UnknownName: no such file or name; the message lists the known names.
    """
    p = Path(name_or_path)
    if p.suffix == ".npz" or p.parent != Path("."):
        if p.is_file():
            return p
        raise UnknownName(f"material file {str(p)!r} not found")
    for d in material_dirs():
        cand = d / f"{p.name}.npz"
        if cand.is_file():
            return cand
    raise UnknownName(
        f"unknown material {str(name_or_path)!r}; expected a .npz path or one of "
        f"{', '.join(material_names()) or '(none found)'}"
    )


def load_material_with_metadata(
    name_or_path: str | Path = DEFAULT_MATERIAL,
) -> tuple[ThreePhaseNeurons, dict[str, Any]]:
    """Load a material by name (``flexinol_thesis``, ``flexinol``) or path, with its metadata
    (provenance, fit errors, calibration). Raises :class:`UnknownName` or
    :class:`~twin.errors.DataFileError`."""
    return load_hrnn(resolve_material(name_or_path))


def load_material(name_or_path: str | Path = DEFAULT_MATERIAL) -> ThreePhaseNeurons:
    """Load a material's neurons by name or path (default: the calibrated thesis tendon)."""
    return load_material_with_metadata(name_or_path)[0]


# --------------------------------------------------------------------------------------------
# Isobaric characteristics
# --------------------------------------------------------------------------------------------


def isobaric_cycle(
    neurons: ThreePhaseNeurons,
    stress_pa: float,
    *,
    low_k: float = 293.15,
    high_k: float = 423.15,
    step_k: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cool from austenite at ``high_k`` to ``low_k`` and heat back, at constant stress.

    Returns:
        ``(temperature_k, detwinned_fraction, strain)`` along the heating branch from ``low_k`` to
        ``high_k`` in steps of at most ``step_k``: the w^2-weighted x_M+ (fixed neurons included)
        and the series output (3.23). The cooling is the ``"cooled"`` reset.
    """
    if neurons.batch_shape != ():
        raise InvalidInput(f"isobaric_cycle: one network expected, got {neurons.shape}")
    net = ThreePhaseHRNN(neurons, "series")
    net.reset(low_k, stress_pa, state="cooled", cooling_start_k=high_k, cooling_step_k=step_k)
    n = max(1, math.ceil((high_k - low_k) / step_k))
    temps = low_k + (high_k - low_k) * np.arange(n + 1) / n
    frac = np.empty(n + 1)
    strain = np.empty(n + 1)
    for i, t in enumerate(temps):
        net.update(stress_pa, t)
        frac[i] = float(net.mean_fractions()[0])
        strain[i] = float(net.strain(stress_pa))
    return temps, frac, strain


def _cooling_curve(
    neurons: ThreePhaseNeurons, stress_pa: float, low_k: float, high_k: float, step_k: float
) -> tuple[np.ndarray, np.ndarray]:
    net = ThreePhaseHRNN(neurons, "series")
    net.reset(high_k, stress_pa, state="austenite")
    n = max(1, math.ceil((high_k - low_k) / step_k))
    temps = high_k + (low_k - high_k) * np.arange(n + 1) / n
    frac = np.empty(n + 1)
    for i, t in enumerate(temps):
        net.update(stress_pa, t)
        frac[i] = float(net.mean_fractions()[0])
    return temps, frac


def _crossing(temps: np.ndarray, frac: np.ndarray, level: float) -> float:
    """First temperature along the branch where ``frac`` crosses ``level`` (linear interp.)."""
    above = frac >= level
    idx = np.flatnonzero(above[:-1] != above[1:])
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    f0, f1 = frac[i], frac[i + 1]
    lam = 0.5 if f1 == f0 else (level - f0) / (f1 - f0)
    return float(temps[i] + lam * (temps[i + 1] - temps[i]))


def transformation_temperatures(
    neurons: ThreePhaseNeurons,
    stress_pa: float,
    recovered: Sequence[float] = (0.05, 0.5, 0.95),
    *,
    low_k: float = 293.15,
    high_k: float = 423.15,
    step_k: float = 0.1,
) -> dict[str, dict[float, float]]:
    """Temperatures [K] at which a given fraction of the detwinned strain is recovered on heating
    (reverse, M+ -> A) and has formed again on cooling (forward), at constant stress.

    The fraction refers to the detwinned fraction at ``low_k`` after cooling under the stress.
    NaN where the branch does not reach the level inside [low_k, high_k].
    """
    t_h, f_h, _ = isobaric_cycle(neurons, stress_pa, low_k=low_k, high_k=high_k, step_k=step_k)
    t_c, f_c = _cooling_curve(neurons, stress_pa, low_k, high_k, step_k)
    full = max(float(f_h[0]), 1e-12)
    heat = {q: _crossing(t_h, 1.0 - f_h / full, q) for q in recovered}
    # on cooling, "recovered q" is reached when the formed fraction drops to 1 - q from above
    cool = {q: _crossing(t_c[::-1], 1.0 - f_c[::-1] / full, q) for q in recovered}
    return {"heating": heat, "cooling": cool}


# --------------------------------------------------------------------------------------------
# Calibration to the thesis wire
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Calibration:
    """Map from the measured wire to the thesis wire (applied by :func:`calibrate`).

    Attributes:
        temperature_offset_k: How much lower each neuron's forward threshold lies at the pivot
            stress after calibration [K].
        slope_pa_k: a_f of every neuron after calibration [Pa/K] (the thesis: 3.5 MPa/K; the
            measured neurons have 3-20 MPa/K, ~8 on average). Each neuron keeps its temperature
            hysteresis Delta sigma / a_f.
        pivot_stress_pa: Stress at which the neurons' spread in temperature is kept [Pa].
        margin_pa: Loop margin m [Pa]: after calibration sigma_M+/- >= m and
            Delta sigma - sigma_M+/- >= m (Delta sigma widened to 2 m where needed), see
            :data:`twin.sma.fit.LOOP_MARGIN` (25 / chi_m = 25 MPa at chi_m = 1e-6 /Pa).
        min_reverse_temperature_k: Lowest temperature at which any neuron may start to recover
            at zero stress [K] (30 C: the thesis line sigma_M(T) reaches 0 at 30.7 C,
            equations.md 2). Below it a neuron's detwinned state must be stable (sigma_r <= -m)
            at zero load, like the thesis wire's (sigma_M(24 C) < 0); a neuron that reverts at
            room temperature under the pretension and re-detwins on the next update makes the
            sigma(k-1) pair scheme chatter.
        min_temperature_f_k: Lowest T_f after calibration [K] (25 C, the T_f of the neuron
            equivalent to Table 2.1): no neuron is austenite at the 24 C ambient (f_A <= S(-5) =
            0.7 %). Without it the 10 K lower thresholds of the load-line calibration left 13 % of
            the wire austenitic at room temperature; heated once, that part never returned to
            martensite at the low stresses after cooling and the pair's residual bend grew to
            20-21 deg (docs/decisions.md 2026-12-16). 0 switches it off.
        width_pa: Delta sigma of every neuron after calibration [Pa] (60 MPa = the thesis'
            Delta = sigma_A - sigma_M, Table 2.1), widened to 2 m where needed; None keeps each
            neuron's hysteresis in kelvin (Delta sigma' = a Delta sigma / a_f), which put the
            measured wire's ~20 K (78 MPa at 3.9 MPa/K) into the thesis wire.
        weight_sum: sum w^2 of the transforming neurons after calibration (None: unchanged).
            The measured wire recovers 0.78 eps_T (4.1-4.6 % strain at 50-200 MPa); the thesis
            wire recovers all of eps_T = 0.053 (MAS: x+ + x- = 1) and is installed at
            eps_p = 0.0425 = 0.8 eps_T, keeping a detwinning reserve in the antagonist. 1.0 scales
            the weights up by 1 / sum w^2 and removes the fixed austenite neuron (3.10).
    """

    temperature_offset_k: float
    slope_pa_k: float
    pivot_stress_pa: float = 200e6
    margin_pa: float = 25e6
    min_reverse_temperature_k: float = 297.15
    weight_sum: float | None = 1.0
    min_temperature_f_k: float = 298.15
    width_pa: float | None = 60e6

    def __post_init__(self) -> None:
        for name in ("temperature_offset_k", "slope_pa_k", "pivot_stress_pa"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise InvalidParameter(f"Calibration.{name} = {v!r}: must be finite")
        if self.slope_pa_k <= 0:
            raise InvalidParameter(f"Calibration.slope_pa_k = {self.slope_pa_k!r}: must be > 0")
        if not (
            math.isfinite(self.min_reverse_temperature_k) and self.min_reverse_temperature_k > 0
        ):
            raise InvalidParameter(
                f"Calibration.min_reverse_temperature_k = {self.min_reverse_temperature_k!r}: "
                "must be > 0 K"
            )
        if self.weight_sum is not None and not (0.0 < self.weight_sum <= 1.0):
            raise InvalidParameter(
                f"Calibration.weight_sum = {self.weight_sum!r}: must be in (0, 1] or None"
            )
        if not (math.isfinite(self.margin_pa) and self.margin_pa >= 0):
            raise InvalidParameter(f"Calibration.margin_pa = {self.margin_pa!r}: must be >= 0")
        if not (math.isfinite(self.min_temperature_f_k) and self.min_temperature_f_k >= 0):
            raise InvalidParameter(
                f"Calibration.min_temperature_f_k = {self.min_temperature_f_k!r}: must be >= 0 K"
            )
        if self.width_pa is not None and not (math.isfinite(self.width_pa) and self.width_pa > 0):
            raise InvalidParameter(f"Calibration.width_pa = {self.width_pa!r}: must be > 0")

    def to_dict(self) -> dict[str, float | None]:
        return {k: (None if v is None else float(v)) for k, v in asdict(self).items()}


def calibrate(neurons: ThreePhaseNeurons, cal: Calibration) -> ThreePhaseNeurons:
    """Apply a :class:`Calibration` to every neuron (3.17), (3.18), (3.21).

    a_f' = a (one slope for all neurons) and Delta sigma' = ``cal.width_pa`` (or, with None,
    a Delta sigma / a_f: the same hysteresis in kelvin); the forward
    threshold at the pivot stress, T_fwd(sigma_p) = T_f + (sigma_p - sigma_M+/-) / a_f, moves by
    -offset; T_f' follows from the line through it: T_f' = T_fwd(sigma_p) - offset -
    (sigma_p - sigma_M+/-') / a. So every threshold moves with stress at 1/a K/Pa as in the
    thesis, each neuron keeps its hysteresis Delta sigma'/a_f' = Delta sigma/a_f [K], and the
    neurons keep their spread of T_fwd at the pivot stress (parallel lines: at every stress).

    Loop margins: Delta sigma' >= 2 m and m <= sigma_M+/-' <= Delta sigma' - m. Stable at room
    temperature: where a neuron would start to recover at zero stress below T_min, i.e.
    T_f' + (Delta sigma' - sigma_M+/-' - m) / a < T_min, its T_f' is raised to meet T_min (its
    thresholds move up rigidly), and no T_f' lies below ``cal.min_temperature_f_k``. Raises
    InvalidParameter if a T_f' would not be > 0 K.
    With ``weight_sum`` the squared weights are scaled to that sum
    (the fixed austenite neuron takes the rest, (3.10)); chi's are unchanged.
    """
    sp = cal.pivot_stress_pa
    af, width = neurons.slope_pa_k, neurons.width_pa
    s0 = neurons.sigma_twinned_pa
    t_fwd_new = neurons.temperature_f_k + (sp - s0) / af - cal.temperature_offset_k
    af_new = np.full_like(af, cal.slope_pa_k)
    m = cal.margin_pa
    width_new = np.maximum(
        cal.slope_pa_k * width / af if cal.width_pa is None else np.full_like(af, cal.width_pa),
        2.0 * m,
    )
    s0_new = np.clip(s0, m, width_new - m)
    tf_new = t_fwd_new - (sp - s0_new) / af_new
    tf_floor = cal.min_reverse_temperature_k - (width_new - s0_new - m) / af_new
    tf_new = np.maximum(np.maximum(tf_new, tf_floor), cal.min_temperature_f_k)
    if np.any(tf_new <= 0):
        raise InvalidParameter(
            f"calibrate: {cal} gives T_f down to {tf_new.min():.1f} K; must stay > 0 K"
        )
    changes: dict[str, Any] = {
        "temperature_f_k": tf_new,
        "slope_pa_k": af_new,
        "sigma_twinned_pa": s0_new,
        "width_pa": width_new,
    }
    if cal.weight_sum is not None:
        w2 = neurons.weight**2
        total = np.sum(w2, axis=-1, keepdims=True)
        if np.any(total <= 0):
            raise InvalidParameter("calibrate: weight_sum given but the neurons carry no weight")
        changes["weight"] = np.sqrt(w2 * (cal.weight_sum / total))
        rest = 1.0 - cal.weight_sum - np.asarray(neurons.fixed_detwinned_weight) ** 2
        changes["fixed_austenite_weight"] = np.sqrt(np.maximum(rest, 0.0))
    return neurons.replace(**changes)


@dataclass(frozen=True)
class ThesisTargets:
    """The thesis' transformation stresses by its own definition (section 2.5, Figs 2.13b and
    2.14, next to (2.18)-(2.19)): where the optimal load line sigma = K (eps_p - eps) (2.17) of
    one tendon bending the tube alone crosses the unloading curves, i.e. the stress of the
    single-tendon load-line equilibrium (:func:`twin.sma.pcb.simulate_load_line`) when the wire
    is heated from ``ambient_k``.

    Attributes:
        stress_low_pa, temperature_low_k: sigma_M(85 C) = 190 MPa.
        stress_high_pa, temperature_high_k: sigma_M(95 C) = 225 MPa.
        ambient_k: Where the heating starts, the wire installed at its pre-strain [K].
    """

    stress_low_pa: float = 190e6
    temperature_low_k: float = 85.0 + _KELVIN
    stress_high_pa: float = 225e6
    temperature_high_k: float = 95.0 + _KELVIN
    ambient_k: float = 24.0 + _KELVIN

    @property
    def slope_pa_k(self) -> float:
        return (self.stress_high_pa - self.stress_low_pa) / (
            self.temperature_high_k - self.temperature_low_k
        )


def load_line_stresses(
    neurons: ThreePhaseNeurons,
    temperatures_k: Sequence[float],
    *,
    ambient_k: float = 24.0 + _KELVIN,
    step_k: float = 0.5,
) -> np.ndarray:
    """Single-tendon load-line equilibrium stress [Pa] at each temperature of one heating from
    ``ambient_k`` (section 2.5; :func:`twin.sma.pcb.simulate_load_line`), read by linear
    interpolation between samples ``step_k`` apart."""
    from twin.sma.pcb import simulate_load_line

    top = max(temperatures_k)
    n = max(2, math.ceil((top - ambient_k) / step_k) + 1)
    temps = np.linspace(ambient_k, top, n)
    sigma = simulate_load_line(neurons, temps).sigma_plus_pa
    return np.interp(np.asarray(temperatures_k, dtype=float), temps, sigma)


def fit_calibration(
    neurons: ThreePhaseNeurons,
    targets: ThesisTargets | None = None,
    *,
    pivot_stress_pa: float = 200e6,
    tol_pa: float = 0.05e6,
    max_evaluations: int = 60,
    **cal_kw: Any,
) -> tuple[Calibration, dict[str, float]]:
    """Find (offset, slope) so that the calibrated tendon's load-line equilibrium (2.17) reaches
    190 MPa at 85 C and 225 MPa at 95 C (:class:`ThesisTargets`).

    A damped Newton iteration on the two stress errors in MPa, started from the thesis slope and
    no offset. Returns the calibration and a report (achieved
    stresses in MPa, evaluations). ``cal_kw`` are the other :class:`Calibration` fields.

    Raises:
        InvalidParameter: No calibration within ``tol_pa`` of both targets.
    """
    from twin.sma.fit import default_margin_pa

    tg = targets or ThesisTargets()
    at = (tg.temperature_low_k, tg.temperature_high_k)
    want = np.array([tg.stress_low_pa, tg.stress_high_pa]) / 1e6
    calls = 0
    cal_kw.setdefault("margin_pa", default_margin_pa(neurons.update_rule, neurons.chi_m_per_pa))

    def cal_of(x: np.ndarray) -> Calibration:
        return Calibration(float(x[0]), float(x[1]) * 1e6, pivot_stress_pa, **cal_kw)

    def errors(x: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        got = load_line_stresses(calibrate(neurons, cal_of(x)), at, ambient_k=tg.ambient_k)
        return np.asarray(got / 1e6 - want)

    # Newton on (offset [K], slope [MPa/K]) with a forward-difference Jacobian (steps of 0.2 K
    # and 0.05 MPa/K: the stresses are read from a 0.5 K sampled heating, so much smaller steps
    # see the sampling), each step at most 5 K and 1 MPa/K and halved until the error shrinks;
    # slope kept >= 0.5 MPa/K.
    x = np.array([0.0, tg.slope_pa_k / 1e6])
    r = errors(x)
    steps = np.array([0.2, 0.05])
    while calls < max_evaluations and np.max(np.abs(r)) > tol_pa / 1e6:
        jac = np.column_stack(
            [(errors(x + np.eye(2)[i] * steps[i]) - r) / steps[i] for i in (0, 1)]
        )
        try:
            dx = -np.linalg.solve(jac, r)
        except np.linalg.LinAlgError:
            break
        dx *= min(1.0, 1.0 / max(abs(dx[0]) / 5.0, abs(dx[1]) / 1.0, 1e-300))
        lam = 1.0
        while calls < max_evaluations:
            x_new = x + lam * dx
            x_new[1] = max(x_new[1], 0.5)
            r_new = errors(x_new)
            if np.max(np.abs(r_new)) < np.max(np.abs(r)):
                x, r = x_new, r_new
                break
            lam *= 0.5
        else:
            break
    cal = cal_of(x)
    got = (r + want) * 1e6  # the load-line stresses at x, from its last evaluation
    if np.max(np.abs(r)) > tol_pa / 1e6:
        raise InvalidParameter(
            f"fit_calibration: no calibration reaches the load-line targets {want.tolist()} MPa "
            f"(best {np.round(got / 1e6, 2).tolist()} MPa at offset {cal.temperature_offset_k:.2f}"
            f" K, slope {cal.slope_pa_k / 1e6:.3f} MPa/K)"
        )
    report = {
        "evaluations": float(calls),
        "load_line_stress_at_low_temperature_mpa": float(got[0] / 1e6),
        "load_line_stress_at_high_temperature_mpa": float(got[1] / 1e6),
    }
    return cal, report


# --------------------------------------------------------------------------------------------
# Checks and the build of the default materials
# --------------------------------------------------------------------------------------------


def antagonistic_check(
    neurons: ThreePhaseNeurons,
    *,
    ambient_c: float = 24.0,
    peak_c: float = 95.0,
    step_k: float = 0.5,
) -> dict[str, float]:
    """Quasi-static PCB pair (:mod:`twin.sma.pcb`, series scheme 3.62-3.71): xz+ heated from
    ``ambient_c`` to ``peak_c`` and cooled back, xz- held at ambient; both tendons installed
    prestrained at theta = 0. Returns the bend at the peak, the residual bend after cooling and
    the largest bend [deg]. The thesis: 0-90 deg, residual about 10 deg (thesis-facts.md)."""
    from twin.sma.pcb import simulate_pair

    n = max(2, math.ceil((peak_c - ambient_c) / step_k) + 1)
    up = np.linspace(ambient_c, peak_c, n)
    t_plus = np.concatenate([up, up[::-1][1:]]) + _KELVIN
    t_minus = np.full_like(t_plus, ambient_c + _KELVIN)
    theta = np.degrees(simulate_pair(neurons, neurons, t_plus, t_minus).theta_rad)
    return {
        "theta_at_peak_deg": float(theta[n - 1]),
        "residual_deg": float(theta[-1]),
        "max_deg": float(np.max(theta)),
    }


def characteristics(neurons: ThreePhaseNeurons) -> dict[str, Any]:
    """Transformation temperatures [C] (5/50/95 % recovered on heating, formed on cooling) at
    50, 100, 190, 200 and 225 MPa, and the stress hysteresis at 200 MPa (50 % points times the
    thresholds' slope) — the numbers the README reports."""
    out: dict[str, Any] = {}
    for s in (50e6, 100e6, 190e6, 200e6, 225e6):
        tt = transformation_temperatures(neurons, s)
        out[f"{s / 1e6:.0f}MPa"] = {
            branch: {f"{q:g}": round(v - _KELVIN, 2) for q, v in vals.items()}
            for branch, vals in tt.items()
        }
    h = out["200MPa"]
    out["hysteresis_k_at_200MPa"] = round(h["heating"]["0.5"] - h["cooling"]["0.5"], 2)
    return out


def plot_fit(
    neurons: ThreePhaseNeurons, curves: Sequence[Any], path: str | Path, title: str = ""
) -> None:
    """Fit-vs-data figure: measured strain (dots) and the network (lines) against temperature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from twin.sma.fit import curve_errors, predict_strain

    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 4), sharey=True)
    for ax, c in zip(np.atleast_1d(axes), curves, strict=True):
        pred = predict_strain(neurons, c)
        err = curve_errors(pred, c)
        ax.plot(c.temperature_c, c.strain * 100, "k.", ms=2, label="measured")
        ax.plot(c.temperature_c, pred * 100, "r-", lw=1, label="HRNN")
        ax.set_title(f"{c.label}: RMSE {err['rmse_strain']:.1e}")
        ax.set_xlabel("temperature [C]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("strain [%]")
    np.atleast_1d(axes)[0].legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def build_default_materials(
    data_dir: str | Path | None = None,
    out_dir: str | Path | None = None,
    *,
    n_neurons: int = 300,
    seed: int = 0,
    refine: bool = False,
) -> dict[str, Any]:
    """Fit ``flexinol.npz`` to the measured curves, derive ``flexinol_thesis.npz``, plot both.

    Reproduce with ``python -m twin.sma.material`` (writes ``twin/data/materials``).
    """
    import hashlib
    import time

    from twin.sma.data import read_isobaric
    from twin.sma.fit import fit_three_phase
    from twin.sma.hrnn import save_hrnn

    root = Path(__file__).resolve().parents[1] / "data" / "materials"
    out = Path(out_dir) if out_dir is not None else root
    data = Path(data_dir) if data_dir is not None else root.parent / "flexinol"
    files = sorted(data.glob("isobaric_*MPa.txt"), key=lambda p: int(p.stem.split("_")[1][:-3]))
    if not files:
        raise UnknownName(f"no isobaric_*MPa.txt files in {data}")
    curves = [read_isobaric(p) for p in files]
    t0 = time.perf_counter()
    fit = fit_three_phase(curves, n_neurons=n_neurons, seed=seed, refine=refine)
    fit_s = time.perf_counter() - t0
    provenance = {
        "data": "Flexinol isobaric curves, maestrolab/calibrating data/NiTi_flexinol "
        "(twin/data/flexinol/README.md)",
        "data_files": {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in files},
        "date": time.strftime("%Y-%m-%d"),
        "code": "twin.sma.material.build_default_materials",
    }
    raw_meta = {
        **provenance,
        "kind": "raw fit: three-phase stress-based HRNN (thesis 3.6 setting)",
        "fit": fit.settings,
        "fit_seconds": fit_s,
        "n_neurons": fit.neurons.n_neurons,
        "errors": fit.errors,
        "train_rmse": fit.train_rmse,
        "validation_rmse": fit.validation_rmse,
        "characteristics": characteristics(fit.neurons),
    }
    cal, rep = fit_calibration(fit.neurons)
    thesis = calibrate(fit.neurons, cal)
    pair = antagonistic_check(thesis)
    pair_full_duty = antagonistic_check(thesis, peak_c=102.0)
    thesis_meta = {
        **provenance,
        "kind": "flexinol.npz calibrated to the thesis wire (section 2.5): sigma_M(85 C) = "
        "190 MPa, sigma_M(95 C) = 225 MPa where the single-tendon load line (2.17) crosses the "
        "unloading curves (the load-line equilibrium heated from 24 C)",
        "calibration": cal.to_dict(),
        "calibration_targets": asdict(ThesisTargets()),
        "calibration_report": rep,
        "characteristics": characteristics(thesis),
        "antagonistic_pair_24_95_24_c": pair,
        "antagonistic_pair_24_102_24_c": pair_full_duty,
        "n_neurons": thesis.n_neurons,
    }
    out.mkdir(parents=True, exist_ok=True)
    save_hrnn(out / "flexinol.npz", fit.neurons, raw_meta)
    save_hrnn(out / "flexinol_thesis.npz", thesis, thesis_meta)
    plot_fit(
        fit.neurons,
        curves,
        out / "flexinol_fit.png",
        f"flexinol.npz: {fit.neurons.n_neurons} neurons, chi_m = {fit.neurons.chi_m_per_pa:g} /Pa",
    )
    return {"raw": raw_meta, "thesis": thesis_meta}


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(build_default_materials(), indent=1, default=str))
