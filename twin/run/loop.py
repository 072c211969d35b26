"""THE control loop: one period at a time, over the IO backend protocol, for every run.

The same code runs the twin (:class:`twin.io.twin_backend.TwinBackend`), a replayed log
(:class:`twin.io.replay.ReplayBackend`) and, through a hardware backend, the rig. It sees the
backend only through :class:`twin.io.protocol.IOBackend` (an import-linter contract checks that
this module imports no backend, no simulator and no renderer). Every period (architecture.md):

    sample      = backend.read()                      time, frames or a tip, temperatures?, flags
    measurement = sensor.measure(sample)              the tracker on frames, or the backend's tip
    T_hat       = sample.temperatures_k, or the thermal observer's estimate (2.22 on the duties)
    duty, ref   = drive.command(t, measurement)       the controller, the open-loop table, an agent
    safe, flags = guard.apply(duty, t, T_hat, valid)  twin/io/safety
    backend.write(safe); recorder.append(row)

The period body lives in one place, :class:`ControlLoop`, which can be stepped one control period
at a time (:meth:`~ControlLoop.start` -> the first sample, :meth:`~ControlLoop.step` -> the next
one, :meth:`~ControlLoop.finish` -> the last row, :meth:`~ControlLoop.close`): an RL environment
(``twin.envs``) steps it with an :class:`ActionDrive`. :func:`run_loop` drives it for a fixed
number of periods with a progress report; every run goes through it.

Log rows (one per control period, ``t_s`` = the sample time ``t_k``): what was read at ``t_k``
(the true state in ``sample.truth``, the measurement, the temperatures the guard saw) and what was
decided at ``t_k`` (``duty``: the safe duty written, in force over ``[t_k, t_k+1)``; the reference
and the flags behind it). The last row of :func:`run_loop` is the final sample, with the zero duty
of the shutdown. The backend is entered as a context manager when the loop starts and left when it
stops, so its outputs go to zero on every exit path: the end, a fault, an exception in a controller
or a backend, Ctrl-C, and a stepped loop that is closed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, Self

import numpy as np
from numpy.typing import NDArray

from twin.errors import FaultError, InvalidInput, LinkError, TwinError
from twin.io.protocol import IOBackend, Sample
from twin.io.safety import SafetyFlag, SafetyGuard
from twin.measurement import Reference, TipMeasurement
from twin.params import KELVIN_OFFSET, TENDON_NAMES
from twin.run.interrupts import raise_if_terminated
from twin.run.progress import progress_periods, resolve_progress
from twin.thermal.observer import ThermalObserver

__all__ = [
    "Drive",
    "ClosedLoopDrive",
    "OpenLoopDrive",
    "ActionDrive",
    "RowSink",
    "FrameSink",
    "LoopResult",
    "Observed",
    "ControlLoop",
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


class ActionDrive:
    """Duties chosen outside the loop, one period at a time: an RL agent, a test, a tele-operator.

    :meth:`set` the duties before each :meth:`ControlLoop.step`; :meth:`command` answers them for
    that period, so the guard, the observer and the recorder see them like a controller's output.
    It is a closed-loop drive (``needs_measurement``): while the measurement is invalid the guard
    holds or zeroes the output as it does for a controller. Values are passed on as set (the guard
    clamps and flags what is out of range); the caller checks them if it must refuse bad input.

    Args:
        name: Its name in the log and the summary.
        reference_at: t [s] -> (theta_rad, phi_rad) for the log's reference columns, or None.
    """

    needs_measurement = True

    def __init__(
        self,
        name: str = "agent",
        reference_at: Callable[[float], tuple[float, float]] | None = None,
    ) -> None:
        self.name = name
        self._reference_at = reference_at
        self.duty = np.zeros(N)

    def set(self, duty: NDArray[np.float64]) -> None:
        """The duties of the next period, tendon order (xz+, xz-, yz+, yz-)."""
        self.duty = np.array(duty, dtype=float)

    def reset(self) -> None:
        """Zero duty until the first :meth:`set`."""
        self.duty = np.zeros(N)

    def reference_at(self, t_s: float) -> tuple[float, float] | None:
        return None if self._reference_at is None else self._reference_at(t_s)

    def command(self, t_s: float, measurement: TipMeasurement) -> NDArray[np.float64]:
        return self.duty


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


@dataclass(frozen=True, eq=False)
class Observed:
    """One sample as the loop saw it: what the next decision is made on.

    Attributes:
        index: The sample's period index k (0 for the first sample).
        sample: The backend's sample (``truth`` goes to the log only).
        measurement: The sensor's measurement of it, None without a sensor.
        temperature_k: The temperatures the guard sees [K]: measured ones where the sample
            carries them, else the observer's estimate.
        estimate_k: The observer's estimate [K].
        measured_k: The measured temperatures [K], or None.
    """

    index: int
    sample: Sample
    measurement: TipMeasurement | None
    temperature_k: NDArray[np.float64]
    estimate_k: NDArray[np.float64]
    measured_k: NDArray[np.float64] | None

    @property
    def t_s(self) -> float:
        return self.sample.t_s


class ControlLoop:
    """THE loop, one control period at a time; :func:`run_loop` drives it, so does ``twin.envs``.

    Life cycle: :meth:`start` (drive and observer reset, the backend entered, the first sample read
    and observed) -> :meth:`step` per period (decide on the present sample, guard, record, write;
    read and observe the next sample) -> :meth:`finish` (the last row: the present sample with the
    shutdown's zero duty) or :meth:`close` (no last row). The backend is left (zero written,
    deactivated, closed) as soon as the loop stops: after :meth:`finish` or :meth:`close`, after a
    fault, and on any exception, which then propagates. Used as a context manager, it closes on
    exit.

    Faults: a finding of ``monitor`` zeroes the row's duty, adds ``FAULT`` and stops the loop
    (:attr:`fault`). With ``latch_faults``, an exception of the backend or the controller does the
    same (a last row with the ``FAULT`` flag); without, it propagates (outputs zeroed all the same).
    The loop never raises the latched :class:`~twin.errors.FaultError` itself: :func:`run_loop`
    does, after the loop has stopped.

    Args: as :func:`run_loop`.

    Attributes:
        observed: The present sample (:class:`Observed`), None before :meth:`start`.
        duty: The safe duty decided at the last step (written unless a fault stopped the loop).
        flags: The ``safety_flags`` word of the last decision.
        result: The :class:`LoopResult` so far.
    """

    def __init__(
        self,
        backend: IOBackend,
        drive: Drive,
        *,
        sensor: Any | None,
        observer: ThermalObserver,
        guard: SafetyGuard | None,
        recorder: RowSink | None = None,
        frame_sinks: Iterable[FrameSink] = (),
        on_period: Callable[[int, Sample], None] | None = None,
        pacer: Any | None = None,
        monitor: Any | None = None,
        latch_faults: bool = False,
    ) -> None:
        self.backend = backend
        self.drive = drive
        self.sensor = sensor
        self.observer = observer
        self.guard = guard
        self.recorder = recorder
        self.sinks = list(frame_sinks)
        self.on_period = on_period
        self.pacer = pacer
        self.monitor = monitor
        self.latch_faults = latch_faults
        self.result = LoopResult()
        self.observed: Observed | None = None
        self.duty: NDArray[np.float64] = np.zeros(N)
        self.flags = 0
        self._zero = np.zeros(N)
        self._state = "new"  # -> "running" -> "stopped"
        self._fault: FaultError | None = None
        self._wall0 = 0.0
        self._t = 0.0
        self._sampled_at = 0.0

    # -- life cycle ---------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Started and not stopped: :meth:`step` and :meth:`finish` may be called."""
        return self._state == "running"

    @property
    def fault(self) -> FaultError | None:
        """The fault that stopped the loop, or None."""
        return self._fault

    def start(self) -> Observed | None:
        """Reset the drive and the observer, enter the backend, read and observe the first sample.

        Returns:
            The first sample as observed; if reading it latched a fault, the loop has stopped
            (:attr:`fault`) and the answer is None.
        """
        if self._state != "new":
            raise InvalidInput(f"ControlLoop.start() when {self._state}: a loop starts once")
        self.drive.reset()
        self.observer.reset()
        self.backend.__enter__()
        self._state = "running"
        self._wall0 = time.perf_counter()  # the loop's own time: not the backend's set-up
        if self.pacer is not None:
            self.pacer.start()
        self._t = 0.0
        self._sampled_at = time.perf_counter()
        try:
            self._observe(self.backend.read(), 0)
        except BaseException as exc:
            self._failed(exc)
        return self.observed

    def step(self) -> Observed:
        """One control period: decide on the present sample, record it, write; read the next one.

        Returns:
            The next sample as observed, or, when a fault stopped the loop, the present one.
        """
        self._check_running("step")
        try:
            raise_if_terminated()  # a SIGTERM whose raise a finalizer swallowed (interrupts.py)
            safe = self._decide(final=False)
            if self._fault is not None:
                self.close()
            else:
                self._advance(safe)
        except BaseException as exc:
            self._failed(exc)
        return self._present()

    def finish(self) -> None:
        """The last row (the present sample with the shutdown's zero duty), then :meth:`close`."""
        self._check_running("finish")
        try:
            self._decide(final=True)
        except BaseException as exc:
            self._failed(exc)
            return
        self.close()

    def close(self) -> None:
        """Stop: leave the backend (zero written, deactivated, closed). Idempotent."""
        if self._state != "running":
            self._state = "stopped"
            return
        self._state = "stopped"
        self.result.wall_s = time.perf_counter() - self._wall0
        self.result.fault = self._fault
        self.backend.__exit__(None, None, None)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- the period ---------------------------------------------------------------------------
    def _check_running(self, what: str) -> None:
        if self._state != "running":
            state = "before start()" if self._state == "new" else "after the loop stopped"
            raise InvalidInput(f"ControlLoop.{what}() {state}")

    def _present(self) -> Observed:
        if self.observed is None:  # a running loop has observed its first sample; for mypy
            raise InvalidInput("ControlLoop: no sample observed")
        return self.observed

    def _observe(self, sample: Sample, index: int) -> None:
        measurement = None if self.sensor is None else self.sensor.measure(sample)
        if sample.frames:  # with the tracker's measurement of them, for the video
            for sink in self.sinks:
                sink.write(sample.frames, t_s=sample.t_s, measurement=measurement)
        measured_k = sample.temperatures_k
        estimate_k = self.observer.temperature_k
        seen_k = estimate_k if measured_k is None else measured_k
        self._t = sample.t_s
        self._sampled_at = time.perf_counter()
        self.observed = Observed(index, sample, measurement, seen_k, estimate_k, measured_k)

    def _decide(self, final: bool) -> NDArray[np.float64]:
        obs = self._present()
        sample, measurement, t, index = obs.sample, obs.measurement, obs.sample.t_s, obs.index
        drive, guard, result = self.drive, self.guard, self.result
        reference = drive.reference_at(t)
        if final:  # the final sample: the shutdown writes zero
            safe, flags = self._zero, 0
        else:
            m = measurement or TipMeasurement.invalid(t, "no tip sensor")
            c0 = time.perf_counter()
            duty = drive.command(t, m)
            result.controller_s.append(time.perf_counter() - c0)
            if guard is not None:
                valid = m.valid if drive.needs_measurement else True
                safe, flags = guard.apply(duty, t, obs.temperature_k, measurement_valid=valid)
            else:
                safe, flags = np.asarray(duty, dtype=float), 0
        stale = getattr(drive, "reference_stale", None)
        if stale is not None and not final and stale():
            flags |= SafetyFlag.REFERENCE_STALE
        found = self.monitor.check(sample, flags) if self.monitor is not None else None
        if found is not None:
            self._fault = FaultError(found, t)
            safe, flags = self._zero, flags | SafetyFlag.FAULT
        if self.recorder is not None:
            row = _row(sample, measurement, reference, safe, flags, obs.estimate_k, obs.measured_k)
            if self.pacer is not None and index > 0:
                row["loop_lateness_ms"] = self.pacer.lateness_s[-1] * 1e3
            self.recorder.append(row)
        if self.on_period is not None:
            self.on_period(index, sample)
        result.last_measurement = measurement
        result.t_end_s = t
        self.duty, self.flags = safe, int(flags)
        return safe

    def _advance(self, safe: NDArray[np.float64]) -> None:
        index = self._present().index
        self.backend.write(safe)
        if self.pacer is not None:
            self.pacer.wait()
        sample = self.backend.read()
        self.observer.advance(safe, sample.t_s - self._t)
        self.result.periods = index + 1
        self._observe(sample, index + 1)

    def _failed(self, exc: BaseException) -> None:
        """An exception inside a period: latch it as a fault (``latch_faults``) and stop, or leave
        the backend with it and re-raise."""
        if not self.latch_faults or not isinstance(exc, Exception) or isinstance(exc, FaultError):
            if self._state == "running":
                self._state = "stopped"
                self.result.fault = self._fault
                self.backend.__exit__(type(exc), exc, exc.__traceback__)
            raise exc
        t = self._t
        where = "link" if isinstance(exc, LinkError | TwinError) else "controller or loop"
        fault = FaultError(f"{where} fault: {type(exc).__name__}: {exc}", t)
        fault.__cause__ = exc
        fault.t_s = t + (time.perf_counter() - self._sampled_at)  # when it was detected
        self._fault = fault
        if self.recorder is not None:  # the last row: zero duty, the FAULT flag
            self.recorder.append(
                {"t_s": fault.t_s, "duty": self._zero, "safety_flags": int(SafetyFlag.FAULT)}
            )
        self.close()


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
    """Run ``n_periods`` control periods of ``drive`` on ``backend`` (a :class:`ControlLoop`).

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
    mode = resolve_progress(progress)  # a bad mode is refused before the backend is opened
    loop = ControlLoop(
        backend,
        drive,
        sensor=sensor,
        observer=observer,
        guard=guard,
        recorder=recorder,
        frame_sinks=frame_sinks,
        on_period=on_period,
        pacer=pacer,
        monitor=monitor,
        latch_faults=latch_faults,
    )
    with loop:
        loop.start()
        if loop.running:
            for index in progress_periods(n_periods + 1, period_s, mode, description):
                if index == n_periods:
                    loop.finish()
                else:
                    loop.step()
                if not loop.running:
                    break
    if loop.fault is not None and latch_faults:
        raise loop.fault
    return loop.result
