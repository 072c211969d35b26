"""The controller-independent safety guard between every controller and every IO backend.

Whatever a controller answers, the duty that reaches a backend has passed :meth:`SafetyGuard.apply`:
finite, in [0, max_duty], never both tendons of an antagonistic pair (thesis 2.1: "never both
tendons of a pair at once"), zero on a tendon hotter than the limit until it has cooled by the
hysteresis, and a safe output while the measurement is invalid. Each step answers an integer word of
:class:`SafetyFlag` bits (the run log's ``safety_flags`` column) and counts events for
summary.json's ``safety_events``. Temperatures in kelvin inside, the limit given in Celsius at the
edge (``ThermalParams.temperature_limit_c``, default 90 C).

Bits of the ``safety_flags`` word:

==== ====== ===================== ===========================================================
bit  value  name                  meaning (this step)
==== ====== ===================== ===========================================================
0    1      DUTY_CLAMPED          a requested duty was outside [0, max_duty] and was clipped
1    2      DUTY_NAN              a requested duty was NaN/inf; that tendon got 0
2    4      PAIR_CONFLICT         both tendons of a pair were asked for; the smaller was zeroed
                                  (both on an exact tie)
3    8      MEASUREMENT_INVALID   the measurement was invalid; the held (or zero) output was sent
4    16     HOLD_EXPIRED          invalid for longer than max_hold_s; zero output instead of hold
5    32     TEMPERATURE_INVALID   a temperature reading was NaN/inf; that tendon was cut
6    64     ESTOP                 the latched software stop is on; all outputs zero
7    128    SLEW_LIMITED          a duty change was limited by max_slew_per_s
8    256    OVER_TEMP_XZP         xz+ over the limit (latched until limit - hysteresis); cut
9    512    OVER_TEMP_XZM         xz- over the limit; cut
10   1024   OVER_TEMP_YZP         yz+ over the limit; cut
11   2048   OVER_TEMP_YZM         yz- over the limit; cut
12   4096   FAULT                 a latched fault (link, watchdog, stale sensor, controller
                                  error): all outputs zero, the run stops (twin.run.faults)
13   8192   REFERENCE_STALE       a live reference went stale; the last set-point is held
==== ====== ===================== ===========================================================
"""

from __future__ import annotations

import enum
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput, InvalidParameter
from twin.params import KELVIN_OFFSET, TENDON_NAMES, ThermalParams, TwinParams

__all__ = ["SafetyFlag", "SafetyGuard", "INVALID_MEASUREMENT_MODES", "OVER_TEMPERATURE_BITS"]

INVALID_MEASUREMENT_MODES = ("hold", "zero")
N = len(TENDON_NAMES)


class SafetyFlag(enum.IntFlag):
    """Bits of the per-step ``safety_flags`` word (table in the module docstring)."""

    NONE = 0
    DUTY_CLAMPED = 1 << 0
    DUTY_NAN = 1 << 1
    PAIR_CONFLICT = 1 << 2
    MEASUREMENT_INVALID = 1 << 3
    HOLD_EXPIRED = 1 << 4
    TEMPERATURE_INVALID = 1 << 5
    ESTOP = 1 << 6
    SLEW_LIMITED = 1 << 7
    OVER_TEMP_XZP = 1 << 8
    OVER_TEMP_XZM = 1 << 9
    OVER_TEMP_YZP = 1 << 10
    OVER_TEMP_YZM = 1 << 11
    FAULT = 1 << 12
    REFERENCE_STALE = 1 << 13


OVER_TEMPERATURE_BITS = (
    SafetyFlag.OVER_TEMP_XZP,
    SafetyFlag.OVER_TEMP_XZM,
    SafetyFlag.OVER_TEMP_YZP,
    SafetyFlag.OVER_TEMP_YZM,
)
"""Over-temperature bit of each tendon, in tendon order."""

_SINGLE_BITS = tuple(f for f in SafetyFlag if f.value and (f.value & (f.value - 1)) == 0)
_SINGLE_BIT_NAMES = tuple((int(f), f.name or "") for f in _SINGLE_BITS)
# the bits as plain ints for the per-period arithmetic (IntFlag operators are slow)
_DUTY_CLAMPED = int(SafetyFlag.DUTY_CLAMPED)
_DUTY_NAN = int(SafetyFlag.DUTY_NAN)
_PAIR_CONFLICT = int(SafetyFlag.PAIR_CONFLICT)
_MEASUREMENT_INVALID = int(SafetyFlag.MEASUREMENT_INVALID)
_HOLD_EXPIRED = int(SafetyFlag.HOLD_EXPIRED)
_TEMPERATURE_INVALID = int(SafetyFlag.TEMPERATURE_INVALID)
_ESTOP = int(SafetyFlag.ESTOP)
_SLEW_LIMITED = int(SafetyFlag.SLEW_LIMITED)
_OVER_TEMPERATURE_INTS = tuple(int(f) for f in OVER_TEMPERATURE_BITS)


