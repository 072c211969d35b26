"""THE control loop: one period at a time, over the IO backend protocol, for every run.

The same function runs the twin (:class:`twin.io.twin_backend.TwinBackend`), a replayed log
(:class:`twin.io.replay.ReplayBackend`) and, through a hardware backend, the rig. It sees the
backend only through :class:`twin.io.protocol.IOBackend` (an import-linter contract checks that
this module imports no backend, no simulator and no renderer). Every period (architecture.md):

    sample      = backend.read()                      time, frames or a tip, temperatures?, flags
    measurement = sensor.measure(sample)              the tracker on frames, or the backend's tip
    T_hat       = sample.temperatures_k, or the thermal observer's estimate (2.22 on the duties)
    duty, ref   = drive.command(t, measurement)       the controller, or the open-loop table
    safe, flags = guard.apply(duty, t, T_hat, valid)  twin/io/safety
    backend.write(safe); recorder.append(row)

Log rows (one per control period, ``t_s`` = the sample time ``t_k``): what was read at ``t_k``
(the true state in ``sample.truth``, the measurement, the temperatures the guard saw) and what was
decided at ``t_k`` (``duty``: the safe duty written, in force over ``[t_k, t_k+1)``; the reference
and the flags behind it). The last row is the final sample, with the zero duty of the shutdown.
The backend is used as a context manager, so its outputs go to zero on every exit path: the end,
an exception in a controller or a backend, Ctrl-C.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from twin.errors import FaultError, InvalidInput, LinkError, TwinError
from twin.io.protocol import IOBackend, Sample
from twin.io.safety import SafetyFlag, SafetyGuard
from twin.measurement import Reference, TipMeasurement
from twin.params import KELVIN_OFFSET, TENDON_NAMES
from twin.run.progress import progress_periods, resolve_progress
from twin.thermal.observer import ThermalObserver

__all__ = [
    "Drive",
    "ClosedLoopDrive",
    "OpenLoopDrive",
    "RowSink",
    "FrameSink",
    "LoopResult",
    "run_loop",
    "KELVIN_OFFSET",
]

N = len(TENDON_NAMES)


class Drive(Protocol):
    """What decides the duty of each period: a controller with a reference, or a table."""

    name: str
    needs_measurement: bool

    def reset(self) -> None: ...

    def reference_at(self, t_s: float) -> tuple[float, float] | None:
        """The bending reference (theta, phi) [rad] at ``t_s``, None in open loop."""
        ...

    def command(self, t_s: float, measurement: TipMeasurement) -> NDArray[np.float64]:
        """The requested duties (before the guard) for the period starting at ``t_s``."""
        ...


class ClosedLoopDrive:
    """A controller (the ``controllers`` protocol) following ``reference_at``.

    Args:
        controller: any object with ``name``, ``reset()`` and ``update(t_s, measurement,
            reference) -> duty[4]``; this module never imports ``controllers``.
        reference_at: t [s] -> (theta_rad, phi_rad).
        reference_stale: () -> True while a live reference is stale (flagged in the log).
    """

    needs_measurement = True

    def __init__(
        self,
        controller: Any,
        reference_at: Callable[[float], tuple[float, float]],
        reference_stale: Callable[[], bool] | None = None,
    ) -> None:
        self.controller = controller
        self._reference_at = reference_at
        self.reference_stale = reference_stale
        self.name = str(getattr(controller, "name", type(controller).__name__))

    def reset(self) -> None:
        self.controller.reset()

    def reference_at(self, t_s: float) -> tuple[float, float]:
        return self._reference_at(t_s)

    def command(self, t_s: float, measurement: TipMeasurement) -> NDArray[np.float64]:
        theta, phi = self._reference_at(t_s)
        return np.asarray(
            self.controller.update(t_s, measurement, Reference(theta, phi)), dtype=float
        )


class OpenLoopDrive:
    """An input table: duties, or constant currents driven as the PWM duty of the same mean i^2.

    Args:
        input_at: t [s] -> 4 inputs in tendon order.
        input_kind: ``"duty"`` or ``"current"`` [A].
        max_current_a: The driver's full-duty current i_max [A] (``ThermalParams.max_current_a``):
            a current ``i`` becomes the duty ``(i / i_max)^2`` (thesis 4.5/4.6, mean i^2).
    """

    needs_measurement = False
    name = "open-loop"

    def __init__(
        self,
        input_at: Callable[[float], NDArray[np.float64]],
        input_kind: str = "duty",
        max_current_a: float | None = None,
    ) -> None:
        if input_kind not in ("duty", "current"):
            raise InvalidInput(f"input kind {input_kind!r}; expected duty or current")
        if input_kind == "current" and not (max_current_a and max_current_a > 0):
            raise InvalidInput("a current table needs the driver's max_current_a > 0")
        self.input_at = input_at
        self.input_kind = input_kind
        self._i_max2 = None if max_current_a is None else max_current_a**2

    def reset(self) -> None:
        """A table has no state."""

    def reference_at(self, t_s: float) -> None:
        return None

    def command(self, t_s: float, measurement: TipMeasurement) -> NDArray[np.float64]:
        u = np.asarray(self.input_at(t_s), dtype=float)
        if self.input_kind == "current" and self._i_max2 is not None:
            return np.minimum(u * u / self._i_max2, 1.0)
        return u


class RowSink(Protocol):
    """Where the loop puts each row (``twin.records.log.RunRecorder``, a list, a sweep)."""

    def append(self, row: Mapping[str, Any]) -> None: ...


class FrameSink(Protocol):
    """Where camera frames go as they arrive (a video writer), with their time and the
    sensor's measurement of them (None without a sensor)."""

    def write(
        self,
        frames: Mapping[str, NDArray[Any]],
        *,
        t_s: float | None = None,
        measurement: TipMeasurement | None = None,
    ) -> None: ...


