"""Fitting HRNN tendon models: Levenberg-Marquardt (3.5)-(3.9), normalisation (3.10), re-seeding.

Two layers:

* A generic Levenberg-Marquardt trainer, :func:`levenberg_marquardt`, that takes ANY residual
  function ``r(x)`` (and its Jacobian, exact or by :func:`finite_difference_jacobian`), with early
  stopping on a validation residual. The later PCB identification through the implicit scheme
  (3.8.3) reuses it with its own forward model.
* The three-phase, stress-based (series) network on isobaric heating/cooling curves (thesis 3.5.3
  and 3.6 setting), :func:`fit_three_phase`: random neurons, non-negative least squares on the
  squared weights (the converged limit of weights-only LM, because the output (3.23) is linear in
  w^2), genetic re-seeding of the neurons that carry no weight (3.5.3), early stopping on a
  validation set, and optional LM refinement of all neuron parameters with the exact Jacobian from
  :func:`neuron_strains_with_sensitivity`.

Weight normalisation (3.10), sum w^2 = 1, is an option. With the thesis eps_T = 0.053 it cannot fit
a wire that recovers only 4.1-4.6 % strain (hrnn-fitting.md); ``normalisation="fixed_austenite"``
keeps sum w^2 = 1 by giving the remainder to the fixed always-austenite neuron of section 3.8.3,
which keeps the austenite elastic modulus right without restricting the transforming neurons.

Strain reference: the data are zero in full austenite under load, so the prediction compared with
them is the network strain (3.23) minus the elastic austenite strain sigma / E_A.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from scipy.special import expit

from twin.errors import InvalidInput, InvalidParameter
from twin.sma.data import IsobaricCurve
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons, UpdateRule

__all__ = [
    "ResidualFn",
    "LMResult",
    "levenberg_marquardt",
    "finite_difference_jacobian",
    "jacobian_error",
    "NeuronRanges",
    "InputSchedule",
    "input_schedule",
    "sample_neurons",
    "transition_temperatures",
    "slope_range_from_curves",
    "neuron_strains",
    "neuron_strains_with_sensitivity",
    "predict_strain",
    "curve_errors",
    "FitResult",
    "fit_three_phase",
    "LOOP_MARGIN",
    "STATIC_MARGIN",
    "DEFAULT_TWINNED_MPA",
    "default_margin_pa",
    "HELD_OUT_SLOPE_MPA_K",
    "interpolation_baseline",
]

ResidualFn = Callable[[np.ndarray], np.ndarray]
Normalisation = Literal["none", "fixed_austenite", "thesis"]

# --------------------------------------------------------------------------------------------
# Generic Levenberg-Marquardt (3.5)-(3.9)
# --------------------------------------------------------------------------------------------


def finite_difference_jacobian(
    residual: ResidualFn, x: np.ndarray, *, rel_step: float = 1e-6, abs_step: float = 1e-8
) -> np.ndarray:
    """Central-difference Jacobian ``J[k, j] = d r_k / d x_j``.

    Args:
        residual: The residual function.
        x: Where to differentiate.
        rel_step: Step relative to ``|x_j|``.
        abs_step: Smallest step (for ``x_j`` near 0).
    """
    x = np.asarray(x, dtype=float)
    r0 = np.asarray(residual(x), dtype=float)
    jac = np.empty((r0.size, x.size))
    for j in range(x.size):
        h = max(abs_step, rel_step * abs(x[j]))
        xp = x.copy()
        xm = x.copy()
        xp[j] += h
        xm[j] -= h
        jac[:, j] = (np.asarray(residual(xp)) - np.asarray(residual(xm))) / (2.0 * h)
    return jac


def jacobian_error(
    residual: ResidualFn,
    jacobian: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    **fd_kw: float,
) -> float:
    """Largest difference between an analytic Jacobian and central differences, relative to the
    largest entry of the finite-difference Jacobian (0 means identical)."""
    j_fd = finite_difference_jacobian(residual, x, **fd_kw)
    j_an = np.asarray(jacobian(np.asarray(x, dtype=float)))
    if j_an.shape != j_fd.shape:
        raise InvalidInput(f"jacobian: shape {j_an.shape}; residual gives {j_fd.shape}")
    scale = max(float(np.max(np.abs(j_fd))), 1e-300)
    return float(np.max(np.abs(j_an - j_fd)) / scale)


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes:
        x: The parameters returned: the best on the validation set when one was given, else the
            last accepted.
        cost: Training cost V = 1/2 sum r^2 at ``x`` (3.6).
        validation_cost: Validation cost at ``x`` (None without a validation set).
        epochs: Accepted LM steps taken.
        best_epoch: Epoch of ``x`` (0: the start).
        stopped_early: True when the validation cost stopped improving for ``patience`` epochs.
        cost_history: Training cost per epoch, starting with epoch 0.
        validation_history: Validation cost per epoch (empty without a validation set).
        message: Why it stopped.
    """

    x: np.ndarray
    cost: float
    validation_cost: float | None
    epochs: int
    best_epoch: int
    stopped_early: bool
    cost_history: np.ndarray
    validation_history: np.ndarray
    message: str


