"""The one exception hierarchy of catheter-twin.

Every error the package raises on purpose derives from :class:`TwinError`; the subclasses also derive
from the matching built-in, so ``except ValueError`` keeps working for callers that do not know us.
"""

from __future__ import annotations

__all__ = [
    "TwinError",
    "InvalidParameter",
    "InvalidInput",
    "ModelError",
    "PhysicsError",
    "DataFileError",
    "UnknownName",
    "HardwareError",
    "LinkError",
    "FaultError",
]


class TwinError(Exception):
    """Root of every error catheter-twin raises on purpose."""


class InvalidParameter(TwinError, ValueError):
    """A parameter is out of range, of the wrong type, or unknown.

    The message names the field, the value seen and what is allowed.
    """


class InvalidInput(TwinError, ValueError):
    """A run-time input (duty, current, image, command-line value) is not acceptable."""


class UnknownName(TwinError, KeyError):
    """A name (tendon, scenario, camera, controller) that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain
        return str(self.args[0]) if self.args else ""


class ModelError(TwinError, RuntimeError):
    """The MJCF model cannot be built, compiled or loaded."""


class PhysicsError(TwinError, RuntimeError):
    """MuJoCo raised a warning or produced a non-finite state while stepping."""


class DataFileError(TwinError, ValueError):
    """A data file (measurements, material, calibration) is malformed, truncated or mismatched."""


class HardwareError(TwinError, RuntimeError):
    """A hardware driver or device is missing or refused a configuration (named in the message)."""


class LinkError(TwinError, ConnectionError):
    """The link to a rig (the virtual rig's socket, a device) is down, stalled or answered wrongly."""


class FaultError(TwinError, RuntimeError):
    """A run stopped on a latched fault (lost link, watchdog, stale sensor, over-temperature,
    controller error): every output was zeroed and the log holds the run up to the fault.

    Attributes:
        reason: What latched, in words (also the message).
        t_s: When the fault was detected [s] (loop time).
    """

    def __init__(self, reason: str, t_s: float = float("nan")) -> None:
        super().__init__(reason)
        self.reason = reason
        self.t_s = t_s
