"""Time to fit the default tendon material (``flexinol.npz``) to the three Flexinol curves."""

from __future__ import annotations

import time

from twin.params import PACKAGE_DATA_DIR
from twin.sma.data import read_isobaric
from twin.sma.fit import fit_three_phase

__all__ = ["run"]

_DATA = PACKAGE_DATA_DIR / "flexinol"


def run(quick: bool = False) -> dict[str, float | str | bool]:
    """``material_fit_s``: the default fit (300 neurons, 30 re-seeding rounds, LM refinement).

    ``quick`` skips the LM refinement (NNLS + re-seeding only, about 5x faster, RMSE about
    4-6e-4 instead of 3-4e-4); ``material_fit_mode`` says which was timed.
    """
    curves = [read_isobaric(_DATA / f"isobaric_{s}MPa.txt") for s in (50, 100, 200)]
    t0 = time.perf_counter()
    fit = fit_three_phase(curves, n_neurons=300, seed=0, refine=not quick)
    seconds = time.perf_counter() - t0
    return {
        "material_fit_s": seconds,
        "material_fit_mode": "nnls+reseed (quick, no LM refinement)" if quick else "full",
        "material_fit_quick": quick,
        "material_fit_rmse_max_strain": max(e["rmse_strain"] for e in fit.errors.values()),
    }
