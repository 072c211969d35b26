"""The thermal observer: tendon temperatures estimated from the commanded duties (thesis 2.22, 4.3).

The thesis rig measures no tendon temperature (section 4.2); its HRNN controller estimates ``T``
with the identified two-lag model (2.22) driven by the PWM duties it sends (Fig 4.4, "T_hat"). The
run loop does the same for the safety guard and any model-based controller: one
:class:`~twin.thermal.twolag.TwoLagThermal` per tendon, advanced with the duty that was written,
held over the control period (zero-order hold, exact for the PWM mean). Where a backend reports
measured temperatures (thermocouples), those replace the estimate; the true temperature of the twin
only ever reaches the log.

Example:
    >>> obs = ThermalObserver(load_params().thermal)
    >>> obs.advance([1.0, 0.0, 0.0, 0.0], 0.02)   # after writing that duty for one period
    >>> obs.temperature_k                          # the estimate the guard sees
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.params import TENDON_NAMES, ThermalParams, TwinParams
from twin.thermal.twolag import TwoLagThermal

__all__ = ["ThermalObserver"]


class ThermalObserver:
    """Open-loop estimate of the four tendon temperatures from the commanded PWM duties.

    Args:
        params: The identified thermal parameters (``TwinParams.thermal``), or all parameters.
    """

    def __init__(self, params: ThermalParams | TwinParams) -> None:
        self.model = TwoLagThermal(params, len(TENDON_NAMES))
        self._i_max2 = self.model.params.max_current_a**2

    def reset(self, temperature_k: ArrayLike | None = None) -> None:
        """Back to ambient (the rig is switched on cold), or to a known steady temperature [K]."""
        self.model.reset(temperature_k)

    def advance(self, duty: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """Advance ``dt_s`` with ``duty`` held (the duty just written); returns the estimate [K].

        The step is rounded to the nanosecond, so the exact ZOH factors of a steady control period
        are computed once (a rig's jittering clock gives a new dt each period; 1 ns of a 3 s mode
        changes nothing).

        Raises:
            InvalidInput: a duty outside [0, 1] or NaN, or a negative step (the guard and the
                backends never give one).
        """
        u = np.asarray(duty, dtype=float)
        dt = round(float(dt_s), 9)
        if u.shape != (len(TENDON_NAMES),) or not (
            dt >= 0.0 and all(0.0 <= x <= 1.0 for x in u.tolist())
        ):
            return self.model.step_duty(duty, dt_s)  # the checked path names what is wrong
        return self.model.advance_unchecked(u * self._i_max2, dt)

    @property
    def temperature_k(self) -> NDArray[np.float64]:
        """The estimated temperatures [K], tendon order xz+, xz-, yz+, yz- (a copy)."""
        return self.model.temperature_k.copy()

    @property
    def modes_k(self) -> NDArray[np.float64]:
        """The modal state (4, 2) [K] of (2.22): what a feed-forward controller propagates."""
        return self.model.modes.copy()
