"""Running experiments: THE control loop over the IO seam, scenarios, tip sensors, run folders.

:func:`~twin.run.loop.run_loop` is the one loop every run goes through (twin, replay, rig), a driver
of :class:`~twin.run.loop.ControlLoop` (the same loop stepped one period at a time: ``twin.envs``);
:func:`~twin.run.experiment.run_experiment` wraps it into a run folder; the scenario and sensor
registries (:mod:`twin.run.scenarios`, :mod:`twin.run.sensors`) name what can be run and measured.
"""

from twin.run.experiment import run_experiment
from twin.run.loop import (
    ActionDrive,
    ClosedLoopDrive,
    ControlLoop,
    LoopResult,
    OpenLoopDrive,
    run_loop,
)
from twin.run.scenarios import SCENARIOS, Scenario, make_scenario, register_scenario
from twin.run.sensors import SENSORS, make_sensor, register_sensor

__all__ = [
    "ActionDrive",
    "ClosedLoopDrive",
    "ControlLoop",
    "LoopResult",
    "OpenLoopDrive",
    "SCENARIOS",
    "SENSORS",
    "Scenario",
    "make_scenario",
    "make_sensor",
    "register_scenario",
    "register_sensor",
    "run_experiment",
    "run_loop",
]
