"""Tuning the PI / PID on the twin: the plant that :func:`controllers.tuning.tune` optimises.

The tuning method is :func:`controllers.tuning.tune` (Ziegler-Nichols open loop, then Nelder-Mead
on a closed-loop step cost); this module supplies the plant: one plane of the twin (default
parameters with the seeded tendon scatter) behind :class:`twin.io.twin_backend.TwinBackend`, driven
through the antagonistic split with the other plane's tendons off and measured by the true tip
sampled and held at the camera rate (what the 5 Hz cameras give, without rendering: the tracker's
error is small next to the hold, see docs/controllers.md). Every experiment starts from a freshly
reset twin, so the result is deterministic; ``docs/controllers.md`` records the command that
produced ``TWIN_TUNED_GAINS``. Part of the composition layer: it imports ``controllers``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from twin.errors import InvalidInput
from twin.io.twin_backend import TwinBackend
from twin.measurement import TipMeasurement
from twin.params import TwinParams, load_params

__all__ = [
    "twin_duty_plant",
    "tune_on_twin",
    "DEFAULT_REFERENCE_DEG",
    "DEFAULT_LAMBDA_S",
    "DEFAULT_CIRCLE_WEIGHT",
    "DEFAULT_CIRCLE_PERIOD_S",
    "DEFAULT_CHATTER_WEIGHT",
    "TUNABLE_KINDS",
    "RESIDUAL_OVERSHOOT_WEIGHT",
]

TUNABLE_KINDS = ("pi", "pid", "hrnn-ff+pi")
"""What :func:`tune_on_twin` tunes: the PI, the PID, and the residual PI of ``hrnn-ff+pi``."""

RESIDUAL_OVERSHOOT_WEIGHT = 5.0e4
"""Overshoot weight of the ``hrnn-ff+pi`` cost: 1 deg on the 45 deg step costs 25, about half the
step's ITAE (the feed-forward's command at the end of the rise is what overshoots; the PI's 1000
makes 1 deg cost 0.5)."""

DEFAULT_REFERENCE_DEG = 45.0
"""Plane step of the tuning cost: the circle's plane amplitude (and ~ the step's 42.4 deg)."""
DEFAULT_LAMBDA_S = 3.0
"""IMC closed-loop time constant of the start: the fast thermal mode (2.22, tau1 = 3 s)."""
DEFAULT_CIRCLE_WEIGHT = 2000.0
"""Cost per unit of relative RMS error on the circle plane: 1 deg RMS on 45 deg costs 44, about the
step's ITAE (docs/controllers.md)."""
DEFAULT_CIRCLE_PERIOD_S = 360.0 / 4.3
"""One revolution of the thesis circle at 4.3 deg/s (Fig 4.18) [s]."""
DEFAULT_CHATTER_WEIGHT = 200.0
"""Cost per unit of mean |du| per period: a relay-like answer (|du| ~ 0.05) costs ~10, a smooth
step ~0.1 (docs/controllers.md)."""


def twin_duty_plant(
    params: TwinParams, seed: int = 0
) -> Callable[[], Callable[[Any], TipMeasurement]]:
    """A :data:`controllers.tuning.DutyStep` factory on one twin backend, reset per experiment.

    Each call restarts the backend (straight, ambient, wires installed, scatter from ``seed``) and
    returns ``step(duty) -> TipMeasurement`` that writes the duty, advances one control period and
    reads the true tip, through the backend protocol like any other run.
    """
    backend = TwinBackend(params, deliver="tip", seed=seed)

    def make() -> Callable[[Any], TipMeasurement]:
        backend.close()  # zero outputs, then a fresh start: straight, ambient, wires installed
        backend.configure()
        backend.activate()
        backend.read()  # the sample at t = 0

        def step(duty: Any) -> TipMeasurement:
            backend.write(duty)
            tip = backend.read().tip
            if tip is None:  # deliver="tip" always answers one
                raise InvalidInput("the twin backend answered no tip")
            return tip

        return step

    return make


