"""PNG plots of a run, from its log arrays, and of the statics check.

Figures are made with matplotlib's object API (``matplotlib.figure.Figure``, which renders with
Agg when saved): nothing here touches pyplot or the process-wide backend, so importing or calling
these functions never changes a user's interactive matplotlib set-up.

:func:`run_figures` and :func:`tracking_figures` build the figures (file name -> Figure, to be
inspected); :func:`plot_run` and :func:`plot_tracking` save them into a run folder. What they draw:

* only series with at least one finite value, and a legend only on axes with labelled artists
  (an open-loop run has no measured theta, a run without a camera no measured phi);
* phi (true, measured, reference, and the phi error) only where the matching theta is at least
  :data:`PHI_UNDEFINED_BELOW_THETA_DEG`: the bending plane of a straight tube is undefined;
* the error panel zoomed to the 1st-99th percentile of the error after the first rise (the
  label says so when the transient runs off it), so a 50 deg transient does not flatten the
  steady state;
* the rise (10-90 %) and the settling time of a step, when the caller passes its metrics;
* the duties as steps (each row's duty is held over its period; the last row is the zero the
  shutdown writes, drawn as the drop at the end, not as a ramp);
* the guard's temperature limit on the temperature panel, when the caller passes it;
* one colour scale (temperature) over the four stress-strain panels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin.params import TENDON_NAMES, TwinParams

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from twin.model.statics import ArcResult

__all__ = [
    "PHI_UNDEFINED_BELOW_THETA_DEG",
    "ERROR_ZOOM_PERCENTILES",
    "ERROR_ZOOM_MIN_HALF_RANGE_DEG",
    "mask_phi",
    "error_zoom_limits",
    "run_figures",
    "tracking_figures",
    "plot_run",
    "plot_tracking",
    "plot_arc",
]

PHI_UNDEFINED_BELOW_THETA_DEG = 1.0
"""phi is not drawn where the matching theta is below this [deg] (the plane of a straight tube)."""

ERROR_ZOOM_PERCENTILES = (1.0, 99.0)
"""The error panel shows this percentile range of the error after the first rise (padded)."""

ERROR_ZOOM_MIN_HALF_RANGE_DEG = 1.0
"""The zoomed error panel always shows at least +- this [deg]."""

_RISE_FRACTION = 0.1
"""The zoom starts when the plane error first falls to this fraction of its largest value."""

_DPI = 110


def _subplots(*args: Any, **kwargs: Any) -> tuple[Any, Any]:
    """``(figure, axes)`` like ``pyplot.subplots``, on a figure pyplot does not know about."""
    from matplotlib.figure import Figure

    figure_keys = ("figsize", "dpi", "layout")
    fig = Figure(**{k: kwargs.pop(k) for k in figure_keys if k in kwargs})
    return fig, fig.subplots(*args, **kwargs)


def _finite(y: Any) -> bool:
    return bool(np.any(np.isfinite(np.asarray(y, dtype=float))))


def _plot(ax: Axes, x: Any, y: Any, *fmt: str, **kwargs: Any) -> Any:
    """``ax.plot`` for a series with at least one finite value; None (nothing drawn) otherwise."""
    if not (_finite(x) and _finite(y)):
        return None
    return ax.plot(x, y, *fmt, **kwargs)[0]


def _legend(ax: Axes, **kwargs: Any) -> None:
    """A legend when the axis has labelled artists; none (and no warning) otherwise."""
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(**kwargs)


def _column(log: Mapping[str, np.ndarray], key: str, n: int, shape: tuple[int, ...] = ()) -> Any:
    """``log[key]`` as floats, or all NaN when the log lacks the column."""
    if key in log:
        return np.asarray(log[key], dtype=float)
    return np.full((n, *shape), np.nan)


def mask_phi(phi_deg: Any, theta_deg: Any) -> np.ndarray:
    """``phi_deg`` with NaN where ``theta_deg`` is below :data:`PHI_UNDEFINED_BELOW_THETA_DEG`
    (or not finite): phi is undefined for a straight tube."""
    phi = np.array(phi_deg, dtype=float)
    theta = np.asarray(theta_deg, dtype=float)
    with np.errstate(invalid="ignore"):
        undefined = ~(np.abs(theta) >= PHI_UNDEFINED_BELOW_THETA_DEG)
    phi[undefined] = np.nan
    return phi


def error_zoom_limits(errors: list[np.ndarray], size_deg: np.ndarray) -> tuple[float, float] | None:
    """y-limits of the zoomed error panel, None when there is nothing finite to zoom on.

    ``errors``: the plotted error series [deg]; ``size_deg``: the error magnitude that defines the
    first rise (the zoom starts where it first falls to 10 % of its largest value after that
    value). The limits are
    the :data:`ERROR_ZOOM_PERCENTILES` of all errors from there on, padded by 15 % (0.2 deg at
    least), and include +- :data:`ERROR_ZOOM_MIN_HALF_RANGE_DEG`.
    """
    size = np.abs(np.asarray(size_deg, dtype=float))
    start = 0
    if _finite(size):
        at_peak = int(np.nanargmax(size))
        below = np.nonzero(size[at_peak:] <= _RISE_FRACTION * size[at_peak])[0]
        start = at_peak + int(below[0]) if below.size else 0
    values = np.concatenate([np.asarray(e, dtype=float)[start:] for e in errors])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    lo, hi = (float(v) for v in np.percentile(values, ERROR_ZOOM_PERCENTILES))
    pad = max(0.15 * (hi - lo), 0.2)
    m = ERROR_ZOOM_MIN_HALF_RANGE_DEG
    return min(lo - pad, -m), max(hi + pad, m)


def _metric(metrics: Mapping[str, Any] | None, key: str) -> float | None:
    """A metric as a float (NaN when it was computed but never reached), None when absent."""
    if metrics is None or key not in metrics:
        return None
    value = metrics[key]
    return float("nan") if value is None else float(value)


def _mark_step_metrics(
    axes: list[Axes], log: Mapping[str, np.ndarray], metrics: Mapping[str, Any] | None
) -> None:
    """The rise (10-90 %, a shaded span) and the settling time (a dashed line) of a step, on the
    theta panel (with labels) and the others (without); what was never reached is said in text."""
    rise = _metric(metrics, "rise_time_s")
    settling = _metric(metrics, "settling_time_s")
    t = np.asarray(log["t_s"], dtype=float)
    if len(t) == 0 or (rise is None and settling is None):
        return
    t0 = float(t[0])
    missing = []
    if rise is not None and math.isfinite(rise):
        # where the rise began: the first 10 % crossing, as step_metrics measures it
        theta = np.asarray(log["theta_deg"], dtype=float)
        span = float(np.asarray(log["theta_ref_deg"], dtype=float)[-1]) - float(theta[0])
        reached = (theta - theta[0]) * np.sign(span) >= abs(_RISE_FRACTION * span)
        if span != 0 and np.any(reached):
            t10 = float(t[np.argmax(reached)])
            for k, ax in enumerate(axes):
                ax.axvspan(
                    t10,
                    t10 + rise,
                    color="tab:green",
                    alpha=0.12,
                    lw=0,
                    label=f"rise 10-90 %: {rise:.2f} s" if k == 0 else None,
                )
    elif rise is not None:
        missing.append("rise: never 90 %")
    if settling is not None and math.isfinite(settling):
        for k, ax in enumerate(axes):
            ax.axvline(
                t0 + settling,
                color="tab:green",
                ls="--",
                lw=1.0,
                label=f"settled: {settling:.2f} s" if k == 0 else None,
            )
    elif settling is not None:
        missing.append("not settled")
    if missing:
        axes[0].text(
            0.99,
            0.03,
            "; ".join(missing),
            transform=axes[0].transAxes,
            ha="right",
            va="bottom",
            fontsize=8,
            color="tab:green",
        )


def _temperatures(log: Mapping[str, np.ndarray], n: int) -> tuple[np.ndarray, str]:
    """The temperatures to draw and what they are: true (twin), else measured, else estimated."""
    for key, what in (
        ("temperature_c", ""),
        ("temperature_measured_c", " (measured)"),
        ("temperature_estimate_c", " (estimate)"),
    ):
        temps = _column(log, key, n, (len(TENDON_NAMES),))
        if _finite(temps):
            return temps, what
    return _column(log, "temperature_c", n, (len(TENDON_NAMES),)), ""


def run_figures(
    log: Mapping[str, np.ndarray], title: str, *, temperature_limit_c: float | None = None
) -> dict[str, Figure]:
    """The figures of every run, by file name: ``bend_temperature_current.png`` (bending angle,
    temperatures with the guard's ``temperature_limit_c`` [C] when given, currents) and
    ``stress_strain.png`` (the tendons' loops on one temperature colour scale)."""
    t = np.asarray(log["t_s"], dtype=float)
    n = len(t)
    figures: dict[str, Figure] = {}
    fig, axes = _subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    _plot(ax, t, _column(log, "theta_deg", n), label="theta (true)")
    _plot(ax, t, _column(log, "theta_measured_deg", n), "--", lw=0.8, label="theta (measured)")
    _plot(ax, t, _column(log, "theta_ref_deg", n), ":", color="k", label="reference")
    ax.set_ylabel("bending angle [deg]")
    _legend(ax, fontsize=8)
    ax.set_title(title)
    temps, what = _temperatures(log, n)
    current = _column(log, "current_a", n, (len(TENDON_NAMES),))
    for i, name in enumerate(TENDON_NAMES):
        colour = f"C{i}"
        _plot(axes[1], t, temps[:, i], color=colour, label=f"{name}{what}")
        _plot(axes[2], t, current[:, i], color=colour, label=name)
    limit = temperature_limit_c
    if limit is not None and math.isfinite(limit):
        axes[1].axhline(limit, color="r", ls="--", lw=1.2, label="limit")
        lo, hi = axes[1].get_ylim()  # room above the line for the legend
        top = max(hi, limit)
        axes[1].set_ylim(lo, top + 0.2 * (top - lo))
    else:
        limit = None
    axes[1].set_ylabel("temperature [C]")
    axes[2].set_ylabel("current (rms) [A]")
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
    _legend(axes[1], fontsize=8, ncol=5, loc="best" if limit is None else "upper right")
    _legend(axes[2], fontsize=8, ncol=4)
    fig.tight_layout()
    figures["bend_temperature_current.png"] = fig

    fig, axes = _subplots(2, 2, figsize=(9, 7), layout="constrained")
    strain = _column(log, "strain", n, (len(TENDON_NAMES),))
    stress = _column(log, "stress_pa", n, (len(TENDON_NAMES),))
    colour_t = _column(log, "temperature_c", n, (len(TENDON_NAMES),))
    coloured = _finite(colour_t)
    vmin = float(np.nanmin(colour_t)) if coloured else None
    vmax = float(np.nanmax(colour_t)) if coloured else None
    sc = None
    for ax, (i, name) in zip(axes.flat, enumerate(TENDON_NAMES), strict=True):
        if coloured:
            sc = ax.scatter(
                strain[:, i] * 100,
                stress[:, i] / 1e6,
                c=colour_t[:, i],
                s=2,
                cmap="plasma",
                vmin=vmin,
                vmax=vmax,
            )
        else:
            ax.scatter(strain[:, i] * 100, stress[:, i] / 1e6, s=2)
        ax.set_title(f"{name}")
        ax.set_xlabel("strain [%]")
        ax.set_ylabel("stress [MPa]")
        ax.grid(True, alpha=0.3)
    if sc is not None:
        fig.colorbar(sc, ax=list(axes.flat), label="T [C]", shrink=0.9)
        fig.suptitle("tendon stress-strain loops (colour: temperature, one scale)")
    else:
        fig.suptitle("tendon stress-strain loops")
    figures["stress_strain.png"] = fig
    return figures


def tracking_figures(
    log: Mapping[str, np.ndarray],
    title: str,
    length_m: float,
    targets_m: Any = None,
    *,
    metrics: Mapping[str, Any] | None = None,
) -> dict[str, Figure]:
    """The closed-loop figures, by file name: ``tracking.png`` (theta and phi vs reference, the
    zoomed plane errors, duties; the rise and settling of ``metrics`` -- ``rise_time_s``,
    ``settling_time_s`` as :func:`twin.records.metrics.step_metrics` gives them, None/NaN = never
    reached -- when present) and ``tip_path.png`` (tip path vs reference, and the tip targets,
    numbered, when given)."""
    from twin.kinematics import plane_angles, tip_position
    from twin.records.metrics import wrap_deg

    t = np.asarray(log["t_s"], dtype=float)
    n = len(t)
    theta, phi = log["theta_deg"], log["phi_deg"]
    theta_m = _column(log, "theta_measured_deg", n)
    phi_m = _column(log, "phi_measured_deg", n)
    theta_r, phi_r = log["theta_ref_deg"], log["phi_ref_deg"]
    th, ph = np.radians(theta), np.radians(phi)
    th_r, ph_r = np.radians(theta_r), np.radians(phi_r)
    figures: dict[str, Figure] = {}
    fig, axes = _subplots(4, 1, figsize=(9, 11), sharex=True)
    _plot(axes[0], t, theta_r, "k:", label="reference")
    _plot(axes[0], t, theta, label="true")
    _plot(axes[0], t, theta_m, "--", lw=0.8, label="measured (held)")
    axes[0].set_ylabel("theta [deg]")
    axes[0].set_title(title)
    _plot(axes[1], t, mask_phi(phi_r, theta_r), "k:", label="reference")
    _plot(axes[1], t, mask_phi(phi, theta), label="true")
    _plot(axes[1], t, mask_phi(phi_m, theta_m), "--", lw=0.8, label="measured (held)")
    axes[1].set_ylabel(f"phi [deg]\n(where theta >= {PHI_UNDEFINED_BELOW_THETA_DEG:g} deg)")
    xz, yz = plane_angles(th, ph)
    xz_r, yz_r = plane_angles(th_r, ph_r)
    e_xz, e_yz = np.degrees(xz_r - xz), np.degrees(yz_r - yz)
    e_phi = mask_phi(mask_phi(wrap_deg(np.asarray(phi_r) - np.asarray(phi)), theta), theta_r)
    _plot(axes[2], t, e_xz, label="xz plane error")
    _plot(axes[2], t, e_yz, label="yz plane error")
    _plot(axes[2], t, e_phi, lw=0.6, label="phi error")
    axes[2].set_ylabel("error [deg]")
    limits = error_zoom_limits([e_xz, e_yz, e_phi], np.hypot(e_xz, e_yz))
    if limits is not None:
        axes[2].set_ylim(*limits)
        shown = np.concatenate([e_xz, e_yz, e_phi])
        shown = shown[np.isfinite(shown)]
        if np.any((shown < limits[0]) | (shown > limits[1])):
            p0, p1 = ERROR_ZOOM_PERCENTILES
            axes[2].set_ylabel(f"error [deg]\n(zoomed: {p0:g}-{p1:g} % after the rise)")
    duty = _column(log, "duty", n, (len(TENDON_NAMES),))
    for i, name in enumerate(TENDON_NAMES):
        _plot(axes[3], t, duty[:, i], drawstyle="steps-post", label=name)
    axes[3].set_ylabel("duty (held per period)")
    axes[3].set_xlabel("t [s]")
    _mark_step_metrics([axes[0], axes[2]], log, metrics)
    for a in axes:
        a.grid(True, alpha=0.3)
        _legend(a, fontsize=7, ncol=4)
    fig.tight_layout()
    figures["tracking.png"] = fig

    ref_tip = tip_position(th_r, ph_r, length_m)
    tip_true = _column(log, "tip_true_m", n, (3,))
    tip_meas = _column(log, "tip_measured_m", n, (3,))
    fig, axes = _subplots(1, 2, figsize=(10, 5))
    for ax, (i, j, names) in zip(axes, ((0, 1, ("x", "y")), (0, 2, ("x", "z"))), strict=True):
        _plot(ax, ref_tip[:, i] * 1e3, ref_tip[:, j] * 1e3, "k:", label="reference")
        if targets_m is not None:
            pts = np.asarray(targets_m, dtype=float) * 1e3
            ax.plot(pts[:, i], pts[:, j], "rx", ms=8, mew=2, label="targets")
            for k, pt in enumerate(pts):
                ax.annotate(str(k + 1), (pt[i], pt[j]), textcoords="offset points", xytext=(4, 4))
        _plot(ax, tip_true[:, i] * 1e3, tip_true[:, j] * 1e3, label="true tip")
        _plot(ax, tip_meas[:, i] * 1e3, tip_meas[:, j] * 1e3, "--", lw=0.8, label="measured tip")
        ax.set_xlabel(f"{names[0]} [mm]")
        ax.set_ylabel(f"{names[1]} [mm]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        _legend(ax, fontsize=8)
    axes[0].set_title("tip path, top view")
    axes[1].set_title("tip path, side view")
    fig.tight_layout()
    figures["tip_path.png"] = fig
    return figures


def _save(figures: Mapping[str, Figure], out_dir: Path) -> list[Path]:
    paths = []
    for name, fig in figures.items():
        paths.append(Path(out_dir) / name)
        fig.savefig(paths[-1], dpi=_DPI)
    return paths


def plot_run(
    log: Mapping[str, np.ndarray],
    out_dir: Path,
    title: str,
    *,
    temperature_limit_c: float | None = None,
) -> list[Path]:
    """Bending angle, temperatures (with the guard's limit [C] when given), currents,
    stress-strain loops (:func:`run_figures`) into ``out_dir``; returns the PNG paths."""
    return _save(run_figures(log, title, temperature_limit_c=temperature_limit_c), out_dir)


def plot_tracking(
    log: Mapping[str, np.ndarray],
    out_dir: Path,
    title: str,
    length_m: float,
    targets_m: Any = None,
    *,
    metrics: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Closed-loop plots (:func:`tracking_figures`) into ``out_dir``; returns the PNG paths.
    ``metrics``: the run's step metrics (``rise_time_s``, ``settling_time_s``) to mark."""
    return _save(tracking_figures(log, title, length_m, targets_m, metrics=metrics), out_dir)


def plot_arc(results: list[ArcResult], params: TwinParams, path: Path) -> None:
    """MuJoCo tips against the analytic arcs, one panel per plane (thesis Fig 2.10)."""
    from twin import kinematics
    from twin.model.statics import BEND_PHI_RAD

    length = params.tube.length_m
    fig, axes = _subplots(1, 2, figsize=(10, 5), sharey=True)
    s = np.linspace(0.0, length, 100)
    for ax, (plane, tendons) in zip(
        axes, (("xz", ("xz+", "xz-")), ("yz", ("yz+", "yz-"))), strict=True
    ):
        lateral = 0 if plane == "xz" else 1
        for r in results:
            if r.tendon not in tendons:
                continue
            th = math.radians(r.theta_target_deg)
            pts = np.array(
                [kinematics.point_at_arclength(th, BEND_PHI_RAD[r.tendon], length, si) for si in s]
            )
            ax.plot(pts[:, lateral] * 1e3, pts[:, 2] * 1e3, color="0.6", lw=1)
            ax.plot(
                r.tip_m[lateral] * 1e3,
                r.tip_m[2] * 1e3,
                "o",
                ms=5,
                label=f"{r.tendon} {r.theta_target_deg:.0f} deg: {r.tip_error_percent_l:.3f} %L",
            )
        ax.set_title(f"{plane} plane: MuJoCo tip (dots) vs analytic arc (lines)")
        ax.set_xlabel(f"{plane[0]} [mm]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        _legend(ax, fontsize=7, loc="lower center")
    axes[0].set_ylabel("z [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
