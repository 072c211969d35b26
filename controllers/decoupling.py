"""Decoupled planes and the antagonistic PWM split (thesis 2.8.1, 4.1-4.4).

The four-tendon catheter is controlled as two independent planar (PCB) systems. A bend
(theta, phi) projects onto the planes as theta_xz = theta sin phi and theta_yz = theta cos phi
(2.33/2.34, 4.1/4.2); each plane's controller answers one signed command u in [-1, 1], and the
split sends a positive command to the ``+`` tendon and a negative one to the ``-`` tendon, never
both (2.8.1, with the seed's "u- = u" read as u- = |u|, equations.md 1.1).

Angles in radians. phi wrap-around needs no special care in the plane errors: sin and cos are
2 pi periodic, and at theta = 0 both projections are 0 whatever phi is, so the (undefined) phi of a
straight tube never produces an error.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput
from twin.measurement import Reference, TipMeasurement

__all__ = [
    "reference_planes",
    "measurement_planes",
    "plane_errors",
    "split_pair",
    "planes_to_duty",
    "duty_to_planes",
    "wrap_to_pi",
    "angle_difference",
]


def _planes(theta_rad: float, phi_rad: float) -> tuple[float, float]:
    """:func:`twin.kinematics.plane_angles` (2.33/2.34, 4.1/4.2) of one bend, on Python floats
    (numpy's ufuncs on scalars cost a few microseconds each, every control period)."""
    return theta_rad * math.sin(phi_rad), theta_rad * math.cos(phi_rad)


def reference_planes(reference: Reference) -> tuple[float, float]:
    """(theta_xz, theta_yz) of a reference [rad], (4.1/4.2) on the reference angles."""
    return _planes(float(reference.theta_rad), float(reference.phi_rad))


def measurement_planes(measurement: TipMeasurement) -> tuple[float, float]:
    """(theta_xz, theta_yz) of a measurement [rad], (4.1/4.2); raises if it is invalid.

    Raises:
        InvalidInput: the measurement is flagged invalid (its angles are placeholders).
    """
    if not measurement.valid:
        raise InvalidInput(
            f"measurement at t = {measurement.t_s} s is invalid ({measurement.reason!r}); "
            "its angles cannot be projected"
        )
    return _planes(float(measurement.theta_rad), float(measurement.phi_rad))


def plane_errors(reference: Reference, measurement: TipMeasurement) -> tuple[float, float]:
    """Plane tracking errors (e_xz, e_yz) [rad]. Implements (4.3)/(4.4).

    e_xz = theta_ref sin phi_ref - theta sin phi, e_yz = theta_ref cos phi_ref - theta cos phi.
    """
    r_xz, r_yz = reference_planes(reference)
    y_xz, y_yz = measurement_planes(measurement)
    return r_xz - y_xz, r_yz - y_yz


def _split(u: float) -> tuple[float, float]:
    """:func:`split_pair` of one finite command, on Python floats (the controllers' hot path)."""
    return (u if u >= 0.0 else 0.0), (-u if u < 0.0 else 0.0)


def _finite_command(u: float) -> float:
    v = float(u)
    if not math.isfinite(v):
        raise InvalidInput(f"plane command must be finite, got {v!r}")
    return v


def split_pair(u: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Antagonistic split of a signed plane command (2.8.1): (u+, u-), never both non-zero.

    u >= 0 gives u+ = u, u- = 0; otherwise u- = |u|, u+ = 0. Vectorised.

    Raises:
        InvalidInput: a command is NaN or infinite (a controller bug; the guard is not the place to
            hide it).
    """
    arr = np.asarray(u, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"plane command must be finite, got {arr.tolist()}")
    return np.where(arr >= 0.0, arr, 0.0), np.where(arr < 0.0, -arr, 0.0)


def planes_to_duty(u_xz: float, u_yz: float, saturate: bool = True) -> NDArray[np.float64]:
    """Two plane commands to the four duties (xz+, xz-, yz+, yz-) by the split of
    :func:`split_pair` (2.8.1), on Python floats: one array built, no numpy call per command
    (the numpy form cost 20-70 us per control period; docs/decisions.md 2026-12-20).

    Args:
        u_xz: signed xz-plane command (positive heats ``xz+``), nominally in [-1, 1].
        u_yz: signed yz-plane command (positive heats ``yz+``).
        saturate: clip each duty to [0, 1] (on by default; off only to inspect raw commands).

    Returns:
        Duties, shape (4,).

    Raises:
        InvalidInput: a command is NaN or infinite.
    """
    xp, xm = _split(_finite_command(u_xz))
    yp, ym = _split(_finite_command(u_yz))
    if saturate:
        return np.array([min(xp, 1.0), min(xm, 1.0), min(yp, 1.0), min(ym, 1.0)])
    return np.array([xp, xm, yp, ym])


def duty_to_planes(duty: ArrayLike) -> tuple[float, float]:
    """Inverse of :func:`planes_to_duty` for split duties: (d_xz+ - d_xz-, d_yz+ - d_yz-)."""
    d = np.asarray(duty, dtype=float)
    if d.shape != (4,):
        raise InvalidInput(f"duty must have shape (4,), got {d.shape}")
    return float(d[0] - d[1]), float(d[2] - d[3])


def wrap_to_pi(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Angle wrapped to (-pi, pi] (the range of ``TipMeasurement.phi_rad``)."""
    a = np.asarray(angle_rad, dtype=float)
    wrapped = np.mod(a + math.pi, 2.0 * math.pi) - math.pi
    return np.where(wrapped == -math.pi, math.pi, wrapped)


def angle_difference(a_rad: ArrayLike, b_rad: ArrayLike) -> NDArray[np.float64]:
    """Shortest signed difference a - b, wrapped to (-pi, pi]: phi errors across the +-pi seam."""
    return wrap_to_pi(np.asarray(a_rad, dtype=float) - np.asarray(b_rad, dtype=float))
