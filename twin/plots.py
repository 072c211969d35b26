"""PNG plots of a run, from its log arrays (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from twin.params import TENDON_NAMES  # noqa: E402

__all__ = ["plot_run"]


def plot_run(log: dict[str, np.ndarray], out_dir: Path, title: str) -> list[Path]:
    """Bending angle, temperatures, inputs, stress-strain loops; returns the PNG paths."""
    t = log["t_s"]
    paths = []
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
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
    plt.close(fig)

    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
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
    plt.close(fig)
    return paths
