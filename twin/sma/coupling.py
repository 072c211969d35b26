"""The SMA tendon coupling: installing the wires, the per-tendon scatter, and the implicit update.

What the plugin loop (:class:`twin.sim.catheter.Twin`) needs from the material models to couple a
series HRNN tendon (thesis 3.19, 3.23) to a strain-controlled wire, as public API:

* :func:`scattered_neurons`: four per-tendon networks and pre-strains with a seeded
  manufacturing scatter;
* :func:`install_prestrain`: the wires installed as on the rig (loaded from twinned martensite to
  their pre-strain and pre-tension);
* :func:`structure_compliance`: how far a tendon's strain gives way to its own stress through the
  chain and the other tendons;
* :class:`ImplicitSeriesUpdate`: one HRNN update whose stress is consistent with the strain it
  produces on the structure's load line (predictor, then a safeguarded Newton solve where the
  predictor misses: equations.md 2, the explicit sigma(k-1) loop chatters between martensite and
  austenite there). It keeps the
  network's linearisation ``eps = C sigma + X`` (3.19, 3.23) from the update that produced it, so the
  loop's hold check, its stress predictor and the tendon springs (the 3.42 idea) reuse it.
"""

from __future__ import annotations

import numpy as np

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES, TwinParams
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons
from twin.sma.load_line_kernel import load_line_compliance as _load_line_compliance
from twin.sma.load_line_kernel import solve_load_line as _solve_load_line

__all__ = [
    "ImplicitSeriesUpdate",
    "install_prestrain",
    "scattered_neurons",
    "CORRECTOR_ITERATIONS",
    "STRESS_TOLERANCE_PA",
    "structure_compliance",
]

STRESS_TOLERANCE_PA = 0.05e6
"""Stress consistency of the coupling [Pa]: the loop holds the network while the predicted stress
stays within it, and the implicit update solves sigma = g(sigma) to it (docs/decisions.md
2026-12-17: 2 MPa left the loop 1.9-2.5 deg from its converged solution)."""
CORRECTOR_ITERATIONS = 40
"""Most corrector evaluations of the implicit solve (safeguarded Newton; 2.5 in all on average,
including the predictor's, docs/decisions.md 2026-12-19)."""


def structure_compliance(
    tendon_jacobian: np.ndarray,
    dof_stiffness: np.ndarray,
    tendon_stiffness_n_m: np.ndarray,
    area_m2: float,
    length_m: float,
) -> np.ndarray:
    """Quasi-static tendon strain per unit of its own stress, through the chain [1/Pa].

    A tension change dF on tendon i bends the chain (joint stiffness D) against the springs of
    the other tendons (stiffness k_j, zero when slack): d eps_i = -s_i d sigma_i with
    s_i = (A / L) J_i (D + sum_{j != i} k_j J_j^T J_j)^-1 J_i^T, computed by Woodbury from the
    small P = J D^-1 J^T (:func:`twin.sma.load_line_kernel.load_line_compliance`, compiled; the
    Twin calls it once per HRNN update). (The thesis' pair equilibrium 2.40-2.42 is the
    one-plane, straight-chain case.)

    Args:
        tendon_jacobian: d l / d q, shape (4, nv) [m/rad].
        dof_stiffness: Joint stiffness per degree of freedom (nv,) [N m/rad], > 0.
        tendon_stiffness_n_m: The tendons' spring stiffness (4,), zero for a slack wire [N/m].
        area_m2: Wire cross-section [m^2].
        length_m: Wire (tube) length [m].
    """
    j = np.ascontiguousarray(tendon_jacobian, dtype=float)
    d = np.ascontiguousarray(dof_stiffness, dtype=float)
    k = np.ascontiguousarray(tendon_stiffness_n_m, dtype=float)
    if j.ndim != 2 or d.shape != (j.shape[1],) or k.shape != (j.shape[0],):
        raise InvalidInput(
            f"structure_compliance: jacobian {j.shape}, dof stiffness {d.shape} and tendon "
            f"stiffness {k.shape} do not fit (expected (n, nv), (nv,), (n,))"
        )
    if not (np.all(d > 0.0) and np.all(k >= 0.0)):
        raise InvalidInput(
            "structure_compliance: joint stiffness must be > 0, tendon stiffness >= 0"
        )
    return _load_line_compliance(j, d, k, area_m2 / length_m, np.empty(j.shape[0]))


