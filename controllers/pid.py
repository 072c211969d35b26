"""Discrete PI / PID per plane (thesis 4.8): the controllers and their gain presets.

Implements (4.8), u(k) = Kp e(k) + Ki Ts sum_{j<=k} e(j) + Kd (e(k) - e(k-1)) / Ts with Ts = 0.02 s,
one controller per decoupled plane (4.1-4.4, ``controllers.decoupling``), with three changes a lab
controller needs. With a constant reference, a new sample every period, no filter
(``derivative_filter_s=0``) and ``anti_windup="none"`` they reduce to (4.8): the registry's
``pid-thesis``. The anti-windup does not reduce to it while the command saturates: there (4.8)'s
integrator winds up, which is what made the thesis' PID overshoot (Fig 4.10; on the twin's planar
step 11.6 deg, against 0.1 deg with conditional integration: docs/decisions.md 2026-12-20):

* the derivative acts on the (first-order filtered) measurement, not on the error, so a reference
  step gives no derivative kick: D(k) = -Kd (y_f(k) - y_f(k-1)) / dt;
* anti-windup: conditional integration (default: the integrator does not integrate while the output
  is saturated and the error pushes further into saturation) or back-calculation;
* the derivative and its filter advance only when a new sample arrives (``measurement.t_s``
  changed), with dt the time between samples: the cameras run at 5 Hz, the loop at 50 Hz.

Gains are SI: duty per radian of plane angle (kp), per radian-second (ki), duty-seconds per radian
(kd). The thesis works in degrees of plane angle -> duty fraction in [0, 1] (0.1143 duty per degree
saturates a 9 deg error; a percent reading would give at most 6 % duty for a 50 deg error, which
cannot move the tip), so :meth:`PidGains.from_degrees` multiplies by 180/pi.

Tuning lives in :mod:`controllers.tuning` (Ziegler-Nichols open loop, then a closed-loop
Nelder-Mead); ``TWIN_TUNED_GAINS`` below records its result on the twin and the command that
reproduces it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controllers.controller import ControllerFlag
from controllers.decoupling import (
    duty_to_planes,
    measurement_planes,
    planes_to_duty,
    reference_planes,
)
from twin.errors import InvalidParameter
from twin.measurement import Reference, TipMeasurement

__all__ = [
    "DEFAULT_TS_S",
    "ANTI_WINDUP",
    "PidGains",
    "THESIS_GAINS",
    "TWIN_TUNED_GAINS",
    "SURROGATE_GAINS",
    "PlanePid",
    "PidController",
    "temperature_feedforward",
]

DEFAULT_TS_S = 0.02
"""Control period of the thesis rig (xPC Target, 4.8): 0.02 s."""

ANTI_WINDUP = ("conditional", "back-calculation", "none")


@dataclass(frozen=True)
class PidGains:
    """Gains of one plane, SI: kp [1/rad], ki [1/(rad s)], kd [s/rad] (duty per plane angle)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    provenance: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise InvalidParameter(f"PID gain {name} = {v!r}: must be a finite number >= 0")

    @classmethod
    def from_degrees(
        cls, kp_per_deg: float, ki_per_deg_s: float = 0.0, kd_s_per_deg: float = 0.0, **kw: str
    ) -> PidGains:
        """Gains given per degree of plane angle (the thesis' units) -> SI (per radian)."""
        k = 180.0 / math.pi
        return cls(kp_per_deg * k, ki_per_deg_s * k, kd_s_per_deg * k, **kw)

    @property
    def kind(self) -> str:
        """ "pi" when kd = 0, else "pid"."""
        return "pi" if self.kd == 0.0 else "pid"


THESIS_GAINS = PidGains.from_degrees(
    0.1143, 0.02, 0.05, provenance="thesis 4.4.3: Kp 0.1143, Ki 0.02, Kd 0.05 per degree, Ts 0.02 s"
)
"""(4.8) gains of the thesis' simulated PID (the third gain is misprinted as a second Ki)."""

SURROGATE_GAINS: dict[str, PidGains] = {
    "pi": PidGains(kp=3.261, ki=1.482, provenance="tune() on thermal_surrogate_plant"),
    "pid": PidGains(kp=5.394, ki=3.668, kd=1.736, provenance="tune() on thermal_surrogate_plant"),
}
"""The first, provisional presets: ``controllers.tuning.tune(thermal_surrogate_plant(), kind)``
(docs/decisions.md 2026-12-13); the start of the tuning on the twin."""

_TWIN_PROVENANCE = (
    "tune() on the twin's xz plane, 5 Hz held truth, step 45 deg + circle plane, 60 runs from "
    "SURROGATE_GAINS: python -m twin.app.commands.tune --kind {kind} --max-evaluations 60 "
    "(docs/controllers.md, 2026-12-13)"
)

