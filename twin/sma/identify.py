"""Identification of one antagonistic plane's HRNNs from measured bending angles (thesis 3.8.3).

The thesis identified the PCB catheter from output measurements only (Figs 3.45-3.48): the tendon
temperatures (from the identified thermal model 2.22 on the applied PWM) and the bending angle of
the plane; two networks of 400 stress-based three-phase neurons plus two fixed, non-transforming
neurons each (one always detwinned martensite, one always austenite), trained with
Levenberg-Marquardt through the implicit series PCB scheme (3.62-3.71), 18 epochs.

Here:

* :class:`PlaneRecord` is what an identification run yields, from the twin or a rig: time, the two
  tendons' estimated temperatures, the measured plane angle (:func:`twin.kinematics.plane_angles`).
* The neurons are drawn at random from a :class:`PairNeuronBox` (:data:`DEFAULT_PCB_BOX`), with the
  loop margins that keep a held neuron from bleeding; the wire constants (E_A, E_M, eps_T, chi)
  come from the wire's material file, not from the plant.
* The parameters are the squared weights v = w^2 >= 0 (the output (3.23) is linear in them) of both
  tendons, transforming and fixed. The forward model is :class:`twin.sma.pcb.SeriesPairStepper`
  (the same stepper the feed-forward controller runs), sub-stepped to 0.05 K.
* The Jacobian is exact: forward sensitivities d f_M+ / d w^2 carried through every sub-step of
  the scheme (:func:`_tangent_run`), since the neuron states move with the weights through
  sigma(k-1) (a Jacobian at frozen states was 185 % off and stalled the fit, docs/decisions.md);
  it costs ~10-50 forward runs per epoch instead of 2 (n + 2) (finite differences).

Example:
    >>> model = identify_plane(train_record, test_record, wire_neurons, geometry, plane="xz")
    >>> model.metadata["train_rmse_deg"], model.metadata["test_rmse_deg"]
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import DataFileError, InvalidInput, InvalidParameter
from twin.sma.fit import levenberg_marquardt
from twin.sma.hrnn import ThreePhaseNeurons, load_hrnn, save_hrnn
from twin.sma.pcb import PairGeometry, SeriesPairStepper

__all__ = [
    "PLANES",
    "PAIR_MODEL_KIND",
    "PlaneRecord",
    "PairModel",
    "draw_pair_neurons",
    "simulate_record",
    "identify_plane",
    "save_pair_model",
    "load_pair_model",
]

PLANES = ("xz", "yz")
PAIR_MODEL_KIND = "identified-pcb-pair"
THESIS_NEURONS = 400
"""Transforming neurons per tendon in the thesis' PCB identification (section 3.8.3)."""
THESIS_EPOCHS = 18


@dataclass(frozen=True)
class PlaneRecord:
    """One identification run of a plane, resampled to the rows used for fitting.

    Attributes:
        t_s: Sample times [s], increasing.
        temperature_plus_k, temperature_minus_k: Estimated temperatures of the + and - tendon [K].
        theta_rad: Measured plane angle [rad] (positive towards the + tendon).
        source: Where it came from (a log path, "twin seed 0 ..."), for the model's metadata.
    """

    t_s: np.ndarray
    temperature_plus_k: np.ndarray
    temperature_minus_k: np.ndarray
    theta_rad: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        arrays = [
            np.asarray(getattr(self, n), dtype=float)
            for n in ("t_s", "temperature_plus_k", "temperature_minus_k", "theta_rad")
        ]
        n = arrays[0].shape
        if len(n) != 1 or any(a.shape != n for a in arrays):
            raise InvalidInput(f"PlaneRecord: arrays of one equal length expected ({self.source})")
        if n[0] < 10:
            raise InvalidInput(f"PlaneRecord: {n[0]} samples; need at least 10 ({self.source})")
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise InvalidInput(f"PlaneRecord: NaN or infinite samples ({self.source})")
        if np.any(np.diff(arrays[0]) <= 0):
            raise InvalidInput(f"PlaneRecord: times must increase ({self.source})")
        if np.any(arrays[1] <= 0) or np.any(arrays[2] <= 0):
            raise InvalidInput(f"PlaneRecord: temperatures must be > 0 K ({self.source})")
        for name, a in zip(
            ("t_s", "temperature_plus_k", "temperature_minus_k", "theta_rad"), arrays, strict=True
        ):
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class PairModel:
    """An identified plane: stacked neurons (row 0 the + tendon, row 1 the - tendon) and geometry.

    Attributes:
        plane: ``"xz"`` or ``"yz"``.
        neurons: Shape (2, n), weights identified, fixed neurons included.
        geometry: The tube and tendon constants the model was identified with.
        metadata: Fit figures and provenance (``train_rmse_deg``, ``test_rmse_deg``, ...).
    """

    plane: str
    neurons: ThreePhaseNeurons
    geometry: PairGeometry
    metadata: dict[str, Any] = field(default_factory=dict)

    def stepper(self, max_temperature_step_k: float = 0.05) -> SeriesPairStepper:
        return SeriesPairStepper(self.neurons, self.geometry, max_temperature_step_k)

    @property
    def n_neurons(self) -> int:
        return self.neurons.n_neurons


