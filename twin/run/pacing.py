"""Real-time pacing of the control loop: absolute deadlines on a monotonic clock.

The rig runs at Ts = 0.02 s (thesis 2.7, xPC Target). :class:`RealTimePacer` holds the loop to
absolute deadlines ``t0 + k Ts`` (no drift): it sleeps until just before a deadline, then spins the
last ``spin_s`` (a sleep alone wakes up to a millisecond late). A period that starts after its
deadline is a miss; when the loop falls a whole period or more behind, the missed ticks are dropped
instead of run back to back (no catch-up burst that would hammer the actuators), and counted.
The clock is injected (:class:`MonotonicClock` on a rig, a fake in tests), so tests never sleep.
"""

from __future__ import annotations

import math

import numpy as np

from twin.errors import InvalidParameter
from twin.io.clock import Clock, MonotonicClock

__all__ = ["Clock", "MonotonicClock", "RealTimePacer"]


class RealTimePacer:
    """Wait for each period's absolute deadline and account for lateness.

    Args:
        period_s: The control period Ts [s].
        clock: The clock (default :class:`MonotonicClock`).
        spin_s: How long before a deadline the sleep ends and the spin begins [s]. 2 ms: on the
            2-core machine a sleep woke up to 2.7 ms late while the rig rendered (0.8 ms of spin
            gave p99 lateness 1.9-2.4 ms; docs/decisions.md).

    Attributes:
        lateness_s: Wake-up time minus deadline of every period [s] (>= 0).
        misses: Periods that began after their deadline (by more than ``miss_tolerance_s``).
        skipped: Ticks dropped after an overrun of a whole period or more.
    """

    def __init__(
        self,
        period_s: float,
        clock: Clock | None = None,
        spin_s: float = 0.002,
        miss_tolerance_s: float = 0.002,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise InvalidParameter(f"period_s = {period_s!r}: must be > 0")
        self.period_s = float(period_s)
        self.clock: Clock = clock or MonotonicClock()
        self.spin_s = float(spin_s)
        self.miss_tolerance_s = float(miss_tolerance_s)
        self.start()

    def start(self) -> None:
        """Deadlines from now: ``t0 + k Ts``, k = 1, 2, ..."""
        self.t0 = self.clock.now()
        self._k = 0
        self.lateness_s: list[float] = []
        self.misses = 0
        self.skipped = 0

    def elapsed_s(self) -> float:
        """Seconds since :meth:`start` on the pacer's clock."""
        return self.clock.now() - self.t0

    def wait(self) -> float:
        """Block until the next deadline; returns the lateness of this wake-up [s]."""
        self._k += 1
        deadline = self.t0 + self._k * self.period_s
        now = self.clock.now()
        if now < deadline:
            if deadline - now > self.spin_s:
                self.clock.sleep(deadline - now - self.spin_s)
            while self.clock.now() < deadline:
                pass
            now = self.clock.now()
        late = now - deadline
        if late > self.miss_tolerance_s:
            self.misses += 1
        behind = int(late // self.period_s)
        if behind >= 1:  # drop the ticks we missed: the next deadline is in the future
            self._k += behind
            self.skipped += behind
        self.lateness_s.append(late)
        return late

    def summary(self) -> dict[str, float | int]:
        """``loop_jitter_ms_p50/p99/max``, ``deadline_misses``, ``deadline_miss_fraction``,
        ``skipped_periods`` for summary.json."""
        lat = np.asarray(self.lateness_s) * 1e3
        n = len(lat)
        return {
            "loop_jitter_ms_p50": float(np.percentile(lat, 50)) if n else 0.0,
            "loop_jitter_ms_p99": float(np.percentile(lat, 99)) if n else 0.0,
            "loop_jitter_ms_max": float(np.max(lat)) if n else 0.0,
            "deadline_misses": int(self.misses),
            "deadline_miss_fraction": float(self.misses / n) if n else 0.0,
            "skipped_periods": int(self.skipped),
        }
