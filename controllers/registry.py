"""Controller names -> factories: what ``catheter-twin run --controller NAME`` can build.

Built in:
    ``off``: zero duty (open-loop relaxation).
    ``pid-thesis``: the thesis' simulated PID, (4.8) as written with Kp 0.1143, Ki 0.02, Kd 0.05
        per degree: a plain integrator (no anti-windup) and an unfiltered derivative, so it winds
        up while the duty saturates and overshoots as the thesis' did (Fig 4.10;
        docs/decisions.md 2026-12-20). ``anti_windup="conditional"`` gives it the lab's guard.
    ``pi``, ``pid``: twin-tuned gains (``controllers.pid.TWIN_TUNED_GAINS``, found with
        ``controllers.pid.tune``).

    ``hrnn-ff``, ``hrnn-ff+pi``: the thesis' HRNN feed-forward controller (section 4.3), alone or
        with a PI on the measured residual (``controllers.hrnn_ff.RESIDUAL_GAINS``); they need the
        identified plane models (``models=``) and the thermal parameters (``thermal=``), which the
        command line loads.

Other modules add theirs with :func:`register`; factories import their module when called, so the
registry never imports a controller it is not asked for.

Example:
    >>> ctrl = make_controller("pi", derivative_filter_s=0.05)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from controllers.controller import Controller, ZeroController
from controllers.pid import THESIS_GAINS, TWIN_TUNED_GAINS, PidController, PidGains
from twin.errors import InvalidParameter, UnknownName

__all__ = ["ControllerEntry", "register", "make_controller", "controller_names", "describe"]

ControllerFactory = Callable[..., Controller]


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller: its factory (keyword options only) and a one-line description."""

    name: str
    factory: ControllerFactory
    description: str


_REGISTRY: dict[str, ControllerEntry] = {}


def register(
    name: str, factory: ControllerFactory, description: str, replace: bool = False
) -> None:
    """Add a controller factory under ``name``.

    Raises:
        InvalidParameter: ``name`` is taken and ``replace`` is False, or ``name`` is empty.
    """
    if not name or name != name.strip():
        raise InvalidParameter(f"controller name {name!r}: must be a non-empty word")
    if name in _REGISTRY and not replace:
        raise InvalidParameter(f"controller {name!r} is already registered; pass replace=True")
    _REGISTRY[name] = ControllerEntry(name, factory, description)


def controller_names() -> tuple[str, ...]:
    """Registered names, sorted."""
    return tuple(sorted(_REGISTRY))


def describe() -> dict[str, str]:
    """name -> description, for ``--help`` texts and summary.json."""
    return {n: _REGISTRY[n].description for n in controller_names()}


def make_controller(name: str, **options: object) -> Controller:
    """A fresh, reset controller.

    Args:
        name: a registered name (see :func:`controller_names`).
        **options: passed to the factory (for the PID family: ``gains``, ``ts_s``,
            ``derivative_filter_s``, ``anti_windup``, ``tracking_time_s``, ``feedforward``,
            ``initial_duty``).

    Raises:
        UnknownName: ``name`` is not registered; the message lists the registered ones.
    """
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise UnknownName(
            f"unknown controller {name!r}; expected one of {', '.join(controller_names())}"
        ) from None
    ctrl = entry.factory(**options)
    ctrl.reset()
    return ctrl


def _pid_factory(
    name: str, default_gains: Callable[[], PidGains], **defaults: object
) -> ControllerFactory:
    """Factory reading its default gains at build time (so an update of the presets applies);
    ``defaults`` are :class:`PlanePid` options the caller's own options override."""

    def factory(**options: object) -> Controller:
        gains = options.pop("gains", None) or default_gains()
        return PidController(gains, name=name, **{**defaults, **options})  # type: ignore[arg-type]

    return factory


def _hrnn_factory(name: str, residual: bool) -> ControllerFactory:
    def factory(models: object = None, thermal: object = None, **options: object) -> Controller:
        if models is None or thermal is None:
            raise InvalidParameter(
                f"{name} needs the identified plane models (models=) and the thermal parameters "
                "(thermal=); make the models with: catheter-twin identify --plane xz|yz"
            )
        from controllers.hrnn_ff import HrnnFeedForwardController, default_residual_gains

        gains = default_residual_gains() if residual else None
        return HrnnFeedForwardController(
            models,  # type: ignore[arg-type]
            thermal,  # type: ignore[arg-type]
            residual_gains=gains,
            name=name,
            **options,  # type: ignore[arg-type]
        )

    return factory


register("off", lambda: ZeroController(), "zero duty on every tendon")
register(
    "pid-thesis",
    # (4.8) as written: a plain integrator (no anti-windup) on the unfiltered measurement
    _pid_factory("pid-thesis", lambda: THESIS_GAINS, anti_windup="none", derivative_filter_s=0.0),
    "thesis (4.8) PID as written (no anti-windup): Kp 0.1143, Ki 0.02, Kd 0.05 per degree, Ts "
    "0.02 s",
)
register("pi", _pid_factory("pi", lambda: TWIN_TUNED_GAINS["pi"]), "decoupled PI, twin-tuned gains")
register(
    "pid", _pid_factory("pid", lambda: TWIN_TUNED_GAINS["pid"]), "decoupled PID, twin-tuned gains"
)
register(
    "hrnn-ff",
    _hrnn_factory("hrnn-ff", residual=False),
    "thesis 4.3 HRNN feed-forward (pseudoinverse of identified plane models), no feedback",
)
register(
    "hrnn-ff+pi",
    _hrnn_factory("hrnn-ff+pi", residual=True),
    "HRNN feed-forward plus a PI on the measured residual, tuned with the feed-forward in the loop",
)
