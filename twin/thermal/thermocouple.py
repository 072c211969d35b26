"""Simulated tendon thermocouples: what a K-type probe on each wire would report to the rig.

The thesis rig has no temperature sensing (section 4.2); a rig that adds it would glue a fine
K-type junction to each sleeve and read it through a cold-junction-compensated amplifier. Such a
reading lags the wire (the bead and the glue have their own heat capacity), is noisy, and comes in
steps of the converter's resolution. :class:`SimulatedThermocouples` turns the twin's true wire
temperatures into that reading:

``y <- y + (1 - exp(-dt / tau)) (T - y)`` (first-order lag, exact for ``T`` held over ``dt``), then
``reading = round((y + offset + N(0, noise)) / resolution) * resolution``, counted in Celsius as
the converter does.

Defaults: 0.3 s lag (a 0.13 mm exposed junction on a 0.15 mm wire: of the order of the wire's own
bare-wire time constant; the sleeve model's fast mode is 3 s, so the probe is much faster than the
wire), 0.25 K noise and 0.25 K resolution (a MAX31855-class converter: 14-bit, 0.25 C per count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidParameter
from twin.params import KELVIN_OFFSET, TENDON_NAMES

__all__ = ["ThermocoupleSpec", "SimulatedThermocouples"]


@dataclass(frozen=True)
class ThermocoupleSpec:
    """A probe-and-converter model.

    Attributes:
        time_constant_s: first-order lag of the junction [s], > 0.
        noise_std_k: standard deviation of the reading noise [K], >= 0.
        resolution_k: quantisation step of the converter [K], >= 0 (0: none).
        offset_k: calibration offset added to the reading [K].
    """

    time_constant_s: float = 0.3
    noise_std_k: float = 0.25
    resolution_k: float = 0.25
    offset_k: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("time_constant_s", self.time_constant_s, self.time_constant_s > 0, "> 0 s"),
            ("noise_std_k", self.noise_std_k, self.noise_std_k >= 0, ">= 0 K"),
            ("resolution_k", self.resolution_k, self.resolution_k >= 0, ">= 0 K"),
            ("offset_k", self.offset_k, True, "finite"),
        )
        for name, value, ok, allowed in checks:
            if not (math.isfinite(value) and ok):
                raise InvalidParameter(f"thermocouple {name} = {value!r}: must be {allowed}")


class SimulatedThermocouples:
    """Four thermocouple readings of the twin's true tendon temperatures.

    Args:
        spec: The probe model.
        rng: The noise source (seeded by the caller: the same seed gives the same readings).
        temperature_k: Initial junction temperature [K] (the ambient the rig starts at).
    """

    def __init__(
        self, spec: ThermocoupleSpec, rng: np.random.Generator, temperature_k: ArrayLike
    ) -> None:
        self.spec = spec
        self.rng = rng
        self.reset(temperature_k)

    def reset(self, temperature_k: ArrayLike) -> None:
        """Junctions in equilibrium at ``temperature_k`` (scalar or per tendon) [K]."""
        self._junction_k = np.broadcast_to(
            np.asarray(temperature_k, dtype=float), (len(TENDON_NAMES),)
        ).copy()

    def read(self, true_temperature_k: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """Advance the junctions ``dt_s`` towards ``true_temperature_k`` and return the reading [K].

        ``true_temperature_k`` is taken as held over ``dt_s`` (the twin's temperature at the end
        of the control period; the lag is far shorter than the wire's, so the error is small).
        """
        true = np.asarray(true_temperature_k, dtype=float)
        gain = -math.expm1(-max(float(dt_s), 0.0) / self.spec.time_constant_s)
        self._junction_k += gain * (true - self._junction_k)
        reading_c = self._junction_k - KELVIN_OFFSET + self.spec.offset_k
        if self.spec.noise_std_k > 0:
            reading_c = reading_c + self.rng.normal(0.0, self.spec.noise_std_k, reading_c.shape)
        if self.spec.resolution_k > 0:  # the converter counts in Celsius
            reading_c = np.round(reading_c / self.spec.resolution_k) * self.spec.resolution_k
        return np.asarray(reading_c + KELVIN_OFFSET, dtype=float)
