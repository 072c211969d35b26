"""The controller protocol: measurements and references in, four PWM duties out.

A controller is pure of I/O: it never reads a clock, a file, a device or the simulator. It is called
once per control period ``Ts`` by whoever runs the loop (the twin's run loop or the hardware loop)
and answers four duties in [0, 1] in the project's tendon order ``xz+, xz-, yz+, yz-``
(architecture.md). The same controller object therefore runs on the twin and on the rig; what it
may import is limited to ``twin.measurement``, ``twin.kinematics``, ``twin.params`` and
``twin.errors`` (a test checks this), never ``twin.sim.catheter``.

Example:
    >>> ctrl = make_controller("pid-thesis")       # controllers.registry
    >>> ctrl.reset()
    >>> duty = ctrl.update(t_s, measurement, reference)   # np.ndarray, shape (4,)
"""

from __future__ import annotations

import enum
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput
from twin.measurement import Reference, TipMeasurement
from twin.params import TENDON_NAMES

__all__ = ["Controller", "ControllerFlag", "ZeroController", "controller_flags", "check_duty"]

N_TENDONS = len(TENDON_NAMES)


class ControllerFlag(enum.IntFlag):
    """Status bits a controller may report for its last update (``controller.flags``).

    Bits:
        HOLD_INVALID (1): the measurement was invalid; the last output was held.
        INTEGRATOR_FROZEN (2): at least one integrator did not integrate this step (anti-windup or
            invalid measurement).
        SATURATED (4): at least one plane command hit its limit before the split.
        NOT_MEASURED_YET (8): no valid measurement has been seen since reset; output is the reset
            output (zero unless a bumpless start was requested).
    """

    NONE = 0
    HOLD_INVALID = 1
    INTEGRATOR_FROZEN = 2
    SATURATED = 4
    NOT_MEASURED_YET = 8


@runtime_checkable
class Controller(Protocol):
    """What every controller provides (architecture.md, "Controller protocol").

    Attributes:
        name: registry name of the controller ("pid-thesis", "pi", ...), written to summary.json.
    """

    name: str

    def reset(self) -> None:
        """Forget all state: the next :meth:`update` starts as from power-on."""
        ...

    def update(
        self, t_s: float, measurement: TipMeasurement, reference: Reference
    ) -> NDArray[np.float64]:
        """One control period.

        Args:
            t_s: time of this control step [s] (monotonic within a run).
            measurement: latest tip measurement; may be invalid (``valid = False``) or repeated
                (the cameras run slower than the control loop: same ``t_s`` as before).
            reference: the bending reference to reach.

        Returns:
            Duties, shape (4,), in [0, 1], tendon order xz+, xz-, yz+, yz-. Never NaN.
        """
        ...


def controller_flags(controller: object) -> int:
    """The controller's :class:`ControllerFlag` word of its last update, 0 if it reports none."""
    return int(getattr(controller, "flags", 0))


def check_duty(duty: ArrayLike, where: str = "duty") -> NDArray[np.float64]:
    """``duty`` as a float array of shape (4,), or :class:`InvalidInput` naming what is wrong.

    Only the shape and the type are checked here: range and NaN handling is the safety guard's job
    (``twin/io/safety.py``), which flags instead of raising.
    """
    try:
        arr = np.asarray(duty, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(
            f"{where} must be 4 numbers ({', '.join(TENDON_NAMES)}): {exc}"
        ) from None
    if arr.shape != (N_TENDONS,):
        raise InvalidInput(
            f"{where} must have shape (4,) in tendon order {', '.join(TENDON_NAMES)}, "
            f"got shape {arr.shape}"
        )
    return arr


class ZeroController:
    """Always zero duty: the tube cools and relaxes. The registry's ``"off"``."""

    name = "off"
    flags = 0

    def reset(self) -> None:
        """Nothing to forget."""

    def update(
        self, t_s: float, measurement: TipMeasurement, reference: Reference
    ) -> NDArray[np.float64]:
        """Four zeros, whatever the inputs."""
        return np.zeros(N_TENDONS)