def levenberg_marquardt(
    residual: ResidualFn,
    x0: np.ndarray,
    jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
    *,
    validation: ResidualFn | None = None,
    lower: np.ndarray | float | None = None,
    upper: np.ndarray | float | None = None,
    max_epochs: int = 100,
    patience: int = 5,
    mu: float = 1e-3,
    mu_factor: float = 10.0,
    mu_max: float = 1e12,
    scaling: bool = True,
    ftol: float = 1e-10,
) -> LMResult:
    """Levenberg-Marquardt minimisation of V = 1/2 sum r(x)^2, implements (3.6)-(3.9).

    Each epoch solves ``(J^T J + mu D) dx = -J^T r`` (3.8), where ``D`` is the identity of (3.8)
    or, with ``scaling``, Marquardt's diag(J^T J) (parameters of different units); a step that
    lowers V is taken and mu shrinks by ``mu_factor``, otherwise mu grows and the step is tried
    again (3.9). Bounds are kept by projecting each trial point onto the box.

    Early stopping (thesis 3.5.3): when ``validation`` is given, the parameters with the lowest
    validation cost are returned, and training stops after ``patience`` epochs without a new best.

    Args:
        residual: ``r(x)``, any forward model's error vector (e.g. prediction - measurement).
        x0: Start parameters.
        jacobian: ``dr/dx`` of shape (len(r), len(x)); None uses central differences.
        validation: Residual on held-out data, for early stopping only.
        lower, upper: Box bounds (scalars or arrays), None for unbounded.
        max_epochs: Most accepted steps.
        patience: Epochs without validation improvement before stopping.
        mu: Initial damping.
        mu_factor: Damping change per accepted/rejected step.
        mu_max: Damping at which the search gives up (no descent direction left).
        scaling: Marquardt scaling of the damping term.
        ftol: Stop when the relative cost decrease of an accepted step is below this.
    """
    x = np.asarray(x0, dtype=float).copy()
    lo = np.full(x.shape, -np.inf) if lower is None else np.broadcast_to(lower, x.shape)
    hi = np.full(x.shape, np.inf) if upper is None else np.broadcast_to(upper, x.shape)
    if np.any(lo > hi):
        raise InvalidParameter("levenberg_marquardt: some lower bounds exceed the upper bounds")
    x = np.clip(x, lo, hi)
    jac_fn = jacobian or (lambda z: finite_difference_jacobian(residual, z))
    r = np.asarray(residual(x), dtype=float)
    cost = 0.5 * float(r @ r)
    costs = [cost]
    vals: list[float] = []
    best_x, best_val, best_epoch = x.copy(), math.inf, 0
    if validation is not None:
        rv = np.asarray(validation(x))
        best_val = 0.5 * float(rv @ rv)
        vals.append(best_val)
    epoch, since_best, message, stopped_early = 0, 0, "max_epochs reached", False
    while epoch < max_epochs:
        jac = np.asarray(jac_fn(x), dtype=float)
        g = jac.T @ r
        h = jac.T @ jac
        d = np.diag(h).copy() if scaling else np.ones(x.size)
        d = np.maximum(d, 1e-12 * max(float(d.max()), 1e-300))
        accepted = False
        while mu <= mu_max:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
                    step = scipy.linalg.solve(h + mu * np.diag(d), -g, assume_a="pos")
            except (np.linalg.LinAlgError, ValueError, scipy.linalg.LinAlgWarning):
                mu *= mu_factor  # too ill-conditioned at this damping: damp more
                continue
            x_new = np.clip(x + step, lo, hi)
            r_new = np.asarray(residual(x_new), dtype=float)
            cost_new = 0.5 * float(r_new @ r_new)
            if np.isfinite(cost_new) and cost_new < cost:
                accepted = True
                break
            mu *= mu_factor
        if not accepted:
            message = "no step lowers the cost (damping at its limit)"
            break
        mu = max(mu / mu_factor, 1e-15)
        epoch += 1
        rel = (cost - cost_new) / max(cost, 1e-300)
        x, r, cost = x_new, r_new, cost_new
        costs.append(cost)
        if validation is not None:
            rv = np.asarray(validation(x))
            v = 0.5 * float(rv @ rv)
            vals.append(v)
            if v < best_val:
                best_x, best_val, best_epoch, since_best = x.copy(), v, epoch, 0
            else:
                since_best += 1
                if since_best >= patience:
                    message, stopped_early = "validation cost stopped improving", True
                    break
        if rel < ftol:
            message = "relative cost decrease below ftol"
            break
    if validation is None:
        best_x, best_epoch = x, epoch
        out_cost, out_val = cost, None
    else:
        rb = np.asarray(residual(best_x))
        out_cost, out_val = 0.5 * float(rb @ rb), best_val
    return LMResult(
        x=best_x,
        cost=out_cost,
        validation_cost=out_val,
        epochs=epoch,
        best_epoch=best_epoch,
        stopped_early=stopped_early,
        cost_history=np.asarray(costs),
        validation_history=np.asarray(vals),
        message=message,
    )


# --------------------------------------------------------------------------------------------
# Three-phase network on isobaric curves
# --------------------------------------------------------------------------------------------

_KELVIN = 273.15


LOOP_MARGIN = 25.0
"""chi_m times the stress margin that keeps a neuron's state over a million updates: a twinned
neuron at zero stress detwins by S(-chi_m sigma_M+/-) per update and a detwinned one bleeds by
1 - S(chi_m (Delta sigma - sigma_M+/-)), so both margins need chi_m * margin >= 25 (e^-25 ~ 1e-11)
when the twin updates the HRNN at 1 kHz for minutes (mujoco-modeling.md 6: the bleed).

With the rate-independent update (the default, :class:`~twin.sma.hrnn.ThreePhaseNeurons`) nothing
accumulates over updates; the same margins then bound what a neuron loses once, at zero stress
(S(-25) ~ 1e-11), so a released wire keeps its detwinned strain and a slack twinned one stays
twinned."""


STATIC_MARGIN = 10.0
"""chi_m times the stress margin of the rate-independent update: nothing accumulates over
updates, so the margin only bounds what a neuron holds at zero stress once, S(-10) = 4.5e-5 of
its fraction (a released detwinned wire, a slack twinned one). 10 MPa at chi_m = 1e-6 /Pa; the
25 MPa of :data:`LOOP_MARGIN` gave the calibrated pair a residual bend of 21 deg (band 5-20,
docs/decisions.md 2026-12-16)."""

DEFAULT_TWINNED_MPA = (10.0, 45.0)
"""sigma_M+/- range [MPa] of the default fit: down to the static margin (the thesis' 3.6 fit
drew 9-50 MPa; the data are fully detwinned at 50 MPa at low temperature)."""


