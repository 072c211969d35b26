"""Quasi-static antagonistic tendon pair on the tube (thesis 3.49-3.71, equations.md 1.6).

Two SMA tendons at offsets +a and -a bend the tube in one plane (the "PCB" of section 2.8). The tube
is a linear spring between them (2.43)-(2.45):

    sigma+ - sigma- = K (eps_p - eps+),    eps_p - eps+ = eps- - eps_p,    K = E I / (a^2 A)  (2.42)

so with delta = eps_p - eps+ the angle is theta = L delta / a = L (sigma+ - sigma-) / (K a).

Each tendon is a :class:`~twin.sma.hrnn.ThreePhaseHRNN`:

* series (stress-based, preferred, 3.62-3.71): at its present state the tendon is the linear law
  eps = C sigma + X (:meth:`ThreePhaseHRNN.linearisation`); the 2x2 system is solved for
  sigma+(k), sigma-(k).
* parallel (strain-based, 3.49-3.61): the tendon stress is sum_i w_i^2 Eeff_i (eps - eps_T x_M+,i).

Slack (section 2.8.2): a tendon never carries compression. The series solve does not clip: when a
stress comes out negative that tendon is set to zero and the other one is RE-SOLVED alone
(sigma+ = B1 / A11 of (3.70)); the parallel solve treats every neuron as an element that carries no
compression (element slack) and solves the resulting piecewise-linear, strictly monotone equation
in delta exactly, so a tendon whose elements are all slack carries zero.

Time stepping: the neuron states are updated with the previous stresses sigma(k-1) and the new
temperatures, then the pair is solved (semi-implicit, as in the thesis). The sigma(k-1) loop
chatters for large temperature steps (equations.md 2: Delta theta up to 187 deg per step above
~0.1 K per update; reproduced here with 1 K steps), so :meth:`AntagonisticPair.advance` sub-steps
temperature in increments of at most ``max_temperature_step_k`` = 0.05 K. A plain fixed-point
iteration of sigma(k) inside a step was tried and rejected: with 1 K steps it settles on the slack
branch (theta = 0 throughout), so sub-stepping is the only safe way offered.

With the rate-independent update (:class:`~twin.sma.hrnn.ThreePhaseNeurons`) sub-stepping is not
enough: a neuron keeps the extremes of its input, so one overshoot of the sigma(k-1) step (a cluster
of neurons transforming at once) detwins both wires for good (measured on the default material:
theta 27 -> 0 deg, both slack, at 35.5 C). A step whose stresses move by more than
``PAIR_TOLERANCE_PA`` is then redone implicitly (:meth:`AntagonisticPair._implicit_step`: the
tube's delta by Brent's method, each tendon's stress consistent with its own update). A single
tendon on the tube, the load line of the thesis' transformation stresses, is
:func:`simulate_load_line`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.optimize
from scipy.special import expit

from twin.errors import InvalidInput, InvalidParameter
from twin.params import TwinParams
from twin.sma.hrnn import Representation, ThreePhaseHRNN, ThreePhaseNeurons, ThreePhaseState

__all__ = [
    "PairGeometry",
    "PairSolution",
    "PairTrajectory",
    "AntagonisticPair",
    "solve_series_pair",
    "solve_element_pair",
    "prestrained_fraction",
    "simulate_pair",
    "simulate_cycle",
    "SeriesPairStepper",
    "simulate_load_line",
]

DEFAULT_MAX_TEMPERATURE_STEP_K = 0.05
PAIR_TOLERANCE_PA = 0.5e6
"""Largest stress change a semi-implicit series pair step may make before it is redone
implicitly (:meth:`AntagonisticPair._implicit_step`) [Pa]."""
PAIR_DELTA_XTOL = 1e-9
"""Tolerance of the tube's delta in the implicit pair step (theta to ~1e-5 deg)."""
PAIR_STRESS_XTOL_PA = 1e3
"""Tolerance of a tendon's stress in the implicit pair step [Pa]."""
LOAD_LINE_TOLERANCE_PA = 0.01e6
"""Largest load-line residual accepted from the predictor in :func:`simulate_load_line` [Pa]."""
LOAD_LINE_BISECTIONS = 32
"""Bisection steps of the implicit load-line update (0 .. K eps_p = 464 MPa to ~1e-7 MPa)."""


