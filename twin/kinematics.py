"""Constant-curvature kinematics of the catheter (thesis 2.23-2.34, equations.md 1.1).

Base frame (architecture.md): origin at site ``base``, z along the straight tube, x towards the
``xz+`` tendon, y towards the ``yz+`` tendon. A bend of angle ``theta`` in the plane of orientation
``phi`` puts the tip at x = rho sin phi, y = rho cos phi, z = (L / theta) sin theta with
rho = (L / theta)(1 - cos theta). Every function is well defined at theta = 0 (series expansions) and
vectorised over numpy arrays. Angles in radians, lengths in metres.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "tip_position",
    "tip_rotation",
    "point_at_arclength",
    "tip_to_bend",
    "tendon_length_changes",
    "plane_angles",
    "bend_from_plane_angles",
]

_SMALL = 1e-4  # below this |theta| use the Taylor series (error < 1e-17 relative)


def _sinc_terms(theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(sin t / t, (1 - cos t) / t), exact at t = 0."""
    t = np.asarray(theta, dtype=float)
    small = np.abs(t) < _SMALL
    safe = np.where(small, 1.0, t)
    t2 = t * t
    s = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(safe) / safe)
    c = np.where(small, t / 2.0 - t * t2 / 24.0, (1.0 - np.cos(safe)) / safe)
    return s, c


def tip_position(theta: ArrayLike, phi: ArrayLike, length_m: float) -> NDArray[np.float64]:
    """Tip position [m] of a constant-curvature arc, shape (..., 3) (thesis 2.23-2.31)."""
    return point_at_arclength(theta, phi, length_m, length_m)


def point_at_arclength(
    theta: ArrayLike, phi: ArrayLike, length_m: float, s_m: float
) -> NDArray[np.float64]:
    """Point at arc length ``s_m`` from the base on an arc of total angle ``theta``."""
    th = np.asarray(theta, dtype=float) * (s_m / length_m)
    ph = np.asarray(phi, dtype=float)
    s, c = _sinc_terms(th)
    rho = s_m * c
    return np.stack(np.broadcast_arrays(rho * np.sin(ph), rho * np.cos(ph), s_m * s), axis=-1)


def tip_rotation(theta: float, phi: float) -> NDArray[np.float64]:
    """Rotation (3x3, base frame) of the tip frame: its z axis is the tip tangent.

    The bend is a rotation by ``theta`` about the axis (-cos phi, sin phi, 0), which is the axis
    that turns +z towards (sin phi, cos phi, 0).
    """
    axis = np.array([-np.cos(phi), np.sin(phi), 0.0])
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


def tip_to_bend(
    tip_m: ArrayLike, length_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse constant-curvature map: tip position -> (theta, phi).

    Uses the tip's lateral distance rho and height z: for an arc, tan(theta / 2) = rho / z, which holds
    for every theta in [0, pi) independently of the arc length (the chord makes angle theta/2 with the
    base axis). phi = atan2(x, y), 0 at theta = 0. The length enters only through consistency, so a tip
    off the arc surface still gives the best chord-angle estimate.
    """
    p = np.asarray(tip_m, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(x, y)
    theta = 2.0 * np.arctan2(rho, z)
    phi = np.where(rho > 1e-12 * length_m, np.arctan2(x, y), 0.0)
    return theta, phi


def tendon_length_changes(theta: ArrayLike, phi: ArrayLike, offset_m: float) -> NDArray[np.float64]:
    """Length changes [m] of (xz+, xz-, yz+, yz-) (thesis 2.23-2.31).

    dl_xz+ = -a theta sin phi = -dl_xz-, dl_yz+ = -a theta cos phi = -dl_yz-.
    """
    th = np.asarray(theta, dtype=float)
    ph = np.asarray(phi, dtype=float)
    dxz = -offset_m * th * np.sin(ph)
    dyz = -offset_m * th * np.cos(ph)
    return np.stack(np.broadcast_arrays(dxz, -dxz, dyz, -dyz), axis=-1)


def plane_angles(
    theta: ArrayLike, phi: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Planar projections (thesis 2.33/2.34): theta_xz = theta sin phi, theta_yz = theta cos phi."""
    th = np.asarray(theta, dtype=float)
    ph = np.asarray(phi, dtype=float)
    return th * np.sin(ph), th * np.cos(ph)


def bend_from_plane_angles(
    theta_xz: ArrayLike, theta_yz: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`plane_angles`: theta = hypot, phi = atan2(theta_xz, theta_yz).

    At theta = 0, phi is 0 by convention (any phi gives the same straight tube).
    """
    a = np.asarray(theta_xz, dtype=float)
    b = np.asarray(theta_yz, dtype=float)
    theta = np.hypot(a, b)
    phi = np.where(theta > 0.0, np.arctan2(a, b), 0.0)
    return theta, phi