TWIN_TUNED_GAINS: dict[str, PidGains] = {
    # docs/controllers.md: the command, the cost, the camera verification and the comparison
    "pi": PidGains(kp=34.873, ki=9.741, provenance=_TWIN_PROVENANCE.format(kind="pi")),
    "pid": PidGains(
        kp=35.844, ki=7.4747, kd=0.22493, provenance=_TWIN_PROVENANCE.format(kind="pid")
    ),
}
"""The registry's "pi" and "pid" presets, tuned on the twin (per degree: PI Kp 0.609, Ki 0.170;
PID Kp 0.626, Ki 0.130, Kd 0.0039). Reproduce with ``python -m twin.app.commands.tune --kind pi
--max-evaluations 60`` (and ``--kind pid``), about 14 min each on one core."""


class PlanePid:
    """PI/PID of one plane: signed command in [u_min, u_max] from plane reference and measurement.

    Args:
        gains: the plane's gains.
        ts_s: control period [s]; the integrator advances by ``ts_s`` every call.
        derivative_filter_s: time constant of the first-order filter on the measurement that the
            derivative acts on [s]; 0 means unfiltered (then the derivative is exactly (4.8)'s for a
            constant reference).
        anti_windup: "conditional" (default), "back-calculation" or "none".
        tracking_time_s: back-calculation time constant [s]; default sqrt(Ti Td) for a PID, Ti for
            a PI (Astrom and Hagglund).
        u_min, u_max: command limits (the split maps [-1, 1] onto the two duties).
        feedforward: optional u_ff(reference) added to the command (e.g.
            :func:`temperature_feedforward`); None keeps the controller a pure PI/PID.
    """

    def __init__(
        self,
        gains: PidGains,
        ts_s: float = DEFAULT_TS_S,
        derivative_filter_s: float = 0.1,
        anti_windup: str = "conditional",
        tracking_time_s: float | None = None,
        u_min: float = -1.0,
        u_max: float = 1.0,
        feedforward: Callable[[float], float] | None = None,
    ) -> None:
        if not (math.isfinite(ts_s) and ts_s > 0.0):
            raise InvalidParameter(f"ts_s = {ts_s!r}: must be a finite period > 0 s")
        if not (math.isfinite(derivative_filter_s) and derivative_filter_s >= 0.0):
            raise InvalidParameter(f"derivative_filter_s = {derivative_filter_s!r}: must be >= 0 s")
        if anti_windup not in ANTI_WINDUP:
            raise InvalidParameter(
                f"anti_windup = {anti_windup!r}; expected one of {', '.join(ANTI_WINDUP)}"
            )
        if not u_min < u_max:
            raise InvalidParameter(f"u_min = {u_min!r} must be below u_max = {u_max!r}")
        if tracking_time_s is None:
            ti = gains.kp / gains.ki if gains.ki > 0 else math.inf
            td = gains.kd / gains.kp if gains.kp > 0 else 0.0
            tracking_time_s = math.sqrt(ti * td) if td > 0 else ti
        if not tracking_time_s > 0.0:
            raise InvalidParameter(f"tracking_time_s = {tracking_time_s!r}: must be > 0 s")
        self.gains = gains
        self.ts_s = float(ts_s)
        self.derivative_filter_s = float(derivative_filter_s)
        self.anti_windup = anti_windup
        self.tracking_time_s = float(tracking_time_s)
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.feedforward = feedforward
        self.reset()

    def reset(self, u0: float | None = None) -> None:
        """Clear the state (integrator 0, no previous sample, output 0).

        Args:
            u0: None for a cold start, exactly (4.8) from zero state. A number asks for a bumpless
                start: the first valid update outputs ``u0`` (clipped to the limits) exactly, the
                integrator being set to u0 - P - D - FF of that update. Either way the derivative
                filter starts at the first measurement, so there is no kick from a stale sample.
        """
        self.integral = 0.0
        self.derivative = 0.0
        self.y_filtered: float | None = None
        self.t_sample_s: float | None = None
        self._pending_u0: float | None = None
        self.u = 0.0
        if u0 is not None:
            self.u = float(np.clip(u0, self.u_min, self.u_max))
            self._pending_u0 = self.u
        self.flags = ControllerFlag.NOT_MEASURED_YET

    def update(self, r: float, y: float, t_sample_s: float, valid: bool = True) -> float:
        """One control period: the signed plane command.

        Args:
            r: plane reference [rad].
            y: measured plane angle [rad] (ignored when ``valid`` is False).
            t_sample_s: time stamp of the measurement [s]; a repeated stamp is the same sample.
            valid: False holds the last command and freezes the integrator (flags say so).
        """
        g = self.gains
        if not valid or not (math.isfinite(y) and math.isfinite(r)):
            self.flags = ControllerFlag.HOLD_INVALID | ControllerFlag.INTEGRATOR_FROZEN
            if self.y_filtered is None:
                self.flags |= ControllerFlag.NOT_MEASURED_YET
            return self.u
        flags = ControllerFlag.NONE
        if self.y_filtered is None or self.t_sample_s is None:
            self.y_filtered, self.t_sample_s, self.derivative = y, t_sample_s, 0.0
        elif t_sample_s > self.t_sample_s:
            dt = t_sample_s - self.t_sample_s
            alpha = dt / (self.derivative_filter_s + dt)
            y_new = self.y_filtered + alpha * (y - self.y_filtered)
            self.derivative = -g.kd * (y_new - self.y_filtered) / dt
            self.y_filtered, self.t_sample_s = y_new, t_sample_s
        e = r - y
        p = g.kp * e
        ff = 0.0 if self.feedforward is None else float(self.feedforward(r))
        if self._pending_u0 is not None:
            self.integral = self._pending_u0 - p - self.derivative - ff
            self._pending_u0 = None
            flags |= ControllerFlag.INTEGRATOR_FROZEN
        else:
            candidate = self.integral + g.ki * self.ts_s * e
            v = p + candidate + self.derivative + ff
            pushing_up = v > self.u_max and e > 0.0
            pushing_down = v < self.u_min and e < 0.0
            if self.anti_windup == "conditional" and (pushing_up or pushing_down):
                flags |= ControllerFlag.INTEGRATOR_FROZEN
            else:
                self.integral = candidate
        v = p + self.integral + self.derivative + ff
        u = min(max(v, self.u_min), self.u_max)
        if u != v:
            flags |= ControllerFlag.SATURATED
            if self.anti_windup == "back-calculation":
                self.integral += (self.ts_s / self.tracking_time_s) * (u - v)
        self.u, self.flags = u, flags
        return u


