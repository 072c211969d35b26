"""Independent re-implementations of the twin's kernels, written from the equations, for tests.

Nothing here calls ``twin.sma.hrnn`` or ``twin.thermal`` arithmetic: the neuron parameters are read
as data, and the updates are written the plain way (``scipy.special.expit`` sigmoids, a matrix
exponential for the thermal model), so a planted error in the optimised kernels (``tanh`` sigmoid
form, fused buffers, cached ZOH rows) cannot also be in the reference.

- :class:`ReferenceThreePhaseHRNN`: equations 3.12-3.19, 3.23 (equations.md 1.5), T_r = T_f.
- :class:`ReferenceTwoLagThermal`: equation 2.22 as the linear system ``dz/dt = A z + B j``,
  discretised with ``scipy.linalg.expm`` of the augmented matrix (exact for a held ``j``).
- :func:`reference_structure_compliance`: the load line's slope by Woodbury in numpy (LAPACK
  solve), the form the compiled ``twin.sma.load_line_kernel.load_line_compliance`` replaced.
- :class:`ReferenceLoop`: the twin's plugin loop as first written, on whatever network and thermal
  model the Twin it drives holds (its own kernels, or the two above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg import expm
from scipy.special import expit

from twin.model.physics import tendon_jacobian
from twin.sim.catheter import Twin
from twin.sma.coupling import (
    CORRECTOR_ITERATIONS,
    STRESS_TOLERANCE_PA,
    install_prestrain,
)
from twin.sma.hrnn import ThreePhaseHRNN

TOLERANCE_PA = 0.05e6
"""The coupling's stress tolerance (``twin.sma.coupling.STRESS_TOLERANCE_PA``)."""


def reference_structure_compliance(  # type: ignore[no-untyped-def]
    jacobian, dof_stiffness, tendon_stiffness_n_m, area_m2, length_m
) -> np.ndarray:
    """See :func:`twin.sma.coupling.structure_compliance`: M = P - P K^1/2 (I + K^1/2 P K^1/2)^-1
    K^1/2 P with P = J D^-1 J^T, then m_ii / (1 - k_i m_ii), in numpy."""
    p = (jacobian / dof_stiffness) @ jacobian.T
    k = np.asarray(tendon_stiffness_n_m, dtype=float)
    kh = np.sqrt(k)
    pk = p * kh
    inner = kh[:, None] * pk + np.eye(len(k))
    m = (p - pk @ np.linalg.solve(inner, pk.T)).diagonal()
    return m / (1.0 - k * m) * (area_m2 / length_m)


@dataclass
class ReferenceState:
    f_m: np.ndarray
    f_a: np.ndarray