def scattered_neurons(
    neurons: ThreePhaseNeurons, params: TwinParams, rng: np.random.Generator
) -> tuple[ThreePhaseNeurons, np.ndarray]:
    """Four per-tendon networks with a seeded manufacturing scatter, and the four pre-strains.

    The scatter shifts each tendon's transformation temperatures T_f by one normal draw (std
    ``loop.scatter_temperature_std_k``) and its installed pre-strain (std
    ``loop.scatter_prestrain_std``); off (identical tendons) when ``loop.scatter`` is false.
    """
    base = neurons if neurons.temperature_f_k.ndim == 2 else neurons.stacked(len(TENDON_NAMES))
    prestrain = np.full(len(TENDON_NAMES), params.tendon.prestrain)
    if not params.loop.scatter:
        return base, prestrain
    shift_k = rng.normal(0.0, params.loop.scatter_temperature_std_k, len(TENDON_NAMES))
    prestrain = prestrain + rng.normal(0.0, params.loop.scatter_prestrain_std, len(TENDON_NAMES))
    return base.replace(temperature_f_k=base.temperature_f_k + shift_k[:, None]), prestrain


def install_prestrain(
    hrnn: ThreePhaseHRNN,
    prestrain: np.ndarray,
    temperature_k: np.ndarray,
    pretension_pa: float,
    *,
    stress_step_pa: float = 0.02e6,
    max_stress_pa: float = 400e6,
) -> None:
    """Install the wires as on the rig: load each from twinned martensite until, released to
    ``prestrain``, it holds ``pretension_pa``; the HRNN ends in that detwinned state.

    The load rises in small stress steps (detwinning is irreversible at room temperature, so an
    overshoot cannot be taken back) until the wire's zero-stress strain X reaches
    ``prestrain - pretension C``; the release to ``prestrain`` is elastic.
    """
    hrnn.reset(temperature_k, 0.0, state="twinned")
    target = np.asarray(prestrain, dtype=float)
    sigma = np.zeros_like(target)
    for _ in range(int(max_stress_pa / stress_step_pa)):
        c, x = hrnn.linearisation()
        done = x >= target - pretension_pa * c
        if np.all(done):
            return
        sigma = sigma + stress_step_pa
        # an installed wire rests unloaded while the others finish: repeated updates at its
        # loading stress would keep detwinning it (the sigmoids never quite saturate)
        hrnn.update(np.where(done, 0.0, sigma), temperature_k)
    raise InvalidInput(
        f"cannot install pre-strain {target} below {max_stress_pa / 1e6:.0f} MPa: the "
        f"material's transformation strain ({hrnn.neurons.transformation_strain}) is too small"
    )


