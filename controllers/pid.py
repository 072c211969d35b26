"""Discrete PI / PID per plane (thesis 4.8) and a reproducible tuning method.

Implements (4.8), u(k) = Kp e(k) + Ki Ts sum_{j<=k} e(j) + Kd (e(k) - e(k-1)) / Ts with Ts = 0.02 s,
one controller per decoupled plane (4.1-4.4, ``controllers.decoupling``), with three changes a lab
controller needs and that reduce to (4.8) for a constant reference and an unfiltered measurement:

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

Tuning (:func:`tune`): the thesis "Ziegler-Nichols open loop" followed by a deterministic local
optimisation. (1) An open-loop step test on any plane plant identifies a first-order-plus-dead-time
model by least squares (:func:`identify_fopdt`); (2) the Ziegler-Nichols reaction-curve rules give
the initial gains (:func:`ziegler_nichols`); (3) Nelder-Mead on the log-gains minimises a
closed-loop step cost (ITAE plus overshoot and effort penalties) measured on the same plant with
this module's controller, saturation and anti-windup included (:func:`optimise_gains`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from controllers.controller import ControllerFlag
from controllers.decoupling import duty_to_planes, planes_to_duty, reference_planes
from twin.errors import InvalidInput, InvalidParameter
from twin.kinematics import plane_angles
from twin.measurement import Reference, TipMeasurement
from twin.params import ThermalParams

__all__ = [
    "DEFAULT_TS_S",
    "ANTI_WINDUP",
    "PidGains",
    "THESIS_GAINS",
    "TWIN_TUNED_GAINS",
    "PlanePid",
    "PidController",
    "temperature_feedforward",
    "DutyStep",
    "plane_plant",
    "Fopdt",
    "identify_fopdt",
    "ziegler_nichols",
    "ClosedLoopStep",
    "simulate_step",
    "max_sensitivity",
    "TuningCost",
    "optimise_gains",
    "TuningResult",
    "tune",
    "thermal_surrogate_plant",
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

TWIN_TUNED_GAINS: dict[str, PidGains] = {
    # Provisional: tune(thermal_surrogate_plant(ThermalParams()), kind=...) with the defaults below
    # (docs/decisions.md 2026-12-13). Replace by the same tune() run against the twin's plane plant.
    "pi": PidGains(kp=3.261, ki=1.482, provenance="provisional: tune() on thermal_surrogate_plant"),
    "pid": PidGains(
        kp=5.394, ki=3.668, kd=1.736, provenance="provisional: tune() on thermal_surrogate_plant"
    ),
}
"""Slots for the twin-tuned "pi" and "pid" presets of the registry."""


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
        if measurement.valid:
            xz, yz = plane_angles(measurement.theta_rad, measurement.phi_rad)
            ys = (float(xz), float(yz))
        else:
            ys = (0.0, 0.0)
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


# ----------------------------------------------------------------------------------------- tuning

PlaneStep = Callable[[float], float]
"""Apply a signed plane command for one control period, return the plane angle measured at its end
[rad]."""
PlantFactory = Callable[[], PlaneStep]
"""A fresh plant at rest (every experiment of the tuning starts from one)."""


@dataclass(frozen=True)
class Fopdt:
    """First-order plus dead time model y = K du (1 - exp(-(t - L)/T)) for t > L."""

    gain: float
    time_constant_s: float
    dead_time_s: float
    rms_residual: float = 0.0

    def step_response(self, t_s: NDArray[np.float64], du: float) -> NDArray[np.float64]:
        """Response to a step ``du`` at t = 0."""
        tt = np.clip(np.asarray(t_s, float) - self.dead_time_s, 0.0, None)
        return self.gain * du * -np.expm1(-tt / self.time_constant_s)


DutyStep = Callable[[NDArray[np.float64]], TipMeasurement]
"""Apply four duties (xz+, xz-, yz+, yz-) for one control period, return the tip measurement."""


def plane_plant(make_duty_step: Callable[[], DutyStep], plane: str = "xz") -> PlantFactory:
    """Adapt a four-duty plant (the twin, the rig) to the one-plane plant that tuning needs.

    Args:
        make_duty_step: returns a fresh plant at rest as a :data:`DutyStep` (e.g. resets the twin
            and returns ``lambda duty: <step the twin with duty, measure>``).
        plane: "xz" or "yz"; the other plane's tendons stay off.

    Returns:
        A :data:`PlantFactory`: the plane command goes through the split, the plane angle
        (4.1/4.2) of the measurement comes back; an invalid measurement repeats the last angle.
    """
    if plane not in ("xz", "yz"):
        raise InvalidParameter(f"plane = {plane!r}; expected 'xz' or 'yz'")
    index = 0 if plane == "xz" else 1

    def factory() -> PlaneStep:
        step4 = make_duty_step()
        last = 0.0

        def step(u: float) -> float:
            nonlocal last
            duty = planes_to_duty(u, 0.0) if index == 0 else planes_to_duty(0.0, u)
            m = step4(duty)
            if m.valid:
                last = float(plane_angles(m.theta_rad, m.phi_rad)[index])
            return last

        return step

    return factory


def _run_open_loop(
    plant_factory: PlantFactory, commands: NDArray[np.float64]
) -> NDArray[np.float64]:
    step = plant_factory()
    return np.array([step(float(u)) for u in commands])


def identify_fopdt(
    plant_factory: PlantFactory,
    step_command: float = 0.5,
    initial_command: float = 0.0,
    settle_s: float = 0.0,
    duration_s: float = 60.0,
    ts_s: float = DEFAULT_TS_S,
) -> Fopdt:
    """Open-loop step test and least-squares FOPDT fit (the thesis' Ziegler-Nichols open loop).

    The plant runs ``settle_s`` at ``initial_command``, then ``duration_s`` at ``step_command``;
    sample k of the step is taken at t = (k + 1) ts. Initial guess by the two-point method
    (28.3 % and 63.2 % times), then ``scipy.optimize.least_squares`` on (K, T, L).
    """
    n_settle, n = round(settle_s / ts_s), round(duration_s / ts_s)
    if n < 10:
        raise InvalidInput(f"duration_s = {duration_s!r} gives {n} samples; need at least 10")
    du = step_command - initial_command
    if du == 0.0:
        raise InvalidInput("step_command equals initial_command: no step to identify")
    cmds = np.concatenate([np.full(n_settle, initial_command), np.full(n, step_command)])
    y_all = _run_open_loop(plant_factory, cmds)
    y0 = y_all[n_settle - 1] if n_settle > 0 else 0.0
    y = y_all[n_settle:] - y0
    t = (np.arange(n, dtype=np.float64) + 1.0) * ts_s
    k0 = y[-1] / du
    if not (math.isfinite(k0) and k0 != 0.0):
        raise InvalidInput(f"the plant did not respond to the step (final change {y[-1]!r})")
    frac = y / y[-1]
    t28 = t[np.argmax(frac >= 0.283)]
    t63 = t[np.argmax(frac >= 0.632)]
    tau0 = max(1.5 * (t63 - t28), ts_s)
    dead0 = max(t63 - tau0, 0.0)

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return Fopdt(x[0], x[1], x[2]).step_response(t, du) - y

    fit = least_squares(
        residual,
        x0=[k0, tau0, dead0],
        bounds=([-np.inf, ts_s / 10, 0.0], [np.inf, np.inf, duration_s]),
        x_scale=[abs(k0), tau0, max(dead0, ts_s)],
    )
    gain, tau, dead = (float(v) for v in fit.x)
    return Fopdt(gain, tau, dead, float(np.sqrt(np.mean(fit.fun**2))))


def ziegler_nichols(model: Fopdt, kind: str = "pi", ts_s: float = DEFAULT_TS_S) -> PidGains:
    """Ziegler-Nichols reaction-curve rules (1942) on an FOPDT model.

    PI: Kp = 0.9 T/(K L), Ti = 3.33 L; PID: Kp = 1.2 T/(K L), Ti = 2 L, Td = 0.5 L; ki = Kp/Ti,
    kd = Kp Td. L is floored at one control period (the loop's own delay).
    """
    if kind not in ("pi", "pid"):
        raise InvalidParameter(f"kind = {kind!r}; expected 'pi' or 'pid'")
    dead = max(model.dead_time_s, ts_s)
    k = abs(model.gain)
    if kind == "pi":
        kp = 0.9 * model.time_constant_s / (k * dead)
        return PidGains(kp, kp / (dead / 0.3), 0.0, provenance="Ziegler-Nichols open loop, PI")
    kp = 1.2 * model.time_constant_s / (k * dead)
    return PidGains(kp, kp / (2.0 * dead), kp * 0.5 * dead, provenance="Ziegler-Nichols, PID")


@dataclass(frozen=True)
class ClosedLoopStep:
    """A closed-loop step response and its figures (angles in rad, times in s)."""

    t_s: NDArray[np.float64]
    y: NDArray[np.float64]
    u: NDArray[np.float64]
    itae: float
    overshoot: float
    final_error: float
    effort: float


def simulate_step(
    plant_factory: PlantFactory,
    gains: PidGains,
    reference_rad: float,
    duration_s: float = 60.0,
    ts_s: float = DEFAULT_TS_S,
    **plane_options: object,
) -> ClosedLoopStep:
    """Closed-loop step 0 -> ``reference_rad`` of one plane with :class:`PlanePid`.

    The measurement y(k) is what the plant returned at the end of the previous period (one sample of
    loop delay, as on the rig). ITAE = sum t |e| ts / |r|; overshoot = max(0, max(y/r) - 1);
    effort = mean |u|; final error = mean e over the last 5 % of the run, over r.
    """
    ctrl = PlanePid(gains, ts_s=ts_s, **plane_options)  # type: ignore[arg-type]
    step = plant_factory()
    n = round(duration_s / ts_s)
    t = np.arange(n, dtype=np.float64) * ts_s
    y, u = np.empty(n), np.empty(n)
    y_meas = step(0.0)
    for k in range(n):
        y[k] = y_meas
        u[k] = ctrl.update(reference_rad, y_meas, t[k])
        y_meas = step(u[k])
    e = (reference_rad - y) / abs(reference_rad)
    tail = max(n // 20, 1)
    return ClosedLoopStep(
        t_s=t,
        y=y,
        u=u,
        itae=float(np.sum(t * np.abs(e)) * ts_s),
        overshoot=float(max(0.0, np.max(y / reference_rad) - 1.0)),
        final_error=float(np.mean(e[-tail:])),
        effort=float(np.mean(np.abs(u))),
    )


def max_sensitivity(
    model: Fopdt,
    gains: PidGains,
    ts_s: float = DEFAULT_TS_S,
    derivative_filter_s: float = 0.1,
) -> float:
    """Ms = max_w |1 / (1 + C(jw) G(jw))| of the loop on the FOPDT model (robustness measure).

    G = K e^{-jw(L + 1.5 ts)} / (1 + jw T): the identified plant plus the loop's one-sample
    measurement delay and half a sample of zero-order hold. C = kp + ki/(jw) + kd jw/(1 + jw Tf)
    (the feedback path: derivative on the filtered measurement). Ms <= 1.7 keeps a gain margin
    >= 2.4 and a phase margin >= 34 deg; larger values mean a loop close to oscillation.
    """
    delay = model.dead_time_s + 1.5 * ts_s
    w = np.logspace(-4.0, np.log10(math.pi / ts_s), 4000) / 1.0
    jw = 1j * w
    plant = abs(model.gain) * np.exp(-jw * delay) / (1.0 + jw * model.time_constant_s)
    ctrl = gains.kp + gains.ki / jw + gains.kd * jw / (1.0 + jw * derivative_filter_s)
    return float(np.max(np.abs(1.0 / (1.0 + ctrl * plant))))


@dataclass(frozen=True)
class TuningCost:
    """Closed-loop step cost: ITAE + overshoot_weight overshoot^2 + effort_weight mean|u|, plus
    sensitivity_weight (Ms - max_sensitivity)^2 when the FOPDT model's Ms exceeds the bound.

    The Ms bound is what keeps the optimum from the high-gain, near-bang-bang answer that a
    noise-free simulation rewards (measured on the thermal surrogate: kp > 100 /rad unbounded).
    None disables it (pure performance, e.g. to compare with ITAE tables).
    """

    overshoot_weight: float = 1000.0
    effort_weight: float = 0.0
    max_sensitivity: float | None = 1.7
    sensitivity_weight: float = 1000.0

    def __call__(self, res: ClosedLoopStep, ms: float | None = None) -> float:
        cost = res.itae + self.overshoot_weight * res.overshoot**2 + self.effort_weight * res.effort
        if self.max_sensitivity is not None and ms is not None:
            cost += self.sensitivity_weight * max(0.0, ms - self.max_sensitivity) ** 2
        return float(cost)


def _evaluate(
    plant_factory: PlantFactory,
    gains: PidGains,
    reference_rad: float,
    duration_s: float,
    ts_s: float,
    cost: TuningCost,
    model: Fopdt | None,
    plane_options: dict[str, object],
) -> float:
    res = simulate_step(plant_factory, gains, reference_rad, duration_s, ts_s, **plane_options)
    ms = None
    if model is not None and cost.max_sensitivity is not None:
        tf = float(plane_options.get("derivative_filter_s", 0.1))  # type: ignore[arg-type]
        ms = max_sensitivity(model, gains, ts_s, tf)
    return cost(res, ms)


def optimise_gains(
    plant_factory: PlantFactory,
    initial: PidGains,
    reference_rad: float,
    duration_s: float = 60.0,
    cost: TuningCost | None = None,
    model: Fopdt | None = None,
    max_evaluations: int = 150,
    ts_s: float = DEFAULT_TS_S,
    **plane_options: object,
) -> tuple[PidGains, float, int]:
    """Nelder-Mead on log(kp, ki[, kd]) minimising :class:`TuningCost` of closed-loop steps.

    Deterministic (no randomness), so the same plant gives the same gains. The first simplex
    divides each gain by e^0.5 (Ziegler-Nichols is aggressive: quarter decay). The Ms bound needs
    ``model`` (without one it is not applied). Returns (gains, cost, evaluations). A PI initial
    guess (kd = 0) stays a PI.
    """
    cost = cost or TuningCost()
    use_kd = initial.kd > 0.0
    x0 = np.log([initial.kp, max(initial.ki, 1e-9)] + ([initial.kd] if use_kd else []))

    def gains_of(x: NDArray[np.float64]) -> PidGains:
        kd = float(np.exp(x[2])) if use_kd else 0.0
        return PidGains(float(np.exp(x[0])), float(np.exp(x[1])), kd)

    def objective(x: NDArray[np.float64]) -> float:
        return _evaluate(
            plant_factory, gains_of(x), reference_rad, duration_s, ts_s, cost, model, plane_options
        )

    simplex = np.vstack([x0, x0 - 0.5 * np.eye(len(x0))])
    opt = minimize(
        objective,
        x0,
        method="Nelder-Mead",
        options={
            "maxfev": max_evaluations,
            "xatol": 1e-3,
            "fatol": 1e-4,
            "initial_simplex": simplex,
        },
    )
    best = gains_of(opt.x)
    return (
        PidGains(best.kp, best.ki, best.kd, provenance="tune(): ZN open loop + Nelder-Mead"),
        float(opt.fun),
        int(opt.nfev),
    )


@dataclass(frozen=True)
class TuningResult:
    """Everything :func:`tune` found, for docs/decisions.md and reproduction."""

    gains: PidGains
    cost: float
    model: Fopdt
    initial_gains: PidGains
    initial_cost: float
    evaluations: int
    max_sensitivity: float


def tune(
    plant_factory: PlantFactory,
    kind: str = "pi",
    step_command: float = 0.6,
    initial_command: float = 0.0,
    reference_rad: float = math.radians(50.0),
    identify_s: float = 90.0,
    duration_s: float = 60.0,
    cost: TuningCost | None = None,
    max_evaluations: int = 150,
    ts_s: float = DEFAULT_TS_S,
    **plane_options: object,
) -> TuningResult:
    """The tuning method: FOPDT step test -> Ziegler-Nichols -> closed-loop Nelder-Mead.

    Args:
        plant_factory: fresh plane plants (see :data:`PlantFactory`); for the twin, one plane driven
            through the split with the other plane's tendons off.
        kind: "pi" or "pid".
        step_command, initial_command: open-loop identification step (signed plane command).
        reference_rad: closed-loop step the cost is measured on.
        identify_s, duration_s: lengths of the open-loop and closed-loop experiments [s].
        cost: the :class:`TuningCost` (default: ITAE, overshoot penalty, Ms <= 1.7).
        max_evaluations: closed-loop runs allowed to Nelder-Mead.
        **plane_options: :class:`PlanePid` options used in every closed-loop run (anti-windup,
            derivative filter); use the same ones in the controller you deploy.
    """
    cost = cost or TuningCost()
    model = identify_fopdt(
        plant_factory, step_command, initial_command, duration_s=identify_s, ts_s=ts_s
    )
    init = ziegler_nichols(model, kind, ts_s)
    opts = dict(plane_options)
    init_cost = _evaluate(plant_factory, init, reference_rad, duration_s, ts_s, cost, model, opts)
    gains, best, nfev = optimise_gains(
        plant_factory, init, reference_rad, duration_s, cost, model, max_evaluations, ts_s, **opts
    )
    tf = float(opts.get("derivative_filter_s", 0.1))  # type: ignore[arg-type]
    ms = max_sensitivity(model, gains, ts_s, tf)
    return TuningResult(gains, best, model, init, init_cost, nfev + 1, ms)


def thermal_surrogate_plant(
    thermal: ThermalParams | None = None,
    deg_per_k: float = 1.63,
    deadband_k: float = 17.0,
    ts_s: float = DEFAULT_TS_S,
) -> PlantFactory:
    """A cheap plane plant for provisional gains: (2.22) per tendon, a static angle map, the split.

    Each tendon's rise T = g1 j/(tau1 s + 1) + g2 j/(tau2 s + 1) with j = u i_max^2 (exact
    zero-order-hold discretisation); plane angle = m(T+) - m(T-) with
    m(T) = deg_per_k max(T - deadband_k, 0) in degrees. The defaults are the straight-line fit of
    the 200-neuron HRNN antagonistic curve of equations.md 2 (21.3 deg at 54 C, 70.3 deg at 84 C,
    ambient 24 C). No hysteresis, no residual bend: the twin will differ, hence "provisional".
    """
    th = thermal or ThermalParams()
    j_max = th.max_current_a**2
    gains = np.array([th.gain_fast_k_a2, th.gain_slow_k_a2])
    decay = np.exp(-ts_s / np.array([th.time_constant_fast_s, th.time_constant_slow_s]))

    def factory() -> PlaneStep:
        state = np.zeros((2, 2))  # (tendon +/-, lag fast/slow)

        def step(u: float) -> float:
            nonlocal state
            j = np.array([max(u, 0.0), max(-u, 0.0)])[:, None] * j_max
            state = decay * state + (1.0 - decay) * gains * j
            rise = state.sum(axis=1)
            angle = deg_per_k * np.clip(rise - deadband_k, 0.0, None)
            return math.radians(float(angle[0] - angle[1]))

        return step

    return factory
