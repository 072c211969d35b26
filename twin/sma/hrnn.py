"""Hysteretic recurrent neural networks (HRNN) of the SMA tendons (thesis chapter 3).

Two networks live here:

* :class:`TwoPhaseHRNN`, the scalar-input hysteron network of (3.3)-(3.4) (a smooth Preisach model).
* :class:`ThreePhaseHRNN`, the stress/temperature network of three-phase neurons (3.11)-(3.26),
  equations.md section 1.5, in the stress-based (series, (3.19)/(3.23)) and the strain-based
  (parallel, (3.24)-(3.26)) representations.

Both are vectorised over neurons (last axis) and over any leading tendon axis: neuron parameters of
shape ``(n,)`` describe one network, ``(n_tendons, n)`` one network per tendon. Temperatures are
kelvin, stresses pascal. Sigmoids are :func:`scipy.special.expit` or, in the hot loop, the
equivalent (1 + tanh(z/2))/2, so no overflow warnings for any finite input, and every phase
fraction stays in [0, 1] by construction (each update is a convex combination of two sigmoids).

Simplifications of the thesis used throughout (equations.md 1.5): T_r = T_f (3.20), which makes the
temperature state memoryless, f_A(k) = S(chi_a (T(k) - T_f)); b_f = sigma_M+/- - a_f T_f (3.21);
Delta sigma_A = Delta sigma_M+/- = Delta sigma (3.22). So each neuron has four parameters (T_f, a_f,
sigma_M+/-, Delta sigma) and a weight w whose square enters the output.

Loop shaping: chi_m = 1e-6 /Pa and chi_a = 5 /K by default (equations.md 2 and 5: chi_m = 1e-5 /Pa
chatters in the coupled loop; hrnn-fitting.md: chi_m = 1e-7 /Pa fits the tensile data slightly
better but softer values bleed detwinned strain in the loop). The value is a field of the neuron
set, saved with it, so the fit and the loop always use the same one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.special import expit

from twin.errors import DataFileError, InvalidInput, InvalidParameter
from twin.sma.hrnn_kernel import activate as _activate_kernel
from twin.sma.hrnn_kernel import fraction_means as _fraction_means
from twin.sma.hrnn_kernel import transform as _transform_kernel

__all__ = [
    "HRNN_SCHEMA",
    "HRNN_SCHEMA_VERSION",
    "HRNN_UNITS",
    "TwoPhaseHRNN",
    "ThreePhaseNeurons",
    "ThreePhaseState",
    "ThreePhaseHRNN",
    "UPDATE_RULES",
    "UpdateRule",
    "save_hrnn",
    "load_hrnn",
]

HRNN_SCHEMA = "catheter-twin/hrnn-three-phase"
HRNN_SCHEMA_VERSION = 1
HRNN_UNITS: dict[str, str] = {
    "temperature_f_k": "K",
    "slope_pa_k": "Pa/K",
    "sigma_twinned_pa": "Pa",
    "width_pa": "Pa",
    "weight": "1 (output uses weight**2)",
    "fixed_detwinned_weight": "1 (output uses weight**2)",
    "fixed_austenite_weight": "1 (output uses weight**2)",
    "chi_m_per_pa": "1/Pa",
    "update_rule": "'thesis' (3.12) or 'rate_independent'",
    "chi_a_per_k": "1/K",
    "e_austenite_pa": "Pa",
    "e_martensite_pa": "Pa",
    "transformation_strain": "1",
}

Representation = Literal["series", "parallel"]
UpdateRule = Literal["thesis", "rate_independent"]
UPDATE_RULES: tuple[str, ...] = ("thesis", "rate_independent")
"""The f_M+ updates a neuron set may use (:attr:`ThreePhaseNeurons.update_rule`)."""
# the hot loop's ufuncs, looked up once; einsum's C core without its Python wrapper (the same
# computation: np.einsum hands the call to it when optimize is off) where numpy exposes it
_subtract, _multiply, _tanh = np.subtract, np.multiply, np.tanh
try:
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy layouts
    _einsum = np.einsum
_ARRAY_FIELDS = ("temperature_f_k", "slope_pa_k", "sigma_twinned_pa", "width_pa", "weight")
_BATCH_FIELDS = ("fixed_detwinned_weight", "fixed_austenite_weight")
_SCALAR_FIELDS = (
    "chi_m_per_pa",
    "chi_a_per_k",
    "e_austenite_pa",
    "e_martensite_pa",
    "transformation_strain",
)


def _as_rows(value: Any) -> np.ndarray:
    """A stress or temperature in the kernel's 2-d layout: a number as (1, 1), a 1-d array (one
    network: its per-neuron values, or one value) as one row, a (tendons, 1 or neurons) array
    as it is."""
    if type(value) is np.ndarray and value.ndim == 2:  # the hot loop's layout
        return value
    if isinstance(value, float):
        return np.full((1, 1), value)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2:
        return arr
    return arr.reshape(1, -1)


def _finite_array(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameter(f"{name}: not a numeric array ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter(f"{name}: contains non-finite values; all must be finite")
    return arr


# --------------------------------------------------------------------------------------------
# Two-phase network (3.3)-(3.4)
# --------------------------------------------------------------------------------------------


class TwoPhaseHRNN:
    """Network of two-phase hysteretic neurons, implements (3.3) and (3.4).

    Neuron i switches on near ``alpha_i`` when the input rises and off near ``beta_i < alpha_i``
    when it falls: ``f_i(k) = [1 - f_i(k-1)] S(chi (u(k) - alpha_i)) + f_i(k-1) S(chi (u(k) -
    beta_i))`` (3.3); the output is ``y(k) = sum_i w_i^2 f_i(k)`` (3.4). For large ``chi`` this is a
    Preisach model (return-point memory and wiping-out).

    Args:
        alpha: Switch-on thresholds, shape ``(n,)`` or ``(batch, n)``.
        beta: Switch-off thresholds, same shape, ``beta < alpha``.
        weight: Weights w (output uses w**2), same shape.
        chi: Sigmoid sharpness [1/input unit], > 0.
    """

    def __init__(
        self, alpha: Any, beta: Any, weight: Any, chi: float = 100.0, initial_fraction: float = 0.0
    ) -> None:
        self.alpha = _finite_array("alpha", alpha)
        self.beta = _finite_array("beta", beta)
        self.weight = _finite_array("weight", weight)
        if not (self.alpha.shape == self.beta.shape == self.weight.shape) or self.alpha.ndim < 1:
            raise InvalidParameter(
                f"alpha, beta, weight: shapes {self.alpha.shape}, {self.beta.shape}, "
                f"{self.weight.shape} must be equal and at least 1-d"
            )
        if np.any(self.beta >= self.alpha):
            raise InvalidParameter("beta: every beta_i must be below alpha_i (3.3)")
        if not (math.isfinite(chi) and chi > 0):
            raise InvalidParameter(f"chi = {chi!r}: must be finite and > 0")
        self.chi = float(chi)
        self._w2 = self.weight**2
        self.f = np.empty_like(self.alpha)
        self.reset(initial_fraction)

    def reset(self, fraction: float = 0.0) -> None:
        """Set every neuron's state to ``fraction`` in [0, 1] (0: all off, negative saturation)."""
        if not (0.0 <= fraction <= 1.0):
            raise InvalidInput(f"fraction = {fraction!r}: must lie in [0, 1]")
        self.f.fill(fraction)

    def update(self, u: Any) -> np.ndarray:
        """Advance one step with input ``u`` (scalar or batch shape); returns the output (3.4)."""
        uu = np.asarray(u, dtype=float)
        if not np.all(np.isfinite(uu)):
            raise InvalidInput(f"input u = {u!r}: must be finite")
        uu = uu[..., None]
        s_on = expit(self.chi * (uu - self.alpha))
        s_off = expit(self.chi * (uu - self.beta))
        f = s_on + self.f * (s_off - s_on)
        np.clip(f, 0.0, 1.0, out=self.f)
        return self.output()

    def output(self) -> np.ndarray:
        """Network output ``sum w^2 f`` (3.4), per batch entry."""
        return np.sum(self._w2 * self.f, axis=-1)

    def run(self, inputs: Any) -> np.ndarray:
        """Outputs for a sequence of inputs (first axis time), starting from the present state."""
        seq = np.asarray(inputs, dtype=float)
        return np.array([self.update(u) for u in seq])


