"""PNG plots of a run, from its log arrays, and of the statics check.

Figures are made with matplotlib's object API (``matplotlib.figure.Figure``, which renders with
Agg when saved): nothing here touches pyplot or the process-wide backend, so importing or calling
these functions never changes a user's interactive matplotlib set-up.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin.params import TENDON_NAMES, TwinParams

if TYPE_CHECKING:
    from twin.model.statics import ArcResult

__all__ = ["plot_run", "plot_tracking", "plot_arc"]


def _subplots(*args: Any, **kwargs: Any) -> tuple[Any, Any]:
    """``(figure, axes)`` like ``pyplot.subplots``, on a figure pyplot does not know about."""
    from matplotlib.figure import Figure

    figure_keys = ("figsize", "dpi")
    fig = Figure(**{k: kwargs.pop(k) for k in figure_keys if k in kwargs})
    return fig, fig.subplots(*args, **kwargs)


def plot_run(log: dict[str, np.ndarray], out_dir: Path, title: str) -> list[Path]:
    """Bending angle, temperatures, inputs, stress-strain loops; returns the PNG paths."""
    t = log["t_s"]
    paths = []
    fig, axes = _subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, log["theta_deg"], label="theta (true)")
    if np.any(np.isfinite(log["theta_measured_deg"])):
        ax.plot(t, log["theta_measured_deg"], "--", label="theta (measured)")
    if np.any(np.isfinite(log["theta_ref_deg"])):
        ax.plot(t, log["theta_ref_deg"], ":", color="k", label="reference")
    ax.set_ylabel("bending angle [deg]")
    ax.legend(fontsize=8)
    ax.set_title(title)
    for i, name in enumerate(TENDON_NAMES):
        axes[1].plot(t, log["temperature_c"][:, i], label=name)
        axes[2].plot(t, log["current_a"][:, i], label=name)
    axes[1].set_ylabel("temperature [C]")
    axes[2].set_ylabel("current (rms) [A]")
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8, ncol=4)
    fig.tight_layout()
    paths.append(out_dir / "bend_temperature_current.png")
    fig.savefig(paths[-1], dpi=110)

    fig, axes = _subplots(2, 2, figsize=(9, 7))
    for ax, (i, name) in zip(axes.flat, enumerate(TENDON_NAMES), strict=True):
        sc = ax.scatter(
            log["strain"][:, i] * 100,
            log["stress_pa"][:, i] / 1e6,
            c=log["temperature_c"][:, i],
            s=2,
            cmap="plasma",
        )
        ax.set_title(f"{name}")
        ax.set_xlabel("strain [%]")
        ax.set_ylabel("stress [MPa]")
        ax.grid(True, alpha=0.3)
        fig.colorbar(sc, ax=ax, label="T [C]")
    fig.suptitle("tendon stress-strain loops (colour: temperature)")
    fig.tight_layout()
    paths.append(out_dir / "stress_strain.png")
    fig.savefig(paths[-1], dpi=110)
    return paths


def plot_tracking(
    log: dict[str, np.ndarray],
    out_dir: Path,
    title: str,
    length_m: float,
    targets_m: Any = None,
) -> list[Path]:
    """Closed-loop plots: theta and phi vs reference, plane errors, duties; tip path vs reference
    (and the tip targets, numbered, when given)."""
    from twin.kinematics import plane_angles, tip_position
    from twin.records.metrics import wrap_deg

    t = log["t_s"]
    th, ph = np.radians(log["theta_deg"]), np.radians(log["phi_deg"])
    th_r, ph_r = np.radians(log["theta_ref_deg"]), np.radians(log["phi_ref_deg"])
    fig, axes = _subplots(4, 1, figsize=(9, 11), sharex=True)
    axes[0].plot(t, log["theta_ref_deg"], "k:", label="reference")
    axes[0].plot(t, log["theta_deg"], label="true")
    axes[0].plot(t, log["theta_measured_deg"], "--", lw=0.8, label="measured (held)")
    axes[0].set_ylabel("theta [deg]")
    axes[0].set_title(title)
    axes[1].plot(t, log["phi_ref_deg"], "k:", label="reference")
    axes[1].plot(t, log["phi_deg"], label="true")
    axes[1].plot(t, log["phi_measured_deg"], "--", lw=0.8, label="measured (held)")
    axes[1].set_ylabel("phi [deg]")
    xz, yz = plane_angles(th, ph)
    xz_r, yz_r = plane_angles(th_r, ph_r)
    axes[2].plot(t, np.degrees(xz_r - xz), label="xz plane error")
    axes[2].plot(t, np.degrees(yz_r - yz), label="yz plane error")
    axes[2].plot(t, wrap_deg(log["phi_ref_deg"] - log["phi_deg"]), lw=0.6, label="phi error")
    axes[2].set_ylabel("error [deg]")
    for i, name in enumerate(TENDON_NAMES):
        axes[3].plot(t, log["duty"][:, i], label=name)
    axes[3].set_ylabel("duty")
    axes[3].set_xlabel("t [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    paths = [out_dir / "tracking.png"]
    fig.savefig(paths[0], dpi=110)

    ref_tip = tip_position(th_r, ph_r, length_m)
    fig, axes = _subplots(1, 2, figsize=(10, 5))
    for ax, (i, j, names) in zip(axes, ((0, 1, ("x", "y")), (0, 2, ("x", "z"))), strict=True):
        ax.plot(ref_tip[:, i] * 1e3, ref_tip[:, j] * 1e3, "k:", label="reference")
        if targets_m is not None:
            pts = np.asarray(targets_m, dtype=float) * 1e3
            ax.plot(pts[:, i], pts[:, j], "rx", ms=8, mew=2, label="targets")
            for k, pt in enumerate(pts):
                ax.annotate(str(k + 1), (pt[i], pt[j]), textcoords="offset points", xytext=(4, 4))
        ax.plot(log["tip_true_m"][:, i] * 1e3, log["tip_true_m"][:, j] * 1e3, label="true tip")
        ax.plot(
            log["tip_measured_m"][:, i] * 1e3,
            log["tip_measured_m"][:, j] * 1e3,
            "--",
            lw=0.8,
            label="measured tip",
        )
        ax.set_xlabel(f"{names[0]} [mm]")
        ax.set_ylabel(f"{names[1]} [mm]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("tip path, top view")
    axes[1].set_title("tip path, side view")
    fig.tight_layout()
    paths.append(out_dir / "tip_path.png")
    fig.savefig(paths[-1], dpi=110)
    return paths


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
        ax.legend(fontsize=7, loc="lower center")
    axes[0].set_ylabel("z [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
