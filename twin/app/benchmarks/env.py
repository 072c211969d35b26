"""Speed of the Gymnasium environment (``twin.envs``): steps per second without rendering.

One step is one control period Ts of THE loop on the twin (truth sensor, guard, observer), driven
by a random agent (uniform duties, seeded, the same every round). While the steps are timed, the
backend's ``write`` and ``read`` and the plant's ``Twin.step`` (thermal, HRNN, ``mj_step``) are
timed inside them, so one run splits each step into the physics, the backend's sample around it
(the true state, the tip) and the rest: the env's own cost (the loop, the guard, the observer,
the observation and the reward), ``env_overhead_us_per_step``. Medians over ``REPEATS`` rounds,
as the loop benchmark does, so a burst of load on a shared machine moves one round, not the
result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from twin.envs.catheter import CatheterEnv

__all__ = ["run", "REPEATS"]

REPEATS = 3
TARGET = (0.6, 0.8)  # (theta, phi) [rad]: the same episode every round


class _Timed:
    """Wraps a callable and sums the wall time spent in it."""

    def __init__(self, f: Callable[..., Any]) -> None:
        self.f, self.s = f, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.f(*args, **kwargs)
        finally:
            self.s += time.perf_counter() - t0


def _round(env: CatheterEnv, actions: np.ndarray) -> dict[str, float]:
    n = len(actions)
    t0 = time.perf_counter()
    env.reset(seed=0, options={"target": TARGET, "scatter_seed": 0})
    reset_s = time.perf_counter() - t0
    backend, plant = env.backend, env.backend.twin
    read, write = _Timed(backend.read), _Timed(backend.write)
    step = _Timed(plant.step)  # type: ignore[union-attr]
    backend.read, backend.write, plant.step = read, write, step  # type: ignore[method-assign, union-attr]
    try:
        w0, c0 = time.perf_counter(), time.thread_time()
        for a in actions:
            env.step(a)
        wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
    finally:  # the instance attributes go; the class's methods are back
        del backend.read, backend.write, plant.step  # type: ignore[union-attr]
    return {
        "env": wall / n,
        "env_cpu": cpu / n,
        "backend": (read.s + write.s) / n,
        "twin": step.s / n,
        "reset": reset_s,
    }


def run(quick: bool = False) -> dict[str, float]:
    env = CatheterEnv()
    steps = 500 if quick else 2000
    actions = np.random.default_rng(0).uniform(0.0, 1.0, (steps, 4)).astype(np.float32)
    env.reset(seed=0)
    for a in actions[:100]:  # warm-up: first-call costs, caches
        env.step(a)
    rounds = [_round(env, actions) for _ in range(REPEATS)]
    env.close()

    def median(f: Callable[[dict[str, float]], float]) -> float:
        return float(np.median([f(r) for r in rounds]))

    return {
        "env_steps_per_s": 1.0 / median(lambda r: r["env"]),
        "env_steps_per_s_cpu": 1.0 / median(lambda r: r["env_cpu"]),
        "env_us_per_step": median(lambda r: r["env"]) * 1e6,
        "env_twin_step_us": median(lambda r: r["twin"]) * 1e6,
        "env_backend_sample_us": median(lambda r: r["backend"] - r["twin"]) * 1e6,
        "env_overhead_us_per_step": median(lambda r: r["env"] - r["backend"]) * 1e6,
        "env_overhead_fraction": median(lambda r: (r["env"] - r["backend"]) / r["env"]),
        "env_reset_ms": median(lambda r: r["reset"]) * 1e3,
    }