def default_margin_pa(update_rule: str, chi_m_per_pa: float) -> float:
    """The loop margin m [Pa] a neuron set with this update rule and sharpness needs:
    :data:`LOOP_MARGIN` / chi_m for the thesis' (3.12), :data:`STATIC_MARGIN` / chi_m for the
    rate-independent update."""
    return (STATIC_MARGIN if update_rule == "rate_independent" else LOOP_MARGIN) / chi_m_per_pa


HELD_OUT_SLOPE_MPA_K = (8.0, 20.0)
"""a_f range [MPa/K] for fits meant to predict stress levels they were not fitted on.

The default box (3-20 MPa/K) lets a fit on two Flexinol curves use slopes of 3-7 MPa/K that match
those curves but shift their transitions 0.14-0.33 K/MPa, where the data's onsets, middles and
ends move 0.055-0.15 K/MPa (:func:`slope_range_from_curves`: 6.7-18.3 MPa/K); extrapolated to
200 MPa the heating onset and end then come 9-11 K late. Drawing a_f from 8-20 MPa/K halves the
200 MPa held-out RMSE and cuts the 100 MPa one by a quarter (models/materials/README.md, held-out
curves), at the cost of a worse fit to the curves fitted (up to 8e-4 instead of 5.5e-4)."""


