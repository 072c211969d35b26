"""Tendon temperatures: the identified model (2.22), the physical sleeve model (2.15-2.21), the
observer the guard uses, and simulated thermocouples."""

from twin.thermal.observer import ThermalObserver
from twin.thermal.pwm import current_to_current_squared, duty_for_rise, duty_to_current_squared
from twin.thermal.sleeve import SleeveRun, SleeveThermal, tendon_resistance_ohm
from twin.thermal.thermocouple import SimulatedThermocouples, ThermocoupleSpec
from twin.thermal.twolag import TwoLagThermal, rise_time_63_s

__all__ = [
    "SimulatedThermocouples",
    "SleeveRun",
    "SleeveThermal",
    "ThermalObserver",
    "ThermocoupleSpec",
    "TwoLagThermal",
    "current_to_current_squared",
    "duty_for_rise",
    "duty_to_current_squared",
    "rise_time_63_s",
    "tendon_resistance_ohm",
]
