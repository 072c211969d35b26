"""A reproducible tuning method for the PI/PID of :mod:`controllers.pid`, on any plane plant.

The thesis tuned by "Ziegler-Nichols open loop"; this module does that and then improves it:

1. an open-loop step test on a plane plant identifies a first-order-plus-dead-time model by least
   squares (:func:`identify_fopdt`);
2. the Ziegler-Nichols reaction-curve rules give the initial gains (:func:`ziegler_nichols`);
3. Nelder-Mead on the log-gains minimises a closed-loop step cost (ITAE plus overshoot and
   robustness penalties) measured on the same plant with :class:`controllers.pid.PlanePid`,
   saturation and anti-windup included (:func:`optimise_gains`).

A plane plant is any :data:`PlantFactory`; :func:`plane_plant` adapts a four-duty plant (the twin,
the rig) to one plane. The closed-loop experiments can sample and hold the measurement
(``sample_period_s``) as the 5 Hz cameras do, with the sample's own time stamp, so the derivative
sees what it sees on the rig. This module never imports the simulator: the twin's plant is built in
``twin/app/tuning.py`` (``catheter-twin tune``), which passes it in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from controllers.decoupling import planes_to_duty
from controllers.pid import DEFAULT_TS_S, PidGains, PlanePid
from twin.errors import InvalidInput, InvalidParameter
from twin.kinematics import plane_angles
from twin.measurement import TipMeasurement
from twin.params import ThermalParams

__all__ = [
    "PlaneStep",
    "PlantFactory",
    "DutyStep",
    "plane_plant",
    "Fopdt",
    "identify_fopdt",
    "ziegler_nichols",
    "imc_gains",
    "ClosedLoopStep",
    "simulate_step",
    "sine_reference",
    "simulate_tracking",
    "TrackingTask",
    "max_sensitivity",
    "TuningCost",
    "optimise_gains",
    "TuningResult",
    "tune",
    "thermal_surrogate_plant",
    "PlaneFeedForwardLike",
    "feedforward_in_the_loop",
]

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


def imc_gains(
    model: Fopdt,
    kind: str = "pi",
    closed_loop_time_s: float = 3.0,
    ts_s: float = DEFAULT_TS_S,
    extra_delay_s: float = 0.0,
) -> PidGains:
    """IMC (lambda) rules on an FOPDT model (Rivera, Morari and Skogestad 1986).

    With the effective delay L' = L + 1.5 ts + ``extra_delay_s`` (the loop's sample delay, hold and
    sensor) and the desired closed-loop time constant lambda: PI Kp = T/(K (lambda + L')),
    Ti = T; PID Kp = (T + L'/2)/(K (lambda + L'/2)), Ti = T + L'/2, Td = T L'/(2 T + L').
    Unlike Ziegler-Nichols it stays finite for a plant that responds at once (L = 0).
    """
    if kind not in ("pi", "pid"):
        raise InvalidParameter(f"kind = {kind!r}; expected 'pi' or 'pid'")
    if not closed_loop_time_s > 0.0:
        raise InvalidParameter(f"closed_loop_time_s = {closed_loop_time_s!r}: must be > 0 s")
    dead = model.dead_time_s + 1.5 * ts_s + extra_delay_s
    k, tau, lam = abs(model.gain), model.time_constant_s, closed_loop_time_s
    if kind == "pi":
        kp = tau / (k * (lam + dead))
        return PidGains(kp, kp / tau, 0.0, provenance=f"IMC PI, lambda {lam:g} s")
    kp = (tau + dead / 2) / (k * (lam + dead / 2))
    ti, td = tau + dead / 2, tau * dead / (2 * tau + dead)
    return PidGains(kp, kp / ti, kp * td, provenance=f"IMC PID, lambda {lam:g} s")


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
    chatter: float = 0.0


def simulate_step(
    plant_factory: PlantFactory,
    gains: PidGains,
    reference_rad: float,
    duration_s: float = 60.0,
    ts_s: float = DEFAULT_TS_S,
    sample_period_s: float | None = None,
    **plane_options: object,
) -> ClosedLoopStep:
    """Closed-loop step 0 -> ``reference_rad`` of one plane with :class:`PlanePid`.

    The measurement y(k) is what the plant returned at the end of the previous period (one sample of
    loop delay, as on the rig). With ``sample_period_s`` (e.g. 0.2 s for 5 Hz cameras) a new sample
    is taken only every that long and held in between, stamped with its own time (the controller's
    derivative advances per sample, as with ``TipMeasurement.t_s``). ITAE = sum t |e| ts / |r|;
    overshoot = max(0, max(y/r) - 1); effort = mean |u|; chatter = mean |u(k) - u(k-1)|; final
    error = mean e over the last 5 % of the run, over r. Errors are of the plant's output, not of
    the held sample.
    """
    if sample_period_s is not None and not sample_period_s >= ts_s:
        raise InvalidParameter(
            f"sample_period_s = {sample_period_s!r}: must be None or >= the period {ts_s} s"
        )
    ctrl = PlanePid(gains, ts_s=ts_s, **plane_options)  # type: ignore[arg-type]
    step = plant_factory()
    n = round(duration_s / ts_s)
    t = np.arange(n, dtype=np.float64) * ts_s
    y, u = np.empty(n), np.empty(n)
    y_plant = step(0.0)
    y_held, t_held, next_sample = y_plant, 0.0, 0.0
    for k in range(n):
        y[k] = y_plant
        if sample_period_s is None:
            y_held, t_held = y_plant, t[k]
        elif t[k] >= next_sample - 1e-9:
            y_held, t_held = y_plant, t[k]
            next_sample += sample_period_s
        u[k] = ctrl.update(reference_rad, y_held, t_held)
        y_plant = step(u[k])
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
        chatter=float(np.mean(np.abs(np.diff(u)))) if n > 1 else 0.0,
    )


def sine_reference(amplitude_rad: float, period_s: float) -> Callable[[float], float]:
    """r(t) = amplitude sin(2 pi t / period): one plane of the thesis circle (Fig 4.18), whose
    plane references are theta sin(phi(t)) and theta cos(phi(t)) with phi ramped at a constant rate;
    it crosses zero twice per period, where the pair hands over (slack, deadband, hysteresis)."""
    return lambda t: amplitude_rad * math.sin(2.0 * math.pi * t / period_s)


def simulate_tracking(
    plant_factory: PlantFactory,
    gains: PidGains,
    reference: Callable[[float], float],
    duration_s: float,
    ts_s: float = DEFAULT_TS_S,
    sample_period_s: float | None = None,
    **plane_options: object,
) -> float:
    """RMS tracking error [rad] of one plane following ``reference(t)`` from rest, closed loop.

    Same loop as :func:`simulate_step` (one period of loop delay, optional sample-and-hold).
    """
    ctrl = PlanePid(gains, ts_s=ts_s, **plane_options)  # type: ignore[arg-type]
    step = plant_factory()
    n = round(duration_s / ts_s)
    y_plant = step(0.0)
    y_held, t_held, next_sample = y_plant, 0.0, 0.0
    sq = 0.0
    for k in range(n):
        t = k * ts_s
        r = reference(t)
        sq += (r - y_plant) ** 2
        if sample_period_s is None:
            y_held, t_held = y_plant, t
        elif t >= next_sample - 1e-9:
            y_held, t_held = y_plant, t
            next_sample += sample_period_s
        y_plant = step(ctrl.update(r, y_held, t_held))
    return math.sqrt(sq / max(n, 1))


@dataclass(frozen=True)
class TrackingTask:
    """A tracking experiment added to the tuning cost: weight * RMS error / scale.

    Attributes:
        reference: r(t) [rad] (e.g. :func:`sine_reference`).
        duration_s: run length [s].
        scale_rad: error normalisation (the amplitude) [rad].
        weight: cost per unit of relative RMS error.
    """

    reference: Callable[[float], float]
    duration_s: float
    scale_rad: float
    weight: float = 2000.0


def max_sensitivity(
    model: Fopdt,
    gains: PidGains,
    ts_s: float = DEFAULT_TS_S,
    derivative_filter_s: float = 0.1,
    extra_delay_s: float = 0.0,
) -> float:
    """Ms = max_w |1 / (1 + C(jw) G(jw))| of the loop on the FOPDT model (robustness measure).

    G = K e^{-jw(L + 1.5 ts)} / (1 + jw T): the identified plant plus the loop's one-sample
    measurement delay and half a sample of zero-order hold. C = kp + ki/(jw) + kd jw/(1 + jw Tf)
    (the feedback path: derivative on the filtered measurement). ``extra_delay_s`` adds a delay
    (half the sample period of a sample-and-hold sensor). Ms <= 1.7 keeps a gain margin >= 2.4
    and a phase margin >= 34 deg; larger values mean a loop close to oscillation. An unstable
    loop (the unwrapped phase of C G below -180 deg at a gain crossover: the Nyquist curve
    encircles -1) gives ``inf``: its |S| on the axis says nothing about robustness.
    """
    delay = model.dead_time_s + 1.5 * ts_s + extra_delay_s
    w = np.logspace(-4.0, np.log10(math.pi / ts_s), 4000) / 1.0
    jw = 1j * w
    plant = abs(model.gain) * np.exp(-jw * delay) / (1.0 + jw * model.time_constant_s)
    ctrl = gains.kp + gains.ki / jw + gains.kd * jw / (1.0 + jw * derivative_filter_s)
    loop = ctrl * plant
    magnitude = np.abs(loop)
    phase = np.unwrap(np.angle(loop))
    crossings = np.nonzero(np.diff(np.sign(magnitude - 1.0)) != 0)[0]
    if np.any(phase[crossings] < -math.pi) or np.any(phase[crossings + 1] < -math.pi):
        return math.inf
    return float(np.max(np.abs(1.0 / (1.0 + loop))))


@dataclass(frozen=True)
class TuningCost:
    """Closed-loop step cost: ITAE + overshoot_weight overshoot^2 + effort_weight mean|u|
    + chatter_weight mean|du|, plus sensitivity_weight (Ms - max_sensitivity)^2 when the FOPDT
    model's Ms exceeds the bound (an unstable model loop costs 1e6).

    The Ms bound is what keeps the optimum from the high-gain, near-bang-bang answer that a
    noise-free simulation rewards (measured on the thermal surrogate: kp > 100 /rad unbounded).
    None disables it (pure performance, e.g. to compare with ITAE tables).
    """

    overshoot_weight: float = 1000.0
    effort_weight: float = 0.0
    max_sensitivity: float | None = 1.7
    sensitivity_weight: float = 1000.0
    chatter_weight: float = 0.0

    def __call__(self, res: ClosedLoopStep, ms: float | None = None) -> float:
        cost = res.itae + self.overshoot_weight * res.overshoot**2 + self.effort_weight * res.effort
        cost += self.chatter_weight * res.chatter
        if self.max_sensitivity is not None and ms is not None:
            excess = ms - self.max_sensitivity
            cost += (
                1e6
                if not math.isfinite(excess)
                else self.sensitivity_weight * max(0.0, excess) ** 2
            )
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
    sample_period_s: float | None = None,
    tracking: TrackingTask | None = None,
) -> float:
    res = simulate_step(
        plant_factory, gains, reference_rad, duration_s, ts_s, sample_period_s, **plane_options
    )
    ms = None
    if model is not None and cost.max_sensitivity is not None:
        ms = _ms(model, gains, ts_s, plane_options, sample_period_s)
    total = cost(res, ms)
    if tracking is not None:
        rms = simulate_tracking(
            plant_factory,
            gains,
            tracking.reference,
            tracking.duration_s,
            ts_s,
            sample_period_s,
            **plane_options,
        )
        total += tracking.weight * rms / abs(tracking.scale_rad)
    return total


def _ms(
    model: Fopdt,
    gains: PidGains,
    ts_s: float,
    plane_options: dict[str, object],
    sample_period_s: float | None,
) -> float:
    tf = float(plane_options.get("derivative_filter_s", 0.1))  # type: ignore[arg-type]
    hold = 0.0 if sample_period_s is None else 0.5 * sample_period_s
    return max_sensitivity(model, gains, ts_s, tf, hold)


def optimise_gains(
    plant_factory: PlantFactory,
    initial: PidGains,
    reference_rad: float,
    duration_s: float = 60.0,
    cost: TuningCost | None = None,
    model: Fopdt | None = None,
    max_evaluations: int = 150,
    ts_s: float = DEFAULT_TS_S,
    sample_period_s: float | None = None,
    log: Callable[[PidGains, float], None] | None = None,
    tracking: TrackingTask | None = None,
    **plane_options: object,
) -> tuple[PidGains, float, int]:
    """Nelder-Mead on log(kp, ki[, kd]) minimising :class:`TuningCost` of closed-loop steps.

    Deterministic (no randomness), so the same plant gives the same gains. The first simplex
    divides each gain by e^0.5 (Ziegler-Nichols is aggressive: quarter decay). The Ms bound needs
    ``model`` (without one it is not applied). Returns (gains, cost, evaluations). A PI initial
    guess (kd = 0) stays a PI. ``log(gains, cost)`` is called after every evaluation. With
    ``tracking`` every evaluation also runs that experiment and adds its cost.
    """
    cost = cost or TuningCost()
    use_kd = initial.kd > 0.0
    x0 = np.log([initial.kp, max(initial.ki, 1e-9)] + ([initial.kd] if use_kd else []))

    def gains_of(x: NDArray[np.float64]) -> PidGains:
        kd = float(np.exp(x[2])) if use_kd else 0.0
        return PidGains(float(np.exp(x[0])), float(np.exp(x[1])), kd)

    def objective(x: NDArray[np.float64]) -> float:
        g = gains_of(x)
        c = _evaluate(
            plant_factory,
            g,
            reference_rad,
            duration_s,
            ts_s,
            cost,
            model,
            plane_options,
            sample_period_s,
            tracking,
        )
        if log is not None:
            log(g, c)
        return c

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
    sample_period_s: float | None = None,
    initial_gains: PidGains | None = None,
    initial_rule: str = "ziegler-nichols",
    closed_loop_time_s: float = 3.0,
    log: Callable[[PidGains, float], None] | None = None,
    tracking: TrackingTask | None = None,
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
        sample_period_s: sample-and-hold period of the measurement in the closed-loop runs
            (0.2 s for the 5 Hz cameras), None to measure every period.
        initial_gains: start Nelder-Mead here instead of at the rule's gains (the
            identification still runs and its model still bounds Ms).
        initial_rule: "ziegler-nichols" (the thesis) or "imc" (:func:`imc_gains` with
            ``closed_loop_time_s``; for plants with no dead time, where Ziegler-Nichols diverges).
        log: called with (gains, cost) after every closed-loop evaluation.
        tracking: an optional :class:`TrackingTask` whose cost is added to the step's (e.g. one
            plane of the circle, so the gains also hold through the pair hand-over).
        **plane_options: :class:`PlanePid` options used in every closed-loop run (anti-windup,
            derivative filter); use the same ones in the controller you deploy.
    """
    cost = cost or TuningCost()
    model = identify_fopdt(
        plant_factory, step_command, initial_command, duration_s=identify_s, ts_s=ts_s
    )
    if initial_gains is not None and initial_gains.kind != kind:
        raise InvalidParameter(f"initial_gains {initial_gains!r} are not a {kind!r} controller")
    hold = 0.0 if sample_period_s is None else 0.5 * sample_period_s
    if initial_gains is not None:
        init = initial_gains
    elif initial_rule == "ziegler-nichols":
        init = ziegler_nichols(model, kind, ts_s)
    elif initial_rule == "imc":
        init = imc_gains(model, kind, closed_loop_time_s, ts_s, hold)
    else:
        raise InvalidParameter(
            f"initial_rule = {initial_rule!r}; expected 'ziegler-nichols' or 'imc'"
        )
    opts = dict(plane_options)
    init_cost = _evaluate(
        plant_factory,
        init,
        reference_rad,
        duration_s,
        ts_s,
        cost,
        model,
        opts,
        sample_period_s,
        tracking,
    )
    gains, best, nfev = optimise_gains(
        plant_factory,
        init,
        reference_rad,
        duration_s,
        cost,
        model,
        max_evaluations,
        ts_s,
        sample_period_s,
        log,
        tracking,
        **opts,
    )
    ms = _ms(model, gains, ts_s, opts, sample_period_s)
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


class PlaneFeedForwardLike(Protocol):
    """One plane's feed-forward (``controllers.hrnn_ff.PlaneFeedForward``): reference in, the
    pair's duties out."""

    def reset(self) -> None: ...

    def update(self, t_s: float, theta_ref_rad: float) -> NDArray[np.float64]: ...


def feedforward_in_the_loop(
    plant_factory: PlantFactory,
    feedforward: PlaneFeedForwardLike,
    ts_s: float = DEFAULT_TS_S,
) -> tuple[PlantFactory, Callable[[float], float]]:
    """The plant and the :class:`PlanePid` ``feedforward`` that tune the residual PI of
    ``hrnn-ff+pi`` (section 4.3 plus feedback) with the feed-forward in the loop.

    The feed-forward's command enters the PI as its ``feedforward`` term, so saturation and the
    anti-windup see the sum, exactly as in ``controllers.hrnn_ff.HrnnFeedForwardController``; the
    feed-forward stays a feed-forward (its estimate T-hat integrates its own command, so it is a
    function of the reference alone). Each fresh plant resets the feed-forward, so every
    experiment of the tuning starts both from rest.

    Returns:
        (plant factory, ``feedforward(r)`` for :class:`PlanePid`): the PI's ``update`` calls the
        feed-forward once per period at the plant's own clock.
    """
    periods = [0]

    def factory() -> PlaneStep:
        feedforward.reset()
        periods[0] = 0
        step = plant_factory()

        def plant_step(u: float) -> float:
            periods[0] += 1
            return step(u)

        return plant_step

    def command(r: float) -> float:
        d = feedforward.update(periods[0] * ts_s, r)
        return float(d[0] - d[1])

    return factory, command
