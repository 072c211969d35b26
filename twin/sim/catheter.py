"""The Twin: SMA tendons driving the MuJoCo catheter (the "Python plugin loop", architecture.md).

Each HRNN update (every ``loop.hrnn_update_steps`` physics steps):

1. the thermal state advances over the elapsed time from the PWM duty or the current (exact ZOH of
   (2.22), ``twin/thermal/twolag.py``);
2. each tendon's strain is read from MuJoCo's tendon length: eps = eps_p + (l - l_straight) / L
   (thesis 2.9/2.40: the pre-strain eps_p holds in the straight pose);
3. the stress follows from the series HRNN's linearisation eps = C sigma + X (3.19, 3.23) at that
   strain, sigma = max(0, (eps - X) / C), and the HRNN advances with (sigma, T), in temperature
   sub-steps of at most ``loop.max_temperature_step_k`` (equations.md 2: larger steps chatter);
   each sub-step's stress is solved on the load line of the structure (the chain and the other
   tendons' springs, :func:`twin.sma.coupling.structure_compliance`) to 0.05 MPa;
4. the force enters MuJoCo as the tendon's own spring from the new linearisation (the 3.42 idea):
   stiffness k = A / (C L) and a deadband spring length [l_straight - L, l_straight - L (eps_p -
   X)], so the tension is k (l - l_rest) when the wire is taut and zero when slack. MuJoCo
   re-evaluates the spring every physics step and integrates it implicitly (``discrete``), which
   is why the HRNN may run less often than the physics (mujoco-modeling.md section 6;
   docs/decisions.md).

``coupling = "motor"`` instead writes the HRNN tension sigma A to the tendon motors (the simplest
coupling, kept to measure against; it needs an HRNN update every physics step).

The coupling's material side (pre-strain installation, scatter, the implicit stress update) is
public API in :mod:`twin.sma.coupling`; this module owns what is MuJoCo's (tendon lengths, springs).

Speed (docs/decisions.md, issue 4 and 2026-12-20): within one :meth:`Twin.step` the loop keeps
the HRNN's linearisation from the update that produced it (the hold check, the predictor and the
springs used to recompute it), calls the unchecked fast paths of the network and the thermal model
(``advance_unchecked``, ``linearisation_unchecked``, ``zoh_rows``/``advance_zoh``; inputs are
validated once per step), and rewrites the springs only when they change. The arithmetic around
the load-line solve (lengths, strains, hold check, the springs) is compiled in
:mod:`twin.sim.update_kernel`, the load line's slope and the solve in
:mod:`twin.sma.load_line_kernel`. The results are those of the loop as first written to a few ulps
(``tests/test_sim.py`` keeps that loop to compare).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from twin import kinematics
from twin.errors import InvalidInput, ModelError
from twin.model.builder import compile_scene
from twin.model.physics import check_state, flush_subnormal_velocities, tendon_jacobian
from twin.params import TENDON_NAMES, TwinParams
from twin.sim.update_kernel import begin_update as _begin_update
from twin.sim.update_kernel import write_coupling as _write_coupling
from twin.sma.coupling import (
    STRESS_TOLERANCE_PA,
    ImplicitSeriesUpdate,
    install_prestrain,
    scattered_neurons,
)
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons
from twin.sma.load_line_kernel import load_line_compliance as _load_line_compliance
from twin.thermal.twolag import TwoLagThermal

__all__ = ["Twin", "TwinState", "MAX_CURRENT_A"]

MAX_CURRENT_A = 0.4
"""Largest constant current accepted [A] (the thesis drives 0.20-0.32 A)."""
SUBNORMAL_FLOOR = 1e-200
"""Joint speeds below this are zeroed after each step (see ``flush_subnormal_velocities``)."""
RATE_INDEPENDENT_HOLD_K = 1e-5
"""Temperature change below which a rate-independent network with an unchanged stress is held [K]."""
THESIS_RULE_HOLD_PA = 2e6
"""Stress change below which a (3.12) network is held, with its temperature within a sub-step [Pa]."""


@dataclass(frozen=True)
class TwinState:
    """Everything a log row needs, in SI units, tendon order xz+, xz-, yz+, yz-."""

    t_s: float
    duty: np.ndarray
    current_a: np.ndarray
    temperature_k: np.ndarray
    stress_pa: np.ndarray
    strain: np.ndarray
    tendon_length_m: np.ndarray
    fraction_detwinned: np.ndarray
    fraction_austenite: np.ndarray
    tip_m: np.ndarray
    tip_rotation: np.ndarray
    theta_rad: float
    phi_rad: float


class Twin:
    """The simulated catheter: thermal -> HRNN -> MuJoCo, advanced by control periods.

    Args:
        params: All parameters (``twin.load_params()``).
        neurons: The tendon material (one network, or one per tendon); the calibrated Flexinol
            material when None.
        seed: Seed of the manufacturing scatter (see :func:`twin.sma.coupling.scattered_neurons`).
    """

    def __init__(
        self, params: TwinParams, neurons: ThreePhaseNeurons | None = None, seed: int = 0
    ) -> None:
        if neurons is None:
            from twin.sma.material import load_material

            neurons = load_material()
        self.params = params
        self.base_neurons = neurons
        self.model = compile_scene(params)
        self.data = mujoco.MjData(self.model)
        self.thermal = TwoLagThermal(params.thermal, len(TENDON_NAMES))
        self._tip_site = self.model.site("tip").id
        self._length_m = params.tube.length_m
        self._area_m2 = params.tendon.area_m2
        self._substeps = max(1, round(params.loop.control_period_s / params.sim.timestep_s))
        self._hrnn_every = (
            1
            if params.loop.coupling == "motor"
            else min(params.loop.hrnn_update_steps, self._substeps)
        )
        self._spring = params.loop.coupling == "spring"
        # the physics step of :meth:`step` (``twin.app.benchmarks.loop`` records the springs it sees)
        self._mj_step = mujoco.mj_step
        self._max_step_k = params.loop.max_temperature_step_k
        # views into MuJoCo's buffers, which never move (attribute access builds a new view)
        self._ten_length = self.data.ten_length
        self._h = params.sim.timestep_s
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._warnings = self.data.warning.number
        self._stiffness = self.model.tendon_stiffness
        self._dof_stiffness = self.model.jnt_stiffness[self.model.dof_jntid].copy()
        self._lengthspring = self.model.tendon_lengthspring
        self._rest_length = self._lengthspring[:, 1]
        self._ctrl = self.data.ctrl
        # the update's four-element work vectors (written in place by the compiled calls)
        self._strain = np.empty(len(TENDON_NAMES))
        self._predictor = np.empty(len(TENDON_NAMES))
        self._taut_stiffness = np.empty(len(TENDON_NAMES))
        self._compliance = np.empty(len(TENDON_NAMES))
        mujoco.mj_forward(self.model, self.data)
        # d l / d q: a view of MuJoCo's, or constant (fixed tendons, tendon.routing = "fixed")
        self._ten_jacobian = tendon_jacobian(self.model, self.data)
        if not np.shares_memory(self._ten_jacobian, self.data.ten_J) and np.any(
            self.model.wrap_type != mujoco.mjtWrap.mjWRAP_JOINT
        ):
            raise ModelError(
                "the Twin needs tendons that span the whole chain or fixed tendons "
                "(tendon.routing); this model's tendon Jacobian is sparse and moves"
            )
        self._straight_length_m = self.data.ten_length.copy()
        # the springs' deadband starts below any length a wire can reach (a spatial tendon's
        # length is near L, a fixed one's near 0): a slack wire never pushes
        self._slack_floor_m = self._straight_length_m - self._length_m
        self._length_now_m = self._straight_length_m.copy()
        self.reset(seed)

    # -- set-up ------------------------------------------------------------------------------

    def reset(self, seed: int = 0) -> None:
        """Straight tube at ambient temperature, wires freshly installed; scatter from ``seed``."""
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        neurons, self.prestrain = scattered_neurons(self.base_neurons, self.params, rng)
        self.hrnn = ThreePhaseHRNN(neurons, "series")
        self._implicit = ImplicitSeriesUpdate(self.hrnn)
        # (3.12) moves a sigmoid neuron on at an unchanged input, so that network is held until
        # its input moved by a sub-step or 2 MPa (fewer updates, less drift); the
        # rate-independent update at an unchanged input is the identity, so it is held only
        # while the input is unchanged (a 0.05 K dead band made the closed loop jump:
        # docs/decisions.md 2026-12-17)
        self._hold_k, self._hold_pa = (
            (RATE_INDEPENDENT_HOLD_K, STRESS_TOLERANCE_PA)
            if neurons.update_rule == "rate_independent"
            else (self.params.loop.max_temperature_step_k, THESIS_RULE_HOLD_PA)
        )
        self.thermal.reset()
        mujoco.mj_resetData(self.model, self.data)
        ambient = np.full(len(TENDON_NAMES), self.params.thermal.ambient_temperature_k)
        install_prestrain(self.hrnn, self.prestrain, ambient, self.params.tendon.pretension_pa)
        self._temperature_hrnn_k = ambient.copy()
        self.duty = np.zeros(4)
        self.current_a = np.zeros(4)
        self._current_squared = np.zeros(4)
        # thermal (a, g (1 - a) j) per update length, kept while j is held (one step() call)
        self._drives: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.stress_pa = np.zeros(4)
        self._coupling_stale = True
        self._couple(*self.hrnn.linearisation(), self.strain())
        mujoco.mj_forward(self.model, self.data)
        self._begin_updates()
        self._update_hrnn(0.0)
        self._settle_straight()

    def _settle_straight(self, seconds: float = 1.0) -> None:
        """Let the pre-tensioned, scattered tendons find their equilibrium before t = 0."""
        n = round(seconds / self.params.sim.timestep_s)
        for _ in range(0, n, self._hrnn_every):
            mujoco.mj_step(self.model, self.data, self._hrnn_every)
            self._update_hrnn(0.0)
        check_state(self.model, self.data)
        self.data.time = 0.0
        self._steps_done = 0  # physics steps since t = 0: the time is steps x h, not a running sum
        mujoco.mj_kinematics(self.model, self.data)  # the tip and the views at t = 0

    # -- the loop ----------------------------------------------------------------------------

    def tendon_length_m(self) -> np.ndarray:
        """The tendon lengths at the present joint positions [m] (after the last step)."""
        return self._length_now_m.copy()

    def strain(self) -> np.ndarray:
        """Tendon strains at the present positions: eps = eps_p + (l - l_straight) / L (2.9)."""
        return self.prestrain + (self._length_now_m - self._straight_length_m) / self._length_m

    def applied_stress_pa(self) -> np.ndarray:
        """The tension MuJoCo applies now, per wire area [Pa] (what the log calls stress).

        Spring coupling: k (l - l_rest) when taut, 0 when slack, at the present length; with k
        = A / (C L) and l_rest = l_straight - L (eps_p - X) this is max(0, (eps - X) / C) of the
        HRNN's linearisation (3.19, 3.23) at the present strain. Motor coupling: the motor force.
        """
        if self._spring:
            stretch = self._length_now_m - self._rest_length
            return np.maximum(stretch, 0.0) * self._stiffness / self._area_m2
        return self.data.ctrl / self._area_m2

    def _begin_updates(self) -> None:
        """Start a run of :meth:`_update_hrnn` calls that own the HRNN and the tendon springs.

        Within the run the linearisation of the present HRNN state is kept
        (``ImplicitSeriesUpdate.lin``) instead of recomputed, and the springs are rewritten only
        when it changed; each :meth:`step` starts a new run, so a change made to ``hrnn`` or
        ``model`` between steps is picked up exactly as before.
        """
        self._implicit.refresh()
        self._coupling_stale = True

    def _update_hrnn(self, dt_s: float) -> None:
        if dt_s > 0.0:
            drive = self._drives.get(dt_s)
            if drive is None:  # once per step() and update length: j is held over the step
                a_row, gain_row = self.thermal.zoh_rows(dt_s)
                drive = self._drives[dt_s] = (a_row, self._current_squared[:, None] * gain_row)
            temperature = self.thermal.advance_zoh(*drive)
        else:
            temperature = self.thermal.temperature_k
        previous = self._temperature_hrnn_k
        c, x = self._implicit.lin
        strain, predictor, taut = self._strain, self._predictor, self._taut_stiffness
        # lengths, strains and the hold check in one compiled call
        n_sub = _begin_update(
            temperature, previous, self._ten_length, self._ten_jacobian, self._qvel, self._h,
            self.prestrain, self._straight_length_m, self._length_m, self._area_m2, c, x,
            self.stress_pa, self._hold_k, self._hold_pa, self._max_step_k, self._spring,
            self._coupling_stale, self._slack_floor_m, self._stiffness, self._lengthspring,
            self._ctrl, self._length_now_m, strain, predictor, taut,
        )  # fmt: skip
        if n_sub == 0:
            # Inputs unchanged: the network held. Updating the sigmoid neurons again at the same
            # input moves their state on (3.12 is a relay only in the limit chi -> inf), so the
            # result would depend on the update rate; the PCB scheme updates per input change too.
            self._coupling_stale = False
            return
        compliance = _load_line_compliance(
            self._ten_jacobian, self._dof_stiffness, taut, self._area_m2 / self._length_m,
            self._compliance,
        )  # fmt: skip
        d_temp = temperature - previous
        eps = strain
        for k in range(1, n_sub + 1):
            t = previous + d_temp * (k / n_sub)
            sigma, predictor, eps = self._implicit.update(eps, t[:, None], predictor, compliance)
        self._temperature_hrnn_k = temperature
        self.stress_pa = sigma
        self._couple(*self._implicit.lin, strain)

    def _couple(self, c: np.ndarray, x: np.ndarray, strain: np.ndarray) -> None:
        """Write the coupling of linearisation (c, x) at ``strain`` into MuJoCo (see the module)."""
        _write_coupling(
            self._spring, c, x, strain, self.prestrain, self._straight_length_m, self._length_m,
            self._area_m2, self._slack_floor_m, self._coupling_stale, self._stiffness,
            self._lengthspring, self._ctrl,
        )  # fmt: skip
        self._coupling_stale = False

    @staticmethod
    def _check_inputs(values: np.ndarray, what: str, high: float, unit: str = "") -> np.ndarray:
        """Four finite per-tendon inputs in [0, high], or :class:`InvalidInput` naming the tendon."""
        v = np.asarray(values, dtype=float)
        if v.shape != (4,):
            raise InvalidInput(f"{what}: shape {v.shape}; expected 4 values (xz+, xz-, yz+, yz-)")
        for name, x in zip(TENDON_NAMES, v.tolist(), strict=True):
            if not (math.isfinite(x) and 0.0 <= x <= high):
                raise InvalidInput(
                    f"{what} of tendon {name} = {x!r}{unit}: must be in [0, {high:g}]{unit}"
                )
        return v

    def step(self, duty: np.ndarray | None = None, *, current_a: np.ndarray | None = None) -> None:
        """Advance one control period with a PWM duty [0, 1] or constant currents [A] per tendon.

        PWM gives a mean i^2 = u i_max^2 (thesis 4.5/4.6); the thermal model sees the mean, as the
        PWM period is far below its 3 s fast mode.
        """
        if (duty is None) == (current_a is None):
            raise InvalidInput("give exactly one of duty and current_a")
        i_max = self.params.thermal.max_current_a
        if duty is not None:
            self.duty = self._check_inputs(duty, "duty", 1.0)
            self._current_squared = self.duty * i_max**2
            self.current_a = np.sqrt(self._current_squared)
        else:
            self.current_a = self._check_inputs(current_a, "current", MAX_CURRENT_A, " A")  # type: ignore[arg-type]
            self._current_squared = self.current_a**2
            self.duty = np.minimum(self._current_squared / i_max**2, 1.0)
        h = self._h
        start = float(self.data.time)
        model, data = self.model, self.data
        self._begin_updates()
        self._drives.clear()
        done = 0
        while done < self._substeps:
            n = min(self._hrnn_every, self._substeps - done)
            self._mj_step(model, data, n)
            done += n
            self._update_hrnn(n * h)
        # check_state's verdict, cheaply: a finite sum means finite entries (NaN and inf spread)
        qvel = self._qvel.tolist()
        if any(self._warnings.tolist()) or not math.isfinite(sum(self._qpos.tolist()) + sum(qvel)):
            check_state(model, data, since_s=start)
        if min(map(abs, qvel)) < SUBNORMAL_FLOOR:  # rarely: then zero the ones below
            flush_subnormal_velocities(data, SUBNORMAL_FLOOR)
        # t = n h exactly: MuJoCo's running sum of h drifts (400 x 2.5 ms fell short of 1.0 s and
        # a duty table switching at 1.0 s switched one period late)
        self._steps_done += self._substeps
        data.time = self._steps_done * h
        # the tip, the sites and the views at the present positions (mj_step leaves them one
        # physics step stale); the tendon lengths are _update_hrnn's (see update_kernel.begin_update)
        mujoco.mj_kinematics(model, data)

    # -- state -------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def control_period_s(self) -> float:
        return self._substeps * self.params.sim.timestep_s

    def tip(self) -> np.ndarray:
        """True tip (site ``tip`` = ``tip_marker``) in the base frame [m]."""
        return self.data.site_xpos[self._tip_site].copy()

    def bend(self) -> tuple[float, float]:
        """True (theta, phi) [rad] from the tip by the constant-curvature inverse."""
        theta, phi = kinematics.tip_to_bend(self.tip(), self._length_m)
        return float(theta), float(phi)

    def state(self) -> TwinState:
        theta, phi = self.bend()
        x_m, x_a, _ = self.hrnn.mean_fractions()
        return TwinState(
            t_s=self.time_s,
            duty=self.duty.copy(),
            current_a=self.current_a.copy(),
            temperature_k=self.thermal.temperature_k.copy(),
            stress_pa=self.applied_stress_pa(),
            strain=self.strain(),
            tendon_length_m=self.tendon_length_m(),
            fraction_detwinned=np.asarray(x_m).copy(),
            fraction_austenite=np.asarray(x_a).copy(),
            tip_m=self.tip(),
            tip_rotation=self.data.site_xmat[self._tip_site].reshape(3, 3).copy(),
            theta_rad=theta,
            phi_rad=phi,
        )
