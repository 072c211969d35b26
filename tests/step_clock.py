"""A clock for tests of real-time code: it moves only when slept on (no test sleeps)."""

from __future__ import annotations


class StepClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(seconds, 0.0)
