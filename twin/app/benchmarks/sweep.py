"""Speed-up of ``catheter-twin sweep`` with 2 local workers over 1, on the same 8 cases.

Both sweeps run in this one benchmark, one after the other, so the machine's load is shared
between them: the thesis step with the PI on the true tip (truth sensor, per-case plots on, as
a sweep's default) over seeds 0..7, 60 s simulated each as ``catheter-twin run step`` (10 s
with ``quick``). The wall times include starting the worker processes (spawn: a fresh
interpreter importing the twin, about a second, in parallel), which a user waits for too; the
sweep-level plots are left out (the same serial work in both). On a 2-core machine shared with
other work the ratio measures the load as much as the engine.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from twin.app.sweep import run_sweep
from twin.app.sweep_cases import load_spec

__all__ = ["run", "sweep_wall_s", "CASES"]

CASES = 8
"""Cases of each timed sweep."""

_SPEC = """
name = "bench"
[base]
scenario = "step"
controller = "pi"
sensor = "truth"
duration_s = {duration_s}
[monte_carlo]
seeds = {cases}
"""


def sweep_wall_s(spec_path: Path, out_dir: Path, workers: int) -> float:
    """Wall time [s] of a whole local sweep of ``spec_path`` with ``workers`` processes."""
    outcome = run_sweep(
        load_spec(spec_path), out_dir, engine="local", workers=workers, progress=False, plots=False
    )
    if outcome.failed:
        raise RuntimeError(f"bench sweep: {outcome.failed} case(s) failed in {out_dir}")
    return outcome.wall_s


def run(quick: bool = False) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="catheter-twin-bench-sweep-") as tmp:
        folder = Path(tmp)
        spec = folder / "bench.toml"
        spec.write_text(_SPEC.format(duration_s=10.0 if quick else 60.0, cases=CASES))
        one = sweep_wall_s(spec, folder / "one", 1)
        two = sweep_wall_s(spec, folder / "two", 2)
    return {
        "sweep_1_worker_s": one,
        "sweep_2_workers_s": two,
        "sweep_speedup_2_workers": one / two,
    }
