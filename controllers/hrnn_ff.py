"""The HRNN feed-forward controller of the thesis (section 4.3, Figs 4.3-4.4, Table 4.1).

Per plane, an identified pair of HRNNs (:mod:`twin.sma.identify`) serves twice:

* **G, the observer**: driven by the controller's own thermal estimate T-hat (2.22 on the duties it
  applies), it gives theta_NN, the neuron states and the stresses.
* **G^-1, the pseudoinverse** (Fig 4.4): if |theta_ref - theta_NN| <= theta_tol (0.5 deg) hold the
  present temperatures, u = T-hat / c (4.5, c = 78 K); otherwise pick the active tendon (the one
  bending towards the reference; the passive gets u = 0), copy G's state, let the passive tendon
  cool along its free response (the inverse Laplace transform of 2.22 from its modal state, over a
  100 s horizon) while the active temperature rises by Delta T per look-ahead step, until the
  copy's theta crosses theta_ref: that temperature is T_ff, and u_active = T_ff / c + K_temp (T_ff -
  T-hat_active) (4.7, K_temp = 0.04 /K), saturated to [0, 1].

Real time: the look-ahead is the expensive part (a 50 deg step needs ~200 increments of 0.25 K,
each a few sub-steps of two 200-neuron networks). It runs as an anytime job: at most
``search_steps_per_period`` pair updates per control period, resumed next period; until it
finishes, its temperature so far (a lower bound of T_ff: the search only heats) stands in for
T_ff, so the active tendon heats from the first period; its T_ff is used from the period it
finishes, then a new job starts from the then-present state, so T_ff is refreshed continuously.
The look-ahead time per increment (``search_dt_s``) paces the passive tendon's cooling profile:
``horizon_s / search_dt_s`` increments span the thesis' 100 s horizon.

``hrnn-ff+pi`` adds a PI on the measured residual (a model never equals the plant): the HRNN
command enters each plane's PI as its feed-forward term, so the PI's anti-windup sees the sum. The
HRNN part stays a feed-forward: T-hat integrates its own command, not the sum (on the sum, the dead
zone's hold u = T-hat / c would integrate the PI's output, a second integrator), and it drops the
lag term of (4.7), whose boost the PI's P term provides, and its dead zone holds the last command
instead of T-hat / c (:data:`RESIDUAL_FEEDFORWARD`). The PI's
gains (:data:`RESIDUAL_GAINS`) are tuned with that feed-forward in the loop (``catheter-twin tune
--kind hrnn-ff+pi``).

This module imports the pure models (``twin.sma``, ``twin.thermal``) and never the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.controller import ControllerFlag
from controllers.decoupling import reference_planes
from controllers.pid import PidController, PidGains
from twin.errors import InvalidParameter
from twin.measurement import Reference, TipMeasurement
from twin.params import ThermalParams
from twin.sma.identify import PLANES, PairModel
from twin.sma.pcb import SeriesPairStepper
from twin.thermal.twolag import TwoLagThermal

__all__ = [
    "FeedForwardSettings",
    "DEAD_ZONE_HOLDS",
    "PlaneFeedForward",
    "HrnnFeedForwardController",
    "default_residual_gains",
    "RESIDUAL_GAINS",
    "RESIDUAL_FEEDFORWARD",
]


DEAD_ZONE_HOLDS = ("temperature", "command")
"""What the dead zone of Fig 4.4 may hold: see :attr:`FeedForwardSettings.dead_zone_hold`."""


@dataclass(frozen=True)
class FeedForwardSettings:
    """Table 4.1 and the look-ahead.

    Attributes:
        theta_tol_deg: Dead zone theta_tol [deg] (Table 4.1: 0.5).
        k_temp_per_k: K_temp [1/K] of (4.7) (Table 4.1: 0.04); 0 leaves the static command
            u = T_ff / c (4.5), as in ``hrnn-ff+pi`` (:data:`RESIDUAL_FEEDFORWARD`).
        full_duty_rise_k: c [K], the steady rise at 100 % duty (4.5, 4.6; Table 4.1: 78).
        delta_t_k: Active temperature increment per look-ahead step [K] (not given in the thesis;
            0.25 K, equations.md 1.7).
        search_dt_s: Look-ahead time per increment [s] (paces the passive cooling profile).
        horizon_s: Passive cooling horizon [s] (thesis: 100).
        max_rise_k: Highest active rise the search tries [K] (default: c, 100 % duty).
        search_steps_per_period: Pair updates the look-ahead may spend per control period.
        max_temperature_step_k: Temperature change per HRNN update (chatter bound, 0.05 K).
        dead_zone_hold: What the dead zone holds: "temperature", the thesis' u = T-hat / c
            (Fig 4.4), or "command", the last command (bumpless), as in ``hrnn-ff+pi``
            (:data:`RESIDUAL_FEEDFORWARD`).
    """

    theta_tol_deg: float = 0.5
    k_temp_per_k: float = 0.04
    full_duty_rise_k: float = 78.0
    delta_t_k: float = 0.25
    search_dt_s: float = 0.5
    horizon_s: float = 100.0
    max_rise_k: float | None = None
    search_steps_per_period: int = 12
    max_temperature_step_k: float = 0.05
    dead_zone_hold: str = "temperature"

    def __post_init__(self) -> None:
        if self.dead_zone_hold not in DEAD_ZONE_HOLDS:
            raise InvalidParameter(
                f"FeedForwardSettings.dead_zone_hold = {self.dead_zone_hold!r}: expected one of "
                f"{', '.join(DEAD_ZONE_HOLDS)}"
            )
        if not (math.isfinite(self.k_temp_per_k) and self.k_temp_per_k >= 0):
            raise InvalidParameter(
                f"FeedForwardSettings.k_temp_per_k = {self.k_temp_per_k!r}: must be >= 0"
            )
        for name in (
            "theta_tol_deg",
            "full_duty_rise_k",
            "delta_t_k",
            "search_dt_s",
            "horizon_s",
            "max_temperature_step_k",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidParameter(f"FeedForwardSettings.{name} = {v!r}: must be > 0")
        if self.search_steps_per_period < 1:
            raise InvalidParameter("FeedForwardSettings.search_steps_per_period must be >= 1")


RESIDUAL_FEEDFORWARD = FeedForwardSettings(
    k_temp_per_k=0.0, search_steps_per_period=6, dead_zone_hold="command"
)
"""The feed-forward of ``hrnn-ff+pi``: Table 4.1 without the lag term of (4.7), u = T_ff / c, and a
bumpless dead zone.

