"""Speed of the HRNN: one update of 4 tendons x 400 three-phase neurons, and one PCB pair step."""

from __future__ import annotations

import time

import numpy as np

from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons
from twin.sma.pcb import AntagonisticPair

__all__ = ["run", "bench_neurons"]


def bench_neurons(n: int = 400, seed: int = 0) -> ThreePhaseNeurons:
    """Neurons from the section 3.8.3 ranges (T_f 20-30 C), seeded."""
    rng = np.random.default_rng(seed)
    return ThreePhaseNeurons(
        temperature_f_k=273.15 + rng.uniform(20.0, 30.0, n),
        slope_pa_k=rng.uniform(3e6, 2e7, n),
        sigma_twinned_pa=rng.uniform(2e7, 2.75e8, n),
        width_pa=rng.uniform(5e7, 6e8, n),
        weight=np.full(n, 1.0 / np.sqrt(n)),
    )


def _median_us(fn, calls: int, repeats: int = 5) -> float:
    per_call = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        per_call.append((time.perf_counter() - t0) / calls)
    return 1e6 * float(np.median(per_call))


def run(quick: bool = False) -> dict[str, float]:
    calls = 500 if quick else 5000
    h = ThreePhaseHRNN(bench_neurons().stacked(4))
    h.reset(300.0)
    stress = np.array([1e8, 8e7, 5e7, 0.0])
    temps = np.array([330.0, 310.0, 300.0, 297.0])
    h.update(stress, temps)
    update_us = _median_us(lambda: h.update(stress, temps), calls)
    lin_us = _median_us(h.linearisation, calls)
    nz = bench_neurons()
    pair = AntagonisticPair(nz, nz)
    pair.reset(297.15, 297.15)
    pair_us = _median_us(lambda: pair.step(330.0, 297.15), max(50, calls // 10))
    return {
        "hrnn_update_us": update_us,
        "hrnn_linearisation_us": lin_us,
        "pcb_series_step_us": pair_us,
    }