@dataclass(frozen=True)
class PairGeometry:
    """Tube and tendon constants of the planar pair.

    Attributes:
        stiffness_pa: K_tube = E I / (a^2 A) [Pa] (2.42).
        length_m: Bending length L [m].
        offset_m: Tendon offset a [m].
        prestrain: eps_p, the tendon strain at theta = 0.
    """

    stiffness_pa: float
    length_m: float
    offset_m: float
    prestrain: float

    def __post_init__(self) -> None:
        for name in ("stiffness_pa", "length_m", "offset_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidParameter(f"PairGeometry.{name} = {v!r}: must be finite and > 0")
        if not (math.isfinite(self.prestrain) and self.prestrain >= 0):
            raise InvalidParameter(f"PairGeometry.prestrain = {self.prestrain!r}: must be >= 0")

    @classmethod
    def from_params(cls, params: TwinParams | None = None) -> PairGeometry:
        """From :class:`TwinParams` (K = ``tube_tendon_stiffness_pa``, L, a, eps_p)."""
        p = params if params is not None else TwinParams()
        return cls(
            stiffness_pa=p.tube_tendon_stiffness_pa,
            length_m=p.tube.length_m,
            offset_m=p.tendon.offset_m,
            prestrain=p.tendon.prestrain,
        )

    def theta_rad(self, sigma_plus_pa: Any, sigma_minus_pa: Any) -> np.ndarray:
        """theta = L (sigma+ - sigma-) / (K a) [rad] (2.45)."""
        return np.asarray(
            self.length_m
            * (np.asarray(sigma_plus_pa) - np.asarray(sigma_minus_pa))
            / (self.stiffness_pa * self.offset_m)
        )


@dataclass(frozen=True)
class PairSolution:
    """Stresses [Pa], strains and angle [rad] of the pair at one instant."""

    sigma_plus_pa: float
    sigma_minus_pa: float
    strain_plus: float
    strain_minus: float
    theta_rad: float

    @property
    def slack_plus(self) -> bool:
        return self.sigma_plus_pa == 0.0

    @property
    def slack_minus(self) -> bool:
        return self.sigma_minus_pa == 0.0


@dataclass(frozen=True)
class PairTrajectory:
    """Per-sample arrays of a simulated temperature history."""

    theta_rad: np.ndarray
    sigma_plus_pa: np.ndarray
    sigma_minus_pa: np.ndarray
    strain_plus: np.ndarray
    strain_minus: np.ndarray

    @property
    def theta_deg(self) -> np.ndarray:
        return np.degrees(self.theta_rad)


# --------------------------------------------------------------------------------------------
# The two solves
# --------------------------------------------------------------------------------------------


def solve_series_pair(
    c_plus: Any, x_plus: Any, c_minus: Any, x_minus: Any, stiffness_pa: float, prestrain: float
) -> tuple[np.ndarray, np.ndarray]:
    """Stresses of the series pair (3.62)-(3.71) with slack re-solve; vectorised.

    Tendon laws eps+- = C+- sigma+- + X+- (valid for sigma >= 0) and the tube constraint give
    A11 sigma+ + A12 sigma- = B1, A21 sigma+ + A22 sigma- = B2 with A11 = C+ + 1/K,
    A12 = A21 = -1/K, A22 = C- + 1/K, B1 = eps_p - X+, B2 = eps_p - X-. If sigma- < 0 it is set to 0
    and sigma+ = B1 / A11 is re-solved (and the reverse); both are 0 when both are slack.

    Returns:
        (sigma+, sigma-) [Pa], both >= 0.
    """
    cp, xp = np.asarray(c_plus, float), np.asarray(x_plus, float)
    cm, xm = np.asarray(c_minus, float), np.asarray(x_minus, float)
    inv_k = 1.0 / stiffness_pa
    a11, a22 = cp + inv_k, cm + inv_k
    b1, b2 = prestrain - xp, prestrain - xm
    det = a11 * a22 - inv_k * inv_k
    sp = (b1 * a22 + inv_k * b2) / det  # Cramer with A12 = A21 = -1/K
    sm = (a11 * b2 + inv_k * b1) / det
    sp_alone = b1 / a11  # sigma- = 0: re-solve row 1 alone
    sm_alone = b2 / a22  # sigma+ = 0: re-solve row 2 alone
    # The tube constraint is strictly monotone in delta, so exactly one of the four slack patterns
    # is consistent; a slack tendon's strain must not exceed its natural strain X.
    both_taut = (sp >= 0) & (sm >= 0)
    plus_only = (sp_alone >= 0) & (b2 + inv_k * sp_alone <= 0)
    minus_only = (sm_alone >= 0) & (b1 + inv_k * sm_alone <= 0)
    sigma_p = np.select([both_taut, plus_only], [sp, sp_alone], 0.0)
    sigma_m = np.select([both_taut, plus_only, minus_only], [sm, 0.0, sm_alone], 0.0)
    return np.asarray(sigma_p), np.asarray(sigma_m)


def _active_sums(
    q: np.ndarray, bp: np.ndarray, cum_k: np.ndarray, cum_kb: np.ndarray, upper: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Sum k and sum k*bp over elements active at q (bp > q if upper else bp < q), bp sorted."""
    if upper:
        idx = np.searchsorted(bp, q, side="right")
        return cum_k[-1] - cum_k[idx], cum_kb[-1] - cum_kb[idx]
    idx = np.searchsorted(bp, q, side="left")
    return cum_k[idx], cum_kb[idx]


def solve_element_pair(
    k_plus: Any,
    natural_plus: Any,
    k_minus: Any,
    natural_minus: Any,
    stiffness_pa: float,
    prestrain: float,
) -> tuple[float, float, float]:
    """Exact solve of a pair of tendons made of no-compression linear elements.

    Tendon stress sigma(eps) = sum_i k_i max(0, eps - e0_i) with element stiffness k_i = w_i^2
    Eeff_i and natural strain e0_i = eps_T x_M+,i (parallel representation (3.25)-(3.26) with
    element slack, section 3.8.3). With eps+ = eps_p - delta, eps- = eps_p + delta the tube
    constraint g(delta) = sigma+(delta) - sigma-(delta) - K delta = 0 is piecewise linear and
    strictly decreasing in delta; its root is found exactly between sorted breakpoints. With one
    element per tendon (k = 1/C, e0 = X) this is the series solve with slack re-solve.

    Returns:
        (sigma+, sigma-, delta).
    """
    kp = np.ravel(np.asarray(k_plus, float))
    km = np.ravel(np.asarray(k_minus, float))
    # plus element active for delta < eps_p - e0; minus element active for delta > e0 - eps_p
    bp_p = prestrain - np.ravel(np.asarray(natural_plus, float))
    bp_m = np.ravel(np.asarray(natural_minus, float)) - prestrain
    op, om = np.argsort(bp_p), np.argsort(bp_m)
    bp_p, kp = bp_p[op], kp[op]
    bp_m, km = bp_m[om], km[om]
    zero = np.zeros(1)
    cp_k = np.concatenate([zero, np.cumsum(kp)])
    cp_kb = np.concatenate([zero, np.cumsum(kp * bp_p)])
    cm_k = np.concatenate([zero, np.cumsum(km)])
    cm_kb = np.concatenate([zero, np.cumsum(km * bp_m)])

    def g(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s0p, s1p = _active_sums(q, bp_p, cp_k, cp_kb, upper=True)
        s0m, s1m = _active_sums(q, bp_m, cm_k, cm_kb, upper=False)
        sig_p = s1p - q * s0p  # sum k (bp - q) over active plus elements
        sig_m = q * s0m - s1m  # sum k (q - bp) over active minus elements
        return sig_p - sig_m - stiffness_pa * q, sig_p, sig_m

    cand = np.unique(np.concatenate([bp_p, bp_m, zero]))
    gv = g(cand)[0]
    i = int(np.searchsorted(-gv, 0.0, side="right"))  # gv decreasing: first index with gv < 0
    if i == 0:  # root below every breakpoint: slope -(sum k+ + K) there
        q0, g0 = cand[0], gv[0]
        slope = cp_k[-1] + stiffness_pa
        delta = q0 + g0 / slope
    elif i == cand.size:  # root above every breakpoint: slope -(sum k- + K) there
        q0, g0 = cand[-1], gv[-1]
        slope = cm_k[-1] + stiffness_pa
        delta = q0 + g0 / slope
    else:
        q0, q1, g0, g1 = cand[i - 1], cand[i], gv[i - 1], gv[i]
        delta = q0 + (q1 - q0) * g0 / (g0 - g1) if g0 != g1 else q0
    _, sp, sm = g(np.array([delta]))
    return max(float(sp[0]), 0.0), max(float(sm[0]), 0.0), float(delta)


# --------------------------------------------------------------------------------------------
# The stateful pair
# --------------------------------------------------------------------------------------------


def prestrained_fraction(neurons: ThreePhaseNeurons, prestrain: float) -> float:
    """Uniform f_M+ at which the tendon's zero-stress strain equals ``prestrain``.

    X = eps_T (f sum w^2 + w_M+^2) = eps_p, clipped to [0, 1] (1: fully detwinned, pretension
    remains). The thesis' MAS initial state x+ - x- = 0.8 ~ eps_p / eps_T (equations.md 1.2) is
    the same state: the installed tendon is just taut at theta = 0.
    """
    if neurons.batch_shape != ():
        raise InvalidInput(f"prestrained_fraction: one network expected, got {neurons.shape}")
    return _prestrained_fraction(
        float(np.sum(neurons.weight**2)),
        float(neurons.fixed_detwinned_weight**2),
        neurons.transformation_strain,
        prestrain,
    )


def _prestrained_fraction(w2: float, wd2: float, eps_t: float, prestrain: float) -> float:
    if w2 <= 0 or eps_t <= 0:
        return 1.0
    return float(np.clip((prestrain / eps_t - wd2) / w2, 0.0, 1.0))


def _strain_controlled_stress(
    hrnn: ThreePhaseHRNN, before: ThreePhaseState, temperature_k: float, strain: float
) -> float:
    """Stress of a strain-controlled series tendon after one update from ``before``: the
    sigma >= 0 with sigma = max(0, (eps - X) / C) of the network updated at sigma (3.19, 3.23),
    by bisection (r = sigma - (eps - X(sigma)) / C(sigma) increases with sigma). The network is
    left updated at the returned stress."""

    def residual(sigma: float) -> float:
        hrnn.set_state(before)
        hrnn.update(sigma, temperature_k)
        c, x = hrnn.linearisation()
        return sigma - max(0.0, float((strain - x) / c))

    if residual(0.0) >= 0.0:
        return 0.0  # slack at zero stress (2.8.2)
    hi = 1e6
    while residual(hi) < 0.0 and hi < 1e10:  # bracket the root
        hi *= 4.0
    sigma = float(scipy.optimize.brentq(residual, 0.0, hi, xtol=PAIR_STRESS_XTOL_PA))
    residual(sigma)
    return sigma


@dataclass(frozen=True)
class PairState:
    """A copy of the full state of an :class:`AntagonisticPair`."""

    plus: ThreePhaseState
    minus: ThreePhaseState
    temperature_plus_k: float
    temperature_minus_k: float
    solution: PairSolution


class AntagonisticPair:
    """Two HRNN tendons on the tube, advanced quasi-statically.

    Args:
        neurons_plus: Neurons of the xz+ tendon, shape (n,).
        neurons_minus: Neurons of the xz- tendon, shape (m,).
        params: Geometry source (default :class:`TwinParams`), or a :class:`PairGeometry`.
        representation: ``"series"`` (3.62-3.71, preferred) or ``"parallel"`` (3.49-3.61).
        max_temperature_step_k: Largest temperature change per neuron update in :meth:`advance`.
    """

    def __init__(
        self,
        neurons_plus: ThreePhaseNeurons,
        neurons_minus: ThreePhaseNeurons,
        params: TwinParams | PairGeometry | None = None,
        *,
        representation: Representation = "series",
        max_temperature_step_k: float = DEFAULT_MAX_TEMPERATURE_STEP_K,
    ) -> None:
        for name, nz in (("neurons_plus", neurons_plus), ("neurons_minus", neurons_minus)):
            if nz.batch_shape != ():
                raise InvalidInput(f"{name}: one network (n,) expected, got shape {nz.shape}")
        if not (math.isfinite(max_temperature_step_k) and max_temperature_step_k > 0):
            raise InvalidParameter(
                f"max_temperature_step_k = {max_temperature_step_k!r}: must be finite and > 0"
            )
        self.geometry = (
            params if isinstance(params, PairGeometry) else PairGeometry.from_params(params)
        )
        self.representation: Representation = representation
        self.plus = ThreePhaseHRNN(neurons_plus, representation)
        self.minus = ThreePhaseHRNN(neurons_minus, representation)
        # the rate-independent update keeps an overshoot of the sigma(k-1) step for good; the
        # thesis' (3.12) relaxes it on the next steps, so its scheme stays the thesis' own
        self._keeps_extremes = "rate_independent" in (
            neurons_plus.update_rule,
            neurons_minus.update_rule,
        )
        self.max_temperature_step_k = float(max_temperature_step_k)
        self.temperature_plus_k = float("nan")
        self.temperature_minus_k = float("nan")
        self.solution = PairSolution(
            0.0, 0.0, self.geometry.prestrain, self.geometry.prestrain, 0.0
        )

    # -- state ---------------------------------------------------------------------------------

    def reset(
        self,
        temperature_plus_k: float,
        temperature_minus_k: float,
        *,
        initial: Literal["prestrained", "detwinned"] = "prestrained",
    ) -> PairSolution:
        """Install the tendons at theta = 0 and solve the pair once (no neuron update).

        Args:
            initial: ``"prestrained"``: each tendon uniformly detwinned to
                :func:`prestrained_fraction` (just taut at zero stress); ``"detwinned"``: fully
                detwinned (f_M+ = 1).
        """
        eps_p = self.geometry.prestrain
        for h, t in ((self.plus, temperature_plus_k), (self.minus, temperature_minus_k)):
            if initial == "prestrained":
                f = prestrained_fraction(h.neurons, eps_p)
            elif initial == "detwinned":
                f = 1.0
            else:
                raise InvalidInput(f"initial = {initial!r}; expected 'prestrained' or 'detwinned'")
            h.reset(t, 0.0, state="detwinned", detwinned_fraction=f)
        self.temperature_plus_k = float(temperature_plus_k)
        self.temperature_minus_k = float(temperature_minus_k)
        self.solution = self._solve()
        return self.solution

    def install_states(
        self,
        plus: ThreePhaseState,
        minus: ThreePhaseState,
        temperature_plus_k: float,
        temperature_minus_k: float,
    ) -> PairSolution:
        """Start from given neuron states (e.g. the MuJoCo loop's installed tendons) and solve."""
        self.plus.set_state(plus)
        self.minus.set_state(minus)
        self.temperature_plus_k = float(temperature_plus_k)
        self.temperature_minus_k = float(temperature_minus_k)
        self.solution = self._solve()
        return self.solution

    @property
    def state(self) -> PairState:
        return PairState(
            self.plus.state,
            self.minus.state,
            self.temperature_plus_k,
            self.temperature_minus_k,
            self.solution,
        )

    def set_state(self, state: PairState) -> None:
        self.plus.set_state(state.plus)
        self.minus.set_state(state.minus)
        self.temperature_plus_k = state.temperature_plus_k
        self.temperature_minus_k = state.temperature_minus_k
        self.solution = state.solution

    # -- solve and step ------------------------------------------------------------------------

    def _solve(self) -> PairSolution:
        g = self.geometry
        if self.representation == "series":
            cp, xp = self.plus.linearisation()
            cm, xm = self.minus.linearisation()
            sp_a, sm_a = solve_series_pair(cp, xp, cm, xm, g.stiffness_pa, g.prestrain)
            sp, sm = float(sp_a), float(sm_a)
            delta = (sp - sm) / g.stiffness_pa
            eps_p, eps_m = g.prestrain - delta, g.prestrain + delta
        else:
            kp, ep = self._elements(self.plus)
            km, em = self._elements(self.minus)
            sp, sm, delta = solve_element_pair(kp, ep, km, em, g.stiffness_pa, g.prestrain)
            eps_p, eps_m = g.prestrain - delta, g.prestrain + delta
            # stores sigma_i(k-1) per neuron, clipped at zero (element slack)
            self.plus.stress(eps_p, element_slack=True)
            self.minus.stress(eps_m, element_slack=True)
        return PairSolution(sp, sm, eps_p, eps_m, float(g.length_m * delta / g.offset_m))

    @staticmethod
    def _elements(h: ThreePhaseHRNN) -> tuple[np.ndarray, np.ndarray]:
        """Element stiffnesses w^2 Eeff_i and natural strains eps_T x_M+,i, fixed neurons last."""
        nz = h.neurons
        k = np.concatenate(
            [
                nz.weight**2 / h.neuron_compliance(),
                [float(nz.fixed_detwinned_weight**2) * nz.e_martensite_pa],
                [float(nz.fixed_austenite_weight**2) * nz.e_austenite_pa],
            ]
        )
        e0 = np.concatenate([nz.transformation_strain * h.f_m, [nz.transformation_strain], [0.0]])
        return k, e0

    def step(self, temperature_plus_k: float, temperature_minus_k: float) -> PairSolution:
        """One update at the new temperatures: neurons with sigma(k-1), then the pair solve.

        Semi-implicit as in the thesis (3.24, section 3.8.3); keep the temperature change per call
        at or below ~0.05 K (or use :meth:`advance`).
        """
        for name, t in (
            ("temperature_plus_k", temperature_plus_k),
            ("temperature_minus_k", temperature_minus_k),
        ):
            if not math.isfinite(t) or t <= 0:
                raise InvalidInput(f"{name} = {t!r}: must be finite and > 0 K")
        sol = self.solution
        if self.representation == "series":
            before = (self.plus.state, self.minus.state)
            self.plus.update(sol.sigma_plus_pa, temperature_plus_k)
            self.minus.update(sol.sigma_minus_pa, temperature_minus_k)
            new = self._solve()
            miss = max(
                abs(new.sigma_plus_pa - sol.sigma_plus_pa),
                abs(new.sigma_minus_pa - sol.sigma_minus_pa),
            )
            if miss > PAIR_TOLERANCE_PA and self._keeps_extremes:
                new = self._implicit_step(before, temperature_plus_k, temperature_minus_k)
            self.solution = new
        else:  # per-neuron sigma_i(k-1), stored (clipped at 0) by the last solve
            self.plus.update(None, temperature_plus_k)
            self.minus.update(None, temperature_minus_k)
            self.solution = self._solve()
        self.temperature_plus_k = float(temperature_plus_k)
        self.temperature_minus_k = float(temperature_minus_k)
        return self.solution

    def _implicit_step(
        self,
        before: tuple[ThreePhaseState, ThreePhaseState],
        temperature_plus_k: float,
        temperature_minus_k: float,
    ) -> PairSolution:
        """The series step redone so that each tendon is updated with the stress it carries after
        the step (the semi-implicit sigma(k-1) step missed it by more than
        ``PAIR_TOLERANCE_PA``, e.g. when a cluster of neurons transforms at once). Used when a
        tendon has the rate-independent update only.

        Unknown: the tube's delta = eps_p - eps+ = eps- - eps_p (2.43)-(2.45). For a trial delta
        each tendon is strain-controlled and its stress is the fixed point sigma =
        max(0, (eps - X(sigma)) / C(sigma)) of an update from its state ``before``
        (:func:`_strain_controlled_stress`); the tube residual sigma+ - sigma- - K delta falls
        with delta, so delta is found by bisection. Without it the rate-independent update
        (:class:`~twin.sma.hrnn.ThreePhaseNeurons`) keeps the overshoot of the sigma(k-1) step: a
        stress spike detwins both wires for good (measured: theta 27 -> 0 deg, both slack).
        """
        g = self.geometry
        eps_p, k_tube = g.prestrain, g.stiffness_pa
        tendons = (
            (self.plus, before[0], temperature_plus_k),
            (self.minus, before[1], temperature_minus_k),
        )

        def stresses(delta: float) -> tuple[float, float]:
            sp = _strain_controlled_stress(*tendons[0], eps_p - delta)
            sm = _strain_controlled_stress(*tendons[1], eps_p + delta)
            return sp, sm

        def tube_residual(delta: float) -> float:
            sp, sm = stresses(delta)
            return sp - sm - k_tube * delta

        delta = float(scipy.optimize.brentq(tube_residual, -eps_p, eps_p, xtol=PAIR_DELTA_XTOL))
        sp, sm = stresses(delta)  # leaves both networks updated at these stresses
        return PairSolution(
            sp, sm, eps_p - delta, eps_p + delta, float(g.length_m * delta / g.offset_m)
        )

    def advance(self, temperature_plus_k: float, temperature_minus_k: float) -> PairSolution:
        """Move from the present temperatures to new ones safely.

        The temperature change is split into equal sub-steps of at most
        ``max_temperature_step_k`` (equations.md 2: the sigma(k-1) loop chatters above ~0.1 K per
        update); each sub-step is one :meth:`step`. A zero change still does one step (a hold).
        """
        if math.isnan(self.temperature_plus_k):
            raise InvalidInput("advance: call reset() first")
        t0p, t0m = self.temperature_plus_k, self.temperature_minus_k
        span = max(abs(temperature_plus_k - t0p), abs(temperature_minus_k - t0m))
        if not math.isfinite(span):
            raise InvalidInput(
                f"advance: temperatures ({temperature_plus_k!r}, {temperature_minus_k!r}) K "
                "must be finite"
            )
        n = max(1, math.ceil(span / self.max_temperature_step_k - 1e-9))
        sol = self.solution
        for k in range(1, n + 1):
            f = k / n
            sol = self.step(
                t0p + (temperature_plus_k - t0p) * f, t0m + (temperature_minus_k - t0m) * f
            )
        return sol


# --------------------------------------------------------------------------------------------
# Reference simulation
# --------------------------------------------------------------------------------------------


def simulate_pair(
    neurons_plus: ThreePhaseNeurons,
    neurons_minus: ThreePhaseNeurons,
    temperatures_plus_k: Any,
    temperatures_minus_k: Any,
    params: TwinParams | PairGeometry | None = None,
    *,
    representation: Representation = "series",
    max_temperature_step_k: float = DEFAULT_MAX_TEMPERATURE_STEP_K,
    initial: Literal["prestrained", "detwinned"] = "prestrained",
    initial_states: tuple[ThreePhaseState, ThreePhaseState] | None = None,
) -> PairTrajectory:
    """Quasi-static response of the pair to two temperature histories [K].

    The tendons are installed at the first sample's temperatures (:meth:`AntagonisticPair.reset`);
    each later sample is reached with :meth:`AntagonisticPair.advance` (sub-steps of at most
    ``max_temperature_step_k``). Sample 0 is the installed state. ``initial_states`` (xz+, xz-)
    replaces the installation by given neuron states (:meth:`AntagonisticPair.install_states`).
    """
    tp = np.asarray(temperatures_plus_k, dtype=float).ravel()
    tm = np.asarray(temperatures_minus_k, dtype=float).ravel()
    if tp.shape != tm.shape or tp.size == 0:
        raise InvalidInput(
            f"temperature histories: shapes {tp.shape} and {tm.shape} must be equal and non-empty"
        )
    if not (np.all(np.isfinite(tp)) and np.all(np.isfinite(tm))):
        raise InvalidInput("temperature histories must be finite")
    pair = AntagonisticPair(
        neurons_plus,
        neurons_minus,
        params,
        representation=representation,
        max_temperature_step_k=max_temperature_step_k,
    )
    if initial_states is None:
        sols = [pair.reset(float(tp[0]), float(tm[0]), initial=initial)]
    else:
        sols = [pair.install_states(*initial_states, float(tp[0]), float(tm[0]))]
    for a, b in zip(tp[1:], tm[1:], strict=True):
        sols.append(pair.advance(float(a), float(b)))
    return PairTrajectory(
        theta_rad=np.array([s.theta_rad for s in sols]),
        sigma_plus_pa=np.array([s.sigma_plus_pa for s in sols]),
        sigma_minus_pa=np.array([s.sigma_minus_pa for s in sols]),
        strain_plus=np.array([s.strain_plus for s in sols]),
        strain_minus=np.array([s.strain_minus for s in sols]),
    )


def simulate_cycle(
    neurons_plus: ThreePhaseNeurons,
    neurons_minus: ThreePhaseNeurons,
    temperatures_plus_k: Any,
    temperatures_minus_k: Any,
    params: TwinParams | PairGeometry | None = None,
    **kw: Any,
) -> np.ndarray:
    """theta [rad] per sample of :func:`simulate_pair` (the reference for the MuJoCo loop)."""
    return simulate_pair(
        neurons_plus, neurons_minus, temperatures_plus_k, temperatures_minus_k, params, **kw
    ).theta_rad


# --------------------------------------------------------------------------------------------
# The fast series pair: identification's forward model, the HRNN controller's observer and search
# --------------------------------------------------------------------------------------------


class SeriesPairStepper:
    """The series pair of :class:`AntagonisticPair` (3.62-3.71) for many steps per call.

    Both tendons live in one network stacked along a tendon axis (``neurons`` of shape (2, n):
    row 0 the + tendon, row 1 the - tendon), updated with the HRNN's unchecked fast path, and the
    2x2 solve with its slack re-solve is done in Python floats: about 35 us a step for 2 x 400
    neurons instead of ~220 us, with the same arithmetic as :meth:`AntagonisticPair.step`
    (semi-implicit: neurons with sigma(k-1), then the solve). Inputs are not checked: the caller
    (identification, the feed-forward controller) owns their validity.

    Args:
        neurons: Stacked neurons, shape (2, n).
        geometry: Tube and tendon constants.
        max_temperature_step_k: Largest temperature change per update in :meth:`advance`.
    """

    def __init__(
        self,
        neurons: ThreePhaseNeurons,
        geometry: PairGeometry,
        max_temperature_step_k: float = DEFAULT_MAX_TEMPERATURE_STEP_K,
    ) -> None:
        if neurons.batch_shape != (2,):
            raise InvalidInput(
                f"SeriesPairStepper: neurons of shape (2, n) expected, got {neurons.shape}"
            )
        if neurons.update_rule != "thesis":
            raise InvalidInput(
                f"SeriesPairStepper: neurons with update_rule {neurons.update_rule!r}; its "
                "semi-implicit step needs the thesis' (3.12) update (AntagonisticPair redoes "
                "the steps of a rate-independent pair implicitly)"
            )
        if not (math.isfinite(max_temperature_step_k) and max_temperature_step_k > 0):
            raise InvalidParameter(
                f"max_temperature_step_k = {max_temperature_step_k!r}: must be finite and > 0"
            )
        self.neurons = neurons
        self.geometry = geometry
        self.max_temperature_step_k = float(max_temperature_step_k)
        self.hrnn = ThreePhaseHRNN(neurons, "series")
        self._inv_k = 1.0 / geometry.stiffness_pa
        self._theta_per_pa = geometry.length_m / (geometry.stiffness_pa * geometry.offset_m)
        self._s = np.zeros((2, 1))
        self._t = np.zeros((2, 1))
        self.sigma_plus_pa = 0.0
        self.sigma_minus_pa = 0.0
        self.temperature_plus_k = float("nan")
        self.temperature_minus_k = float("nan")
        self.theta_rad = 0.0

    def install(self, temperature_plus_k: float, temperature_minus_k: float) -> float:
        """Both tendons just taut at theta = 0 (:func:`prestrained_fraction`), solved once."""
        nz = self.neurons
        w2 = np.sum(nz.weight**2, axis=-1)
        wd2 = np.broadcast_to(nz.fixed_detwinned_weight**2, (2,))
        for row in (0, 1):
            self.hrnn.f_m[row] = _prestrained_fraction(
                float(w2[row]), float(wd2[row]), nz.transformation_strain, self.geometry.prestrain
            )
        t = np.array([temperature_plus_k, temperature_minus_k], dtype=float)
        self.hrnn.f_a[...] = expit(nz.chi_a_per_k * (t[:, None] - nz.temperature_f_k))  # (3.13)
        self.temperature_plus_k, self.temperature_minus_k = float(t[0]), float(t[1])
        return self._solve()

    def _solve(self) -> float:
        c, x = self.hrnn.linearisation_unchecked()
        cp, cm = c.tolist()
        xp, xm = x.tolist()
        inv_k, eps_p = self._inv_k, self.geometry.prestrain
        a11, a22 = cp + inv_k, cm + inv_k
        b1, b2 = eps_p - xp, eps_p - xm
        det = a11 * a22 - inv_k * inv_k
        sp = (b1 * a22 + inv_k * b2) / det
        sm = (a11 * b2 + inv_k * b1) / det
        if not (sp >= 0.0 and sm >= 0.0):  # slack: the same four patterns as solve_series_pair
            sp_alone, sm_alone = b1 / a11, b2 / a22
            if sp_alone >= 0.0 and b2 + inv_k * sp_alone <= 0.0:
                sp, sm = sp_alone, 0.0
            elif sm_alone >= 0.0 and b1 + inv_k * sm_alone <= 0.0:
                sp, sm = 0.0, sm_alone
            else:
                sp, sm = 0.0, 0.0
        self.sigma_plus_pa, self.sigma_minus_pa = sp, sm
        self.theta_rad = self._theta_per_pa * (sp - sm)
        return self.theta_rad

    def step(self, temperature_plus_k: float, temperature_minus_k: float) -> float:
        """One update (neurons at sigma(k-1) and the new temperatures) and the solve; theta [rad]."""
        s, t = self._s, self._t
        s[0, 0], s[1, 0] = self.sigma_plus_pa, self.sigma_minus_pa
        t[0, 0], t[1, 0] = temperature_plus_k, temperature_minus_k
        self.hrnn.advance_unchecked(s, t)
        self.temperature_plus_k, self.temperature_minus_k = temperature_plus_k, temperature_minus_k
        return self._solve()

    def advance(self, temperature_plus_k: float, temperature_minus_k: float) -> float:
        """:meth:`AntagonisticPair.advance`: equal sub-steps of at most the temperature step."""
        t0p, t0m = self.temperature_plus_k, self.temperature_minus_k
        dp, dm = temperature_plus_k - t0p, temperature_minus_k - t0m
        n = max(1, math.ceil(max(abs(dp), abs(dm)) / self.max_temperature_step_k - 1e-9))
        for k in range(1, n + 1):
            f = k / n
            self.step(t0p + dp * f, t0m + dm * f)
        return self.theta_rad

    def get_state(self) -> tuple[np.ndarray, float, float, float, float]:
        """(f_M+ and f_A of both tendons, sigma+, sigma-, T+, T-): a look-ahead's start."""
        return (
            self.hrnn.phase_view().copy(),
            self.sigma_plus_pa,
            self.sigma_minus_pa,
            self.temperature_plus_k,
            self.temperature_minus_k,
        )

    def set_state(self, state: tuple[np.ndarray, float, float, float, float]) -> None:
        phases, sp, sm, tp, tm = state
        self.hrnn.phase_view()[...] = phases
        self.sigma_plus_pa, self.sigma_minus_pa = sp, sm
        self.temperature_plus_k, self.temperature_minus_k = tp, tm
        self.theta_rad = self._theta_per_pa * (sp - sm)


# --------------------------------------------------------------------------------------------
# One tendon on the tube: the load line (2.17)
# --------------------------------------------------------------------------------------------


def simulate_load_line(
    neurons: ThreePhaseNeurons,
    temperatures_k: Any,
    params: TwinParams | PairGeometry | None = None,
    *,
    max_temperature_step_k: float = DEFAULT_MAX_TEMPERATURE_STEP_K,
) -> PairTrajectory:
    """Quasi-static single tendon bending the tube alone: the load line sigma = K (eps_p - eps)
    (2.17, K = E I / (a^2 A), 2.42), theta = L (eps_p - eps) / a.

    The thesis reads its transformation stresses where this line crosses the unloading curves
    (section 2.5, Figs 2.13b/2.14: sigma_M(85 C) = 190 MPa, sigma_M(95 C) = 225 MPa for a =
    1.2 mm). The tendon is installed as :meth:`AntagonisticPair.reset` does ("prestrained": just
    taut at theta = 0, first sample's temperature); each later sample is reached in sub-steps of
    at most ``max_temperature_step_k``, each an implicit series update: the stress sigma(k) with
    which the network is updated is the one on the load line at the strain it produces, eps =
    C sigma + X (3.19, 3.23), found by bisection where the predictor sigma(k-1) misses it by more
    than ``LOAD_LINE_TOLERANCE_PA`` (the semi-implicit sigma(k-1) step leaves +-0.5 MPa of
    scheme noise in the equilibrium with the rate-independent update, which keeps the
    extremes of its input). Slack (2.8.2) at sigma = 0. The absent antagonist's columns are
    zero.
    """
    if neurons.batch_shape != ():
        raise InvalidInput(f"simulate_load_line: one network expected, got {neurons.shape}")
    if not (math.isfinite(max_temperature_step_k) and max_temperature_step_k > 0):
        raise InvalidParameter(
            f"max_temperature_step_k = {max_temperature_step_k!r}: must be finite and > 0"
        )
    temps = np.asarray(temperatures_k, dtype=float).ravel()
    if temps.size == 0 or not np.all(np.isfinite(temps)) or np.any(temps <= 0):
        raise InvalidInput("temperatures_k: must be a non-empty history of finite values > 0 K")
    g = params if isinstance(params, PairGeometry) else PairGeometry.from_params(params)
    net = ThreePhaseHRNN(neurons, "series")
    f0 = prestrained_fraction(neurons, g.prestrain)
    net.reset(float(temps[0]), 0.0, state="detwinned", detwinned_fraction=f0)

    k_tube, eps_p = g.stiffness_pa, g.prestrain

    def load_line(sigma_pa: float) -> tuple[float, float]:
        """(residual, strain) of the present state at ``sigma_pa``: the residual sigma -
        K (eps_p - eps(sigma)) increases with sigma (eps = C sigma + X, X non-decreasing)."""
        c, x = net.linearisation()
        strain = float(c * sigma_pa + x)
        return sigma_pa - k_tube * (eps_p - strain), strain

    def solve_static() -> tuple[float, float]:
        c, x = net.linearisation()
        sigma = max(0.0, float(k_tube * (eps_p - x) / (1.0 + k_tube * c)))
        return sigma, float(c * sigma + x) if sigma > 0 else eps_p

    sigma, strain = solve_static()
    sigmas, strains = [sigma], [strain]
    t_now = float(temps[0])
    for t_next in temps[1:].tolist():
        n = max(1, math.ceil(abs(t_next - t_now) / max_temperature_step_k - 1e-9))
        for k in range(1, n + 1):
            t = t_now + (t_next - t_now) * (k / n)
            before = net.state
            net.update(sigma, t)  # predictor: the last stress
            res, strain = load_line(sigma)
            if abs(res) <= LOAD_LINE_TOLERANCE_PA:
                continue
            lo, hi = (0.0, sigma) if res > 0 else (sigma, k_tube * eps_p)
            for _ in range(LOAD_LINE_BISECTIONS):
                mid = 0.5 * (lo + hi)
                net.set_state(before)
                net.update(mid, t)
                res, strain = load_line(mid)
                lo, hi = (lo, mid) if res > 0 else (mid, hi)
            sigma = 0.5 * (lo + hi)
            net.set_state(before)
            net.update(sigma, t)
            if load_line(sigma)[0] > 0 and sigma <= 2 * LOAD_LINE_TOLERANCE_PA:
                sigma = 0.0  # slack (2.8.2): the wire's natural length exceeds the tube's
            strain = float(net.strain(sigma)) if sigma > 0 else eps_p
        t_now = t_next
        sigmas.append(sigma)
        strains.append(strain)
    sig = np.array(sigmas)
    eps = np.array(strains)
    zeros = np.zeros_like(sig)
    return PairTrajectory(
        theta_rad=g.length_m * (g.prestrain - eps) / g.offset_m,
        sigma_plus_pa=sig,
        sigma_minus_pa=zeros,
        strain_plus=eps,
        strain_minus=zeros + g.prestrain,
    )
