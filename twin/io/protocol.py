"""The IO backend protocol: where the controller loop meets the twin or the rig (architecture.md).

Every backend (the twin, nidaqmx hardware, replay) has the same life cycle, after ros2_control's
hardware interface (vision-hil.md 3.2):

    configure()  -> resources opened, outputs zero, states readable, no actuation
    activate()   -> power may flow; write() is allowed
    write(duty)  -> four PWM duties in [0, 1], tendon order xz+, xz-, yz+, yz-
    read()       -> a :class:`Sample`
    deactivate() -> outputs zero; no more writes
    close()      -> deactivate, then release the device (back to "created")

:class:`BaseBackend` implements the life cycle, the checks and the context manager (which always
zeroes the outputs on exit, exception or not) around five small hooks, so a backend only says how
to talk to its device. :class:`RecordingBackend` is an in-memory backend for tests.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, Self, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput, TwinError
from twin.measurement import TipMeasurement
from twin.params import TENDON_NAMES

__all__ = [
    "Sample",
    "IOBackend",
    "BaseBackend",
    "RecordingBackend",
    "IOStateError",
    "STATES",
    "validated_duty",
]

STATES = ("created", "configured", "active")


class IOStateError(TwinError, RuntimeError):
    """A backend call out of its life cycle (write before activate, read before configure)."""


@dataclass(frozen=True, eq=False)
class Sample:
    """What a backend reads in one control period.

    Attributes:
        t_s: time of the sample [s] (backend clock; simulated time for the twin).
        temperatures_k: tendon temperatures [K], shape (4,), tendon order; None when the backend
            has no temperature sensing. May hold NaN for a failed sensor (the safety guard cuts
            that tendon).
        tip: a tip measurement when the backend measures it (twin truth sensor, EM sensor), else
            None (the tracker measures it from ``frames``).
        frames: camera images by camera name ("cam_xz", "cam_yz"), when a frame arrived this
            period; empty otherwise.
        flags: backend-specific status bits (0 = nominal), logged as they are.
        truth: the simulated plant's true state for the log (log column -> value: temperatures,
            stresses, the true tip, ...), None on hardware. The loop hands it to the recorder
            only; the controller and the guard never see it (they see what the rig gives).
        frame_index: index of ``frames`` in the backend's frame sequence (PNG numbering of a saved
            run), -1 when this sample has none.
        temperatures_t_s: when ``temperatures_k`` was measured [s, the sample's clock]; None when
            it is as new as the sample (or there are no temperatures). A stale reading is a fault.
    """

    t_s: float
    temperatures_k: NDArray[np.float64] | None = None
    tip: TipMeasurement | None = None
    frames: dict[str, NDArray[Any]] = field(default_factory=dict)
    flags: int = 0
    truth: Mapping[str, Any] | None = None
    frame_index: int = -1
    temperatures_t_s: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.t_s):
            raise InvalidInput(f"Sample.t_s must be finite, got {self.t_s!r}")
        if self.temperatures_k is not None:
            temps = np.asarray(self.temperatures_k, dtype=float)
            if temps.shape != (len(TENDON_NAMES),):
                raise InvalidInput(
                    f"Sample.temperatures_k must have shape (4,) ({', '.join(TENDON_NAMES)}), "
                    f"got {temps.shape}"
                )
            object.__setattr__(self, "temperatures_k", temps)


@runtime_checkable
class IOBackend(Protocol):
    """The structural protocol every backend satisfies (architecture.md, "IO backend protocol")."""

    def configure(self) -> None: ...
    def activate(self) -> None: ...
    def write(self, duty: ArrayLike) -> None: ...
    def read(self) -> Sample: ...
    def deactivate(self) -> None: ...
    def close(self) -> None: ...
    def __enter__(self) -> Any: ...
    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


def validated_duty(duty: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(duty, dtype=float)
    if arr.shape != (len(TENDON_NAMES),):
        raise InvalidInput(
            f"duty must have shape (4,) in tendon order {', '.join(TENDON_NAMES)}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr > 1.0):
        raise InvalidInput(
            f"duty must be 4 finite values in [0, 1] (pass it through SafetyGuard), got "
            f"{arr.tolist()}"
        )
    return arr


class BaseBackend(abc.ABC):
    """Life cycle, checks and the zero-on-exit context manager; subclasses fill in the hooks.

    Using a backend as a context manager configures and activates it on entry and, on exit, always
    writes zero duty and deactivates, whatever happened inside the block (and re-raises).

    Example:
        >>> with RecordingBackend() as io:
        ...     io.write(guard.apply(...)[0]); sample = io.read()
    """

    def __init__(self) -> None:
        self.state = "created"
        self.last_duty = np.zeros(len(TENDON_NAMES))

    # -- hooks ------------------------------------------------------------------------------------
    @abc.abstractmethod
    def _configure(self) -> None:
        """Open the device; leave the outputs at zero."""

    def _activate(self) -> None:  # noqa: B027 - optional hook
        """Enable actuation (power stage, PWM tasks started)."""

    @abc.abstractmethod
    def _write(self, duty: NDArray[np.float64]) -> None:
        """Send four validated duties in [0, 1]."""

    @abc.abstractmethod
    def _read(self) -> Sample:
        """Read one sample."""

    def _deactivate(self) -> None:  # noqa: B027 - optional hook
        """Disable actuation after zero duty has been written."""

    def _close(self) -> None:  # noqa: B027 - optional hook
        """Release what :meth:`_configure` opened (outputs are already zero)."""

    # -- protocol ---------------------------------------------------------------------------------
    def configure(self) -> None:
        """Open resources with zero outputs; states become readable."""
        if self.state != "created":
            raise IOStateError(f"configure() in state {self.state!r}; expected 'created'")
        self._configure()
        self.state = "configured"

    def activate(self) -> None:
        """Allow actuation."""
        if self.state != "configured":
            raise IOStateError(f"activate() in state {self.state!r}; expected 'configured'")
        self._activate()
        self.state = "active"

    def write(self, duty: ArrayLike) -> None:
        """Send duties (xz+, xz-, yz+, yz-) in [0, 1].

        Raises:
            IOStateError: the backend is not active.
            InvalidInput: wrong shape, NaN or out of [0, 1]: the backend never clips silently.
        """
        if self.state != "active":
            raise IOStateError(f"write() in state {self.state!r}; call activate() first")
        arr = validated_duty(duty)
        self._write(arr)
        self.last_duty = arr.copy()

    def read(self) -> Sample:
        """One :class:`Sample`; allowed once configured."""
        if self.state == "created":
            raise IOStateError("read() before configure()")
        return self._read()

    def deactivate(self) -> None:
        """Write zero duty, then disable actuation; a no-op when not active."""
        if self.state != "active":
            return
        try:
            self._write(np.zeros(len(TENDON_NAMES)))
            self.last_duty = np.zeros(len(TENDON_NAMES))
        finally:
            self._deactivate()
            self.state = "configured"

    def __enter__(self) -> Self:
        if self.state == "created":
            self.configure()
        if self.state == "configured":
            self.activate()
        return self

    def close(self) -> None:
        """Zero the outputs, deactivate and release the device (renderer, tasks, sockets).

        Idempotent; a closed backend can be configured again.
        """
        try:
            self.deactivate()
        finally:
            if self.state != "created":
                self._close()
                self.state = "created"

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class RecordingBackend(BaseBackend):
    """In-memory backend for tests: records every write, answers scripted samples.

    Args:
        samples: a sequence of samples answered in turn (the last one repeats), or a callable
            ``f(read_index, last_duty) -> Sample``; default: ``Sample(t_s=read_index * ts_s)``.
        ts_s: sample spacing of the default samples [s].

    Attributes:
        writes: every duty sent to the "device", in order, including the zeros of deactivation.
        calls: the life-cycle calls in order ("configure", "activate", "write", "read",
            "deactivate", "close").
    """

    def __init__(
        self,
        samples: Sequence[Sample] | Callable[[int, NDArray[np.float64]], Sample] | None = None,
        ts_s: float = 0.02,
    ) -> None:
        super().__init__()
        self.samples = samples
        self.ts_s = ts_s
        self.writes: list[NDArray[np.float64]] = []
        self.calls: list[str] = []
        self._n_read = 0

    def _configure(self) -> None:
        self.calls.append("configure")

    def _activate(self) -> None:
        self.calls.append("activate")

    def _write(self, duty: NDArray[np.float64]) -> None:
        self.calls.append("write")
        self.writes.append(duty.copy())

    def _read(self) -> Sample:
        self.calls.append("read")
        k, self._n_read = self._n_read, self._n_read + 1
        if self.samples is None:
            return Sample(t_s=k * self.ts_s)
        if callable(self.samples):
            return self.samples(k, self.last_duty)
        if not self.samples:
            raise InvalidInput("RecordingBackend was given an empty sample sequence")
        return self.samples[min(k, len(self.samples) - 1)]

    def _deactivate(self) -> None:
        self.calls.append("deactivate")

    def _close(self) -> None:
        self.calls.append("close")