# --------------------------------------------------------------------------------------------
# Three-phase neurons (3.11)-(3.26)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ThreePhaseNeurons:
    """Parameters of a set of three-phase neurons (3.11)-(3.22).

    Arrays of shape ``(n,)`` (one network) or ``(n_tendons, n)`` (one network per tendon).

    Attributes:
        temperature_f_k: T_f = T_r [K] (3.20).
        slope_pa_k: a_f [Pa/K], the stress-temperature slope of the thresholds (3.17).
        sigma_twinned_pa: sigma_M+/- [Pa], the detwinning stress of twinned martensite (3.17).
        width_pa: Delta sigma [Pa] > 0, the stress hysteresis width (3.18), (3.22).
        weight: w, the output uses w**2 (3.23), (3.26).
        chi_m_per_pa: Stress sigmoid sharpness chi_m [1/Pa] (3.12).
        chi_a_per_k: Temperature sigmoid sharpness chi_a [1/K] (3.13).
        e_austenite_pa: E_A [Pa] (Table 2.1).
        e_martensite_pa: E_M [Pa] (Table 2.1).
        transformation_strain: eps_T (Table 2.1).
        fixed_detwinned_weight: Weight of the fixed always-M+ neuron of section 3.8.3, per tendon
            (shape ``()`` or ``(n_tendons,)``); 0 means absent.
        fixed_austenite_weight: Weight of the fixed always-austenite neuron of section 3.8.3.
        update_rule: How f_M+ moves (:meth:`ThreePhaseHRNN.advance_unchecked`). ``"thesis"``:
            (3.12), f_M+(k) = [1 - f_M+(k-1)] S_f + f_M+(k-1) S_r, a relay only as chi_m -> inf:
            repeated at a held input it drifts to S_f / (1 - S_r + S_f), so its result depends on
            the update rate. ``"rate_independent"``: f_M+(k) = min(max(f_M+(k-1), S_f), S_r),
            the same thresholds and sigmoids, but the fraction moves only when the input crosses
            into a sigmoid's flank (a play operator between the forward and the reverse curve),
            so a held input holds the state for any number of updates and any soft chi_m.
    """

    temperature_f_k: np.ndarray
    slope_pa_k: np.ndarray
    sigma_twinned_pa: np.ndarray
    width_pa: np.ndarray
    weight: np.ndarray
    chi_m_per_pa: float = 1e-6
    chi_a_per_k: float = 5.0
    e_austenite_pa: float = 70e9
    e_martensite_pa: float = 30e9
    transformation_strain: float = 0.053
    fixed_detwinned_weight: np.ndarray = field(default_factory=lambda: np.zeros(()))
    fixed_austenite_weight: np.ndarray = field(default_factory=lambda: np.zeros(()))
    update_rule: UpdateRule = "thesis"

    def __post_init__(self) -> None:
        if self.update_rule not in UPDATE_RULES:
            raise InvalidParameter(
                f"update_rule = {self.update_rule!r}; expected one of {list(UPDATE_RULES)}"
            )
        arrays = {}
        for name in _ARRAY_FIELDS:
            arr = _finite_array(name, getattr(self, name))
            arr.setflags(write=False)
            arrays[name] = arr
            object.__setattr__(self, name, arr)
        shape = arrays["temperature_f_k"].shape
        if len(shape) not in (1, 2) or shape[-1] < 1:
            raise InvalidParameter(
                f"temperature_f_k: shape {shape}; expected (n,) or (n_tendons, n) with n >= 1"
            )
        for name, arr in arrays.items():
            if arr.shape != shape:
                raise InvalidParameter(
                    f"{name}: shape {arr.shape} differs from temperature_f_k's {shape}"
                )
        if np.any(arrays["width_pa"] <= 0):
            raise InvalidParameter(
                f"width_pa: min {arrays['width_pa'].min()!r} Pa; Delta sigma must be > 0 (3.22)"
            )
        if np.any(arrays["temperature_f_k"] <= 0):
            raise InvalidParameter(
                f"temperature_f_k: min {arrays['temperature_f_k'].min()!r} K; must be > 0 K"
            )
        for name in _BATCH_FIELDS:
            arr = _finite_array(name, getattr(self, name))
            if arr.shape not in ((), shape[:-1]):
                raise InvalidParameter(
                    f"{name}: shape {arr.shape}; expected () or the tendon shape {shape[:-1]}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for name in _SCALAR_FIELDS:
            value = getattr(self, name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise InvalidParameter(f"{name} = {value!r}: must be a number") from None
            low_ok = v >= 0 if name == "transformation_strain" else v > 0
            if not (math.isfinite(v) and low_ok):
                allowed = ">= 0" if name == "transformation_strain" else "> 0"
                raise InvalidParameter(f"{name} = {value!r}: must be finite and {allowed}")
            object.__setattr__(self, name, v)

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the neuron arrays, ``(n,)`` or ``(n_tendons, n)``."""
        return tuple(self.temperature_f_k.shape)

    @property
    def n_neurons(self) -> int:
        """Number of transforming neurons per network (fixed neurons not counted)."""
        return self.shape[-1]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Tendon shape: ``()`` or ``(n_tendons,)``."""
        return self.shape[:-1]

    def stacked(self, n_tendons: int) -> ThreePhaseNeurons:
        """The same network repeated for ``n_tendons`` tendons, arrays of shape (n_tendons, n)."""
        if self.temperature_f_k.ndim != 1:
            raise InvalidInput(f"stacked: neurons already have tendon shape {self.batch_shape}")
        if n_tendons < 1:
            raise InvalidInput(f"n_tendons = {n_tendons!r}: must be >= 1")
        kw: dict[str, Any] = {n: np.tile(getattr(self, n), (n_tendons, 1)) for n in _ARRAY_FIELDS}
        kw.update({n: np.full(n_tendons, float(getattr(self, n))) for n in _BATCH_FIELDS})
        kw.update({n: getattr(self, n) for n in _SCALAR_FIELDS})
        return ThreePhaseNeurons(**kw, update_rule=self.update_rule)

    def replace(self, **changes: Any) -> ThreePhaseNeurons:
        """A copy with some fields changed (validated again)."""
        d = self.to_arrays()
        d.update(changes)
        return ThreePhaseNeurons(**d)

    def to_arrays(self) -> dict[str, Any]:
        """All fields as a dict (arrays copied, scalars as floats)."""
        d: dict[str, Any] = {n: np.array(getattr(self, n)) for n in _ARRAY_FIELDS + _BATCH_FIELDS}
        d.update({n: getattr(self, n) for n in _SCALAR_FIELDS})
        d["update_rule"] = self.update_rule
        return d

    @classmethod
    def equivalent(
        cls,
        temperature_f_k: float = 298.15,
        slope_pa_k: float = 3.5e6,
        sigma_twinned_pa: float = 40e6,
        width_pa: float = 60e6,
        **kw: Any,
    ) -> ThreePhaseNeurons:
        """The single neuron equivalent to Table 2.1 (equations.md 1.5): T_f = 25 C, a_f = 3.5
        MPa/K, Delta sigma = 60 MPa, sigma_M+/- = 40 MPa, w = 1."""
        return cls(
            temperature_f_k=np.array([temperature_f_k]),
            slope_pa_k=np.array([slope_pa_k]),
            sigma_twinned_pa=np.array([sigma_twinned_pa]),
            width_pa=np.array([width_pa]),
            weight=np.ones(1),
            **kw,
        )


@dataclass(frozen=True, eq=False)
class ThreePhaseState:
    """A copy of the state of a :class:`ThreePhaseHRNN` (controller look-ahead, section 4.3)."""

    f_m: np.ndarray
    f_a: np.ndarray
    sigma_neuron_pa: np.ndarray


class ThreePhaseHRNN:
    """Stateful network of three-phase neurons, vectorised over a leading tendon axis.

    State per neuron: f_M+ (``f_m``, stress-driven, (3.12)) and f_A (``f_a``, temperature-driven,
    (3.13)), arrays of the neuron shape. Phase fractions (3.14)-(3.16): x_M+ = f_M+,
    x_A = (1 - f_M+) f_A, x_M+/- = (1 - f_M+)(1 - f_A).

    Args:
        neurons: The neuron parameters.
        representation: ``"series"`` (stress-based, output :meth:`strain`, (3.19)/(3.23); every
            neuron sees the tendon stress sigma(k)) or ``"parallel"`` (strain-based, output
            :meth:`stress`, (3.24)-(3.26); every neuron sees the tendon strain and its own stress
            sigma_i(k-1), which :meth:`update` uses when ``stress_pa`` is None).
    """

    def __init__(self, neurons: ThreePhaseNeurons, representation: Representation = "series"):
        if representation not in ("series", "parallel"):
            raise InvalidParameter(
                f"representation = {representation!r}; expected 'series' or 'parallel'"
            )
        self.neurons = neurons
        self.representation: Representation = representation
        shape = neurons.shape
        self._batch = neurons.batch_shape
        nz = neurons
        self._tf = nz.temperature_f_k
        self._af = nz.slope_pa_k
        self._s0 = nz.sigma_twinned_pa
        self._chi_m = nz.chi_m_per_pa
        self._chi_a = nz.chi_a_per_k
        self._chi_width = nz.chi_m_per_pa * nz.width_pa
        self._half_chi_m = 0.5 * nz.chi_m_per_pa
        self._half_chi_a = 0.5 * nz.chi_a_per_k
        self._half_chi_width = 0.5 * self._chi_width
        self._w2 = nz.weight**2
        self._wd2 = nz.fixed_detwinned_weight**2
        self._wa2 = nz.fixed_austenite_weight**2
        self._inv_em = 1.0 / nz.e_martensite_pa
        self._dinv = 1.0 / nz.e_austenite_pa - 1.0 / nz.e_martensite_pa
        self._eps_t = nz.transformation_strain
        self._rate_independent = nz.update_rule == "rate_independent"
        self._c_const = (
            self._inv_em * np.sum(self._w2, axis=-1)
            + self._wd2 * self._inv_em
            + self._wa2 * (self._inv_em + self._dinv)
        )
        # One buffer (f_A, f_M+, x_A, f_M+', f_A f_M+'): the state, then x_A (written by the
        # linearisation) and the stress slope f_M+' = d f_M+/d sigma of advance_slope_unchecked
        # with its product (for the slope's sums), so the hot loop saves/restores both phases
        # with one copy and sums w^2 times (f_M+, x_A[, f_M+', f_A f_M+']) with one einsum.
        self._state = np.zeros((5, *shape))
        self._state[1] = 1.0
        self.sigma_neuron_pa = np.zeros(shape)  # sigma_i(k-1) of the parallel representation
        self._quarter_chi_m = 0.25 * nz.chi_m_per_pa
        self._slope_kept = False  # whether the last update() kept them (linearisation_slope)
        self._z = np.empty((3, *shape))  # z_f/2, z_a/2, z_r/2, then their tanh
        # the half-activations off saturation and their places, for one tanh call
        self._unsaturated = np.empty(self._z.size)
        self._where = np.empty(self._z.size, dtype=np.int64)
        # Without a fixed M+ neuron, (X, C) = (eps_T S_fm, c_const + dinv S_xa) is one multiply
        # and one add on the stacked sums (the same roundings: the added zero changes nothing).
        self._lin_affine: tuple[np.ndarray, np.ndarray] | None = None
        if not np.any(self._wd2):
            expand = (slice(None),) + (None,) * len(self._batch)
            # full shape (2, *batch): same-shape ufuncs skip numpy's broadcasting machinery
            scale = np.broadcast_to(
                np.array([self._eps_t, self._dinv])[expand], (2, *self._batch)
            ).copy()
            offset = np.stack([np.zeros(self._batch), np.broadcast_to(self._c_const, self._batch)])
            self._lin_affine = (scale, offset)
        self._bind_views()

    def _bind_views(self) -> None:
        """Views of the buffers used by the hot loop, looked up once (rebuilt on unpickling)."""
        state = self._state
        # state, f_M+, f_A, (f_A, f_M+), (f_M+, x_A), (f_M+', f_A f_M+'), (f_M+ ... f_A f_M+')
        self._views = (state, state[1], state[0], state[:2], state[1:3], state[3:], state[1:])
        self._d_f_m = state[3]
        # the kernel's arrays, (tendons, neurons) also for one network
        n = self._state.shape[-1]
        arrays = (state[0], state[1], state[2], state[3], state[4], self._tf, self._af)
        z = self._z
        self._kernel_arrays = tuple(
            a.reshape(-1, n) for a in (*arrays, self._s0, self._half_chi_width, z[0], z[1], z[2])
        )
        rows = self._kernel_arrays[0].shape[0]
        self._fraction_arrays = (
            np.ascontiguousarray(np.broadcast_to(self._w2, state.shape[1:])).reshape(-1, n),
            state[1].reshape(-1, n),
            state[0].reshape(-1, n),
            np.ascontiguousarray(np.broadcast_to(self._wd2, self._batch), dtype=float).reshape(
                rows
            ),
            np.ascontiguousarray(np.broadcast_to(self._wa2, self._batch), dtype=float).reshape(
                rows
            ),
        )

    def __getstate__(self) -> dict[str, Any]:
        d = self.__dict__.copy()
        # views would come back as copies
        for name in ("_views", "_kernel_arrays", "_fraction_arrays", "_d_f_m"):
            del d[name]
        return d

    def __setstate__(self, d: dict[str, Any]) -> None:
        self.__dict__.update(d)
        self._bind_views()

    # -- state ---------------------------------------------------------------------------------

    @property
    def f_m(self) -> np.ndarray:
        """f_M+ per neuron (the state itself: write in place, or assign to copy values in)."""
        return self._views[1]

    @f_m.setter
    def f_m(self, value: Any) -> None:
        self._views[1][...] = value

    @property
    def f_a(self) -> np.ndarray:
        """f_A per neuron (the state itself: write in place, or assign to copy values in)."""
        return self._views[2]

    @f_a.setter
    def f_a(self, value: Any) -> None:
        self._views[2][...] = value

    def phase_view(self) -> np.ndarray:
        """(f_A, f_M+) stacked, shape (2, *neuron shape): a view of the state (hot loop)."""
        return self._views[3]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self._batch

    def _batch_values(self, name: str, value: Any) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != () and arr.shape != self._batch:
            raise InvalidInput(
                f"{name}: shape {arr.shape}; expected a scalar or the tendon shape {self._batch}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInput(f"{name} = {value!r}: must be finite")
        return arr

    def reset(
        self,
        temperature_k: Any,
        stress_pa: Any = 0.0,
        *,
        state: Literal["detwinned", "austenite", "twinned", "cooled"] = "detwinned",
        detwinned_fraction: float = 1.0,
        cooling_start_k: float = 413.15,
        cooling_step_k: float = 0.1,
    ) -> None:
        """Set the state.

        Args:
            temperature_k: Present temperature [K] (scalar or per tendon); sets f_A = S(chi_a
                (T - T_f)) except for ``state="austenite"``.
            stress_pa: Present stress [Pa]; used by ``"cooled"`` and as sigma(k-1) of the parallel
                representation.
            state: ``"detwinned"``: f_M+ = ``detwinned_fraction`` (1: fully detwinned, the
                prestrained tendon); ``"twinned"``: f_M+ = 0; ``"austenite"``: f_M+ = 0, f_A = 1;
                ``"cooled"``: austenite at ``cooling_start_k``, then cooled at constant
                ``stress_pa`` to ``temperature_k`` in ``cooling_step_k`` steps (hrnn-fitting.md).
            detwinned_fraction: f_M+ for ``state="detwinned"``, in [0, 1].
        """
        t = self._batch_values("temperature_k", temperature_k)
        s = self._batch_values("stress_pa", stress_pa)
        if not (0.0 <= detwinned_fraction <= 1.0):
            raise InvalidInput(f"detwinned_fraction = {detwinned_fraction!r}: must be in [0, 1]")
        f_a_eq = expit(self._chi_a * (t[..., None] - self._tf))
        if state == "detwinned":
            self.f_m[...] = detwinned_fraction
            self.f_a[...] = f_a_eq
        elif state == "twinned":
            self.f_m[...] = 0.0
            self.f_a[...] = f_a_eq
        elif state == "austenite":
            self.f_m[...] = 0.0
            self.f_a[...] = 1.0
        elif state == "cooled":
            if not cooling_step_k > 0:
                raise InvalidInput(f"cooling_step_k = {cooling_step_k!r}: must be > 0")
            self.f_m[...] = 0.0
            self.f_a[...] = 1.0
            t_hi = max(float(cooling_start_k), float(np.max(t)))
            n = max(1, math.ceil((t_hi - float(np.min(t))) / cooling_step_k))
            for k in range(1, n + 1):
                self.update(s, t_hi + (t - t_hi) * (k / n))
        else:
            raise InvalidInput(
                f"state = {state!r}; expected 'detwinned', 'austenite', 'twinned' or 'cooled'"
            )
        self.sigma_neuron_pa[...] = s[..., None]
        self._slope_kept = False

    @property
    def state(self) -> ThreePhaseState:
        """A copy of the present state."""
        return ThreePhaseState(self.f_m.copy(), self.f_a.copy(), self.sigma_neuron_pa.copy())

    def set_state(self, state: ThreePhaseState) -> None:
        """Restore a state from :attr:`state` (same network shape)."""
        for name in ("f_m", "f_a", "sigma_neuron_pa"):
            value = np.asarray(getattr(state, name), dtype=float)
            if value.shape != self.f_m.shape:
                raise InvalidInput(
                    f"set_state: {name} has shape {value.shape}; expected {self.f_m.shape}"
                )
            getattr(self, name)[...] = value
        self._slope_kept = False

    def copy(self) -> ThreePhaseHRNN:
        """An independent network with the same neurons and a copy of the state."""
        other = ThreePhaseHRNN(self.neurons, self.representation)
        other.set_state(self.state)
        return other

    def tendon_views(self) -> tuple[ThreePhaseHRNN, ...]:
        """One single-tendon network per tendon, sharing this network's state and buffers.

        Advancing view i (the hot-loop methods: :meth:`advance_slope_unchecked`,
        :meth:`linearisation_unchecked`, ...) advances tendon i of this network and leaves the
        others alone, with the arithmetic of a whole update (element-wise, and each tendon's sums
        over the same neurons in the same order: bit for bit, ``tests/test_hrnn.py``). A solver
        can so re-evaluate only the tendons it has not converged yet (the Python load-line solve
        of ``tests/reference_models.py``; the Twin's is compiled whole,
        :mod:`twin.sma.load_line_kernel`). A view's ``neurons`` are tendon i's.
        """
        if len(self._batch) != 1:
            raise InvalidInput(
                f"tendon_views: needs one tendon axis; this network's tendon shape is {self._batch}"
            )
        return tuple(self._tendon_view(i) for i in range(self._batch[0]))

    def _tendon_view(self, i: int) -> ThreePhaseHRNN:
        view = object.__new__(ThreePhaseHRNN)
        view.__dict__.update(self.__dict__)
        nz = self.neurons
        fields: dict[str, Any] = {n: getattr(nz, n)[i] for n in _ARRAY_FIELDS}
        for n in _BATCH_FIELDS:
            value = getattr(nz, n)
            fields[n] = value if value.ndim == 0 else value[i]
        fields.update({n: getattr(nz, n) for n in _SCALAR_FIELDS})
        view.neurons = ThreePhaseNeurons(**fields, update_rule=nz.update_rule)
        view._batch = ()
        # tendon axis first
        for name in ("_tf", "_af", "_s0", "_chi_width", "_half_chi_width", "_w2", "_c_const"):
            setattr(view, name, getattr(self, name)[i])
        for name in ("_wd2", "_wa2"):
            value = getattr(self, name)
            setattr(view, name, value if np.ndim(value) == 0 else value[i])
        view.sigma_neuron_pa = self.sigma_neuron_pa[i]
        # a stacking axis, then the tendon axis
        size = self._z[:, i].size
        view._unsaturated = self._unsaturated[i * size : (i + 1) * size]
        view._where = self._where[i * size : (i + 1) * size]
        for name in ("_state", "_z"):
            setattr(view, name, getattr(self, name)[:, i])
        if self._lin_affine is not None:
            scale, offset = self._lin_affine
            view._lin_affine = (scale[:, i], offset[:, i])
        view._slope_kept = False
        view._bind_views()
        return view

    # -- dynamics ------------------------------------------------------------------------------

    def update(self, stress_pa: Any, temperature_k: Any, *, keep_slope: bool = False) -> None:
        """One step of (3.12)/(3.13) with the thresholds (3.17)/(3.18) taken at f_A(k-1).

        sigma_f = sigma_M+/- + a_f (T - T_f) f_A(k-1) and sigma_r = sigma_f - Delta sigma
        ((3.17), (3.18) with (3.20)-(3.22)); f_M+(k) = [1 - f_M+(k-1)] S(chi_m (sigma - sigma_f))
        + f_M+(k-1) S(chi_m (sigma - sigma_r)) (3.12), or with ``update_rule="rate_independent"``
        f_M+(k) = min(max(f_M+(k-1), S_f), S_r) (see :class:`ThreePhaseNeurons`); f_A(k) =
        S(chi_a (T - T_f)) (3.13 with T_r = T_f).

        Args:
            stress_pa: The tendon stress driving f_M+ [Pa], scalar or per tendon: sigma(k) in the
                series representation, sigma(k-1) in the parallel one (3.24). In the parallel
                representation None means each neuron's own stress sigma_i(k-1) from the last
                :meth:`stress` call.
            temperature_k: T(k) [K], scalar or per tendon.
            keep_slope: Keep how the new state moves with ``stress_pa`` for
                :meth:`linearisation_slope` (:meth:`advance_slope_unchecked`; the same update).
        """
        t = self._batch_values("temperature_k", temperature_k)[..., None]
        if stress_pa is None:
            if self.representation != "parallel":
                raise InvalidInput(
                    "stress_pa = None is only allowed in the parallel representation"
                )
            s: np.ndarray = self.sigma_neuron_pa
        else:
            s = self._batch_values("stress_pa", stress_pa)[..., None]
        if keep_slope:
            self.advance_slope_unchecked(s, t)
            self._slope_kept = True
        else:
            self.advance_unchecked(s, t)
            self._slope_kept = False

    def advance_unchecked(self, s: Any, t: Any) -> None:
        """The arithmetic of :meth:`update` without its checks (the Twin's hot loop):
        :func:`twin.sma.hrnn_kernel.activate`, numpy's ``tanh`` and
        :func:`twin.sma.hrnn_kernel.transform` (3.12, 3.13, 3.17, 3.18).

        Args:
            s: Stresses [Pa] broadcastable to the neuron shape (tendon axis first, then a
                length-1 neuron axis), already finite; a float for one network.
            t: Temperatures [K], the same layout (a length-1 neuron axis).
        """
        self._advance(s, t, False)

    def advance_slope_unchecked(self, s: Any, t: Any) -> None:
        """:meth:`advance_unchecked`, keeping how the new f_M+ moves with the stress for
        :meth:`linearisation_slope_unchecked` (the same f_M+ and f_A, bit for bit).

        With S(z) = (1 + tanh(z/2)) / 2, dS/d sigma = chi_m (1 - tanh^2) / 4 at z_f and z_r
        (3.12, 3.18). The thesis update gives d f_M+/d sigma = (1 - f_M+(k-1)) S_f' +
        f_M+(k-1) S_r' (3.12); the rate-independent one S_f' where S_f lifts f_M+(k-1), S_r' where
        S_r caps it, 0 where f_M+ holds.
        """
        self._advance(s, t, True)

    def _advance(self, s: Any, t: Any, keep_slope: bool) -> None:
        f_a, f_m, x_a, d_f_m, d_f_m_f_a, tf, af, s0, hcw, z_f, z_a, z_r = self._kernel_arrays
        unsaturated, where = self._unsaturated, self._where
        m = _activate_kernel(
            _as_rows(s), _as_rows(t), f_a, tf, af, s0, hcw, self._half_chi_m, self._half_chi_a,
            z_f, z_a, z_r, unsaturated, where,
        )  # fmt: skip
        # S(z) = (1 + tanh(z/2)) / 2: exact in [0, 1], no overflow, a third of expit's cost;
        # numpy's tanh on the half-activations off saturation only (about half of them)
        off = unsaturated[:m]
        _tanh(off, off)
        _transform_kernel(
            z_f, z_a, z_r, f_a, f_m, self._quarter_chi_m, self._rate_independent, keep_slope,
            x_a, d_f_m, d_f_m_f_a, unsaturated, where, m,
        )  # fmt: skip

    def linearisation_slope(self) -> tuple[np.ndarray, np.ndarray]:
        """How :meth:`linearisation` moves with the stress of the last :meth:`update`, which must
        have kept it (``keep_slope=True``): (dC/d sigma, dX/d sigma) per tendon [1/Pa^2, 1/Pa].
        """
        if not self._slope_kept:
            raise InvalidInput("linearisation_slope needs the last update(..., keep_slope=True)")
        dc, dx = self.linearisation_slope_unchecked()
        return np.asarray(dc), np.asarray(dx)

    def linearisation_slope_unchecked(self) -> tuple[np.ndarray, np.ndarray]:
        """(dC/d sigma, dX/d sigma) of :meth:`linearisation` through the last
        :meth:`advance_slope_unchecked` [1/Pa^2, 1/Pa], per tendon.

        X = eps_T sum w^2 f_M+ gives dX = eps_T sum w^2 f_M+'; C = ... + (1/E_A - 1/E_M) sum w^2
        (1 - f_M+) f_A gives dC = -(1/E_A - 1/E_M) sum w^2 f_A f_M+' (3.19, 3.23; f_A does not
        depend on the stress, 3.13). dX >= 0 and dC >= 0: more stress, more detwinned wire.
        """
        # (f_M+', f_A f_M+'), written by the update
        sums = _einsum("...i,...i->...", self._w2, self._views[5])
        return -self._dinv * sums[1], self._eps_t * sums[0]

    def linearisation_with_slope_unchecked(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(C, X) of :meth:`linearisation_unchecked` and (dC/d sigma, dX/d sigma) of
        :meth:`linearisation_slope_unchecked` right after :meth:`advance_slope_unchecked`, the
        same numbers from one weighted sum (the update wrote x_A too)."""
        sums = _einsum("...i,...i->...", self._w2, self._views[6])
        dc, dx = -self._dinv * sums[3], self._eps_t * sums[2]
        if self._lin_affine is not None:
            scale, offset = self._lin_affine
            head = sums[:2]
            head *= scale
            head += offset
            return sums[1], sums[0], dc, dx
        c = self._c_const + self._dinv * sums[1]
        x = self._eps_t * (sums[0] + self._wd2)
        return c, x, dc, dx

    # -- outputs -------------------------------------------------------------------------------

    def fractions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phase fractions (x_M+, x_A, x_M+/-) per neuron, (3.14)-(3.16), fixed neurons excluded."""
        x_m = self.f_m.copy()
        x_a = (1.0 - self.f_m) * self.f_a
        x_t = (1.0 - self.f_m) * (1.0 - self.f_a)
        return x_m, x_a, x_t

    def mean_fractions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w^2-weighted tendon averages of (x_M+, x_A, x_M+/-), fixed neurons included.

        One weighted sum each for x_M+ = f_M+ and x_A = (1 - f_M+) f_A (3.14, 3.15); x_M+/- =
        1 - x_M+ - x_A (3.16) follows from sum w^2 (it is logged every control period).
        """
        w2, f_m, f_a, wd2, wa2 = self._fraction_arrays
        means = _fraction_means(w2, f_m, f_a, wd2, wa2, np.empty((3, w2.shape[0])))
        batch = self._batch
        return means[0].reshape(batch), means[1].reshape(batch), means[2].reshape(batch)

    def neuron_compliance(self) -> np.ndarray:
        """1 / Eeff_i = x_M+/E_M + x_A/E_A + x_M+/-/E_M [1/Pa] per neuron (3.19), (3.25)."""
        x_a = (1.0 - self.f_m) * self.f_a
        return self._inv_em + self._dinv * x_a

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        """Series output as ``strain = C sigma + X`` per tendon at the present state.

        C = sum w^2 / Eeff_i (+ w_M+^2/E_M + w_A^2/E_A of the fixed neurons) [1/Pa] and
        X = eps_T (sum w^2 x_M+,i + w_M+^2), from (3.19) and (3.23).
        """
        c, x = self.linearisation_unchecked()
        return np.asarray(c), np.asarray(x)

    def linearisation_unchecked(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`linearisation` for the hot loop (numpy scalars, not 0-d arrays, for 1-d nets)."""
        state, f_m, f_a, _, head = self._views[:5]  # head: (f_M+, x_A)
        x_a = state[2]
        _multiply(f_m, f_a, x_a)
        _subtract(f_a, x_a, x_a)  # x_A = (1 - f_M+) f_A
        # sum w^2 f_M+ and sum w^2 x_A in one pass over the stacked (f_M+, x_A)
        sums = _einsum("...i,...i->...", self._w2, head)
        if self._lin_affine is not None:
            scale, offset = self._lin_affine
            sums *= scale
            sums += offset
            return sums[1], sums[0]
        # sum w^2 (1/E_M + x_A (1/E_A - 1/E_M)) with sum w^2 precomputed
        c = self._c_const + self._dinv * sums[1]
        x = self._eps_t * (sums[0] + self._wd2)
        return c, x

    def strain(self, stress_pa: Any) -> np.ndarray:
        """Series output (3.19) + (3.23): tendon strain at stress ``stress_pa`` [Pa]."""
        s = self._batch_values("stress_pa", stress_pa)
        c, x = self.linearisation()
        return np.asarray(c * s + x)

    def stress(self, strain: Any, *, element_slack: bool = False) -> np.ndarray:
        """Parallel output (3.25) + (3.26): tendon stress at strain ``strain`` [Pa].

        sigma_i = Eeff_i (eps - eps_T x_M+,i), sigma = sum w^2 sigma_i (+ fixed neurons). The
        neuron stresses are stored as sigma_i(k-1) for the next :meth:`update` with
        ``stress_pa=None``.

        Args:
            strain: Tendon strain, scalar or per tendon.
            element_slack: Clip each neuron's stress at 0 (a wire element carries no compression;
                section 3.8.3 "element slack").
        """
        e = self._batch_values("strain", strain)
        np.divide(
            e[..., None] - self._eps_t * self.f_m,
            self.neuron_compliance(),
            out=self.sigma_neuron_pa,
        )
        s_d = (e - self._eps_t) / self._inv_em
        s_a = e / (self._inv_em + self._dinv)
        if element_slack:
            np.maximum(self.sigma_neuron_pa, 0.0, out=self.sigma_neuron_pa)
            s_d = np.maximum(s_d, 0.0)
            s_a = np.maximum(s_a, 0.0)
        out = np.sum(self._w2 * self.sigma_neuron_pa, axis=-1) + self._wd2 * s_d + self._wa2 * s_a
        return np.asarray(out)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

_RESERVED_META = ("schema", "schema_version", "units")


def _process_umask() -> int:
    """The process umask, read without changing it where Linux shows it (no race with threads)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore (a moment's race with other threads)
    os.umask(mask)
    return mask


def save_hrnn(path: str | Path, neurons: ThreePhaseNeurons, metadata: dict[str, Any]) -> None:
    """Write a neuron set to ``path`` (.npz): the arrays plus a JSON metadata string.

    The metadata stored is ``{"schema", "schema_version", "units"}`` plus the caller's keys
    (provenance: data file, fit settings, date, ...), which must be JSON-serialisable and must not
    use the reserved keys. The file is written to a temporary name next to ``path`` and renamed,
    so a failure never leaves a partial file (nor destroys an existing one).

    Raises:
        InvalidInput: reserved or non-JSON metadata, or a folder that does not exist.
    """
    bad = [k for k in _RESERVED_META if k in metadata]
    if bad:
        raise InvalidInput(f"metadata: reserved key(s) {bad}; they are written by save_hrnn")
    meta = {"schema": HRNN_SCHEMA, "schema_version": HRNN_SCHEMA_VERSION, "units": HRNN_UNITS}
    meta.update(metadata)
    try:
        text = json.dumps(meta, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"metadata: not JSON-serialisable ({exc})") from None
    arrays: dict[str, np.ndarray] = {n: np.asarray(getattr(neurons, n)) for n in _ARRAY_FIELDS}
    arrays.update({n: np.asarray(getattr(neurons, n)) for n in _BATCH_FIELDS})
    arrays.update({n: np.asarray(getattr(neurons, n)) for n in _SCALAR_FIELDS})
    arrays["update_rule"] = np.asarray(neurons.update_rule)
    arrays["metadata_json"] = np.asarray(text)
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InvalidInput(f"cannot write {out}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        # mkstemp makes the file owner-only; give it the mode a plain open() would (umask)
        os.chmod(tmp, 0o666 & ~_process_umask())
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load_hrnn(path: str | Path) -> tuple[ThreePhaseNeurons, dict[str, Any]]:
    """Read a neuron set written by :func:`save_hrnn`.

    Returns:
        The neurons and the metadata dict (schema, schema_version, units and provenance keys).

    Raises:
        DataFileError: The file is missing, not an npz, truncated, lacks an array, has wrong
            shapes or values, or another schema (version).
    """
    p = Path(path)
    try:
        npz = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise DataFileError(f"{p}: HRNN file not found") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DataFileError(f"{p}: not a readable .npz HRNN file ({exc})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise DataFileError(f"{p}: a single .npy array, not an .npz HRNN file")
    try:
        with npz:
            names = set(npz.files)
            required = ("metadata_json",) + _ARRAY_FIELDS + _BATCH_FIELDS + _SCALAR_FIELDS
            missing = [n for n in required if n not in names]
            if missing:
                raise DataFileError(f"{p}: missing array(s) {missing} in HRNN file")
            data = {n: npz[n] for n in required}
            # files written before the rate-independent rule existed use the thesis' (3.12)
            rule = str(npz["update_rule"][()]) if "update_rule" in names else "thesis"
    except DataFileError:
        raise
    except Exception as exc:  # truncated members: zlib.error, EOFError, BadZipFile, ValueError
        raise DataFileError(
            f"{p}: truncated or corrupt HRNN file ({type(exc).__name__}: {exc})"
        ) from None
    try:
        meta = json.loads(str(data.pop("metadata_json")[()]))
    except (ValueError, TypeError) as exc:
        raise DataFileError(f"{p}: metadata_json is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise DataFileError(f"{p}: metadata_json must be a JSON object, got {type(meta).__name__}")
    if meta.get("schema") != HRNN_SCHEMA:
        raise DataFileError(f"{p}: schema {meta.get('schema')!r}; expected {HRNN_SCHEMA!r}")
    if meta.get("schema_version") != HRNN_SCHEMA_VERSION:
        raise DataFileError(
            f"{p}: schema_version {meta.get('schema_version')!r}; this code reads version "
            f"{HRNN_SCHEMA_VERSION}"
        )
    for n in _SCALAR_FIELDS:
        if data[n].shape != ():
            raise DataFileError(f"{p}: {n} has shape {data[n].shape}; expected a scalar")
    try:
        kw: dict[str, Any] = {n: data[n] for n in _ARRAY_FIELDS + _BATCH_FIELDS}
        kw.update({n: float(data[n]) for n in _SCALAR_FIELDS})
        neurons = ThreePhaseNeurons(**kw, update_rule=rule)  # type: ignore[arg-type]
    except (InvalidParameter, TypeError, ValueError) as exc:
        raise DataFileError(f"{p}: invalid HRNN parameters: {exc}") from None
    return neurons, meta
