"""Control metrics of a closed-loop run (the ones the thesis and its users compare, section 4.5).

All angles in degrees here (they go straight into ``summary.json``); phi errors are wrapped to
[-180, 180). Metrics use the true bend of the twin (what the catheter did), not the tracker's
estimate of it; the log holds both.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "wrap_deg",
    "step_metrics",
    "tracking_metrics",
    "tendon_energy_j",
    "pulse_metrics",
    "path_metrics",
]


def wrap_deg(angle_deg: np.ndarray) -> np.ndarray:
    """Wrap to [-180, 180)."""
    return (np.asarray(angle_deg) + 180.0) % 360.0 - 180.0


def step_metrics(
    t_s: np.ndarray,
    theta_deg: np.ndarray,
    phi_deg: np.ndarray,
    theta_ref_deg: float,
    phi_ref_deg: float,
    *,
    band_deg: float = 0.5,
    hold_s: float = 10.0,
) -> dict[str, float]:
    """Rise time (10-90 %), settling time (to within ``band_deg``), overshoot, steady state.

    The steady-state errors are mean absolute errors over the last ``hold_s`` of the run.
    Times that are never reached are NaN (null in JSON).
    """
    start = float(theta_deg[0])
    span = theta_ref_deg - start
    nan = float("nan")

    def first_time(level: float) -> float:
        reached = (theta_deg - start) * np.sign(span) >= abs(level)
        return float(t_s[np.argmax(reached)] - t_s[0]) if np.any(reached) else nan

    rise = first_time(0.9 * span) - first_time(0.1 * span) if span != 0 else nan
    outside = np.abs(theta_deg - theta_ref_deg) > band_deg
    if not np.any(outside):
        settling = 0.0
    elif outside[-1]:
        settling = nan
    else:
        settling = float(t_s[np.nonzero(outside)[0][-1] + 1] - t_s[0])
    overshoot = float(max(0.0, np.max((theta_deg - theta_ref_deg) * np.sign(span or 1.0))))
    hold = t_s >= t_s[-1] - hold_s
    return {
        "rise_time_s": rise,
        "settling_time_s": settling,
        "overshoot_deg": overshoot,
        "steady_state_error_theta_deg": float(np.mean(np.abs(theta_deg[hold] - theta_ref_deg))),
        "steady_state_error_phi_deg": float(np.mean(np.abs(wrap_deg(phi_deg[hold] - phi_ref_deg)))),
    }


def tracking_metrics(
    t_s: np.ndarray,
    theta_deg: np.ndarray,
    phi_deg: np.ndarray,
    theta_ref_deg: np.ndarray,
    phi_ref_deg: np.ndarray,
    window_s: tuple[float, float],
) -> dict[str, float]:
    """RMS errors in theta and (wrapped) phi over ``window_s``."""
    sel = (t_s >= window_s[0]) & (t_s <= window_s[1])
    if not np.any(sel):
        return {"rms_error_theta_deg": float("nan"), "rms_error_phi_deg": float("nan")}
    e_theta = theta_deg[sel] - theta_ref_deg[sel]
    e_phi = wrap_deg(phi_deg[sel] - phi_ref_deg[sel])
    return {
        "rms_error_theta_deg": float(math.sqrt(np.mean(e_theta**2))),
        "rms_error_phi_deg": float(math.sqrt(np.mean(e_phi**2))),
    }


def tendon_energy_j(
    t_s: np.ndarray,
    current_a: np.ndarray,
    fraction_austenite: np.ndarray,
    length_m: float,
    area_m2: float,
    resistivity_martensite_ohm_m: float,
    resistivity_austenite_ohm_m: float,
) -> list[float]:
    """Electrical energy per tendon [J]: the integral of i^2 R(x_A) dt (thesis 2.16).

    Row k of the log holds the current applied over the control period that ends at row k.
    """
    r = (length_m / area_m2) * (
        resistivity_martensite_ohm_m * (1.0 - fraction_austenite)
        + resistivity_austenite_ohm_m * fraction_austenite
    )
    power = current_a**2 * r
    dt = np.diff(t_s)
    return [float(np.sum(power[1:, i] * dt)) for i in range(current_a.shape[1])]


def _time_to_fraction(t: np.ndarray, y: np.ndarray, fraction: float) -> float:
    """First time (from t[0]) at which y - y[0] reaches ``fraction`` of its maximum rise."""
    rise = y - y[0]
    peak = float(np.max(rise))
    if peak <= 0:
        return float("nan")
    level = fraction * peak
    i = int(np.argmax(rise >= level))
    if i == 0:
        return 0.0
    # linear interpolation between the samples around the crossing
    t0, t1, r0, r1 = t[i - 1], t[i], rise[i - 1], rise[i]
    return float(t0 + (level - r0) * (t1 - t0) / (r1 - r0) - t[0])


def pulse_metrics(
    t_s: np.ndarray,
    theta_deg: np.ndarray,
    temperature_k: np.ndarray,
    period_s: float,
    on_fraction: float = 0.5,
) -> dict[str, object]:
    """Metrics of a pulse run on xz+ (issue: heating and temperature time constants, peaks)."""
    on_s = on_fraction * period_s
    first_on = t_s < on_s
    temp = temperature_k[:, 0]
    metrics: dict[str, object] = {
        "heating_time_constant_s": _time_to_fraction(t_s[first_on], theta_deg[first_on], 0.632),
        "temperature_time_constant_s": _time_to_fraction(t_s[first_on], temp[first_on], 0.632),
        "peak_bend_deg": float(np.max(theta_deg)),
        "peak_temperature_k": float(np.max(temp)),
    }
    first_cycle = t_s < period_s
    metrics["residual_bend_deg"] = (
        float(theta_deg[first_cycle][-1]) if t_s[-1] >= period_s - 1.0 else float("nan")
    )
    peaks = []
    n_cycles = int(math.ceil(t_s[-1] / period_s))
    for k in range(n_cycles):
        sel = (t_s >= k * period_s) & (t_s < (k + 1) * period_s)
        if np.any(sel):
            peaks.append(float(np.max(temp[sel])))
    metrics["peak_temperature_k_per_cycle"] = peaks
    return metrics


def path_metrics(
    t_s: np.ndarray,
    tip_m: np.ndarray,
    targets_m: np.ndarray,
    windows_s: list[tuple[float, float]] | tuple[tuple[float, float], ...],
    *,
    settle_window_s: float = 1.0,
    reached_mm: float = 1.0,
) -> dict[str, object]:
    """How well the tip visited a path of targets (thesis 4.5.2, ablation points).

    Each target's error is the mean distance of the tip from it over the last ``settle_window_s``
    of its window (when the tip should be there); ``points_reached`` counts errors within
    ``reached_mm``. ``path_rms_error_mm`` / ``path_max_error_mm`` are the RMS / largest of them.
    """
    tip = np.asarray(tip_m, dtype=float)
    errors = []
    for target, (t0, t1) in zip(np.asarray(targets_m, dtype=float), windows_s, strict=True):
        sel = (t_s >= max(t0, t1 - settle_window_s)) & (t_s <= t1)
        if not np.any(sel):
            errors.append(float("nan"))
            continue
        errors.append(float(np.mean(np.linalg.norm(tip[sel] - target, axis=1)) * 1e3))
    arr = np.asarray(errors)
    finite = arr[np.isfinite(arr)]
    return {
        "point_errors_mm": errors,
        "points_reached": int(np.sum(finite <= reached_mm)),
        "points_total": len(errors),
        "path_rms_error_mm": float(np.sqrt(np.mean(finite**2))) if finite.size else float("nan"),
        "path_max_error_mm": float(np.max(finite)) if finite.size else float("nan"),
    }
