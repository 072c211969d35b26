"""Speed of the full SMA loop without rendering, against bare ``mj_step`` on the same model.

The loop runs ``loop.hrnn_update_steps`` physics steps between HRNN updates and rewrites the tendon
springs each time. MuJoCo's discrete integrator costs more per step while the chain moves (about 44
against 37 us at N = 20 on the 2-core development machine: ``mj_effSolve`` works harder), so the
fair physics reference is the loop's own trajectory: the bare ``mj_step`` calls replay the spring
parameters the loop wrote, chunk by chunk, from the loop's start state (only the ``mj_step`` calls
are timed, and the replay must end in the loop's state, ``loop_replay_exact``).
``loop_network_evaluations_per_update`` is the load-line solve's health: HRNN evaluations per
implicit update in the recording (2.5 with Newton, 9.7 with the regula falsi before it).
``loop_cost_over_resting_mj_step`` keeps the first definition (bare steps from the loop's end
state with the springs frozen, where the chain comes to rest) for comparison, and
``loop_cost_over_plain_mj_step`` divides by plain ``mj_step`` on the bare chain (the physics
benchmark's reference, measured in the same run): the headline, since it is what a user compares
against. All three are printed side by side, with their references in microseconds.

The loop is deterministic, so it is recorded once (untimed, which also warms it up) and then timed
in ``REPEATS`` rounds of (loop from the same reset, its replay, the resting steps); the keys are
medians over the rounds, so a burst of load on the shared machine moves one round, not the result.
The ``_cpu`` keys use the thread's CPU time instead of the wall clock: equal to the wall keys when
the process was not descheduled (a core shared with other jobs still slows both alike).
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from twin.app.benchmarks.physics import bare_step_seconds
from twin.params import TwinParams
from twin.sim.catheter import Twin

__all__ = ["run", "REPEATS"]

REPEATS = 3

Chunk = tuple[np.ndarray, np.ndarray, np.ndarray, int]


def _record(tw: Twin, periods: int, duty: np.ndarray) -> list[Chunk]:
    """The spring parameters and motor controls before each ``mj_step`` call of the loop."""
    chunks: list[Chunk] = []
    step = tw._mj_step

    def recording_step(m: Any, d: Any, n: int) -> None:
        chunks.append((m.tendon_stiffness.copy(), m.tendon_lengthspring.copy(), d.ctrl.copy(), n))
        step(m, d, n)

    tw.reset(0)
    tw._mj_step = recording_step
    try:
        for _ in range(periods):
            tw.step(duty)
    finally:
        tw._mj_step = step
    return chunks


def _round(tw: Twin, periods: int, duty: np.ndarray, chunks: list[Chunk]) -> dict[str, float]:
    """One timed loop run from ``reset(0)``, its bare replay and the resting steps [s]."""
    model = tw.model
    tw.reset(0)
    start = mujoco.MjData(model)
    mujoco.mj_copyData(start, model, tw.data)
    w0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(periods):
        tw.step(duty)
    loop_wall, loop_cpu = time.perf_counter() - w0, time.thread_time() - c0
    # bare mj_step along the same trajectory
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, start)
    stiffness, lengthspring, ctrl = model.tendon_stiffness, model.tendon_lengthspring, data.ctrl
    bare_wall = bare_cpu = 0.0
    for k, length, u, n in chunks:
        stiffness[:] = k
        lengthspring[:] = length
        ctrl[:] = u
        w0, c0 = time.perf_counter(), time.thread_time()
        mujoco.mj_step(model, data, n)
        bare_wall += time.perf_counter() - w0
        bare_cpu += time.thread_time() - c0
    exact = bool(
        np.array_equal(data.qpos, tw.data.qpos) and np.array_equal(data.qvel, tw.data.qvel)
    )
    # the first definition: from the end state, springs frozen (the chain comes to rest)
    steps = sum(n for *_, n in chunks)
    rest = mujoco.MjData(model)
    mujoco.mj_copyData(rest, model, tw.data)
    w0 = time.perf_counter()
    mujoco.mj_step(model, rest, steps)
    rest_wall = time.perf_counter() - w0
    return {
        "loop": loop_wall,
        "loop_cpu": loop_cpu,
        "bare": bare_wall,
        "bare_cpu": bare_cpu,
        "rest": rest_wall,
        "steps": float(steps),
        "simulated": tw.time_s,
        "exact": float(exact),
    }


def run(quick: bool = False) -> dict[str, float]:
    params = TwinParams()
    tw = Twin(params, seed=0)
    seconds = 4.0 if quick else 20.0
    periods = int(seconds / tw.control_period_s)
    duty = np.array([1.0, 0.0, 0.0, 0.0])
    chunks = _record(tw, periods, duty)
    solve = tw._implicit  # the recording's load-line solves (the loop is deterministic)
    evaluations_per_update = solve.evaluations / max(solve.updates, 1)
    rounds = [_round(tw, periods, duty, chunks) for _ in range(REPEATS)]

    def median(f: Any) -> float:
        return float(np.median([f(r) for r in rounds]))

    plain_s = bare_step_seconds(params, 2000 if quick else 10000)
    return {
        "loop_cost_over_plain_mj_step": median(lambda r: r["loop"] / r["steps"]) / plain_s,
        "loop_plain_mj_step_us": plain_s * 1e6,
        "loop_real_time_factor": median(lambda r: r["simulated"] / r["loop"]),
        "loop_cost_over_mj_step": median(lambda r: r["loop"] / r["bare"]),
        "loop_us_per_physics_step": median(lambda r: 1e6 * r["loop"] / r["steps"]),
        "loop_mj_step_us": median(lambda r: 1e6 * r["bare"] / r["steps"]),
        "loop_overhead_us_per_physics_step": median(
            lambda r: 1e6 * (r["loop"] - r["bare"]) / r["steps"]
        ),
        "loop_real_time_factor_cpu": median(lambda r: r["simulated"] / r["loop_cpu"]),
        "loop_cost_over_mj_step_cpu": median(lambda r: r["loop_cpu"] / r["bare_cpu"]),
        "loop_cost_over_resting_mj_step": median(lambda r: r["loop"] / r["rest"]),
        "loop_replay_exact": min(r["exact"] for r in rounds),
        "loop_network_evaluations_per_update": evaluations_per_update,
    }
