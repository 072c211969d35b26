"""The ``arc`` run: the statics check of thesis Fig 2.10, as a run folder with a plot."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from twin import kinematics  # noqa: E402
from twin.params import TwinParams  # noqa: E402
from twin.record import write_summary  # noqa: E402
from twin.statics import BEND_PHI_RAD, ArcResult, arc_check  # noqa: E402

__all__ = ["run_arc"]


def _plot(results: list[ArcResult], params: TwinParams, path: Path) -> None:
    length = params.tube.length_m
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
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
    plt.close(fig)


def run_arc(params: TwinParams, out_dir: Path) -> dict:
    """Pull each tendon to 15, 45, 90 deg; write ``arc.png`` and ``summary.json`` in ``out_dir``."""
    results = arc_check(params)
    out_dir.mkdir(parents=True, exist_ok=True)
    _plot(results, params, out_dir / "arc.png")
    rows = [
        {
            "tendon": r.tendon,
            "theta_target_deg": r.theta_target_deg,
            "tension_n": r.tension_n,
            "theta_deg": r.theta_deg,
            "tip_error_mm": r.tip_error_m * 1e3,
            "tip_error_percent_l": r.tip_error_percent_l,
        }
        for r in results
    ]
    summary = {
        "scenario": "arc",
        "complete": True,
        "n_segments": params.sim.n_segments,
        "max_tip_error_percent_l": max(r.tip_error_percent_l for r in results),
        "cases": rows,
    }
    write_summary(out_dir, summary)
    return summary