@dataclass
class LoopResult:
    """What one run of the loop did.

    Attributes:
        periods: Control periods completed (rows recorded = periods + 1).
        t_end_s: Time of the last sample [s].
        wall_s: Wall-clock time of the loop [s].
        controller_s: Time of each ``drive.command`` call [s].
        last_measurement: The measurement of the last sample.
        fault: The latched fault that stopped the run, or None.
    """

    periods: int = 0
    t_end_s: float = 0.0
    wall_s: float = 0.0
    controller_s: list[float] = field(default_factory=list)
    last_measurement: TipMeasurement | None = None
    fault: FaultError | None = None


def _row(
    sample: Sample,
    measurement: TipMeasurement | None,
    reference: tuple[float, float] | None,
    duty: NDArray[np.float64],
    flags: int,
    estimate_k: NDArray[np.float64],
    measured_k: NDArray[np.float64] | None,
) -> dict[str, Any]:
    row: dict[str, Any] = dict(sample.truth or {})
    row.update(
        t_s=sample.t_s,
        duty=duty,
        safety_flags=int(flags),
        backend_flags=int(sample.flags),
        frame_index=int(sample.frame_index),
        temperature_estimate_c=estimate_k - KELVIN_OFFSET,
        temperature_measured_c=None if measured_k is None else measured_k - KELVIN_OFFSET,
    )
    if reference is not None:
        row.update(
            theta_ref_deg=math.degrees(reference[0]),
            phi_ref_deg=math.degrees(reference[1]),
            theta_ref_rad=reference[0],
            phi_ref_rad=reference[1],
        )
    if measurement is not None:
        valid = measurement.valid
        row.update(
            measurement_valid=int(valid),
            measurement_t_s=measurement.t_s,
            tip_measured_m=np.asarray(measurement.tip_m) if valid else None,
            theta_measured_deg=math.degrees(measurement.theta_rad) if valid else None,
            phi_measured_deg=math.degrees(measurement.phi_rad) if valid else None,
            theta_measured_rad=measurement.theta_rad if valid else None,
            phi_measured_rad=measurement.phi_rad if valid else None,
        )
    return row