class ReferenceThreePhaseHRNN:
    """Series (stress-based) three-phase network, one per tendon, from its parameter arrays."""

    def __init__(self, neurons, f_m: np.ndarray, f_a: np.ndarray) -> None:  # type: ignore[no-untyped-def]
        self.neurons = neurons
        a = neurons.to_arrays()
        self.tf = np.asarray(a["temperature_f_k"], dtype=float)
        self.af = np.asarray(a["slope_pa_k"], dtype=float)
        self.s0 = np.asarray(a["sigma_twinned_pa"], dtype=float)
        self.width = np.asarray(a["width_pa"], dtype=float)
        self.w2 = np.asarray(a["weight"], dtype=float) ** 2
        self.wd2 = np.asarray(a["fixed_detwinned_weight"], dtype=float) ** 2
        self.wa2 = np.asarray(a["fixed_austenite_weight"], dtype=float) ** 2
        self.chi_m = float(a["chi_m_per_pa"])
        self.chi_a = float(a["chi_a_per_k"])
        self.e_a = float(a["e_austenite_pa"])
        self.e_m = float(a["e_martensite_pa"])
        self.eps_t = float(a["transformation_strain"])
        self.rule = str(a["update_rule"])
        self.f_m = np.array(f_m, dtype=float)
        self.f_a = np.array(f_a, dtype=float)

    @property
    def state(self) -> ReferenceState:
        return ReferenceState(self.f_m.copy(), self.f_a.copy())

    def set_state(self, state: ReferenceState) -> None:
        self.f_m = state.f_m.copy()
        self.f_a = state.f_a.copy()

    def update(
        self, stress_pa: np.ndarray, temperature_k: np.ndarray, keep_slope: bool = False
    ) -> None:
        """(3.12) or the rate-independent clamp, (3.13) with thresholds (3.17), (3.18) at f_A(k-1),
        simplified by (3.20)-(3.22). ``keep_slope``: also d f_M+ / d sigma of this update, by the
        chain rule on the expit form (S' = chi_m S (1 - S))."""
        s = np.asarray(stress_pa, dtype=float).reshape(-1, 1)
        t = np.asarray(temperature_k, dtype=float).reshape(-1, 1)
        sigma_f = self.s0 + self.af * (t - self.tf) * self.f_a  # (3.17)
        sigma_r = sigma_f - self.width  # (3.18)
        s_f = expit(self.chi_m * (s - sigma_f))
        s_r = expit(self.chi_m * (s - sigma_r))
        ds_f, ds_r = self.chi_m * s_f * (1.0 - s_f), self.chi_m * s_r * (1.0 - s_r)
        if self.rule == "rate_independent":  # the fraction moves only into a sigmoid's flank
            f_m = np.where(self.f_m < s_f, s_f, np.where(self.f_m > s_r, s_r, self.f_m))
            slope = np.where(self.f_m < s_f, ds_f, np.where(self.f_m > s_r, ds_r, 0.0))
        else:
            f_m = (1.0 - self.f_m) * s_f + self.f_m * s_r  # (3.12)
            slope = (1.0 - self.f_m) * ds_f + self.f_m * ds_r
        self.f_m = np.clip(f_m, 0.0, 1.0)
        self.f_a = expit(self.chi_a * (t - self.tf)) * np.ones_like(self.f_m)  # (3.13)
        self.d_fm = slope if keep_slope else None

    def linearisation_slope(self) -> tuple[np.ndarray, np.ndarray]:
        """d(C, X)/d sigma of :meth:`linearisation` through the last update's f_M+ (f_A holds)."""
        assert self.d_fm is not None
        # per neuron, (x_M+ + x_M+/-)/E_M + x_A/E_A moves by (1/E_M - f_A/E_A - (1 - f_A)/E_M) f'
        per_fraction = 1.0 / self.e_m - self.f_a / self.e_a - (1.0 - self.f_a) / self.e_m
        return (
            np.sum(self.w2 * per_fraction * self.d_fm, axis=-1),
            self.eps_t * np.sum(self.w2 * self.d_fm, axis=-1),
        )

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        """strain = C sigma + X: the series output (3.19) summed with weights w^2 (3.23)."""
        x_m = self.f_m
        x_a = (1.0 - self.f_m) * self.f_a  # (3.15)
        x_t = (1.0 - self.f_m) * (1.0 - self.f_a)  # (3.16)
        compliance = (x_m + x_t) / self.e_m + x_a / self.e_a
        c = np.sum(self.w2 * compliance, axis=-1) + self.wd2 / self.e_m + self.wa2 / self.e_a
        x = self.eps_t * (np.sum(self.w2 * x_m, axis=-1) + self.wd2)
        return c, x


