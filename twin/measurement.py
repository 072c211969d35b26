"""What a sensor hands a controller, and what a controller is asked to reach.

Shared by the tracker (``twin/vision/tracker.py``), the twin's truth sensor, the hardware backends
and every controller, so that the same controller object runs on the twin and on the rig.
Angles in radians, positions in metres in the catheter base frame (architecture.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TipMeasurement", "Reference", "INVALID_REASONS"]

INVALID_REASONS = (
    "no tip",
    "ambiguous blobs",
    "occluded",
    "reprojection",
    "inconsistent",
    "not measured yet",
    "non-finite",
)
"""Reasons a measurement can be invalid; the tracker may add detail after a colon."""


@dataclass(frozen=True)
class TipMeasurement:
    """One tip measurement. Never NaN: an invalid one has ``valid = False`` and a ``reason``.

    Attributes:
        t_s: time of the image pair or sample [s].
        valid: whether the numbers below can be used.
        tip_m: tip marker centre in the base frame [m], zeros when invalid.
        theta_rad: bending angle (constant-curvature inverse), 0 when invalid.
        phi_rad: bending-plane orientation in (-pi, pi], 0 when invalid.
        reprojection_px: RMS reprojection error of the triangulated point [px] (0 for truth).
        reason: why it is invalid ("" when valid).
        pixels: per-view sub-pixel centroids {camera name: (u, v)}.
    """

    t_s: float
    valid: bool
    tip_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    theta_rad: float = 0.0
    phi_rad: float = 0.0
    reprojection_px: float = 0.0
    reason: str = ""
    pixels: dict[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        numbers = (*self.tip_m, self.theta_rad, self.phi_rad, self.reprojection_px, self.t_s)
        if not all(math.isfinite(x) for x in numbers):
            raise ValueError("TipMeasurement must not hold NaN or inf; use invalid() instead")

    @classmethod
    def invalid(cls, t_s: float, reason: str, **pixels: tuple[float, float]) -> TipMeasurement:
        return cls(t_s=float(t_s), valid=False, reason=reason, pixels=dict(pixels))

    @property
    def tip(self) -> np.ndarray:
        return np.asarray(self.tip_m, dtype=float)


@dataclass(frozen=True)
class Reference:
    """A bending reference: theta and phi [rad], or plane angles via :meth:`from_planes`."""

    theta_rad: float
    phi_rad: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.theta_rad) and math.isfinite(self.phi_rad)):
            raise ValueError(f"reference must be finite, got {self.theta_rad}, {self.phi_rad}")
