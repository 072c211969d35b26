"""Guarded MuJoCo stepping: a warning or a non-finite state becomes a :class:`PhysicsError`.

MuJoCo reports trouble (bad qacc, unstable simulation, too many contacts) through ``data.warning``
counters and carries on with a reset state; a twin that silently resets is worse than one that stops
and says when it went wrong (dm_control's ``check_invalid_state`` does the same).
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.errors import PhysicsError

__all__ = ["step", "check_state", "flush_subnormal_velocities", "tendon_jacobian"]

_WARNING_NAMES = {
    int(w.value): name for name, w in mujoco.mjtWarning.__members__.items() if name != "mjNWARNING"
}


def check_state(model: mujoco.MjModel, data: mujoco.MjData, since_s: float | None = None) -> None:
    """Raise :class:`PhysicsError` if MuJoCo warned or the state is not finite.

    MuJoCo resets the state (and its clock) after a bad-state warning, so the time of the trouble
    is the time before the steps being checked: pass it as ``since_s``.
    """
    when = f"t = {data.time if since_s is None else since_s:.6f} s"
    for index, name in _WARNING_NAMES.items():
        if index < len(data.warning) and data.warning[index].number > 0:
            raise PhysicsError(
                f"MuJoCo warning {name} in the step from {when} "
                f"(count {data.warning[index].number}, info {data.warning[index].lastinfo})"
            )
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        raise PhysicsError(f"non-finite state after the step from {when}")


def step(model: mujoco.MjModel, data: mujoco.MjData, nstep: int = 1) -> None:
    """``mj_step`` ``nstep`` times, then :func:`check_state` naming the start time."""
    start = float(data.time)
    mujoco.mj_step(model, data, nstep)
    check_state(model, data, since_s=start)


def tendon_jacobian(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """d l / d q of every tendon, dense (ntendon, nv) [m/rad], as of the last ``mj_fwdPosition``.

    MuJoCo keeps ``ten_J`` in compressed rows (``ten_J_rownnz``, ``ten_J_rowadr``,
    ``ten_J_colind``). Where every tendon touches every degree of freedom (spatial tendons along
    the whole chain) the compressed rows are the dense matrix and this is a view of MuJoCo's
    buffer, current after every step; otherwise (fixed tendons, whose Jacobian is constant, or
    segment tendons) a dense copy.
    """
    full = np.tile(np.arange(model.nv), model.ntendon)
    if model.nJten == full.size and np.array_equal(model.ten_J_colind, full):
        return data.ten_J.reshape(model.ntendon, model.nv)  # type: ignore[no-any-return]
    dense = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(
        dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind
    )
    return dense


def flush_subnormal_velocities(data: mujoco.MjData, floor: float = 1e-200) -> None:
    """Zero joint velocities below ``floor``.

    Undriven joints' velocities can decay into subnormal floats, which slowed ``mj_step`` 12x in a
    prototype (mujoco-modeling.md section 6); flushing them changes nothing physical.
    """
    small = np.abs(data.qvel) < floor
    if small.any():
        data.qvel[small] = 0.0