class PidController:
    """Decoupled PI/PID of the catheter (Fig 4.1): one :class:`PlanePid` per plane, then the split.

    Implements the :class:`controllers.controller.Controller` protocol. ``flags`` holds the
    :class:`ControllerFlag` word of the last update (OR of both planes).

    Args:
        gains: one :class:`PidGains` for both planes, or a pair (xz, yz).
        name: registry name written to the run summary.
        initial_duty: duties to start from bumplessly after :meth:`reset` (default None: a cold
            start from zero state, exactly (4.8)).
        **plane_options: passed to each :class:`PlanePid` (ts_s, derivative_filter_s, anti_windup,
            tracking_time_s, feedforward).
    """

    def __init__(
        self,
        gains: PidGains | tuple[PidGains, PidGains],
        name: str = "pid",
        initial_duty: NDArray[np.float64] | None = None,
        **plane_options: object,
    ) -> None:
        pair = (gains, gains) if isinstance(gains, PidGains) else tuple(gains)
        if len(pair) != 2 or not all(isinstance(g, PidGains) for g in pair):
            raise InvalidParameter(f"gains must be PidGains or a pair (xz, yz), got {gains!r}")
        self.name = name
        self.planes = (PlanePid(pair[0], **plane_options), PlanePid(pair[1], **plane_options))  # type: ignore[arg-type]
        self.initial_duty = None if initial_duty is None else np.asarray(initial_duty, float)
        self.reset()

    def reset(self) -> None:
        """Forget the state; with ``initial_duty`` the first update outputs it (bumpless)."""
        u0: tuple[float | None, float | None] = (None, None)
        if self.initial_duty is not None:
            u0 = duty_to_planes(self.initial_duty)
        for plane, u in zip(self.planes, u0, strict=True):
            plane.reset(u)
        self.flags = int(ControllerFlag.NOT_MEASURED_YET)

    def update(
        self, t_s: float, measurement: TipMeasurement, reference: Reference
    ) -> NDArray[np.float64]:
        """Duties (xz+, xz-, yz+, yz-) from (4.3)/(4.4) errors, (4.8) per plane and the split."""
        refs = reference_planes(reference)
        ys = measurement_planes(measurement) if measurement.valid else (0.0, 0.0)
        u = [
            plane.update(r, y, measurement.t_s, measurement.valid)
            for plane, r, y in zip(self.planes, refs, ys, strict=True)
        ]
        self.flags = int(self.planes[0].flags | self.planes[1].flags)
        return planes_to_duty(u[0], u[1])


def temperature_feedforward(
    rise_for_angle_k: Callable[[float], float], full_duty_rise_k: float = 78.0
) -> Callable[[float], float]:
    """Feed-forward u_ff = T_needed / c on the active tendon of a plane (4.5, c = 78 K).

    Args:
        rise_for_angle_k: steady temperature rise above ambient [K] that holds a plane angle [rad]
            (|angle|; e.g. from an identified static map).
        full_duty_rise_k: c, the steady rise at 100 % duty [K].

    Returns:
        u_ff(r): signed command, sign of r, magnitude min(T_needed(|r|)/c, 1).
    """
    if not full_duty_rise_k > 0.0:
        raise InvalidParameter(f"full_duty_rise_k = {full_duty_rise_k!r}: must be > 0 K")

    def u_ff(r: float) -> float:
        return math.copysign(min(max(rise_for_angle_k(abs(r)), 0.0) / full_duty_rise_k, 1.0), r)

    return u_ff