K_temp (T_ff - T-hat) is a proportional boost on the model's thermal lag; with a PI on the
residual, its P term on the measured error boosts the rise, and the two together saturated the
duty at the last camera frame before arrival (planar step 1.51 deg over, thesis step 1.2-2.5 deg
on seeds 1-3; without it, re-tuned, 0.07 and 0.10-0.14 deg; docs/decisions.md 2026-12-19).

Without the boost T-hat reaches T_ff later, so both planes' look-aheads run most periods on the
thesis step and the circle: 6 pair updates per plane and period (not 12) keep the controller's
p99 under 2 ms (both planes at 12: about 3 ms).

The dead zone holds the last command, not the thesis' u = T-hat / c: with a static command T-hat
lags T_ff by the slow thermal mode, so the thesis' hold stepped the command down when the observer
crept into the dead zone (0.014 duty, 1.1 K, 53 s into the thesis step on seed 2), a disturbance
the residual PI then had to integrate through the hysteresis. Held, the steady-state theta error
with the true tip as the sensor fell from 0.0067-0.0140 to 0.0045-0.0086 deg on seeds 1-3
(docs/decisions.md 2026-12-22)."""


class _Search:
    """One look-ahead of Fig 4.4 in progress (the thesis' over-barred local variables)."""

    def __init__(
        self,
        pair: SeriesPairStepper,
        active: int,
        theta_ref_rad: float,
        profile_k: NDArray[np.float64],
        max_k: float,
        delta_t_k: float,
    ) -> None:
        self.pair = pair
        self.active = active
        self.theta_ref_rad = theta_ref_rad
        self.profile_k = profile_k
        self.max_k = max_k
        self.delta_t_k = delta_t_k
        self.step = 0
        self.temperature_k = pair.temperature_plus_k if active == 0 else pair.temperature_minus_k
        self.result_k: float | None = None
        self._pending: list[Any] | None = None  # an increment's sub-steps still to do

    def run(self, budget: int) -> bool:
        """Advance up to ``budget`` pair updates; True when T_ff is found (or the cap reached).

        An increment whose sub-steps do not fit (a hot passive tendon cools several kelvin per
        look-ahead step) is finished in the next call: the budget bounds every period.
        """
        pair, sign = self.pair, 1.0 if self.active == 0 else -1.0
        used = 0
        while used < budget:
            if self._pending is None:
                if sign * (pair.theta_rad - self.theta_ref_rad) >= 0.0:
                    self.result_k = self.temperature_k
                    return True
                if self.temperature_k >= self.max_k:
                    self.result_k = self.max_k
                    return True
                self.step += 1
                self.temperature_k = min(self.temperature_k + self.delta_t_k, self.max_k)
                passive = float(self.profile_k[min(self.step, len(self.profile_k) - 1)])
                tp, tm = (
                    (self.temperature_k, passive)
                    if self.active == 0
                    else (passive, self.temperature_k)
                )
                t0p, t0m = pair.temperature_plus_k, pair.temperature_minus_k
                span = max(abs(tp - t0p), abs(tm - t0m))
                n = max(1, math.ceil(span / pair.max_temperature_step_k - 1e-9))
                self._pending = [t0p, t0m, tp - t0p, tm - t0m, n, 0]
            t0p, t0m, dp, dm, n, j = self._pending
            j += 1
            pair.step(t0p + dp * (j / n), t0m + dm * (j / n))  # AntagonisticPair.advance's grid
            used += 1
            self._pending = None if j == n else [t0p, t0m, dp, dm, n, j]
        return False


class PlaneFeedForward:
    """G and G^-1 of one plane (Figs 4.3, 4.4): reference angle in, the two duties out.

    Args:
        model: The identified pair of the plane.
        thermal: The thermal model parameters (2.22) of the controller's estimate T-hat.
        settings: Table 4.1 and the look-ahead.
    """

    def __init__(
        self,
        model: PairModel,
        thermal: ThermalParams,
        settings: FeedForwardSettings | None = None,
    ) -> None:
        self.model = model
        self.settings = settings or FeedForwardSettings()
        self.thermal_params = thermal
        s = self.settings
        self._ambient_k = thermal.ambient_temperature_k
        rise = s.full_duty_rise_k if s.max_rise_k is None else s.max_rise_k
        self._max_k = self._ambient_k + rise
        self._profile_times = np.arange(0.0, s.horizon_s + s.search_dt_s / 2, s.search_dt_s)
        self.reset()

    def reset(self) -> None:
        self.thermal = TwoLagThermal(self.thermal_params, 2)
        self.observer = self.model.stepper(self.settings.max_temperature_step_k)
        self._lookahead = self.model.stepper(self.settings.max_temperature_step_k)  # reused
        t = self._ambient_k
        self.observer.install(t, t)
        self.duty = np.zeros(2)
        self.t_s: float | None = None
        self.search: _Search | None = None
        self.feedforward_k: dict[int, float] = {}
        self.theta_nn_rad = 0.0
        self.in_dead_zone = True

    def update(self, t_s: float, theta_ref_rad: float) -> NDArray[np.float64]:
        """One control period at ``t_s``: estimate, observe, invert; returns (u+, u-)."""
        s = self.settings
        if self.t_s is not None and t_s > self.t_s:  # step 7 of the last period: T-hat, then G
            self.thermal.step_duty(self.duty, t_s - self.t_s)
            tp, tm = (float(v) for v in self.thermal.temperature_k)
            self.observer.advance(tp, tm)
        self.t_s = t_s
        self.theta_nn_rad = theta_nn = self.observer.theta_rad
        rise = self.thermal.temperature_k - self._ambient_k
        c = s.full_duty_rise_k
        if abs(theta_ref_rad - theta_nn) <= math.radians(s.theta_tol_deg):  # step 1: dead zone
            self.in_dead_zone = True
            self.search = None
            if s.dead_zone_hold == "temperature":  # else: the last command, bumpless
                self.duty = np.clip(rise / c, 0.0, 1.0)
            return self.duty.copy()
        self.in_dead_zone = False
        active = 0 if theta_ref_rad > theta_nn else 1  # step 2
        job = self.search
        if job is None or job.active != active:
            job = self.search = self._start(active, theta_ref_rad)  # steps 3-4
        else:  # a moving reference moves the running look-ahead's goal (its heating is monotone)
            job.theta_ref_rad = theta_ref_rad
        if job.run(s.search_steps_per_period):  # step 5, within this period's budget
            assert job.result_k is not None
            self.feedforward_k = {active: job.result_k}
            self.search = None  # the next period looks ahead again from its own state
        duty = np.zeros(2)
        t_ff = self.feedforward_k.get(active)
        if t_ff is None and self.search is not None:
            # no look-ahead finished yet for this tendon: the running one's temperature so far is
            # a lower bound of T_ff (it only rises), so heating starts at once
            t_ff = self.search.temperature_k
        t_hat = float(self.thermal.temperature_k[active])
        if t_ff is not None:  # step 6 (4.7)
            duty[active] = (t_ff - self._ambient_k) / c + s.k_temp_per_k * (t_ff - t_hat)
        else:
            duty[active] = rise[active] / c
        self.duty = np.clip(duty, 0.0, 1.0)
        return self.duty.copy()

    def _start(self, active: int, theta_ref_rad: float) -> _Search:
        pair = self._lookahead
        pair.set_state(self.observer.get_state())
        passive = 1 - active
        profile = self.thermal.free_response(self._profile_times)[:, passive]
        return _Search(pair, active, theta_ref_rad, profile, self._max_k, self.settings.delta_t_k)


class HrnnFeedForwardController:
    """``hrnn-ff`` (and, with ``residual_gains``, ``hrnn-ff+pi``) for the four-tendon catheter.

    One :class:`PlaneFeedForward` per plane (xz: tendons xz+, xz-; yz: yz+, yz-); the bend
    reference is split into plane angles (thesis 2.33/2.34).

    Args:
        models: Identified pair per plane, ``{"xz": ..., "yz": ...}``.
        thermal: The thermal parameters of the estimate T-hat.
        settings: Table 4.1 and the look-ahead; None: :class:`FeedForwardSettings` (Table 4.1)
            for the pure feed-forward, :data:`RESIDUAL_FEEDFORWARD` with ``residual_gains``.
        residual_gains: PI (or PID) gains on the measured plane errors; None: pure feed-forward
            (the measurement is not used at all, as in the thesis).
        name: Registry name for the run summary.
    """

    def __init__(
        self,
        models: Mapping[str, PairModel],
        thermal: ThermalParams,
        settings: FeedForwardSettings | None = None,
        residual_gains: PidGains | None = None,
        name: str = "hrnn-ff",
    ) -> None:
        missing = [p for p in PLANES if p not in models]
        if missing:
            raise InvalidParameter(f"{name}: no identified model for plane(s) {missing}")
        for plane in PLANES:
            if models[plane].plane != plane:
                raise InvalidParameter(
                    f"{name}: the {plane} model was identified for plane {models[plane].plane!r}"
                )
        self.name = name
        if settings is None and residual_gains is not None:
            settings = RESIDUAL_FEEDFORWARD
        self.planes = tuple(PlaneFeedForward(models[p], thermal, settings) for p in PLANES)
        self._commands = [0.0, 0.0]
        self.residual: PidController | None = None
        if residual_gains is not None:
            self.residual = PidController(residual_gains, name=name)
            for k, plane_pid in enumerate(self.residual.planes):
                # each plane's PI adds this period's HRNN command of its plane
                plane_pid.feedforward = lambda r, k=k: self._commands[k]
        self.reset()

    def reset(self) -> None:
        for plane in self.planes:
            plane.reset()
        self._commands = [0.0, 0.0]
        if self.residual is not None:
            self.residual.reset()
        self.flags = 0

    def update(
        self, t_s: float, measurement: TipMeasurement, reference: Reference
    ) -> NDArray[np.float64]:
        refs = reference_planes(reference)
        duties = [plane.update(t_s, r) for plane, r in zip(self.planes, refs, strict=True)]
        if self.residual is None:
            self.flags = 0
            return np.concatenate(duties)
        self._commands = [float(d[0] - d[1]) for d in duties]
        out = self.residual.update(t_s, measurement, reference)
        self.flags = int(self.residual.flags)
        if not measurement.valid:  # no residual to correct: the feed-forward alone
            self.flags |= int(ControllerFlag.HOLD_INVALID)
            return np.concatenate(duties)
        return out

    @property
    def theta_nn_rad(self) -> tuple[float, float]:
        """The observer's plane angles (xz, yz) [rad]."""
        return (self.planes[0].theta_nn_rad, self.planes[1].theta_nn_rad)


RESIDUAL_GAINS = PidGains(
    kp=8.1199,
    ki=4.4762,
    provenance="catheter-twin tune --kind hrnn-ff+pi --max-evaluations 30: the xz plane of the "
    "twin, seed 0, 5 Hz held truth, step 45 deg + circle plane, the packaged models and "
    "RESIDUAL_FEEDFORWARD in the loop (its look-ahead budget then 12 pair updates per period), "
    "from TWIN_TUNED_GAINS['pi'] (docs/decisions.md 2026-12-19)",
)
"""The residual PI of ``hrnn-ff+pi``, tuned with its feed-forward (:data:`RESIDUAL_FEEDFORWARD`)
in the loop (per degree: Kp 0.142, Ki 0.078, a quarter and a half of the twin PI's 0.609, 0.170:
the feed-forward carries the command, the PI only the model's error). Tuned while the dead zone
still held T-hat / c; not re-tuned for the bumpless hold, since other gains only move the
steady state within the hysteresis' stick-slip (Ki 0.5x, 2.2x, Kp 1.5x, 2x, docs/decisions.md
2026-12-22)."""


def default_residual_gains() -> PidGains:
    """The residual PI of ``hrnn-ff+pi``: :data:`RESIDUAL_GAINS`."""
    return RESIDUAL_GAINS
