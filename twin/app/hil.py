"""Hardware in the loop: the same loop, controllers and tracker on a rig, in real time.

:func:`run_hil` composes a real-time run: a backend (``virtual``: the rig of ``catheter-twin rig
serve`` in another process; ``nidaqmx``: the NI-DAQmx driver with a channel map; ``replay``: a
recorded log played at its own pace), a camera source for the tracker when the backend does not
bring its frames, the safety guard and thermal observer, the real-time pacer (absolute deadlines),
the fault monitor, and faults latched: any lost link, stalled rig, missing frames, stale or NaN
temperature, over-temperature, E-stop or controller error zeroes every output, logs a last row
and ends the run with :class:`twin.errors.FaultError` (exit code 4 on the command line).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from twin.app.compose import build_controller
from twin.errors import InvalidInput
from twin.io.safety import SafetyGuard
from twin.params import TwinParams
from twin.run.experiment import run_experiment
from twin.run.faults import FaultLimits, FaultMonitor
from twin.run.interrupts import handling_signal
from twin.run.pacing import RealTimePacer
from twin.run.scenarios import Scenario
from twin.run.sensors import make_sensor

__all__ = ["IO_KINDS", "run_hil", "estop_on_signal", "real_time_priority"]

REAL_TIME_PRIORITY = 10
"""SCHED_FIFO priority of the loop process where the OS allows it (xPC Target was hard real time)."""

IO_KINDS = ("virtual", "nidaqmx", "replay")


def estop_on_signal(guard: SafetyGuard, signum: int = signal.SIGUSR1) -> Any:
    """``kill -USR1 <pid>`` latches the guard's E-stop (all outputs zero; the run ends on it)."""

    def handler(sig: int, frame: Any) -> None:
        guard.estop(f"signal {signal.Signals(sig).name}")

    return handling_signal(signum, handler)


@contextmanager
def real_time_priority(priority: int = REAL_TIME_PRIORITY) -> Iterator[str]:
    """Run the loop under ``SCHED_FIFO`` where permitted (root or CAP_SYS_NICE on Linux), else as
    it is; yields the scheduler in use, which goes into summary.json. The loop sleeps most of
    each period, so a real-time priority costs other processes little and removes most of the
    wake-up latency (docs/decisions.md)."""
    if not hasattr(os, "sched_setscheduler"):
        yield "default (no sched_setscheduler)"
        return
    try:
        previous = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        yield f"default ({type(exc).__name__})"
        return
    try:
        yield f"SCHED_FIFO {priority}"
    finally:
        os.sched_setscheduler(0, previous[0], previous[1])


def _virtual_backend(address: str | None, seed: int, params: TwinParams) -> Any:
    from twin.io.rig_client import RigBackend

    if not address:
        raise InvalidInput(
            "--io virtual needs --rig HOST:PORT (start one: catheter-twin rig serve)"
        )
    return RigBackend(address, seed=seed, length_m=params.tube.length_m)


def run_hil(
    scenario: Scenario,
    params: TwinParams,
    out_dir: Path,
    controller: Any,
    *,
    io: str = "virtual",
    rig: str | None = None,
    sensor: str = "camera",
    seed: int = 0,
    backend: Any | None = None,
    clock: Any | None = None,
    limits: FaultLimits | None = None,
    guard: SafetyGuard | None = None,
    progress: bool | None = None,
    hrnn_models: Path | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` in real time on a rig; returns the summary (FaultError on a fault).

    Args:
        scenario: A closed-loop scenario.
        params: The parameters (guard limits, observer, log attributes).
        out_dir: The run folder.
        controller: A controller object or registry name.
        hrnn_models: Folder of the identified plane models for ``hrnn-*`` controllers.
        io: ``virtual`` (needs ``rig``), ``nidaqmx`` or ``replay`` (pass ``backend``).
        rig: ``HOST:PORT`` of the virtual rig.
        sensor: ``camera`` (the tracker on the rig's frames) or ``truth`` (the rig's tip sensor).
        seed: The virtual rig's scatter seed for this run.
        backend: An already built backend (DAQ with its channel map, replay, tests).
        clock: The pacer's clock (tests).
        limits: Fault thresholds.
        guard: The safety guard (default: from ``params``).
    """
    if io not in IO_KINDS:
        raise InvalidInput(f"unknown --io {io!r}; expected one of {', '.join(IO_KINDS)}")
    if not scenario.closed_loop:
        raise InvalidInput(f"{scenario.name}: hil runs closed-loop scenarios")
    if backend is None:
        if io != "virtual":
            raise InvalidInput(f"--io {io} needs its backend (a channel map or a log)")
        backend = _virtual_backend(rig, seed, params)
    ctrl = build_controller(controller, params, hrnn_models)
    guard = guard or SafetyGuard.from_params(params)
    calibration = None
    camera_rate = None
    if sensor == "camera":
        from twin.vision.calibration import calibration_from_params

        calibration = calibration_from_params(params)
    tip_sensor = make_sensor(sensor, calibration)
    ts = params.loop.control_period_s
    pacer = RealTimePacer(ts, clock=clock)
    backend.configure()  # connects now, so a rig that is not there fails before the run starts
    info = getattr(backend, "info", {})
    if sensor == "camera":
        camera_rate = float(info.get("camera_rate_hz", 5.0))
    monitor = FaultMonitor(
        limits,
        camera_period_s=None if camera_rate is None else 1.0 / camera_rate,
        expects_temperatures=bool(info.get("thermocouples", False)),
    )
    with estop_on_signal(guard), real_time_priority() as priority:
        summary_priority = {"scheduler": priority}
        summary = run_experiment(
            scenario,
            backend,
            params,
            out_dir,
            controller=ctrl,
            sensor=tip_sensor,
            seed=seed,
            control_period_s=ts,
            guard=guard,
            progress=progress,
            summary_extra={
                "sensor": sensor,
                "backend": io,
                "rig": getattr(backend, "address", None),
                "camera_rate_hz": camera_rate,
                "real_time": True,
                **summary_priority,
            },
            pacer=pacer,
            monitor=monitor,
            latch_faults=True,
        )
    status = getattr(backend, "status", {})
    if status:  # the virtual rig's own account: did it keep real time?
        summary["rig_overruns"] = int(status.get("overruns", 0))
        summary["rig_watchdog_trips"] = int(status.get("watchdog_trips", 0))
        from twin.records.log import write_summary

        write_summary(out_dir, summary)
    return summary
