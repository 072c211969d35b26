"""The SMA tendon coupling: installing the wires, the per-tendon scatter, and the implicit update.

What the plugin loop (:class:`twin.sim.catheter.Twin`) needs from the material models to couple a
series HRNN tendon (thesis 3.19, 3.23) to a strain-controlled wire, as public API:

* :func:`scattered_neurons`: four per-tendon networks and pre-strains with a seeded
  manufacturing scatter;
* :func:`install_prestrain`: the wires installed as on the rig (loaded from twinned martensite to
  their pre-strain and pre-tension);
* :class:`ImplicitSeriesUpdate`: one HRNN update whose stress is consistent with the strain it
  produces (predictor, then bisection where the wire is nearly strain-controlled: equations.md 2,
  the explicit sigma(k-1) loop chatters between martensite and austenite there). It keeps the
  network's linearisation ``eps = C sigma + X`` (3.19, 3.23) from the update that produced it, so the
  loop's hold check, its stress predictor and the tendon springs (the 3.42 idea) reuse it.
"""

from __future__ import annotations

import numpy as np

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES, TwinParams
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons

__all__ = [
    "ImplicitSeriesUpdate",
    "install_prestrain",
    "scattered_neurons",
    "STRESS_TOLERANCE_PA",
    "BISECTION_STEPS",
]

STRESS_TOLERANCE_PA = 2e6
"""Predictor-corrector mismatch above which the HRNN update is solved implicitly [Pa]."""
BISECTION_STEPS = 40
"""Bisection steps of the implicit HRNN update."""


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
        hrnn: The network, advanced in place (series representation).

    Attributes:
        lin: ``(C, X)`` of the present state, kept from the update that produced it; call
            :meth:`refresh` after anything else changed the network.
    """

    def __init__(self, hrnn: ThreePhaseHRNN) -> None:
        self.hrnn = hrnn
        self._before = np.empty_like(hrnn.phase_view())
        self.lin = hrnn.linearisation_unchecked()

    def refresh(self) -> tuple[np.ndarray, np.ndarray]:
        """Recompute :attr:`lin` from the network's present state."""
        self.lin = self.hrnn.linearisation_unchecked()
        return self.lin

    def update(
        self, strain: np.ndarray, temperature_k: np.ndarray, sigma0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """One HRNN update whose stress is consistent with the strain it produces.

        Predictor: ``sigma0``, the stress of the present linearisation ``lin``. If the updated
        network gives a stress more than ``STRESS_TOLERANCE_PA`` away (the wire is nearly
        strain-controlled, e.g. all four tendons heated against the axially rigid tube), the
        explicit sigma(k-1) loop would chatter between martensite and austenite (equations.md 2);
        the update is then redone from the same state with the stress found by bisection on
        r(sigma) = sigma - (eps - X(sigma)) / C(sigma), which increases with sigma.

        Args:
            strain: Tendon strains (4,).
            temperature_k: Temperatures, shape (4, 1) (the neuron axis added).
            sigma0: The predictor (4,).

        Returns:
            The stress used and the predictor of the next update, max(0, (eps - X) / C) at the
            new state (whose linearisation is left in ``lin``).
        """
        hrnn = self.hrnn
        phases, before = hrnn.phase_view(), self._before
        np.copyto(before, phases)
        hrnn.advance_unchecked(sigma0[:, None], temperature_k)
        self.lin = c, x = hrnn.linearisation_unchecked()
        sigma1 = np.maximum((strain - x) / c, 0.0)
        if not max(map(abs, (sigma1 - sigma0).tolist())) > STRESS_TOLERANCE_PA:
            return sigma0, sigma1
        # the series update leaves sigma_neuron_pa alone: restoring f_M+ and f_A restores it all
        bad = np.abs(sigma1 - sigma0) > STRESS_TOLERANCE_PA
        lo = np.where(bad, 0.0, sigma0)
        hi = np.where(bad, np.maximum(sigma0, sigma1), sigma0)
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            np.copyto(phases, before)
            hrnn.advance_unchecked(mid[:, None], temperature_k)
            c, x = hrnn.linearisation_unchecked()
            high = mid - np.maximum((strain - x) / c, 0.0) > 0.0
            hi = np.where(bad & high, mid, hi)
            lo = np.where(bad & ~high, mid, lo)
        sigma = 0.5 * (lo + hi)
        np.copyto(phases, before)
        hrnn.advance_unchecked(sigma[:, None], temperature_k)
        self.lin = c, x = hrnn.linearisation_unchecked()
        return sigma, np.maximum((strain - x) / c, 0.0)
