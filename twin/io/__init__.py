"""Where controllers meet the twin or the rig: the IO backend protocol and the safety guard.

Backends (the twin, nidaqmx hardware, replay) implement :class:`IOBackend`, usually by subclassing
:class:`BaseBackend`; every duty passes :class:`SafetyGuard` before ``write``.
"""

from twin.io.driver import BaseBackend, IOBackend, IOStateError, RecordingBackend, Sample
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag, SafetyGuard

__all__ = [
    "BaseBackend",
    "IOBackend",
    "IOStateError",
    "RecordingBackend",
    "Sample",
    "SafetyFlag",
    "SafetyGuard",
    "OVER_TEMPERATURE_BITS",
]