class ReferenceTwoLagThermal:
    """``T = T_amb + z1 + z2``, ``tau_k dz_k/dt = -z_k + g_k j`` (2.22), one pair per tendon."""

    def __init__(self, thermal_params, modes: np.ndarray) -> None:  # type: ignore[no-untyped-def]
        p = thermal_params
        self.ambient_k = float(p.ambient_temperature_k)
        self.taus = np.array([p.time_constant_fast_s, p.time_constant_slow_s])
        self.gains = np.array([p.gain_fast_k_a2, p.gain_slow_k_a2])
        self.modes = np.array(modes, dtype=float)
        self._phi: dict[float, np.ndarray] = {}

    @property
    def temperature_k(self) -> np.ndarray:
        return self.ambient_k + self.modes.sum(axis=1)

    def step(self, current_squared_a2: np.ndarray, dt_s: float) -> np.ndarray:
        """Exact ZOH over ``dt_s``: ``expm([[A, B], [0, 0]] dt)`` of the augmented system."""
        phi = self._phi.get(dt_s)
        if phi is None:
            m = np.zeros((3, 3))
            m[0, 0], m[1, 1] = -1.0 / self.taus
            m[:2, 2] = self.gains / self.taus
            phi = self._phi[dt_s] = expm(m * dt_s)
        j = np.asarray(current_squared_a2, dtype=float)
        augmented = np.column_stack([self.modes, j])  # (n, 3)
        self.modes = (augmented @ phi.T)[:, :2]
        return self.temperature_k