def tune_on_twin(
    kind: str,
    *,
    params: TwinParams | None = None,
    plane: str = "xz",
    seed: int = 0,
    camera_rate_hz: float | None = 5.0,
    reference_deg: float = DEFAULT_REFERENCE_DEG,
    duration_s: float = 60.0,
    identify_s: float = 90.0,
    step_command: float = 0.6,
    max_evaluations: int = 40,
    initial_rule: str = "surrogate",
    closed_loop_time_s: float = DEFAULT_LAMBDA_S,
    chatter_weight: float = DEFAULT_CHATTER_WEIGHT,
    circle_weight: float = DEFAULT_CIRCLE_WEIGHT,
    circle_period_s: float = DEFAULT_CIRCLE_PERIOD_S,
    log: Callable[[Any, float], None] | None = None,
    hrnn_models: Path | None = None,
) -> Any:
    """:func:`controllers.tuning.tune` on one plane of the twin; returns its ``TuningResult``.

    ``kind="hrnn-ff+pi"`` tunes the residual PI of the HRNN feed-forward controller with the
    plane's feed-forward in the loop (:func:`controllers.tuning.feedforward_in_the_loop`, the
    identified models of ``hrnn_models``, default the packaged ones), from the twin-tuned PI
    (``initial_rule="surrogate"``).

    Args:
        kind: "pi", "pid" or "hrnn-ff+pi".
        params: twin parameters (default: the model's file, scatter on).
        plane: "xz" or "yz".
        seed: scatter seed of the twin.
        camera_rate_hz: sample-and-hold rate of the measurement, None for every control period.
        reference_deg: closed-loop plane step of the cost [deg].
        duration_s, identify_s: closed-loop and open-loop experiment lengths [s].
        step_command: open-loop identification step (duty of the plane's + tendon).
        max_evaluations: closed-loop runs allowed to Nelder-Mead.
        initial_rule: start of Nelder-Mead: "surrogate" (default: the provisional
            ``SURROGATE_GAINS``, tuned on the thermal surrogate), "imc" or "ziegler-nichols".
        closed_loop_time_s: lambda of the IMC start [s].
        chatter_weight: weight of mean |du| in the cost (:class:`controllers.tuning.TuningCost`).
        circle_weight: weight of the circle-plane tracking task (relative RMS error of
            ``reference_deg`` sin(2 pi t / ``circle_period_s``) over one period); 0 leaves it out.
        circle_period_s: its period [s] (the thesis circle: 360 deg at 4.3 deg/s, 83.7 s).
        log: called with (gains, cost) after every evaluation.
    """
    from controllers.pid import SURROGATE_GAINS, TWIN_TUNED_GAINS
    from controllers.tuning import TrackingTask, TuningCost, plane_plant, sine_reference, tune

    if kind not in TUNABLE_KINDS:
        raise InvalidInput(f"kind {kind!r}; expected one of {', '.join(TUNABLE_KINDS)}")
    if camera_rate_hz is not None and not (math.isfinite(camera_rate_hz) and camera_rate_hz > 0):
        raise InvalidInput(f"camera rate {camera_rate_hz!r} Hz: must be > 0 (or None)")
    p = params or load_params()
    plant = plane_plant(twin_duty_plant(p, seed), plane)
    options: dict[str, Any] = {}
    start = SURROGATE_GAINS.get(kind)
    cost = TuningCost(chatter_weight=chatter_weight)
    if kind == "hrnn-ff+pi":
        from controllers.hrnn_ff import RESIDUAL_FEEDFORWARD, PlaneFeedForward
        from controllers.tuning import feedforward_in_the_loop
        from twin.app.plane_models import load_plane_models

        models = load_plane_models(p, hrnn_models)
        feedforward = PlaneFeedForward(models[plane], p.thermal, RESIDUAL_FEEDFORWARD)
        plant, options["feedforward"] = feedforward_in_the_loop(
            plant, feedforward, p.loop.control_period_s
        )
        start = TWIN_TUNED_GAINS["pi"]
        # no Ms bound: the FOPDT's dead time (0.63 s) is the cold wire's wait for the
        # transformation, not the loop's small-signal delay; the twin PI itself has Ms = inf on it
        cost = TuningCost(
            chatter_weight=chatter_weight,
            overshoot_weight=RESIDUAL_OVERSHOOT_WEIGHT,
            max_sensitivity=None,
        )
    amplitude = math.radians(reference_deg)
    tracking = (
        TrackingTask(
            sine_reference(amplitude, circle_period_s),
            circle_period_s,
            amplitude,
            circle_weight,
        )
        if circle_weight > 0
        else None
    )
    return tune(
        plant,
        "pi" if kind == "hrnn-ff+pi" else kind,
        step_command=step_command,
        reference_rad=math.radians(reference_deg),
        identify_s=identify_s,
        duration_s=duration_s,
        max_evaluations=max_evaluations,
        cost=cost,
        initial_rule="imc" if initial_rule == "surrogate" else initial_rule,
        initial_gains=start if initial_rule == "surrogate" else None,
        closed_loop_time_s=closed_loop_time_s,
        tracking=tracking,
        ts_s=p.loop.control_period_s,
        sample_period_s=None if camera_rate_hz is None else 1.0 / camera_rate_hz,
        log=log,
        **options,
    )