class ImplicitSeriesUpdate:
    """Strain-driven updates of a series three-phase HRNN (one network per tendon).

    Args:
        hrnn: The network, advanced in place (series representation, one tendon axis).

    Attributes:
        lin: ``(C, X)`` of the present state, kept from the update that produced it; call
            :meth:`refresh` after anything else changed the network.
        updates: :meth:`update` calls so far.
        evaluations: Network evaluations they took (the predictor's included; a corrector
            round counts once however many tendons it re-evaluates): the solver's health,
            ``evaluations / updates`` (``catheter-twin bench``:
            ``loop_network_evaluations_per_update``).
        tendon_evaluations: Single-tendon evaluations they took (the predictor counts every
            tendon; a corrector round only the tendons still off the tolerance).
        residual_pa: The largest |sigma - g(sigma)| the last update left [Pa] (within
            ``STRESS_TOLERANCE_PA`` unless ``CORRECTOR_ITERATIONS`` ran out).
    """

    def __init__(self, hrnn: ThreePhaseHRNN) -> None:
        if len(hrnn.batch_shape) != 1:
            raise InvalidInput(
                "ImplicitSeriesUpdate: needs one tendon axis; this network's tendon shape is "
                f"{hrnn.batch_shape}"
            )
        self.hrnn = hrnn
        n = hrnn.batch_shape[0]
        self._before = np.empty_like(hrnn.phase_view())
        self._stress = np.empty(n)
        self._g = np.empty(n)
        self._c = np.empty(n)
        self._x = np.empty(n)
        self._compliance = np.zeros(n)
        self._wd2 = np.array(np.broadcast_to(hrnn._wd2, (n,)), dtype=float)
        self.lin = hrnn.linearisation_unchecked()
        self.updates = 0
        self.evaluations = 0
        self.tendon_evaluations = 0
        self.residual_pa = 0.0

    def refresh(self) -> tuple[np.ndarray, np.ndarray]:
        """Recompute :attr:`lin` from the network's present state."""
        self.lin = self.hrnn.linearisation_unchecked()
        return self.lin

    def update(
        self,
        strain: np.ndarray,
        temperature_k: np.ndarray,
        sigma0: np.ndarray,
        compliance: np.ndarray | float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One HRNN update whose stress is consistent with the strain it produces.

        The wire sits in a structure: a stress change d sigma moves its strain by -s d sigma
        (``compliance`` s, :func:`structure_compliance`; 0 holds the strain). The update solves
        sigma = g(sigma) = max(0, (eps - s (sigma - sigma0) - X(sigma)) / C(sigma)), the network
        advanced at sigma from the present state (3.12/3.17, 3.19, 3.23), i.e. the quasi-static
        point of the structure's load line at the new temperature (the thesis' PCB scheme,
        equations.md 2). Holding the strain instead, a heated wire's stress rises along the
        wire's own stiffness and the structure takes several updates to relax: the loop then lags
        by a few HRNN periods (docs/decisions.md 2026-12-17).

        Predictor: ``sigma0``, the stress of the present linearisation at ``strain``. If
        |sigma0 - g(sigma0)| <= ``STRESS_TOLERANCE_PA`` it is used. Otherwise (the wire nearly
        strain-controlled, a neuron in its sigmoid's flank) the explicit sigma(k-1) loop would
        chatter (equations.md 2) and the rate-independent update keep the overshoot, so the
        update is redone from the same state at the root of r = sigma - g(sigma). r increases
        with sigma (more stress detwins more: X and C grow; dr/d sigma = 1 + (s + X' + g C') / C
        >= 1 where g > 0, 1 where the wire is slack). Newton steps with the network's own slope
        move each tendon until |r| <= the tolerance, inside the bracket the signs of r have
        shown so far (r(0) <= 0); a step that leaves the bracket, or a bracket that did not
        halve in two moves, is a bisection instead (the rate-independent clamps give r kinks,
        where one side's slope misleads). 2.5 evaluations on average, the predictor's included
        (the Illinois regula falsi before it: 9.7; docs/decisions.md 2026-12-19). The solve is
        one compiled call, :func:`twin.sma.load_line_kernel.solve_load_line`.

        Args:
            strain: Tendon strains (4,) at the present positions.
            temperature_k: Temperatures, shape (4, 1) (the neuron axis added) or (4,).
            sigma0: The predictor (4,).
            compliance: s per tendon [1/Pa], or 0.

        Returns:
            The stress used, the predictor of the next update (g at the new state, whose
            linearisation is left in ``lin``) and the strain the structure settles to,
            eps - s (sigma - sigma0), the next sub-step's ``strain``.
        """
        hrnn = self.hrnn
        self.updates += 1
        state = hrnn._state
        before = self._before
        np.copyto(before, state[:2])
        if isinstance(compliance, float):
            s = self._compliance
            s[:] = compliance
        else:
            s = compliance
        sigma, g, c, x = self._stress, self._g, self._c, self._x
        evaluations, tendon_evaluations, self.residual_pa = _solve_load_line(
            strain, temperature_k.reshape(-1), sigma0, s, before, state, hrnn._tf, hrnn._af,
            hrnn._s0, hrnn._half_chi_width, hrnn._w2, hrnn._c_const, self._wd2,
            hrnn._dinv, hrnn._eps_t, hrnn._half_chi_m, hrnn._half_chi_a, hrnn._quarter_chi_m,
            hrnn._rate_independent, STRESS_TOLERANCE_PA, CORRECTOR_ITERATIONS, sigma, g, c, x,
        )  # fmt: skip
        self.evaluations += evaluations
        self.tendon_evaluations += tendon_evaluations
        self.lin = c.copy(), x.copy()
        sigma_pa = sigma.copy()
        # where the predictor held, sigma_pa - sigma0 is +0 and the strain is the one given
        return sigma_pa, g.copy(), strain - s * (sigma_pa - sigma0)
