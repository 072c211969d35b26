"""The ``arc`` check: the statics of thesis Fig 2.10 (tendon tension -> constant-curvature arc),
as a run folder with a plot and a summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from twin.model.statics import arc_check
from twin.params import TwinParams
from twin.records.log import write_summary
from twin.records.plots import plot_arc

__all__ = ["run_arc"]


def run_arc(params: TwinParams, out_dir: Path) -> dict[str, Any]:
    """Pull each tendon to 15, 45, 90 deg; write ``arc.png`` and ``summary.json`` in ``out_dir``."""
    results = arc_check(params)
    rig = params.rig.replace(orientation=results[0].orientation)
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_arc(results, params, out_dir / "arc.png")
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
        "orientation": rig.orientation,  # the analytic arc has no weight: "none"
        "gravity_m_s2": list(rig.gravity_vector_m_s2),
        "max_tip_error_percent_l": max(r.tip_error_percent_l for r in results),
        "cases": rows,
    }
    write_summary(out_dir, summary)
    return summary
