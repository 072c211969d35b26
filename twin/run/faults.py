"""Run-time fault detection for hardware-in-the-loop runs: what latches, and when.

:class:`FaultMonitor` looks at every sample and the guard's answer and names a fault the moment one
holds; the loop then zeroes every output, logs a last row with the ``FAULT`` flag and stops
(:class:`twin.errors.FaultError`). On top of these, any exception of the backend (a lost or stalled
link: :class:`twin.errors.LinkError`) or of the controller latches a fault the same way. Thresholds
in control periods of Ts or camera periods, so they scale with the rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.io.protocol import Sample
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag
from twin.params import TENDON_NAMES

__all__ = ["FaultLimits", "FaultMonitor"]


@dataclass(frozen=True)
class FaultLimits:
    """When a condition becomes a latched fault.

    Attributes:
        frames_missing_periods: Camera periods without a new frame pair (camera sensor only).
        temperature_stale_s: Age of the newest temperature reading [s] (backends that sense them).
        latch_over_temperature: An over-temperature cut ends the run (on a rig it means a
            controller or a wire went wrong), instead of waiting for the tendon to cool.
        latch_estop: The guard's software E-stop ends the run.
    """

    frames_missing_periods: float = 3.0
    temperature_stale_s: float = 0.1
    latch_over_temperature: bool = True
    latch_estop: bool = True


class FaultMonitor:
    """Names the first fault of a run (None while all is well).

    Args:
        limits: The thresholds.
        camera_period_s: 1 / camera rate, when the sensor tracks frames (None otherwise).
        expects_temperatures: The backend reports temperatures (a missing reading is then a fault).
    """

    def __init__(
        self,
        limits: FaultLimits | None = None,
        camera_period_s: float | None = None,
        expects_temperatures: bool = False,
    ) -> None:
        self.limits = limits or FaultLimits()
        self.camera_period_s = camera_period_s
        self.expects_temperatures = expects_temperatures
        self._last_frame_t: float | None = None

    def check(self, sample: Sample, flags: int) -> str | None:
        """The fault this sample (and the guard's ``flags`` for it) shows, or None."""
        t = sample.t_s
        if self.camera_period_s is not None:
            if sample.frames or self._last_frame_t is None:
                self._last_frame_t = t
            gap = t - self._last_frame_t
            if gap > self.limits.frames_missing_periods * self.camera_period_s:
                return f"camera frames stopped: none for {gap:.2f} s"
        if self.expects_temperatures:
            temps = sample.temperatures_k
            if temps is None:
                return "temperature readings missing"
            bad = [
                n
                for n, v in zip(TENDON_NAMES, np.asarray(temps).tolist(), strict=True)
                if not math.isfinite(v)
            ]
            if bad:
                return f"temperature reading NaN/inf on {', '.join(bad)}"
            stamp = sample.temperatures_t_s
            if stamp is not None and t - stamp > self.limits.temperature_stale_s:
                return f"temperature readings stale: {t - stamp:.2f} s old"
        if self.limits.latch_over_temperature:
            hot = [
                n for n, bit in zip(TENDON_NAMES, OVER_TEMPERATURE_BITS, strict=True) if flags & bit
            ]
            if hot:
                return f"over-temperature on {', '.join(hot)}"
        if self.limits.latch_estop and flags & SafetyFlag.ESTOP:
            return "E-stop"
        return None