def run_loop(
    backend: IOBackend,
    drive: Drive,
    n_periods: int,
    *,
    sensor: Any | None,
    observer: ThermalObserver,
    guard: SafetyGuard | None,
    recorder: RowSink | None = None,
    frame_sinks: Iterable[FrameSink] = (),
    progress: bool | str = False,
    description: str = "",
    period_s: float | None = None,
    on_period: Callable[[int, Sample], None] | None = None,
    pacer: Any | None = None,
    monitor: Any | None = None,
    latch_faults: bool = False,
) -> LoopResult:
    """Run ``n_periods`` control periods of ``drive`` on ``backend``.

    Args:
        backend: Any :class:`~twin.io.protocol.IOBackend`; configured, activated, and zeroed and
            closed on exit (whatever happens).
        drive: The controller (:class:`ClosedLoopDrive`) or the table (:class:`OpenLoopDrive`).
        n_periods: Control periods to run (``n_periods + 1`` samples are read).
        sensor: A :class:`twin.run.sensors.TipSensor`, or None when nothing measures the tip (an
            open-loop run on a backend without a sensor).
        observer: The thermal observer; its estimate reaches the guard unless the sample carries
            measured temperatures. It is reset (ambient) at the start.
        guard: The safety guard every duty passes, or None for the thesis' unguarded
            constant-current characterisation (duties are still checked to be in [0, 1]).
        recorder: Receives one row per sample.
        frame_sinks: Receive every frame pair as it arrives (videos).
        progress: ``"bar"``, ``"lines"`` (plain lines for a log file or CI), ``"off"``; True picks
            a bar on a terminal and lines elsewhere (:func:`twin.run.progress.resolve_progress`).
        description: Its label.
        period_s: The control period, for the progress lines' simulated seconds.
        on_period: Called after each recorded row with (index, sample) (run-time checks, sweeps).
        pacer: A :class:`twin.run.pacing.RealTimePacer`: each read waits for its deadline (a
            real-time run); None runs as fast as the backend answers.
        monitor: A :class:`twin.run.faults.FaultMonitor` consulted every sample.
        latch_faults: Turn any exception of the backend or the controller, and every monitor
            finding, into a latched fault: zero written, a last row with the ``FAULT`` flag, then
            :class:`twin.errors.FaultError` (hardware runs). Off: exceptions propagate as they are
            (outputs are zeroed all the same).

    Returns:
        The :class:`LoopResult`.
    """
    if n_periods < 0:
        raise InvalidInput(f"n_periods = {n_periods!r}: must be >= 0")
    result = LoopResult()
    sinks = list(frame_sinks)
    drive.reset()
    observer.reset()
    zero = np.zeros(N)
    fault: FaultError | None = None
    with backend:
        wall0 = time.perf_counter()  # the loop's own time: not the backend's set-up
        if pacer is not None:
            pacer.start()
        t = 0.0
        sampled_at = time.perf_counter()
        try:
            sample = backend.read()
            mode = resolve_progress(progress)
            for index in progress_periods(n_periods + 1, period_s, mode, description):
                measurement = None if sensor is None else sensor.measure(sample)
                if sample.frames:  # with the tracker's measurement of them, for the video
                    for sink in sinks:
                        sink.write(sample.frames, t_s=sample.t_s, measurement=measurement)
                measured_k = sample.temperatures_k
                estimate_k = observer.temperature_k
                seen_k = estimate_k if measured_k is None else measured_k
                t = sample.t_s
                sampled_at = time.perf_counter()
                reference = drive.reference_at(t)
                if index == n_periods:  # the final sample: the shutdown writes zero
                    safe, flags = zero, 0
                else:
                    m = measurement or TipMeasurement.invalid(t, "no tip sensor")
                    c0 = time.perf_counter()
                    duty = drive.command(t, m)
                    result.controller_s.append(time.perf_counter() - c0)
                    if guard is not None:
                        valid = m.valid if drive.needs_measurement else True
                        safe, flags = guard.apply(duty, t, seen_k, measurement_valid=valid)
                    else:
                        safe, flags = np.asarray(duty, dtype=float), 0
                stale = getattr(drive, "reference_stale", None)
                if stale is not None and index < n_periods and stale():
                    flags |= SafetyFlag.REFERENCE_STALE
                found = monitor.check(sample, flags) if monitor is not None else None
                if found is not None:
                    fault = FaultError(found, t)
                    safe, flags = zero, flags | SafetyFlag.FAULT
                if recorder is not None:
                    row = _row(sample, measurement, reference, safe, flags, estimate_k, measured_k)
                    if pacer is not None and index > 0:
                        row["loop_lateness_ms"] = pacer.lateness_s[-1] * 1e3
                    recorder.append(row)
                if on_period is not None:
                    on_period(index, sample)
                result.last_measurement = measurement
                result.t_end_s = t
                if fault is not None or index == n_periods:
                    break
                backend.write(safe)
                if pacer is not None:
                    pacer.wait()
                sample = backend.read()
                observer.advance(safe, sample.t_s - t)
                result.periods = index + 1
        except Exception as exc:
            if not latch_faults or isinstance(exc, FaultError):
                raise
            where = "link" if isinstance(exc, LinkError | TwinError) else "controller or loop"
            fault = FaultError(f"{where} fault: {type(exc).__name__}: {exc}", t)
            fault.__cause__ = exc
            fault.t_s = t + (time.perf_counter() - sampled_at)  # when it was detected
            if recorder is not None:  # the last row: zero duty, the FAULT flag
                recorder.append(
                    {"t_s": fault.t_s, "duty": zero, "safety_flags": int(SafetyFlag.FAULT)}
                )
        result.wall_s = time.perf_counter() - wall0
    result.fault = fault
    if fault is not None and latch_faults:
        raise fault
    return result