@dataclass(frozen=True)
class NeuronRanges:
    """Box from which random neurons are drawn, in coordinates that suit isobaric data.

    A neuron (T_f, a_f, sigma_M+/-, Delta sigma) is drawn as: its heating (reverse) transformation
    temperature at ``reference_stress_pa``, T_rev = T_f + (sigma_ref + Delta sigma - sigma_M+/-)
    / a_f; its slope a_f; its temperature hysteresis Delta sigma / a_f; and sigma_M+/- in MPa.
    Draws that break a constraint are drawn again: T_f >= ``min_temperature_f_c`` and the loop
    margins sigma_M+/- >= m and Delta sigma - sigma_M+/- >= m, m = :data:`LOOP_MARGIN` / chi_m
    (so detwinning is irreversible at low temperature, equations.md 1.5, and nothing bleeds).

    Attributes:
        reverse_temperature_c: Range of T_rev at the reference stress [C].
        slope_mpa_k: Range of a_f [MPa/K].
        hysteresis_k: Range of Delta sigma / a_f [K].
        twinned_mpa: Range of sigma_M+/- [MPa]; the thesis' 3.6 fit used 9-50 MPa, and a
            wire under 50 MPa is fully detwinned at low temperature in the data.
        reference_stress_pa: The stress T_rev refers to [Pa].
        min_temperature_f_c: Lowest T_f [C]. The data start fully martensitic at 30 C under
            every load, so a neuron still austenitic there (T_f well below 30 C) only serves to
            fit the measured loads and extrapolates badly.
        margin_pa: The loop margin m [Pa] (0: none); :func:`fit_three_phase` sets it from chi_m.
    """

    reverse_temperature_c: tuple[float, float] = (55.0, 135.0)
    slope_mpa_k: tuple[float, float] = (3.0, 20.0)
    hysteresis_k: tuple[float, float] = (3.0, 40.0)
    twinned_mpa: tuple[float, float] = (25.0, 45.0)
    reference_stress_pa: float = 100e6
    min_temperature_f_c: float = 32.0
    margin_pa: float = 25e6

    def __post_init__(self) -> None:
        for name in ("reverse_temperature_c", "slope_mpa_k", "hysteresis_k", "twinned_mpa"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InvalidParameter(f"NeuronRanges.{name} = {(lo, hi)!r}: need lo <= hi")
        if self.slope_mpa_k[0] <= 0 or self.hysteresis_k[0] <= 0 or self.twinned_mpa[0] < 0:
            raise InvalidParameter(
                "NeuronRanges: slope and hysteresis ranges must be > 0, twinned_mpa >= 0"
            )
        if not (math.isfinite(self.margin_pa) and self.margin_pa >= 0):
            raise InvalidParameter(f"NeuronRanges.margin_pa = {self.margin_pa!r}: must be >= 0")

    def lows_highs(self) -> tuple[np.ndarray, np.ndarray]:
        b = np.array(
            [self.reverse_temperature_c, self.slope_mpa_k, self.hysteresis_k, self.twinned_mpa]
        )
        return b[:, 0], b[:, 1]

    def to_params(self, u: np.ndarray) -> np.ndarray:
        """Neuron parameters (4, n) = (T_f [K], a_f [Pa/K], sigma_M+/- [Pa], Delta sigma [Pa])
        from sampling coordinates u (4, n)."""
        t_rev_k = u[0] + _KELVIN
        af = u[1] * 1e6
        width = u[2] * af
        s0 = u[3] * 1e6
        tf = t_rev_k - (self.reference_stress_pa + width - s0) / af
        return np.array([np.maximum(tf, 1.0), af, s0, width])

    def violations(self, u: np.ndarray) -> np.ndarray:
        """Columns of u (4, n) that break the T_f bound or the loop margins."""
        p = self.to_params(u)
        bad = p[0] < self.min_temperature_f_c + _KELVIN
        bad |= p[2] < self.margin_pa
        bad |= p[3] - p[2] < self.margin_pa
        return np.flatnonzero(bad)


def sample_neurons(
    rng: np.random.Generator,
    n: int,
    ranges: NeuronRanges | None = None,
    u: np.ndarray | None = None,
) -> np.ndarray:
    """``n`` random neurons, uniform in the :class:`NeuronRanges` box restricted by its
    constraints; returns u of shape (4, n) (convert with :meth:`NeuronRanges.to_params`).
    Given ``u`` (e.g. mutated neurons), only its columns that break a constraint are redrawn."""
    ranges = ranges or NeuronRanges()
    lo, hi = ranges.lows_highs()
    out = lo[:, None] + (hi - lo)[:, None] * rng.random((4, n)) if u is None else u.copy()
    for _ in range(1000):
        bad = ranges.violations(out)
        if bad.size == 0:
            return out
        out[:, bad] = lo[:, None] + (hi - lo)[:, None] * rng.random((4, bad.size))
    raise InvalidParameter(
        f"NeuronRanges: almost no neuron in the box meets its constraints: {ranges}"
    )


def transition_temperatures(
    curve: IsobaricCurve, levels: Sequence[float] = (0.9, 0.5, 0.1)
) -> dict[str, np.ndarray]:
    """Temperatures [K] at which each branch of a curve crosses fractions of its cold strain.

    The heating branch (up to the hottest sample) is read where the strain first falls below
    ``q`` times its first sample's strain; the cooling branch where it first rises above ``q``
    times its last sample's strain. Level 0.9 on heating is the onset of recovery, on cooling
    the end of the forward transformation.

    Returns:
        ``{"heating": (len(levels),), "cooling": (len(levels),)}``; NaN where never crossed.
    """
    i_hot = int(np.argmax(curve.temperature_k))
    out: dict[str, np.ndarray] = {}
    for name, sl, cold in (
        ("heating", slice(0, i_hot + 1), float(curve.strain[0])),
        ("cooling", slice(i_hot, None), float(curve.strain[-1])),
    ):
        t, e = curve.temperature_k[sl], curve.strain[sl]
        temps = []
        for q in levels:
            hit = (
                np.flatnonzero(e < q * cold) if name == "heating" else np.flatnonzero(e > q * cold)
            )
            temps.append(float(t[hit[0]]) if hit.size else math.nan)
        out[name] = np.asarray(temps)
    return out


def slope_range_from_curves(
    curves: Sequence[IsobaricCurve],
    levels: Sequence[float] = (0.9, 0.5, 0.1),
    pad: float = 0.0,
) -> tuple[float, float]:
    """Range of the neuron slope a_f [MPa/K] that the curves' own stress shifts call for.

    Each neuron's heating and cooling thresholds move by 1 / a_f per unit stress ((3.17), (3.18)
    with (3.20)-(3.22)), so the shift dT/dsigma of each transition level (onset, middle, end; see
    :func:`transition_temperatures`) between curves neighbouring in stress is one a_f the
    network needs. The range spans those, widened by the factor ``1 +/- pad``. Drawing the neurons
    from it (``NeuronRanges(slope_mpa_k=...)``) keeps a fit on few stress levels from using
    slopes that match the fitted curves but shift wrongly at other stresses (models/materials
    README: held-out curves).

    Raises:
        InvalidInput: Fewer than two curves of distinct stress, or no positive shift measured.
    """
    if not (math.isfinite(pad) and 0.0 <= pad < 1.0):
        raise InvalidParameter(f"slope_range_from_curves: pad = {pad!r}; need 0 <= pad < 1")
    ordered = sorted(curves, key=lambda c: c.nominal_stress_pa)
    if len(ordered) < 2 or ordered[0].nominal_stress_pa == ordered[-1].nominal_stress_pa:
        raise InvalidInput("slope_range_from_curves: needs curves at two or more stresses")
    slopes: list[float] = []
    for a, b in zip(ordered[:-1], ordered[1:], strict=True):
        ds_mpa = (b.nominal_stress_pa - a.nominal_stress_pa) / 1e6
        if ds_mpa <= 0:
            continue
        ta, tb = transition_temperatures(a, levels), transition_temperatures(b, levels)
        for branch in ("heating", "cooling"):
            dt = tb[branch] - ta[branch]
            slopes.extend(float(ds_mpa / d) for d in dt if math.isfinite(d) and d > 0)
    if not slopes:
        raise InvalidInput(
            "slope_range_from_curves: no transition moves to higher temperature with stress"
        )
    return min(slopes) * (1.0 - pad), max(slopes) * (1.0 + pad)


@dataclass(frozen=True)
class InputSchedule:
    """The fine input sequence that drives the network over one curve.

    The network starts in austenite at ``cooling_start_k`` and is cooled at the first sample's
    stress to the first sample's temperature in equal steps of at most ``max_step_k`` (the
    ``"cooled"`` reset of :meth:`ThreePhaseHRNN.reset`); between samples, temperature and stress
    are interpolated linearly in steps of at most ``max_step_k``, so the fitted neurons behave the
    same when the twin updates them often (mujoco-modeling.md 6: at most about 0.1 K per update).

    Attributes:
        temperature_k: T per network update, after the cooling prelude.
        stress_pa: sigma per update.
        output_index: Update index after which each data sample is read, shape (n_samples,).
        cooling_start_k: Start of the prelude [K].
        max_step_k: Largest temperature change per update [K].
    """

    temperature_k: np.ndarray
    stress_pa: np.ndarray
    output_index: np.ndarray
    cooling_start_k: float
    max_step_k: float


def input_schedule(
    curve: IsobaricCurve, max_step_k: float = 0.1, cooling_start_k: float = 413.15
) -> InputSchedule:
    """Build the :class:`InputSchedule` of a curve."""
    if not (math.isfinite(max_step_k) and max_step_k > 0):
        raise InvalidParameter(f"max_step_k = {max_step_k!r}: must be finite and > 0")
    t, s = curve.temperature_k, curve.stress_pa
    temps: list[np.ndarray] = [t[:1]]
    stresses: list[np.ndarray] = [s[:1]]
    for j in range(1, curve.n):
        m = max(1, math.ceil(abs(t[j] - t[j - 1]) / max_step_k - 1e-9))
        frac = np.arange(1, m + 1) / m
        temps.append(t[j - 1] + (t[j] - t[j - 1]) * frac)
        stresses.append(s[j - 1] + (s[j] - s[j - 1]) * frac)
    lengths = np.array([len(a) for a in temps])
    return InputSchedule(
        temperature_k=np.concatenate(temps),
        stress_pa=np.concatenate(stresses),
        output_index=np.cumsum(lengths) - 1,
        cooling_start_k=max(float(cooling_start_k), float(np.max(t))),
        max_step_k=float(max_step_k),
    )


def _neurons(params: np.ndarray, weight: np.ndarray, **kw: Any) -> ThreePhaseNeurons:
    return ThreePhaseNeurons(
        temperature_f_k=params[0],
        slope_pa_k=params[1],
        sigma_twinned_pa=params[2],
        width_pa=params[3],
        weight=weight,
        **kw,
    )


def neuron_strains(neurons: ThreePhaseNeurons, schedule: InputSchedule) -> np.ndarray:
    """Strain of every neuron (3.19) at each data sample, shape (n_samples, n).

    Runs :class:`ThreePhaseHRNN` (series) over the schedule, so the fit uses the twin's own model.
    """
    if neurons.batch_shape != ():
        raise InvalidInput(f"neuron_strains: one network expected, got {neurons.batch_shape}")
    net = ThreePhaseHRNN(neurons, "series")
    net.reset(
        schedule.temperature_k[0],
        schedule.stress_pa[0],
        state="cooled",
        cooling_start_k=schedule.cooling_start_k,
        cooling_step_k=schedule.max_step_k,
    )
    eps_t = neurons.transformation_strain
    inv_em = 1.0 / neurons.e_martensite_pa
    dinv = 1.0 / neurons.e_austenite_pa - inv_em
    out = np.empty((schedule.output_index.size, neurons.n_neurons))
    is_out = np.zeros(schedule.temperature_k.size, dtype=bool)
    is_out[schedule.output_index] = True
    row = 0
    for k in range(schedule.temperature_k.size):
        s = schedule.stress_pa[k]
        net.update(s, schedule.temperature_k[k])
        if is_out[k]:
            out[row] = s * inv_em + eps_t * net.f_m + s * dinv * (1.0 - net.f_m) * net.f_a
            row += 1
    return out


def neuron_strains_with_sensitivity(
    params: np.ndarray,
    schedule: InputSchedule,
    *,
    chi_m_per_pa: float,
    chi_a_per_k: float,
    e_austenite_pa: float = 70e9,
    e_martensite_pa: float = 30e9,
    transformation_strain: float = 0.053,
    update_rule: UpdateRule = "thesis",
) -> tuple[np.ndarray, np.ndarray]:
    """Neuron strains and their exact derivatives by forward sensitivity through (3.12)-(3.19).

    With ``update_rule="rate_independent"`` f_M+ = min(max(f_M+(k-1), S_f), S_r), whose
    derivative is that of the active bound, or the previous one where neither binds.

    Args:
        params: (4, n) = (T_f [K], a_f [Pa/K], sigma_M+/- [Pa], Delta sigma [Pa]).
        schedule: The input sequence (same prelude as :func:`neuron_strains`).

    Returns:
        ``eps`` of shape (n_samples, n) and ``d eps / d params`` of shape (4, n_samples, n).
        Each neuron depends only on its own four parameters, so this is the whole Jacobian.
    """
    tf, af, s0, width = (np.asarray(p, dtype=float) for p in params)
    n = tf.size
    chi, chia = chi_m_per_pa, chi_a_per_k
    rate_independent = update_rule == "rate_independent"
    eps_t = transformation_strain
    inv_em = 1.0 / e_martensite_pa
    dinv = 1.0 / e_austenite_pa - inv_em
    fm = np.zeros(n)
    fa = np.ones(n)
    dfm = np.zeros((4, n))
    dfa_tf = np.zeros(n)  # f_A depends on T_f only
    e_width = np.zeros((4, 1))
    e_width[3] = 1.0
    e_s0 = np.zeros((4, 1))
    e_s0[2] = 1.0

    def step(s: float, t: float) -> None:
        nonlocal fm, fa, dfm, dfa_tf
        dt = t - tf
        sf = s0 + af * dt * fa
        dsf = np.empty((4, n))
        dsf[0] = -af * fa + af * dt * dfa_tf
        dsf[1] = dt * fa
        dsf[2] = 1.0
        dsf[3] = 0.0
        zf = chi * (s - sf)
        sfv = expit(zf)
        srv = expit(zf + chi * width)
        dsfv = (-chi * sfv * (1.0 - sfv)) * dsf
        dsrv = (-chi * srv * (1.0 - srv)) * (dsf - e_width)
        if rate_independent:
            below, above = fm < sfv, fm > srv
            dfm = np.where(below, dsfv, np.where(above, dsrv, dfm))
            fm = np.minimum(np.maximum(fm, sfv), srv)
        else:
            diff = srv - sfv
            dfm = dsfv + dfm * diff + fm * (dsrv - dsfv)
            fm = np.clip(sfv + fm * diff, 0.0, 1.0)
        fa = expit(chia * dt)
        dfa_tf = -chia * fa * (1.0 - fa)

    t0, s_first = schedule.temperature_k[0], schedule.stress_pa[0]
    t_hi = schedule.cooling_start_k
    m = max(1, math.ceil((t_hi - t0) / schedule.max_step_k))
    for k in range(1, m + 1):
        step(s_first, t_hi + (t0 - t_hi) * (k / m))
    ns = schedule.output_index.size
    eps = np.empty((ns, n))
    deps = np.empty((4, ns, n))
    is_out = np.zeros(schedule.temperature_k.size, dtype=bool)
    is_out[schedule.output_index] = True
    row = 0
    for k in range(schedule.temperature_k.size):
        s = float(schedule.stress_pa[k])
        step(s, float(schedule.temperature_k[k]))
        if is_out[k]:
            eps[row] = s * inv_em + eps_t * fm + s * dinv * (1.0 - fm) * fa
            dfa = np.zeros((4, n))
            dfa[0] = dfa_tf
            deps[:, row] = eps_t * dfm + s * dinv * ((1.0 - fm) * dfa - fa * dfm)
            row += 1
    del e_s0
    return eps, deps


def _reference(curve: IsobaricCurve, e_austenite_pa: float) -> np.ndarray:
    return curve.stress_pa / e_austenite_pa


def predict_strain(
    neurons: ThreePhaseNeurons, curve: IsobaricCurve, max_step_k: float = 0.1
) -> np.ndarray:
    """Network strain on a curve, relative to austenite under the same load (data convention).

    Network output (3.23) including the fixed neurons, minus sigma / E_A.
    """
    sched = input_schedule(curve, max_step_k)
    phi = neuron_strains(neurons, sched)
    s = curve.stress_pa
    em, ea, et = neurons.e_martensite_pa, neurons.e_austenite_pa, neurons.transformation_strain
    fixed = float(neurons.fixed_austenite_weight) ** 2 * s / ea + float(
        neurons.fixed_detwinned_weight
    ) ** 2 * (s / em + et)
    return phi @ (neurons.weight**2) + fixed - s / ea


def curve_errors(prediction: np.ndarray, curve: IsobaricCurve) -> dict[str, float]:
    """RMSE and largest absolute error in strain of a prediction against a curve."""
    err = np.asarray(prediction) - curve.strain
    return {
        "rmse_strain": float(np.sqrt(np.mean(err**2))),
        "max_abs_error_strain": float(np.max(np.abs(err))),
    }


def _nnls(a: np.ndarray, b: np.ndarray, normalisation: Normalisation) -> np.ndarray:
    """Squared weights >= 0 by non-negative least squares, with sum <= 1 ('fixed_austenite') or
    sum == 1 ('thesis', (3.10)) imposed by a heavily weighted extra row when needed."""
    scale = float(np.sqrt(np.mean(a**2))) * math.sqrt(a.shape[0]) * 100.0
    if normalisation == "thesis":
        a = np.vstack([a, np.full((1, a.shape[1]), scale)])
        b = np.append(b, scale)
    w2, _ = scipy.optimize.nnls(a, b, maxiter=50 * a.shape[1])
    if normalisation == "fixed_austenite" and w2.sum() > 1.0:
        a = np.vstack([a, np.full((1, a.shape[1]), scale)])
        b = np.append(b, scale)
        w2, _ = scipy.optimize.nnls(a, b, maxiter=50 * a.shape[1])
        w2 *= min(1.0, 1.0 / max(w2.sum(), 1e-300))
    return w2


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_three_phase`.

    Attributes:
        neurons: The fitted network (neurons without weight removed).
        errors: Per training curve label, ``{"rmse_strain", "max_abs_error_strain"}``.
        train_rmse: RMSE over the training samples (validation samples excluded).
        validation_rmse: RMSE over the interleaved validation samples.
        rounds: Re-seeding rounds run; ``best_round`` the one kept.
        refined: Whether LM refined the neuron parameters; ``lm`` its result.
        seconds: Wall time of the fit.
        settings: The fit settings (JSON-able), for the model file's metadata.
    """

    neurons: ThreePhaseNeurons
    errors: dict[str, dict[str, float]]
    train_rmse: float
    validation_rmse: float
    rounds: int
    best_round: int
    refined: bool
    seconds: float
    settings: dict[str, Any]
    lm: LMResult | None = None
    history: list[dict[str, float]] = field(default_factory=list)


def _design(
    params: np.ndarray,
    schedules: Sequence[InputSchedule],
    curves: Sequence[IsobaricCurve],
    normalisation: Normalisation,
    material: dict[str, Any],
) -> np.ndarray:
    neurons = _neurons(params, np.ones(params.shape[1]), **material)
    blocks = []
    for sched, c in zip(schedules, curves, strict=True):
        phi = neuron_strains(neurons, sched)
        if normalisation != "none":  # sum w^2 = 1 with the austenite neuron taking 1 - sum w^2
            phi = phi - _reference(c, material["e_austenite_pa"])[:, None]
        blocks.append(phi)
    return np.vstack(blocks)


def fit_three_phase(
    curves: Sequence[IsobaricCurve],
    *,
    n_neurons: int = 300,
    seed: int = 0,
    rounds: int = 30,
    patience: int = 8,
    reseed_fraction: float = 0.5,
    mutation_scale: float = 0.05,
    validation_every: int = 4,
    normalisation: Normalisation = "fixed_austenite",
    chi_m_per_pa: float = 1e-6,
    chi_a_per_k: float = 5.0,
    e_austenite_pa: float = 70e9,
    e_martensite_pa: float = 30e9,
    transformation_strain: float = 0.053,
    max_step_k: float = 0.1,
    ranges: NeuronRanges | None = None,
    refine: bool = False,
    refine_epochs: int = 30,
    update_rule: UpdateRule = "rate_independent",
) -> FitResult:
    """Fit a three-phase stress-based network to isobaric curves (thesis 3.5.3 / 3.6 setting).

    1. Draw ``n_neurons`` random neurons from ``ranges`` (default: a_f from
       :data:`HELD_OUT_SLOPE_MPA_K`, sigma_M+/- from :data:`DEFAULT_TWINNED_MPA`, the margins of
       :func:`default_margin_pa`).
    2. Solve for w^2 >= 0 by NNLS on the training samples (weights-only LM converged, (3.7)).
    3. Re-seed (3.5.3): neurons that carry no weight are replaced, a ``reseed_fraction`` of them
       by mutated copies of weighted neurons (parents drawn with probability ~ w^2, Gaussian
       steps of ``mutation_scale`` times the range), the rest at random; go to 2.
    4. Early stopping: every ``validation_every``-th sample of each curve is held out; the network
       with the lowest validation RMSE is kept, and the search stops after ``patience`` rounds
       without improvement.
    5. Optionally (``refine``) refine all parameters of the weighted neurons by
       :func:`levenberg_marquardt` with the exact Jacobian, early-stopped on the same validation
       samples.

    Returns:
        A :class:`FitResult`; ``neurons`` carries only the neurons with weight, and the fixed
        austenite neuron when ``normalisation="fixed_austenite"``.

    The defaults are the ones measured to generalise best to a stress the fit never saw (fit on
    50 + 200 MPa, predict 100 MPa; models/materials/README.md, docs/decisions.md 2026-12-16):
    the rate-independent update, so that the fitted network is the one the loop runs at any
    update rate; chi_m = 1e-6 /Pa; a_f in 8-20 MPa/K; no LM refinement (it fits the curves
    fitted better and the held-out one worse).
    """
    if not curves:
        raise InvalidInput("fit_three_phase: no curves given")
    if n_neurons < 1 or rounds < 1 or validation_every < 2:
        raise InvalidParameter(
            f"n_neurons = {n_neurons}, rounds = {rounds}, validation_every = {validation_every}: "
            "need n_neurons >= 1, rounds >= 1, validation_every >= 2"
        )
    if normalisation not in ("none", "fixed_austenite", "thesis"):
        raise InvalidParameter(
            f"normalisation = {normalisation!r}; expected 'none', 'fixed_austenite' or 'thesis'"
        )
    t_start = time.perf_counter()
    ranges = ranges or NeuronRanges(
        slope_mpa_k=HELD_OUT_SLOPE_MPA_K,
        twinned_mpa=DEFAULT_TWINNED_MPA,
        margin_pa=default_margin_pa(update_rule, chi_m_per_pa),
    )
    rng = np.random.default_rng(seed)
    material = {
        "chi_m_per_pa": chi_m_per_pa,
        "chi_a_per_k": chi_a_per_k,
        "e_austenite_pa": e_austenite_pa,
        "e_martensite_pa": e_martensite_pa,
        "transformation_strain": transformation_strain,
        "update_rule": update_rule,
    }
    schedules = [input_schedule(c, max_step_k) for c in curves]
    y = np.concatenate([c.strain for c in curves])
    ref = np.concatenate([_reference(c, e_austenite_pa) for c in curves])
    offset = ref if normalisation == "none" else np.zeros_like(ref)  # prediction = A w2 - offset
    target = y + offset
    is_val = np.concatenate(
        [np.arange(c.n) % validation_every == validation_every - 1 for c in curves]
    )
    tr, va = ~is_val, is_val
    lo, hi = ranges.lows_highs()
    u = sample_neurons(rng, n_neurons, ranges)
    cols = _design(ranges.to_params(u), schedules, curves, normalisation, material)
    best: dict[str, Any] = {"val": math.inf}
    history: list[dict[str, float]] = []
    since_best = 0
    rounds_run = 0
    for rnd in range(rounds):
        rounds_run = rnd + 1
        w2 = _nnls(cols[tr], target[tr], normalisation)
        pred = cols @ w2
        res = pred - target
        val = float(np.sqrt(np.mean(res[va] ** 2)))
        trn = float(np.sqrt(np.mean(res[tr] ** 2)))
        alive = w2 > 1e-12 * max(float(w2.max()), 1e-300)
        history.append(
            {"round": rnd, "train_rmse": trn, "validation_rmse": val, "active": int(alive.sum())}
        )
        if val < best["val"]:
            best = {
                "val": val,
                "train": trn,
                "u": u[:, alive].copy(),
                "w2": w2[alive].copy(),
                "round": rnd,
            }
            since_best = 0
        else:
            since_best += 1
            if since_best >= patience:
                break
        if rnd == rounds - 1:
            break
        dead = np.flatnonzero(~alive)
        if dead.size == 0:
            continue
        n_mut = int(round(reseed_fraction * dead.size)) if alive.any() else 0
        p = w2[alive] / w2[alive].sum() if alive.any() else None
        new_u = sample_neurons(rng, dead.size, ranges)
        if n_mut:
            parents = rng.choice(np.flatnonzero(alive), size=n_mut, p=p)
            step = mutation_scale * (hi - lo)[:, None] * rng.standard_normal((4, n_mut))
            new_u[:, :n_mut] = np.clip(u[:, parents] + step, lo[:, None], hi[:, None])
            new_u = sample_neurons(rng, dead.size, ranges, u=new_u)
        u[:, dead] = new_u
        cols[:, dead] = _design(ranges.to_params(new_u), schedules, curves, normalisation, material)
    params = ranges.to_params(best["u"])
    w2 = best["w2"]
    lm_result: LMResult | None = None
    if refine:
        params, w2, lm_result = _refine(
            params,
            w2,
            schedules,
            curves,
            tr,
            va,
            target,
            normalisation,
            material,
            refine_epochs,
            ranges,
        )
    fixed_a = max(0.0, 1.0 - float(w2.sum())) if normalisation == "fixed_austenite" else 0.0
    neurons = _neurons(
        params, np.sqrt(w2), fixed_austenite_weight=np.asarray(math.sqrt(fixed_a)), **material
    )
    errors = {}
    res_all = []
    for c in curves:
        pred = predict_strain(neurons, c, max_step_k)
        errors[c.label] = curve_errors(pred, c)
        res_all.append(pred - c.strain)
    res = np.concatenate(res_all)
    settings = {
        "n_neurons_drawn": n_neurons,
        "seed": seed,
        "rounds": rounds,
        "patience": patience,
        "reseed_fraction": reseed_fraction,
        "mutation_scale": mutation_scale,
        "validation_every": validation_every,
        "normalisation": normalisation,
        "max_step_k": max_step_k,
        "update_rule": update_rule,
        "refine": refine,
        "refine_epochs": refine_epochs,
        "initial_state": "austenite at 140 C, cooled at the first sample's stress in "
        f"{max_step_k} K steps (ThreePhaseHRNN.reset state='cooled')",
        "ranges": {
            "reverse_temperature_c": list(ranges.reverse_temperature_c),
            "slope_mpa_k": list(ranges.slope_mpa_k),
            "hysteresis_k": list(ranges.hysteresis_k),
            "twinned_mpa": list(ranges.twinned_mpa),
            "reference_stress_pa": ranges.reference_stress_pa,
            "min_temperature_f_c": ranges.min_temperature_f_c,
            "margin_pa": ranges.margin_pa,
        },
    }
    return FitResult(
        neurons=neurons,
        errors=errors,
        train_rmse=float(np.sqrt(np.mean(res[tr] ** 2))),
        validation_rmse=float(np.sqrt(np.mean(res[va] ** 2))),
        rounds=rounds_run,
        best_round=int(best["round"]),
        refined=refine,
        seconds=time.perf_counter() - t_start,
        settings=settings,
        lm=lm_result,
        history=history,
    )


_PARAM_SCALE = np.array([1.0, 1e6, 1e6, 1e6])  # x in K, MPa/K, MPa, MPa


def _refine(
    params: np.ndarray,
    w2: np.ndarray,
    schedules: Sequence[InputSchedule],
    curves: Sequence[IsobaricCurve],
    tr: np.ndarray,
    va: np.ndarray,
    target: np.ndarray,
    normalisation: Normalisation,
    material: dict[str, Any],
    epochs: int,
    ranges: NeuronRanges,
) -> tuple[np.ndarray, np.ndarray, LMResult]:
    """LM on (w, T_f, a_f, sigma_M+/-, Delta sigma) of the weighted neurons, exact Jacobian.

    Delta sigma enters as sigma_M+/- + g with g >= m, so the loop margins (and T_f >= its bound)
    are box bounds that LM keeps by projection. With a normalisation, sum w^2 <= 1 (the fixed
    austenite neuron's weight 1 - sum w^2 >= 0, (3.10)) is kept by a penalty row
    sqrt(n_train) * max(0, sum w^2 - 1): without it LM drove sum w^2 to 1.17 on the 50 + 100 MPa
    curves, and scaling the weights back afterwards took the fit from 3e-4 to 3.4e-3."""
    n = w2.size
    ea = material["e_austenite_pa"]
    ref = np.concatenate([_reference(c, ea) for c in curves])
    sens_kw = {k: material[k] for k in material}
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = x[n:].reshape(4, n) * _PARAM_SCALE[:, None]
        return x[:n], np.array([p[0], p[1], p[2], p[2] + p[3]])  # width = s0 + g

    def model(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            _, p = unpack(x)
            eps_l, deps_l = [], []
            for sched in schedules:
                e, d = neuron_strains_with_sensitivity(p, sched, **sens_kw)
                eps_l.append(e)
                deps_l.append(d)
            eps = np.vstack(eps_l)
            deps = np.concatenate(deps_l, axis=1)
            if normalisation != "none":
                eps = eps - ref[:, None]
            cache[key] = (eps, deps)
        return cache[key]

    def full_residual(x: np.ndarray) -> np.ndarray:
        w, _ = unpack(x)
        eps, _ = model(x)
        return eps @ (w**2) - target

    def full_jacobian(x: np.ndarray) -> np.ndarray:
        w, _ = unpack(x)
        eps, deps = model(x)
        jw = 2.0 * eps * w
        d = np.array([deps[0], deps[1], deps[2] + deps[3], deps[3]])  # chain rule of s0 + g
        jp = d * (w**2) * _PARAM_SCALE[:, None, None]  # (4, K, n)
        return np.hstack([jw, *jp])

    q = np.array([params[0], params[1], params[2], params[3] - params[2]])
    x0 = np.concatenate([np.sqrt(w2), (q / _PARAM_SCALE[:, None]).ravel()])
    m_mpa = ranges.margin_pa / 1e6
    lower = np.concatenate(
        [
            np.zeros(n),
            np.full(n, ranges.min_temperature_f_c + _KELVIN),
            np.full(n, 0.1),
            np.full(n, m_mpa),
            np.full(n, max(m_mpa, 1.0)),
        ]
    )
    penalty = math.sqrt(float(np.count_nonzero(tr))) if normalisation != "none" else 0.0

    def train_residual(x: np.ndarray) -> np.ndarray:
        excess = max(0.0, float(np.sum(x[:n] ** 2)) - 1.0)
        return np.append(full_residual(x)[tr], penalty * excess)

    def train_jacobian(x: np.ndarray) -> np.ndarray:
        row = np.zeros((1, x.size))
        if float(np.sum(x[:n] ** 2)) > 1.0:
            row[0, :n] = penalty * 2.0 * x[:n]
        return np.vstack([full_jacobian(x)[tr], row])

    result = levenberg_marquardt(
        train_residual,
        x0,
        train_jacobian,
        validation=lambda x: full_residual(x)[va],
        lower=lower,
        max_epochs=epochs,
        patience=5,
    )
    w, p = unpack(result.x)
    w2 = w**2
    if normalisation != "none" and w2.sum() > 1.0:
        w2 = w2 / w2.sum()  # keep sum w^2 <= 1 (3.10): the austenite neuron cannot go negative
    return p, w2, result


def interpolation_baseline(
    held_out: IsobaricCurve, fitted: Sequence[IsobaricCurve]
) -> tuple[np.ndarray, str]:
    """Linear interpolation in stress ("vertical", at fixed temperature) between the two fitted
    curves nearest in stress to the held-out one, on its heating and cooling branches separately.

    Outside the fitted stress range this is linear extrapolation from the two nearest curves
    (the 50 and 200 MPa holdouts); the returned label says which was done.
    """
    if len(fitted) < 2:
        raise InvalidInput("interpolation_baseline: needs at least two fitted curves")
    s = held_out.nominal_stress_pa
    order = sorted(fitted, key=lambda c: abs(c.nominal_stress_pa - s))[:2]
    a, b = sorted(order, key=lambda c: c.nominal_stress_pa)
    sa, sb = a.nominal_stress_pa, b.nominal_stress_pa
    lam = (s - sa) / (sb - sa)
    mode = "interpolation" if 0.0 <= lam <= 1.0 else "extrapolation"
    ia, ib = _branch_interp(a, held_out), _branch_interp(b, held_out)
    return (1.0 - lam) * ia + lam * ib, mode


def _branch_interp(src: IsobaricCurve, at: IsobaricCurve) -> np.ndarray:
    """Strain of ``src`` at the temperatures of ``at``, heating and cooling branches separately
    (each branch sorted by temperature; constant continuation at the ends)."""
    out = np.empty(at.n)
    i_src = int(np.argmax(src.temperature_k))
    i_at = int(np.argmax(at.temperature_k))
    for src_sl, at_sl in (
        (slice(0, i_src + 1), slice(0, i_at + 1)),
        (slice(i_src, None), slice(i_at + 1, None)),
    ):
        t, e = src.temperature_k[src_sl], src.strain[src_sl]
        order = np.argsort(t, kind="stable")
        out[at_sl] = np.interp(at.temperature_k[at_sl], t[order], e[order])
    return out
