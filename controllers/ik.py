"""Cartesian tip targets to bending references: inverse kinematics with mink on the catheter model.

A target tip position (and, for a multi-segment catheter, optionally an approach direction of the
tip) becomes one (theta, phi) per segment (thesis 2.33/2.34: theta_xz = theta sin phi, theta_yz =
theta cos phi), the references the controllers follow (thesis 4.5.2, Fig 4.18; future work 3).

The solver works on the twin's own MuJoCo chain (a model description handed in, never the running
simulator), with mink's differential IK:

* a position task on the ``tip`` site (``mink.FrameTask``, orientation free), and for an approach
  direction an axis task on the tip's z axis (``mink.AxisAlignTask``);
* what keeps the shape realisable by the tendons: equal curvature along a segment, as MuJoCo joint
  equalities (every hinge of a segment equals that segment's first, per plane) that mink enforces
  exactly (``mink.EqualityConstraintTask`` as a QP constraint);
* joint limits: each hinge within theta_max / (hinges of its segment), and afterwards the bend of each
  segment within its theta_max (the box of the joint limits allows more at phi = 45 deg).

The segment count comes from the model (the custom numeric ``catheter_segment_joints`` the builder
writes). A target off the reachable surface (a one-segment tip has two degrees of freedom), beyond
theta_max or farther than the tube reaches gives the nearest reachable point it found, flagged
``reachable = False`` with a reason; nothing raises from inside the solver.

This is the one ``controllers`` module that uses mujoco and mink (an import-linter contract allows
exactly that); it is not imported by ``controllers/__init__``.

Example:
    >>> from twin.model.builder import build_catheter_spec          # in the composition layer
    >>> ik = CatheterIK(build_catheter_spec(params), theta_max_rad=math.radians(90))
    >>> target = ik.tip_for(((math.radians(45), math.radians(30)),))   # a reachable tip
    >>> result = ik.solve(target)
    >>> result.reachable, result.theta_rad, result.phi_rad
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import InvalidInput, InvalidParameter

__all__ = ["CatheterIK", "IKResult", "SEGMENT_JOINTS_NUMERIC"]

SEGMENT_JOINTS_NUMERIC = "catheter_segment_joints"
"""The custom numeric of the catheter model listing the joint pairs per segment (base first)."""
PLANES = ("xz", "yz")


@dataclass(frozen=True)
class IKResult:
    """One inverse-kinematics answer.

    Attributes:
        reachable: The target was reached within the tolerance, inside every segment's theta_max.
        bends_rad: (theta, phi) [rad] per segment, base first.
        tip_m: The tip the configuration reaches, base frame [m].
        residual_m: Distance from that tip to the target [m].
        approach_error_rad: Angle between the tip axis and the asked approach direction (None
            when none was asked).
        iterations: IK steps taken.
        seconds: Wall time of the solve [s].
        reason: Why it is not reachable ("" when it is).
        qpos: The joint configuration found.
    """

    reachable: bool
    bends_rad: tuple[tuple[float, float], ...]
    tip_m: NDArray[np.float64]
    residual_m: float
    approach_error_rad: float | None
    iterations: int
    seconds: float
    reason: str = ""
    qpos: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def theta_rad(self) -> float:
        """Bend of the first (or only) segment [rad]."""
        return self.bends_rad[0][0]

    @property
    def phi_rad(self) -> float:
        """Bending-plane orientation of the first (or only) segment [rad]."""
        return self.bends_rad[0][1]


def _segment_counts(model: mujoco.MjModel) -> tuple[int, ...]:
    try:
        data = model.numeric(SEGMENT_JOINTS_NUMERIC).data
    except KeyError:
        raise InvalidInput(
            f"the model has no custom numeric {SEGMENT_JOINTS_NUMERIC!r}: build it with "
            "twin.model.builder.build_catheter_spec"
        ) from None
    counts = tuple(int(round(c)) for c in data)
    if not counts or any(c < 1 for c in counts):
        raise InvalidInput(f"{SEGMENT_JOINTS_NUMERIC} = {list(data)}: expected positive counts")
    return counts


def _bend_joints(model: mujoco.MjModel, plane: str) -> list[int]:
    """Joint ids of the ``bend_<plane>_NN`` hinges, base first."""
    ids = [j for j in range(model.njnt) if model.joint(j).name.startswith(f"bend_{plane}_")]
    return sorted(ids, key=lambda j: int(model.joint(j).name.rsplit("_", 1)[1]))


class CatheterIK:
    """Tip-position (and approach) inverse kinematics of a constant-curvature-per-segment catheter.

    Args:
        spec: The catheter model (``twin.model.builder.build_catheter_spec(params, segments)``);
            copied, never changed.
        theta_max_rad: The bend one segment of the whole tube's length may reach (the thesis'
            90 deg); a segment of a fraction f of the joints reaches f theta_max (the same
            curvature).
        tolerance_m: Largest residual counted as reached [m].
        max_iterations: IK steps per solve.
    """

    def __init__(
        self,
        spec: mujoco.MjSpec,
        theta_max_rad: float,
        *,
        tolerance_m: float = 1e-4,
        max_iterations: int = 60,
    ) -> None:
        if not (math.isfinite(theta_max_rad) and 0 < theta_max_rad <= math.pi):
            raise InvalidParameter(f"theta_max_rad = {theta_max_rad!r}: allowed (0, pi]")
        if not (math.isfinite(tolerance_m) and tolerance_m > 0):
            raise InvalidParameter(f"tolerance_m = {tolerance_m!r}: must be > 0")
        if max_iterations < 1:
            raise InvalidParameter(f"max_iterations = {max_iterations!r}: must be >= 1")
        self.tolerance_m = float(tolerance_m)
        self.max_iterations = int(max_iterations)
        plain = spec.copy().compile()
        counts = _segment_counts(plain)
        self.segment_joints = counts
        joints = {p: _bend_joints(plain, p) for p in PLANES}
        if any(len(j) != sum(counts) for j in joints.values()):
            raise InvalidInput(
                f"the model has {len(joints['xz'])}/{len(joints['yz'])} xz/yz hinges; its "
                f"{SEGMENT_JOINTS_NUMERIC} says {sum(counts)} per plane"
            )
        self.theta_max_rad = tuple(theta_max_rad * c / sum(counts) for c in counts)
        ik_spec = spec.copy()
        ik_spec.compiler.degree = False
        starts = np.cumsum((0, *counts))
        self._segments: list[dict[str, list[int]]] = []
        names = {p: [plain.joint(j).name for j in joints[p]] for p in PLANES}
        for k, c in enumerate(counts):
            per_joint = self.theta_max_rad[k] / c
            members: dict[str, list[str]] = {}
            for p in PLANES:
                members[p] = names[p][starts[k] : starts[k + 1]]
                for name in members[p]:
                    j = ik_spec.joint(name)
                    j.range = [-per_joint, per_joint]
                    j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                for name in members[p][1:]:
                    eq = ik_spec.add_equality(
                        type=mujoco.mjtEq.mjEQ_JOINT, name1=name, name2=members[p][0]
                    )
                    eq.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]  # q_name = q_first
            self._segments.append(members)  # type: ignore[arg-type]
        self.model = ik_spec.compile()
        self._qadr = [
            {p: [int(self.model.joint(n).qposadr[0]) for n in seg[p]] for p in PLANES}
            for seg in self._segments  # type: ignore[union-attr]
        ]
        self._tip = self.model.site("tip").id
        self.configuration = mink.Configuration(self.model)
        self._position = mink.FrameTask("tip", "site", position_cost=1.0, orientation_cost=0.0)
        self._axis = mink.AxisAlignTask("tip", "site", axis=(0.0, 0.0, 1.0), cost=0.05)
        self._equal = mink.EqualityConstraintTask(self.model, cost=1.0)
        self._limits = [mink.ConfigurationLimit(self.model)]
        self.length_m = float(np.linalg.norm(self._tip_at(np.zeros(self.model.nq))))

    @property
    def n_segments(self) -> int:
        return len(self.segment_joints)

    def _tip_at(self, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
        data = mujoco.MjData(self.model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        return data.site_xpos[self._tip].copy()

    def bends(self, qpos: NDArray[np.float64]) -> tuple[tuple[float, float], ...]:
        """(theta, phi) [rad] of each segment of ``qpos``: the plane angles are the sums of the
        segment's hinges, theta = hypot(theta_xz, theta_yz), phi = atan2(theta_xz, theta_yz)."""
        out = []
        for adr in self._qadr:
            xz, yz = float(np.sum(qpos[adr["xz"]])), float(np.sum(qpos[adr["yz"]]))
            theta = math.hypot(xz, yz)
            out.append((theta, math.atan2(xz, yz) if theta > 0 else 0.0))
        return tuple(out)

    def qpos_for(self, bends_rad: tuple[tuple[float, float], ...]) -> NDArray[np.float64]:
        """The constant-curvature configuration of (theta, phi) per segment."""
        if len(bends_rad) != self.n_segments:
            raise InvalidInput(f"{len(bends_rad)} bends for {self.n_segments} segment(s)")
        q = np.zeros(self.model.nq)
        for (theta, phi), adr in zip(bends_rad, self._qadr, strict=True):
            n = len(adr["xz"])
            q[adr["xz"]] = theta * math.sin(phi) / n
            q[adr["yz"]] = theta * math.cos(phi) / n
        return q

    def tip_for(self, bends_rad: tuple[tuple[float, float], ...]) -> NDArray[np.float64]:
        """The tip [m] of (theta, phi) per segment (forward kinematics of the chain)."""
        return self._tip_at(self.qpos_for(bends_rad))

    def solve(
        self,
        target_m: ArrayLike,
        approach: ArrayLike | None = None,
        initial_bends_rad: tuple[tuple[float, float], ...] | None = None,
    ) -> IKResult:
        """Solve for ``target_m`` (base frame [m]); ``approach`` is the tip direction wanted.

        Raises:
            InvalidInput: a target or approach that is not 3 finite numbers, or a zero approach
                (bad input, not a property of the target: those give ``reachable = False``).
        """
        t0 = time.perf_counter()
        target = np.asarray(target_m, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise InvalidInput(f"IK target must be 3 finite numbers x, y, z [m], got {target_m!r}")
        direction = None
        if approach is not None:
            direction = np.asarray(approach, dtype=float)
            norm = float(np.linalg.norm(direction)) if direction.shape == (3,) else 0.0
            if not (math.isfinite(norm) and norm > 0):
                raise InvalidInput(
                    f"approach must be 3 finite numbers, not all 0; got {approach!r}"
                )
            direction = direction / norm
        if initial_bends_rad is not None:
            q = self.qpos_for(initial_bends_rad)
        else:  # slightly bent towards the target: the straight tube is a singular start
            q = self.qpos_for(((1e-3, math.atan2(target[0], target[1])),) * self.n_segments)
        cfg = self.configuration
        cfg.update(q)
        self._position.set_target(mink.SE3.from_translation(target))
        tasks: list[mink.Task] = [self._position]
        if direction is not None:
            self._axis.set_target(direction)
            tasks.append(self._axis)
        iterations = 0
        reason = ""
        previous = math.inf
        for iterations in range(1, self.max_iterations + 1):  # noqa: B007 - reported after
            try:
                velocity = mink.solve_ik(
                    cfg,
                    tasks,
                    1.0,
                    "daqp",
                    damping=1e-9,
                    limits=self._limits,
                    constraints=[self._equal],
                )
            except mink.MinkError as exc:  # never raise from inside the solver
                reason = f"solver stopped: {type(exc).__name__}"
                break
            cfg.integrate_inplace(velocity, 1.0)
            err = float(np.linalg.norm(cfg.data.site_xpos[self._tip] - target))
            step = float(np.max(np.abs(velocity))) if velocity.size else 0.0
            if err < 1e-9 or step < 1e-10 or abs(previous - err) < 1e-12:
                break
            previous = err
        q = cfg.q.copy()
        bends = list(self.bends(q))
        for k, (theta, phi) in enumerate(bends):  # the joint box allows more than theta_max
            if theta > self.theta_max_rad[k] * (1 + 1e-9):
                bends[k] = (self.theta_max_rad[k], phi)
                reason = reason or f"beyond theta_max of segment {k + 1}"
        if reason.startswith("beyond"):
            q = self.qpos_for(tuple(bends))
        tip = self._tip_at(q)
        residual = float(np.linalg.norm(tip - target))
        approach_error = None
        if direction is not None:
            data = mujoco.MjData(self.model)
            data.qpos[:] = q
            mujoco.mj_kinematics(self.model, data)
            axis = data.site_xmat[self._tip].reshape(3, 3)[:, 2]
            approach_error = math.acos(max(-1.0, min(1.0, float(axis @ direction))))
        if not reason and residual > self.tolerance_m:
            if target[2] < 0:
                reason = "behind the base (z < 0)"
            elif np.linalg.norm(target) > self.length_m:
                reason = "farther than the tube reaches"
            else:
                reason = "off the reachable surface"
        return IKResult(
            reachable=not reason,
            bends_rad=tuple(bends),
            tip_m=tip,
            residual_m=residual,
            approach_error_rad=approach_error,
            iterations=iterations,
            seconds=time.perf_counter() - t0,
            reason=reason,
            qpos=q,
        )