def present_strain(tw) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Tendon strains at the present positions, right after a step: ``ten_length`` and ``ten_J``
    are the step's start, so l = l(k) + h J(k) v(k+1) (tests/test_sim.py checks that rule
    against ``mj_tendon`` on the positions reached)."""
    m, d = tw.model, tw.data
    jacobian = tendon_jacobian(m, d)
    length = d.ten_length + m.opt.timestep * (jacobian @ d.qvel)
    return tw.prestrain + (length - tw._straight_length_m) / tw._length_m


class ReferenceLoop:
    """The Twin loop as first written (commit 784d0ce), on public APIs only: every HRNN update
    recomputes the linearisation, validates its inputs and rewrites the springs. It drives a
    Twin's own model, data, network and thermal model, so both share everything but the loop."""

    def __init__(self, tw: Twin) -> None:
        self.tw = tw

    def reset(self, seed: int) -> None:
        from twin.sma.coupling import scattered_neurons

        tw, p = self.tw, self.tw.params
        neurons, tw.prestrain = scattered_neurons(tw.base_neurons, p, np.random.default_rng(seed))
        tw.hrnn = ThreePhaseHRNN(neurons, "series")
        tw.thermal.reset()
        mujoco.mj_resetData(tw.model, tw.data)
        ambient = np.full(4, p.thermal.ambient_temperature_k)
        install_prestrain(tw.hrnn, tw.prestrain, ambient, p.tendon.pretension_pa)
        self.temperature_hrnn_k = ambient.copy()
        tw.stress_pa = np.zeros(4)
        self.apply_coupling()
        mujoco.mj_forward(tw.model, tw.data)
        self.update_hrnn(0.0, np.zeros(4))
        for _ in range(0, round(1.0 / p.sim.timestep_s), tw._hrnn_every):
            mujoco.mj_step(tw.model, tw.data, tw._hrnn_every)
            self.update_hrnn(0.0, np.zeros(4))
        tw.data.time = 0.0
        self.periods = 0
        mujoco.mj_kinematics(tw.model, tw.data)

    def strain(self) -> np.ndarray:
        return present_strain(self.tw)

    def update_hrnn(self, dt_s: float, current_squared: np.ndarray) -> None:
        tw = self.tw
        if dt_s > 0.0:
            tw.thermal.step(current_squared, dt_s)
        temperature = tw.thermal.temperature_k
        strain = self.strain()
        previous = self.temperature_hrnn_k
        step_k = tw.params.loop.max_temperature_step_k
        hold_k, hold_pa = (
            (1e-5, TOLERANCE_PA)
            if tw.hrnn.neurons.update_rule == "rate_independent"
            else (step_k, 2e6)
        )
        d_temperature = float(np.max(np.abs(temperature - previous)))
        c, x = tw.hrnn.linearisation()
        sigma = np.maximum((strain - x) / c, 0.0)
        d_stress = float(np.max(np.abs(sigma - tw.stress_pa)))
        if d_temperature < hold_k and d_stress < hold_pa:
            self.apply_coupling()
            return
        m, d = tw.model, tw.data
        stiffness = (
            np.where(sigma > 0.0, m.tendon_stiffness, 0.0)
            if tw.params.loop.coupling == "spring"
            else np.zeros(4)
        )
        compliance = reference_structure_compliance(
            tendon_jacobian(m, d),
            m.jnt_stiffness[m.dof_jntid],
            stiffness,
            tw._area_m2,
            tw._length_m,
        )
        n_sub = max(1, math.ceil(d_temperature / step_k))
        for k in range(1, n_sub + 1):
            sigma, strain = self.implicit_update(
                strain, previous + (temperature - previous) * (k / n_sub), compliance
            )
        self.temperature_hrnn_k = temperature.copy()
        tw.stress_pa = sigma
        self.apply_coupling()

    def implicit_update(
        self, strain: np.ndarray, temperature_k: np.ndarray, compliance: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The stress on the structure's load line, by the same safeguarded Newton steps as the
        Twin's (each tendon's bracket from the signs of r, bisection where Newton leaves it)."""
        hrnn = self.tw.hrnn
        c, x = hrnn.linearisation()
        sigma0 = np.maximum((strain - x) / c, 0.0)
        before = hrnn.state

        def residual(sigma: np.ndarray) -> tuple[list[float], np.ndarray, list[float]]:
            """r = sigma - g(sigma), g, and dr/d sigma (1 + (s + X' + g C') / C where taut)."""
            hrnn.set_state(before)
            hrnn.update(sigma, temperature_k, keep_slope=True)
            c, x = hrnn.linearisation()
            dc, dx = hrnn.linearisation_slope()
            g = np.maximum((strain - compliance * (sigma - sigma0) - x) / c, 0.0)
            slope = np.where(g > 0.0, 1.0 + (compliance + dx + g * dc) / c, 1.0)
            return (sigma - g).tolist(), g, slope.tolist()

        r, g, slope = residual(sigma0)
        if np.max(np.abs(r)) <= TOLERANCE_PA:
            return sigma0, strain
        sigma = sigma0.tolist()
        lo, hi, lo_seen = [0.0] * 4, [math.inf] * 4, [False] * 4
        widths: list[list[float]] = [[], [], [], []]  # each tendon's full brackets, in order
        for _ in range(40):
            for i in range(4):
                if abs(r[i]) <= TOLERANCE_PA:
                    continue
                if r[i] < 0.0:
                    lo[i] = max(lo[i], sigma[i])
                    lo_seen[i] = True
                else:
                    hi[i] = min(hi[i], sigma[i])
                newton = sigma[i] - r[i] / slope[i]
                if lo_seen[i] and hi[i] < math.inf:
                    widths[i].append(hi[i] - lo[i])
                    halved = len(widths[i]) < 3 or widths[i][-1] <= 0.5 * widths[i][-3]
                    inside = lo[i] < newton < hi[i]
                    sigma[i] = newton if inside and halved else 0.5 * (lo[i] + hi[i])
                elif newton <= 0.0:
                    sigma[i] = sigma[i] - r[i]
                else:
                    sigma[i] = newton
            r, g, slope = residual(np.array(sigma))
            if np.max(np.abs(r)) <= TOLERANCE_PA:
                break
        sigma_pa = np.array(sigma)
        return sigma_pa, strain - compliance * (sigma_pa - sigma0)

    def apply_coupling(self) -> None:
        tw = self.tw
        c, x = tw.hrnn.linearisation()
        if tw.params.loop.coupling == "spring":
            tw.model.tendon_stiffness[:] = tw._area_m2 / (c * tw._length_m)
            tw.model.tendon_lengthspring[:, 0] = tw._straight_length_m - tw._length_m
            tw.model.tendon_lengthspring[:, 1] = tw._straight_length_m - tw._length_m * (
                tw.prestrain - x
            )
        else:
            tw.data.ctrl[:] = np.maximum((self.strain() - x) / c, 0.0) * tw._area_m2

    def step(self, duty: np.ndarray | None = None, current_a: np.ndarray | None = None) -> None:
        tw = self.tw
        i_max = tw.params.thermal.max_current_a
        j = duty * i_max**2 if duty is not None else current_a**2  # type: ignore[operator]
        h, done = tw.params.sim.timestep_s, 0
        while done < tw._substeps:
            n = min(tw._hrnn_every, tw._substeps - done)
            mujoco.mj_step(tw.model, tw.data, n)
            done += n
            self.update_hrnn(n * h, j)
        self.periods = getattr(self, "periods", 0) + 1
        tw.data.time = self.periods * tw._substeps * h  # t = n h, not MuJoCo's running sum
        mujoco.mj_kinematics(tw.model, tw.data)


def independent_loop(params, seed: int = 0, neurons=None) -> ReferenceLoop:  # type: ignore[no-untyped-def]
    """A Twin driven by :class:`ReferenceLoop` on the two reference kernels above.

    The initial state (installed pre-strain, settled straight pose, scatter of ``seed``) is the
    Twin's own after construction; from there on every HRNN and thermal update is the reference's.
    ``neurons``: the material (default: the packaged one).
    """
    tw = Twin(params, neurons, seed=seed)
    tw.hrnn = ReferenceThreePhaseHRNN(tw.hrnn.neurons, tw.hrnn.f_m, tw.hrnn.f_a)
    tw.thermal = ReferenceTwoLagThermal(params.thermal, tw.thermal.modes)
    loop = ReferenceLoop(tw)
    loop.temperature_hrnn_k = tw._temperature_hrnn_k.copy()
    return loop


TRAJECTORY_NEURONS = slice(None, None, 16)
"""Neurons whose f_M+ the dense trajectory records (every 16th of each tendon)."""


def trajectory_row(tw) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    """What the dense trajectory records after a control period."""
    w2 = tw.hrnn.neurons.weight**2
    return {
        "qpos_rad": tw.data.qpos.copy(),
        "temperature_k": np.asarray(tw.thermal.temperature_k, dtype=float).copy(),
        "stress_pa": np.asarray(tw.stress_pa, dtype=float).copy(),
        "strain": present_strain(tw),
        "mean_detwinned": np.sum(w2 * tw.hrnn.f_m, axis=-1) / np.sum(w2, axis=-1),
        "mean_austenite": np.sum(w2 * tw.hrnn.f_a, axis=-1) / np.sum(w2, axis=-1),
        "f_detwinned": np.asarray(tw.hrnn.f_m)[:, TRAJECTORY_NEURONS].copy(),
    }


def numpy_advance(net: ThreePhaseHRNN, s: np.ndarray, t: np.ndarray, keep_slope: bool) -> None:
    """The three-phase update as numpy ufuncs over whole arrays (the form
    :mod:`twin.sma.hrnn_kernel` replaced, commit 6b3ee45): ``net``'s (f_A, f_M+) advanced in place
    at stress ``s`` and temperature ``t`` (the layouts of ``advance_unchecked``), with
    ``keep_slope`` d f_M+ / d s written where ``linearisation_slope_unchecked`` reads it."""
    nz = net.neurons
    f_m, f_a = net.f_m, net.f_a
    half_chi_m, half_chi_a = 0.5 * nz.chi_m_per_pa, 0.5 * nz.chi_a_per_k
    half_chi_width = 0.5 * (nz.chi_m_per_pa * nz.width_pa)
    quarter_chi_m = 0.25 * nz.chi_m_per_pa
    f_prev = f_m.copy()
    dt = t - nz.temperature_f_k
    zf = dt * nz.slope_pa_k
    za = dt * np.full(f_m.shape, half_chi_a)
    zf *= f_a
    zf += nz.sigma_twinned_pa
    zf = s - zf
    zf *= half_chi_m
    zr = zf + half_chi_width
    zf, za, zr = np.tanh(zf), np.tanh(za), np.tanh(zr)
    d_f = 1.0 - zf * zf
    d_r = 1.0 - zr * zr
    d_f *= quarter_chi_m
    d_r *= quarter_chi_m
    if nz.update_rule == "rate_independent":
        s_f, s_r = (zf + 1.0) * 0.5, (zr + 1.0) * 0.5
        f_a[...] = (za + 1.0) * 0.5
        np.maximum(f_m, s_f, out=f_m)
        np.minimum(f_m, s_r, out=f_m)
        d_f *= s_f > f_prev
        d_r *= f_prev > s_r
        d_f += d_r
    else:
        zr -= zf
        zr *= f_prev
        zr += zf
        f_a[...] = (za + 1.0) * 0.5
        f_m[...] = (zr + 1.0) * 0.5
        np.minimum(f_m, 1.0, out=f_m)
        np.maximum(f_m, 0.0, out=f_m)
        d_r -= d_f
        d_r *= f_prev
        d_f += d_r
    if keep_slope:
        net._d_f_m[...] = d_f


class PythonSeriesUpdate:
    """The load-line solve as Python around the network's update (the Twin's before
    ``twin.sma.load_line_kernel``, 2026-12-20): numpy's ``tanh`` and ``einsum`` sums, Newton and the
    bracket in Python floats. The compiled solve is held against it. Its constructor, attributes
    and :meth:`update` are those of :class:`twin.sma.coupling.ImplicitSeriesUpdate`.
    """

    def __init__(self, hrnn: ThreePhaseHRNN) -> None:
        self.hrnn = hrnn
        self._before = np.empty_like(hrnn.phase_view())
        self.lin = hrnn.linearisation_unchecked()
        self.updates = 0
        self.evaluations = 0
        self.tendon_evaluations = 0
        # the corrector re-evaluates only the tendons still off the tolerance, each through its
        # view of the network (the others' states and results are those of the last round);
        # tendon_views refuses a network without one tendon axis
        self._tendons = hrnn.tendon_views()
        self._stress_rows = np.zeros((len(self._tendons), 1))  # each tendon's (1, 1) input
        self._tendon_inputs = [
            (view.phase_view(), self._before[:, i], self._stress_rows[i : i + 1])
            for i, view in enumerate(self._tendons)
        ]

    def update(
        self,
        strain: np.ndarray,
        temperature_k: np.ndarray,
        sigma0: np.ndarray,
        compliance: np.ndarray | float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`twin.sma.coupling.ImplicitSeriesUpdate.update`, in Python: the predictor, then
        per tendon Newton inside the residual's bracket (bisecting where Newton leaves it or it
        does not halve in two moves), each round re-evaluating only the tendons off the tolerance
        through their :meth:`ThreePhaseHRNN.tendon_views`."""
        hrnn = self.hrnn
        self.updates += 1
        np.copyto(self._before, hrnn.phase_view())
        r, g, slope = self._residual(sigma0, strain, temperature_k, sigma0, compliance)
        if not max(map(abs, r)) > STRESS_TOLERANCE_PA:
            return sigma0, g, strain
        # per tendon: the bracket lo <= root <= hi (r(0) = -g(0) <= 0) and Newton's step in it
        sigma = sigma0.tolist()
        n = len(sigma)
        lo, hi, lo_seen = [0.0] * n, [math.inf] * n, [False] * n
        width_1, width_2 = [math.inf] * n, [math.inf] * n  # the bracket one and two moves ago
        for _ in range(CORRECTOR_ITERATIONS):
            moved = []
            for i, (s_i, r_i, d_i) in enumerate(zip(sigma, r, slope, strict=True)):
                if abs(r_i) <= STRESS_TOLERANCE_PA:
                    continue
                moved.append(i)
                if r_i < 0.0:
                    lo[i], lo_seen[i] = max(lo[i], s_i), True
                else:
                    hi[i] = min(hi[i], s_i)
                step = s_i - r_i / d_i
                if lo_seen[i] and hi[i] < math.inf:
                    # bisect where Newton leaves the bracket or the bracket did not halve in two
                    # moves (at a kink of the clamps one side's slope misleads: Brent's rule)
                    width = hi[i] - lo[i]
                    if not lo[i] < step < hi[i] or width > 0.5 * width_2[i]:
                        step = 0.5 * (lo[i] + hi[i])
                    width_1[i], width_2[i] = width, width_1[i]
                elif step <= 0.0:  # above the root, nothing seen below: g(sigma) in [0, sigma)
                    step = s_i - r_i
                sigma[i] = step
            self._correct(moved, sigma, strain, temperature_k, sigma0, compliance, r, g, slope)
            if not max(map(abs, r)) > STRESS_TOLERANCE_PA:
                break
        sigma_pa = np.array(sigma)
        return sigma_pa, g, strain - compliance * (sigma_pa - sigma0)

    def _correct(
        self,
        moved: list[int],
        sigma: list[float],
        strain: np.ndarray,
        temperature_k: np.ndarray,
        sigma0: np.ndarray,
        compliance: np.ndarray | float,
        r: list[float],
        g: np.ndarray,
        slope: list[float],
    ) -> None:
        """One corrector round: :meth:`_residual` for the ``moved`` tendons alone, each from the
        update's start state at its new ``sigma``, written into ``r``, ``g``, ``slope`` and
        :attr:`lin` (the other tendons keep the last round's: the same numbers, since their
        inputs did not change)."""
        self.evaluations += 1
        self.tendon_evaluations += len(moved)
        c_all, x_all = self.lin
        for i in moved:
            net = self._tendons[i]
            phases, before, stress_row = self._tendon_inputs[i]
            np.copyto(phases, before)
            s_i = stress_row[0, 0] = sigma[i]
            net.advance_slope_unchecked(stress_row, temperature_k[i : i + 1])
            c, x, dc, dx = net.linearisation_with_slope_unchecked()
            s = compliance if isinstance(compliance, float) else float(compliance[i])
            r[i], g[i], slope[i] = _on_load_line(
                float(strain[i]), s, s_i, float(sigma0[i]), float(c), float(x), float(dc),
                float(dx),
            )  # fmt: skip
            c_all[i], x_all[i] = c, x

    def _residual(
        self,
        sigma: np.ndarray,
        strain: np.ndarray,
        temperature_k: np.ndarray,
        sigma0: np.ndarray,
        compliance: np.ndarray | float,
    ) -> tuple[list[float], np.ndarray, list[float]]:
        """r = sigma - g(sigma) and dr/d sigma per tendon, the network advanced at ``sigma``
        from its present state (left in :attr:`lin`), and g.

        g = max(0, (eps - s (sigma - sigma0) - X) / C) gives dr/d sigma = 1 + (s + X' + g C') / C
        where g > 0 and 1 where the wire is slack; X' >= 0 and C' >= 0
        (:meth:`ThreePhaseHRNN.linearisation_slope_unchecked`), so r increases with sigma.
        """
        hrnn = self.hrnn
        self.evaluations += 1
        self.tendon_evaluations += len(sigma)
        hrnn.advance_slope_unchecked(sigma[:, None], temperature_k)
        c, x, dc, dx = hrnn.linearisation_with_slope_unchecked()
        self.lin = c, x
        n = len(sigma)
        s_all = [compliance] * n if isinstance(compliance, float) else compliance.tolist()
        r, g, slope = [], [], []
        for values in zip(
            strain.tolist(), s_all, sigma.tolist(), sigma0.tolist(), c.tolist(), x.tolist(),
            dc.tolist(), dx.tolist(), strict=True,
        ):  # fmt: skip
            r_i, g_i, slope_i = _on_load_line(*values)
            r.append(r_i)
            g.append(g_i)
            slope.append(slope_i)
        return r, np.array(g), slope


def _on_load_line(
    strain: float,
    compliance: float,
    sigma: float,
    sigma0: float,
    c: float,
    x: float,
    dc: float,
    dx: float,
) -> tuple[float, float, float]:
    """One tendon's r = sigma - g(sigma), g = max(0, (eps - s (sigma - sigma0) - X) / C) and
    dr/d sigma = 1 + (s + X' + g C') / C where g > 0 (1 where the wire is slack), in float64."""
    g = max((strain - compliance * (sigma - sigma0) - x) / c, 0.0)
    slope = 1.0 + (compliance + dx + g * dc) / c if g > 0.0 else 1.0
    return sigma - g, g, slope
