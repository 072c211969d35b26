"""Controllers of the catheter: they see measurements and references, never the simulator.

Every controller implements :class:`Controller` (``reset``, ``update(t_s, measurement, reference)
-> duty[4]``) and is built by name with :func:`make_controller` ("off", "pid-thesis", "pi",
"pid", and whatever other modules :func:`register`).
"""

from controllers.controller import (
    Controller,
    ControllerFlag,
    ZeroController,
    check_duty,
    controller_flags,
)
from controllers.decoupling import (
    angle_difference,
    duty_to_planes,
    plane_errors,
    planes_to_duty,
    split_pair,
    wrap_to_pi,
)
from controllers.pid import (
    THESIS_GAINS,
    TWIN_TUNED_GAINS,
    PidController,
    PidGains,
    PlanePid,
)
from controllers.registry import controller_names, make_controller, register
from controllers.tuning import tune

__all__ = [
    "Controller",
    "ControllerFlag",
    "ZeroController",
    "check_duty",
    "controller_flags",
    "angle_difference",
    "duty_to_planes",
    "plane_errors",
    "planes_to_duty",
    "split_pair",
    "wrap_to_pi",
    "THESIS_GAINS",
    "TWIN_TUNED_GAINS",
    "PidController",
    "PidGains",
    "PlanePid",
    "tune",
    "controller_names",
    "make_controller",
    "register",
]
