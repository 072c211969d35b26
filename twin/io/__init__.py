"""Where controllers meet the twin or the rig: the IO backend protocol, the backends, the guard.

Backends implement :class:`IOBackend`, usually by subclassing :class:`BaseBackend`:
:class:`~twin.io.twin_backend.TwinBackend` (the in-process twin),
:class:`~twin.io.replay.ReplayBackend` (a recorded run) and :class:`RecordingBackend` (tests);
every duty passes :class:`SafetyGuard` before ``write``. The backends load on first use, so
importing the protocol never imports MuJoCo.
"""

from typing import Any

from twin.io.protocol import BaseBackend, IOBackend, IOStateError, RecordingBackend, Sample
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag, SafetyGuard

__all__ = [
    "BaseBackend",
    "IOBackend",
    "IOStateError",
    "RecordingBackend",
    "ReplayBackend",
    "Sample",
    "SafetyFlag",
    "SafetyGuard",
    "TwinBackend",
    "OVER_TEMPERATURE_BITS",
]


def __getattr__(name: str) -> Any:
    if name == "TwinBackend":
        from twin.io.twin_backend import TwinBackend

        return TwinBackend
    if name == "ReplayBackend":
        from twin.io.replay import ReplayBackend

        return ReplayBackend
    raise AttributeError(f"module 'twin.io' has no attribute {name!r}")
