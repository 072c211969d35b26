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

import math

import numpy as np

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES, TwinParams
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons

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
    s_i = (A / L) J_i (D + sum_{j != i} k_j J_j^T J_j)^-1 J_i^T. Computed with Woodbury from
    P = J D^-1 J^T (4 x 4): M = J (D + J^T K J)^-1 J^T = P - P K^1/2 (I + K^1/2 P K^1/2)^-1
    K^1/2 P, then tendon i's own spring taken out by Sherman-Morrison, m_ii / (1 - k_i m_ii).
    (The thesis' pair equilibrium 2.40-2.42 is the one-plane, straight-chain case.)

    Args:
        tendon_jacobian: d l / d q, shape (4, nv) [m/rad].
        dof_stiffness: Joint stiffness per degree of freedom (nv,) [N m/rad].
        tendon_stiffness_n_m: The tendons' spring stiffness (4,), zero for a slack wire [N/m].
        area_m2: Wire cross-section [m^2].
        length_m: Wire (tube) length [m].
    """
    j = tendon_jacobian
    p = (j / dof_stiffness) @ j.T
    k = np.asarray(tendon_stiffness_n_m, dtype=float)
    kh = np.sqrt(k)
    pk = p * kh
    inner = kh[:, None] * pk
    inner += _identity(len(k))
    m = (p - pk @ _solve(inner, pk.T)).diagonal()
    return m / (1.0 - k * m) * (area_m2 / length_m)


def _identity(n: int) -> np.ndarray:
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = _IDENTITIES[n] = np.eye(n)
        eye.setflags(write=False)
    return eye


_IDENTITIES: dict[int, np.ndarray] = {}

try:  # np.linalg.solve's LAPACK gufunc without its Python wrapper (two thirds of its cost);
    # I + K^1/2 P K^1/2 is symmetric positive definite, never singular
    from numpy.linalg import _umath_linalg

    def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _umath_linalg.solve(a, b, signature="dd->d")  # type: ignore[no-any-return]

except ImportError:  # pragma: no cover - other numpy layouts
    _solve = np.linalg.solve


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
        with sigma (more stress detwins more: X and C grow; dr/d sigma >= 1). Newton steps with
        the network's own slope (:meth:`ThreePhaseHRNN.advance_slope_unchecked`) move each
        tendon until |r| <= the tolerance, inside the bracket the signs of r have shown so far
        (r(0) <= 0); a step that leaves the bracket, or a bracket that did not halve in two
        moves, is a bisection instead (the rate-independent clamps give r kinks, where one
        side's slope misleads). 2.5 evaluations on average, the predictor's included (the
        Illinois regula falsi before it: 9.7; docs/decisions.md 2026-12-19).

        Args:
            strain: Tendon strains (4,) at the present positions.
            temperature_k: Temperatures, shape (4, 1) (the neuron axis added).
            sigma0: The predictor (4,).
            compliance: s per tendon [1/Pa], or 0.

        Returns:
            The stress used, the predictor of the next update (g at the new state, whose
            linearisation is left in ``lin``) and the strain the structure settles to,
            eps - s (sigma - sigma0), the next sub-step's ``strain``.
        """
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