@dataclass(frozen=True)
class PairNeuronBox:
    """Uniform ranges of the drawn neurons' parameters (thesis 3.8.3 gives one such box).

    Draws that break the loop margins (sigma_M+/- >= m and Delta sigma - sigma_M+/- >= m with
    m = 25 / chi_m: a held neuron keeps its state over millions of updates, twin.sma.fit's
    LOOP_MARGIN) are drawn again.

    Attributes:
        temperature_f_c: T_f [C].
        slope_mpa_k: a_f [MPa/K].
        twinned_mpa: sigma_M+/- [MPa].
        width_mpa: Delta sigma [MPa].
    """

    temperature_f_c: tuple[float, float] = (20.0, 30.0)
    slope_mpa_k: tuple[float, float] = (3.0, 20.0)
    twinned_mpa: tuple[float, float] = (20.0, 275.0)
    width_mpa: tuple[float, float] = (50.0, 600.0)

    def __post_init__(self) -> None:
        for name in ("temperature_f_c", "slope_mpa_k", "twinned_mpa", "width_mpa"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InvalidParameter(f"PairNeuronBox.{name} = {(lo, hi)!r}: need lo <= hi")
        if self.slope_mpa_k[0] <= 0 or self.width_mpa[0] <= 0 or self.twinned_mpa[0] < 0:
            raise InvalidParameter("PairNeuronBox: slopes and widths must be > 0, sigma_M+/- >= 0")

    def draw(self, rng: np.random.Generator, n: int, margin_pa: float) -> np.ndarray:
        """(4, n): T_f [K], a_f [Pa/K], sigma_M+/- [Pa], Delta sigma [Pa]."""
        lo = np.array(
            [
                self.temperature_f_c[0] + 273.15,
                self.slope_mpa_k[0] * 1e6,
                self.twinned_mpa[0] * 1e6,
                self.width_mpa[0] * 1e6,
            ]
        )
        hi = np.array(
            [
                self.temperature_f_c[1] + 273.15,
                self.slope_mpa_k[1] * 1e6,
                self.twinned_mpa[1] * 1e6,
                self.width_mpa[1] * 1e6,
            ]
        )
        out = lo[:, None] + (hi - lo)[:, None] * rng.random((4, n))
        for _ in range(1000):
            bad = np.flatnonzero((out[2] < margin_pa) | (out[3] - out[2] < margin_pa))
            if bad.size == 0:
                return out
            out[:, bad] = lo[:, None] + (hi - lo)[:, None] * rng.random((4, bad.size))
        raise InvalidParameter(f"PairNeuronBox: almost no draw meets the loop margins: {self}")


THESIS_PCB_BOX = PairNeuronBox()
"""Thesis section 3.8.3: T_f 20-30 C, a_f 3-20 MPa/K, sigma 20-275 MPa, Delta sigma 50-600 MPa."""

DEFAULT_PCB_BOX = PairNeuronBox((0.0, 80.0), (2.0, 20.0), (25.0, 60.0), (50.0, 300.0))
"""The box identification draws from by default: T_f 0-80 C, a_f 2-20 MPa/K, sigma_M+/- 25-60
MPa, Delta sigma 50-300 MPa. On a PCB pair of the default material (100 neurons, 12 epochs) it
reached 0.96 deg train / 3.2 deg test RMSE where the thesis box reached 5.1 / 5.4 deg: the thesis'
twinned stresses up to 275 MPa and widths up to 600 MPa put most neurons where this wire never
transforms (docs/decisions.md, 2026-12-16)."""


def draw_pair_neurons(
    wire: ThreePhaseNeurons,
    n: int = THESIS_NEURONS,
    rng: np.random.Generator | None = None,
    box: PairNeuronBox = DEFAULT_PCB_BOX,
) -> ThreePhaseNeurons:
    """2 x ``n`` random neurons with the wire's constants, equal weights summing (w^2) to 0.9 per
    tendon and the two fixed neurons at 0.05 each (the LM start)."""
    if n < 1:
        raise InvalidParameter(f"n_neurons = {n!r}: must be >= 1")
    rng = rng or np.random.default_rng(0)
    margin = 25.0 / wire.chi_m_per_pa
    p = np.stack([box.draw(rng, n, margin) for _ in range(2)], axis=0)  # (2, 4, n)
    return ThreePhaseNeurons(
        temperature_f_k=p[:, 0],
        slope_pa_k=p[:, 1],
        sigma_twinned_pa=p[:, 2],
        width_pa=p[:, 3],
        weight=np.full((2, n), math.sqrt(0.9 / n)),
        chi_m_per_pa=wire.chi_m_per_pa,
        chi_a_per_k=wire.chi_a_per_k,
        e_austenite_pa=wire.e_austenite_pa,
        e_martensite_pa=wire.e_martensite_pa,
        transformation_strain=wire.transformation_strain,
        fixed_detwinned_weight=np.full(2, math.sqrt(0.05)),
        fixed_austenite_weight=np.full(2, math.sqrt(0.05)),
    )


def _with_squared_weights(neurons: ThreePhaseNeurons, v: np.ndarray) -> ThreePhaseNeurons:
    """``neurons`` with v = (v+ (n), vd+, va+, v- (n), vd-, va-) as squared weights."""
    n = neurons.n_neurons
    v = np.sqrt(np.maximum(v, 0.0)).reshape(2, n + 2)
    return neurons.replace(
        weight=v[:, :n], fixed_detwinned_weight=v[:, n], fixed_austenite_weight=v[:, n + 1]
    )


def _squared_weights(neurons: ThreePhaseNeurons) -> np.ndarray:
    w2 = neurons.weight**2
    wd2 = np.broadcast_to(neurons.fixed_detwinned_weight**2, (2,))
    wa2 = np.broadcast_to(neurons.fixed_austenite_weight**2, (2,))
    return np.concatenate([w2, wd2[:, None], wa2[:, None]], axis=1).ravel()


def simulate_record(
    neurons: ThreePhaseNeurons,
    geometry: PairGeometry,
    record: PlaneRecord,
    *,
    max_temperature_step_k: float = 0.05,
) -> np.ndarray:
    """The pair's angle [rad] at each sample of ``record``, installed at its first temperatures."""
    pair = SeriesPairStepper(neurons, geometry, max_temperature_step_k)
    tp, tm = record.temperature_plus_k.tolist(), record.temperature_minus_k.tolist()
    theta = np.empty(len(tp))
    theta[0] = pair.install(tp[0], tm[0])
    for k in range(1, len(tp)):
        theta[k] = pair.advance(tp[k], tm[k])
    return theta


def _solve_partials(
    c: np.ndarray, x: np.ndarray, inv_k: float, eps_p: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Series pair solve (3.62-3.71, slack re-solve) and its partials.

    Returns (sigma+, sigma-, d sigma+ / d (C+, X+, C-, X-), d sigma- / d (C+, X+, C-, X-)).
    """
    cp, cm = float(c[0]), float(c[1])
    xp, xm = float(x[0]), float(x[1])
    a11, a22 = cp + inv_k, cm + inv_k
    b1, b2 = eps_p - xp, eps_p - xm
    det = a11 * a22 - inv_k * inv_k
    sp = (b1 * a22 + inv_k * b2) / det
    sm = (a11 * b2 + inv_k * b1) / det
    if sp >= 0.0 and sm >= 0.0:  # both taut; d/dX = -d/db
        dp = np.array([-sp * a22 / det, -a22 / det, (b1 - sp * a11) / det, -inv_k / det])
        dm = np.array([(b2 - sm * a22) / det, -inv_k / det, -sm * a11 / det, -a11 / det])
        return sp, sm, dp, dm
    sp_alone, sm_alone = b1 / a11, b2 / a22
    zero = np.zeros(4)
    if sp_alone >= 0.0 and b2 + inv_k * sp_alone <= 0.0:
        return sp_alone, 0.0, np.array([-sp_alone / a11, -1.0 / a11, 0.0, 0.0]), zero
    if sm_alone >= 0.0 and b1 + inv_k * sm_alone <= 0.0:
        return 0.0, sm_alone, zero, np.array([0.0, 0.0, -sm_alone / a22, -1.0 / a22])
    return 0.0, 0.0, zero, zero


ACTIVE_SIGMOID = 1e-10
"""A neuron's state sensitivity is propagated while S(1 - S) of one of its stress sigmoids
exceeds this (|chi_m (sigma - threshold)| < 23) or while it still remembers a sensitivity it
is forgetting; at rest (f_M+(k) = f_M+(k-1) to 1e-10) its sensitivity row is carried as is."""


def _tangent_run(
    neurons: ThreePhaseNeurons,
    geometry: PairGeometry,
    record: PlaneRecord,
    v: np.ndarray,
    max_temperature_step_k: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """theta [deg] at each sample and its exact Jacobian d theta / d v (forward sensitivities).

    The same recursion as :class:`SeriesPairStepper` on ``neurons`` with squared weights ``v``
    (install at the first temperatures, sub-steps of at most ``max_temperature_step_k``): the
    neuron update (3.12)-(3.13) with thresholds (3.17)-(3.18) at sigma(k-1) and f_A(k-1), then the
    series solve. Carried along: S = d f_M+ / d v per neuron, and the sums sum_i v_i S_i and
    sum_i v_i f_A,i S_i that the linearisation's derivatives need, updated only for the neurons
    near a threshold (:data:`ACTIVE_SIGMOID`), which keeps a step near O(active neurons x P).
    """
    from scipy.special import expit

    n = neurons.n_neurons
    block = n + 2
    n_par = 2 * block
    vv = v.reshape(2, block)
    w2, vd, va = vv[:, :n], vv[:, n], vv[:, n + 1]
    tf = np.asarray(neurons.temperature_f_k)
    af = np.asarray(neurons.slope_pa_k)
    s0 = np.asarray(neurons.sigma_twinned_pa)
    width = np.asarray(neurons.width_pa)
    chi_m, chi_a = neurons.chi_m_per_pa, neurons.chi_a_per_k
    inv_em, inv_ea = 1.0 / neurons.e_martensite_pa, 1.0 / neurons.e_austenite_pa
    dinv = inv_ea - inv_em
    eps_t = neurons.transformation_strain
    inv_k, eps_p = 1.0 / geometry.stiffness_pa, geometry.prestrain
    theta_deg_per_pa = math.degrees(geometry.length_m / (geometry.stiffness_pa * geometry.offset_m))
    own = [slice(t * block, t * block + n) for t in (0, 1)]

    temps = np.stack([record.temperature_plus_k, record.temperature_minus_k], axis=1)
    f_m = np.empty((2, n))
    sens = np.zeros((2, n, n_par))
    for t in (0, 1):  # install: uniform f_M+ = (eps_p / eps_T - v_d) / sum v (prestrained_fraction)
        total = float(w2[t].sum())
        q = eps_p / eps_t - float(vd[t])
        f0 = q / total if total > 0 else 1.0
        f_m[t] = min(max(f0, 0.0), 1.0)
        if 0.0 < f0 < 1.0:
            sens[t, :, own[t]] = -q / total**2
            sens[t, :, t * block + n] = -1.0 / total
    f_a = expit(chi_a * (temps[0][:, None] - tf))
    sum_s = np.stack([w2[t] @ sens[t] for t in (0, 1)])  # sum_i v_i S_i
    sum_as = np.stack([(w2[t] * f_a[t]) @ sens[t] for t in (0, 1)])  # sum_i v_i f_A,i S_i
    remembers = np.zeros((2, n), dtype=bool)
    remembers[:] = np.any(sens != 0.0, axis=2)

    def linear(t: int) -> tuple[float, float, np.ndarray, np.ndarray]:
        comp = inv_em + dinv * (1.0 - f_m[t]) * f_a[t]
        c = float(w2[t] @ comp) + float(vd[t]) * inv_em + float(va[t]) * inv_ea
        x = eps_t * (float(w2[t] @ f_m[t]) + float(vd[t]))
        dc = -dinv * sum_as[t]
        dx = eps_t * sum_s[t]
        dc[own[t]] += comp
        dc[t * block + n] += inv_em
        dc[t * block + n + 1] += inv_ea
        dx[own[t]] += eps_t * f_m[t]
        dx[t * block + n] += eps_t
        return c, x, dc, dx

    def solve() -> tuple[np.ndarray, np.ndarray]:
        (cp, xp, dcp, dxp), (cm, xm, dcm, dxm) = linear(0), linear(1)
        sp, sm, dp, dm = _solve_partials(np.array([cp, cm]), np.array([xp, xm]), inv_k, eps_p)
        g_p = dp[0] * dcp + dp[1] * dxp + dp[2] * dcm + dp[3] * dxm
        g_m = dm[0] * dcp + dm[1] * dxp + dm[2] * dcm + dm[3] * dxm
        return np.array([sp, sm]), np.stack([g_p, g_m])

    sigma, g_sigma = solve()
    theta = np.empty(len(temps))
    jac = np.empty((len(temps), n_par))
    theta[0] = theta_deg_per_pa * (sigma[0] - sigma[1])
    jac[0] = theta_deg_per_pa * (g_sigma[0] - g_sigma[1])
    previous = temps[0].copy()
    for k in range(1, len(temps)):
        target = temps[k]
        span = float(np.max(np.abs(target - previous)))
        n_sub = max(1, math.ceil(span / max_temperature_step_k - 1e-9))
        for j in range(1, n_sub + 1):
            temperature = previous + (target - previous) * (j / n_sub)
            for t in (0, 1):
                dt = temperature[t] - tf[t]
                z_f = chi_m * (sigma[t] - (s0[t] + af[t] * dt * f_a[t]))
                s_f, s_r = expit(z_f), expit(z_f + chi_m * width[t])
                f_new = np.clip(s_f + f_m[t] * (s_r - s_f), 0.0, 1.0)
                slope_f, slope_r = s_f * (1.0 - s_f), s_r * (1.0 - s_r)
                a = chi_m * ((1.0 - f_m[t]) * slope_f + f_m[t] * slope_r)
                b = s_r - s_f
                near = (slope_f > ACTIVE_SIGMOID) | (slope_r > ACTIVE_SIGMOID)
                rows = np.flatnonzero(near | (remembers[t] & (b < 1.0 - ACTIVE_SIGMOID)))
                if rows.size:
                    old = sens[t, rows]
                    new = b[rows, None] * old + a[rows, None] * g_sigma[t][None, :]
                    delta = new - old
                    sum_s[t] += w2[t, rows] @ delta
                    sum_as[t] += (w2[t, rows] * f_a[t, rows]) @ delta
                    sens[t, rows] = new
                    remembers[t, rows] = np.any(new != 0.0, axis=1)
                fa_new = expit(chi_a * dt)
                moved = np.flatnonzero(np.abs(fa_new - f_a[t]) > 1e-13)
                if moved.size:
                    sum_as[t] += (w2[t, moved] * (fa_new[moved] - f_a[t, moved])) @ sens[t, moved]
                f_m[t], f_a[t] = f_new, fa_new
            sigma, g_sigma = solve()
        previous = target
        theta[k] = theta_deg_per_pa * (sigma[0] - sigma[1])
        jac[k] = theta_deg_per_pa * (g_sigma[0] - g_sigma[1])
    return theta, jac


def identify_plane(
    train: PlaneRecord,
    test: PlaneRecord | None,
    wire: ThreePhaseNeurons,
    geometry: PairGeometry,
    *,
    plane: str,
    validation: PlaneRecord | None = None,
    n_neurons: int = THESIS_NEURONS,
    epochs: int = THESIS_EPOCHS,
    seed: int = 0,
    box: PairNeuronBox = DEFAULT_PCB_BOX,
) -> PairModel:
    """Identify the two HRNNs of ``plane`` on ``train``; report the RMSE on ``test`` as well.

    Returns the model with ``metadata``: ``train_rmse_deg``, ``test_rmse_deg`` (None without a
    test record), ``n_neurons``, ``epochs``, ``fit_seconds``, ``lm_message``, the records' sources.
    """
    if plane not in PLANES:
        raise InvalidInput(f"plane {plane!r}; expected one of {', '.join(PLANES)}")
    if epochs < 1:
        raise InvalidParameter(f"epochs = {epochs!r}: must be >= 1")
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    base = draw_pair_neurons(wire, n_neurons, rng, box)
    measured_deg = np.degrees(train.theta_rad)

    def residual(v: np.ndarray) -> np.ndarray:
        theta = simulate_record(_with_squared_weights(base, v), geometry, train)
        return np.degrees(theta) - measured_deg

    def jacobian(v: np.ndarray) -> np.ndarray:
        return _tangent_run(base, geometry, train, v)[1]

    def validation_residual(v: np.ndarray) -> np.ndarray:
        assert validation is not None
        theta = simulate_record(_with_squared_weights(base, v), geometry, validation)
        return np.degrees(theta - validation.theta_rad)

    result = levenberg_marquardt(
        residual,
        _squared_weights(base),
        jacobian,
        validation=None if validation is None else validation_residual,
        patience=3,
        lower=0.0,
        max_epochs=epochs,
        scaling=True,
        mu=1e-2,
        ftol=1e-6,
    )
    neurons = _with_squared_weights(base, result.x)
    train_rmse = float(np.sqrt(np.mean(residual(result.x) ** 2)))
    test_rmse = None
    if test is not None:
        predicted = simulate_record(neurons, geometry, test)
        test_rmse = float(np.sqrt(np.mean(np.degrees(predicted - test.theta_rad) ** 2)))
    metadata: dict[str, Any] = {
        "plane": plane,
        "n_neurons": n_neurons,
        "epochs": int(result.epochs),
        "lm_message": result.message,
        "train_rmse_deg": train_rmse,
        "test_rmse_deg": test_rmse,
        "fit_seconds": time.perf_counter() - start,
        "seed": seed,
        "train_source": train.source,
        "test_source": None if test is None else test.source,
        "train_samples": len(train),
        "test_samples": None if test is None else len(test),
    }
    return PairModel(plane, neurons, geometry, metadata)


def save_pair_model(path: str | Path, model: PairModel) -> None:
    """Write ``model`` as an HRNN file (:func:`twin.sma.hrnn.save_hrnn`, atomic) with its kind,
    plane and geometry in the metadata."""
    g = model.geometry
    meta = {
        **model.metadata,
        "kind": PAIR_MODEL_KIND,
        "plane": model.plane,
        "geometry": {
            "stiffness_pa": g.stiffness_pa,
            "length_m": g.length_m,
            "offset_m": g.offset_m,
            "prestrain": g.prestrain,
        },
    }
    save_hrnn(path, model.neurons, meta)


def load_pair_model(path: str | Path, plane: str | None = None) -> PairModel:
    """Read a file of :func:`save_pair_model`.

    Raises:
        DataFileError: not such a file (a material HRNN, another plane, missing geometry), with
            the command that makes one.
    """
    make = "make one with: catheter-twin identify --plane {p} --out {path}"
    neurons, meta = load_hrnn(path)
    if meta.get("kind") != PAIR_MODEL_KIND or neurons.batch_shape != (2,):
        raise DataFileError(
            f"{path}: not an identified pair model (kind {meta.get('kind')!r}); "
            + make.format(p=plane or "xz", path=path)
        )
    if plane is not None and meta.get("plane") != plane:
        raise DataFileError(
            f"{path}: identified for plane {meta.get('plane')!r}, not {plane!r}; "
            + make.format(p=plane, path=path)
        )
    try:
        geometry = PairGeometry(**meta["geometry"])
    except (KeyError, TypeError, InvalidParameter) as exc:
        raise DataFileError(f"{path}: bad geometry in the metadata ({exc})") from None
    kept = {k: v for k, v in meta.items() if k not in ("schema", "schema_version", "units")}
    return PairModel(str(meta["plane"]), neurons, geometry, kept)