class SafetyGuard:
    """Makes any requested duty safe; one instance per run, called once per control period.

    Args:
        temperature_limit_c: cut a tendon at or above this temperature [C].
        hysteresis_k: resume once the tendon is at or below limit - hysteresis [K].
        invalid_measurement: "hold" (send the last safe duty) or "zero" while the measurement is
            invalid.
        max_hold_s: longest hold [s] before the output goes to zero (None: hold indefinitely; the
            temperature cut still applies).
        max_duty: upper clamp of every duty (1.0 = full PWM).
        max_slew_per_s: largest duty change per second, None for no limit.
    """

    def __init__(
        self,
        temperature_limit_c: float = 90.0,
        hysteresis_k: float = 2.0,
        invalid_measurement: str = "hold",
        max_hold_s: float | None = 1.0,
        max_duty: float = 1.0,
        max_slew_per_s: float | None = None,
    ) -> None:
        if not math.isfinite(temperature_limit_c):
            raise InvalidParameter(f"temperature_limit_c = {temperature_limit_c!r}: must be finite")
        if not (math.isfinite(hysteresis_k) and hysteresis_k >= 0.0):
            raise InvalidParameter(f"hysteresis_k = {hysteresis_k!r}: must be >= 0 K")
        if invalid_measurement not in INVALID_MEASUREMENT_MODES:
            raise InvalidParameter(
                f"invalid_measurement = {invalid_measurement!r}; expected one of "
                f"{', '.join(INVALID_MEASUREMENT_MODES)}"
            )
        if max_hold_s is not None and not max_hold_s >= 0.0:
            raise InvalidParameter(f"max_hold_s = {max_hold_s!r}: must be >= 0 s or None")
        if not 0.0 < max_duty <= 1.0:
            raise InvalidParameter(f"max_duty = {max_duty!r}: must be in (0, 1]")
        if max_slew_per_s is not None and not max_slew_per_s > 0.0:
            raise InvalidParameter(f"max_slew_per_s = {max_slew_per_s!r}: must be > 0 or None")
        self.temperature_limit_c = float(temperature_limit_c)
        self.hysteresis_k = float(hysteresis_k)
        self.invalid_measurement = invalid_measurement
        self.max_hold_s = max_hold_s
        self.max_duty = float(max_duty)
        self.max_slew_per_s = max_slew_per_s
        self.reset()

    @classmethod
    def from_params(cls, params: TwinParams | ThermalParams, **options: object) -> SafetyGuard:
        """A guard with the limit of ``thermal.temperature_limit_c``; ``options`` as in __init__."""
        thermal = params.thermal if isinstance(params, TwinParams) else params
        return cls(temperature_limit_c=thermal.temperature_limit_c, **options)  # type: ignore[arg-type]

    @property
    def temperature_limit_k(self) -> float:
        """The cut-off temperature [K]."""
        return self.temperature_limit_c + KELVIN_OFFSET

    def reset(self) -> None:
        """Forget the run: outputs zero, latches and counters cleared (the e-stop included)."""
        self.last_duty = np.zeros(N)
        self.last_t_s: float | None = None
        self.over_temperature = np.zeros(N, dtype=bool)
        self.estopped = False
        self.estop_reason = ""
        self._invalid_since_s: float | None = None
        self._previous = 0
        self.events: dict[str, int] = {f.name or "": 0 for f in _SINGLE_BITS}
        self.flagged_steps: dict[str, int] = dict(self.events)
        self.steps = 0

    def estop(self, reason: str = "") -> None:
        """Latch the software stop: every later step answers zeros until :meth:`clear_estop`."""
        self.estopped, self.estop_reason = True, reason

    def clear_estop(self) -> None:
        """Release the software stop (an explicit operator action)."""
        self.estopped, self.estop_reason = False, ""

    def apply(
        self,
        duty: ArrayLike,
        t_s: float,
        temperatures_k: ArrayLike | None = None,
        measurement_valid: bool = True,
    ) -> tuple[NDArray[np.float64], int]:
        """The safe duty for this step and its :class:`SafetyFlag` word.

        Args:
            duty: the controller's request (xz+, xz-, yz+, yz-); may hold NaN or be out of range.
            t_s: time of this control step [s].
            temperatures_k: tendon temperatures [K] (None when not sensed: no thermal cut).
            measurement_valid: False replaces the request by the hold/zero output.

        Raises:
            InvalidInput: ``duty`` or ``temperatures_k`` does not have shape (4,) (a wiring bug,
                not a run-time condition to flag).
        """
        req = np.array(duty, dtype=float, copy=True)
        if req.shape != (N,):
            raise InvalidInput(
                f"duty must have shape (4,) ({', '.join(TENDON_NAMES)}), got {req.shape}"
            )
        # The rules below on four Python floats and an int word: the same arithmetic as numpy
        # on 4-vectors at a fifth of the cost (IntFlag arithmetic alone was half of it).
        flags = 0

        if not measurement_valid:
            flags |= _MEASUREMENT_INVALID
            if self._invalid_since_s is None:
                self._invalid_since_s = t_s
            expired = self.max_hold_s is not None and t_s - self._invalid_since_s > self.max_hold_s
            if expired:
                flags |= _HOLD_EXPIRED
            hold = self.invalid_measurement == "hold" and not expired
            values = self.last_duty.tolist() if hold else [0.0] * N
        else:
            self._invalid_since_s = None
            values = req.tolist()

        max_duty = self.max_duty
        for i, v in enumerate(values):
            if not math.isfinite(v):
                flags |= _DUTY_NAN
                v = 0.0
            clipped = min(max(v, 0.0), max_duty)
            if clipped != v:
                flags |= _DUTY_CLAMPED
            values[i] = clipped

        for plus in (0, 2):
            a, b = values[plus], values[plus + 1]
            if a > 0.0 and b > 0.0:
                flags |= _PAIR_CONFLICT
                values[plus], values[plus + 1] = (
                    (a, 0.0) if a > b else ((0.0, b) if b > a else (0.0, 0.0))
                )

        if self.max_slew_per_s is not None and self.last_t_s is not None:
            step = self.max_slew_per_s * max(t_s - self.last_t_s, 0.0)
            for i, (v, last) in enumerate(zip(values, self.last_duty.tolist(), strict=True)):
                limited = min(max(v, last - step), last + step)
                if limited != v:
                    flags |= _SLEW_LIMITED
                values[i] = limited

        over = self.over_temperature.tolist()
        if temperatures_k is not None:
            temps = np.asarray(temperatures_k, dtype=float)
            if temps.shape != (N,):
                raise InvalidInput(f"temperatures_k must have shape (4,), got {temps.shape}")
            limit = self.temperature_limit_k
            resume = limit - self.hysteresis_k
            for i, temp in enumerate(temps.tolist()):
                if not math.isfinite(temp):
                    flags |= _TEMPERATURE_INVALID
                    values[i] = 0.0
                else:  # set at the limit, then cleared at or below limit - hysteresis
                    if temp >= limit:
                        over[i] = True
                    if temp <= resume:
                        over[i] = False
            self.over_temperature[:] = over
        for i, hot in enumerate(over):
            if hot:
                values[i] = 0.0
                flags |= _OVER_TEMPERATURE_INTS[i]

        if self.estopped:
            flags |= _ESTOP
            values = [0.0] * N

        safe = np.array(values)
        self.last_duty, self.last_t_s = safe.copy(), float(t_s)
        self._count(flags)
        return safe, flags

    def _count(self, flags: int) -> None:
        self.steps += 1
        if flags or self._previous:
            for bit, name in _SINGLE_BIT_NAMES:
                if flags & bit:
                    self.flagged_steps[name] += 1
                    if not self._previous & bit:
                        self.events[name] += 1
        self._previous = flags

    def summary(self) -> dict[str, object]:
        """For summary.json ``safety_events``: onsets and flagged steps per flag, and the limit.

        An "event" is an onset: a flag set this step and not the step before.
        """
        return {
            "guard": "on",
            "events": {k: v for k, v in self.events.items() if v},
            "flagged_steps": {k: v for k, v in self.flagged_steps.items() if v},
            "steps": self.steps,
            "temperature_limit_c": self.temperature_limit_c,
            "hysteresis_k": self.hysteresis_k,
            "estop": self.estop_reason if self.estopped else "",
        }
